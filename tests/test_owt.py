"""scenecut3d._owt.mean_pb_hierarchy_of_maps: higra's C++ run from the native core, edge weights
included, gives higra's own result (tree, altitudes, region adjacency graph) on the pipeline's
boundary maps, and releases the GIL."""

from __future__ import annotations

import threading
from pathlib import Path

import higra as hg
import numpy as np
import pytest

from scenecut3d import SceneCut, _native
from scenecut3d._owt import mean_pb_hierarchy_of_maps
from scenecut3d.synthetic import generate_scene

INDEX = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real" / "index.json"


def graph_weights(strength, orientation, levels=64):
    strength = (np.floor(strength * levels) / levels).astype(np.float32)
    graph = hg.get_4_adjacency_graph(strength.shape)
    return (graph, hg.weight_graph(graph, strength, hg.WeightFunction.mean),
            hg.weight_graph(graph, orientation, hg.WeightFunction.source))


def assert_same_as_higra(strength, orientation, levels=64):
    """mean_pb_hierarchy_of_maps of the quantised map against higra's own, and the saliency computed next."""
    quantised = (np.floor(strength * levels) / levels).astype(np.float32)
    graph, weights, orientations = graph_weights(strength, orientation, levels)
    tree, altitudes = hg.mean_pb_hierarchy(graph, weights, strength.shape, orientations)
    ours, our_altitudes = mean_pb_hierarchy_of_maps(graph, quantised, orientation)
    assert_same_trees(graph, (tree, altitudes), (ours, our_altitudes))
    rag, our_rag = hg.CptHierarchy.get_leaf_graph(tree), hg.CptHierarchy.get_leaf_graph(ours)
    # what the hierarchy stage does next works on it as on higra's
    assert np.array_equal(hg.saliency(tree, altitudes, rag, handle_rag=False), hg.saliency(ours, our_altitudes, our_rag, handle_rag=False))
    return ours


@pytest.fixture(scope="module")
def boundaries():
    cut = SceneCut()
    maps = [cut(generate_scene(seed, 320, 240).frame()).boundary for seed in (0, 3)]
    if INDEX.is_file():
        from scenecut3d.datasets import read_index

        maps.append(cut(read_index(INDEX)[0].frame()).boundary)
    return maps


def test_same_hierarchy_as_higra_on_pipeline_boundary_maps(boundaries):
    for boundary in boundaries:
        tree = assert_same_as_higra(boundary.strength, boundary.orientation)
        assert tree.num_leaves() > 20


def assert_same_trees(graph, reference, ours):
    (tree, altitudes), (our_tree, our_altitudes) = reference, ours
    assert np.array_equal(tree.parents(), our_tree.parents())
    assert np.array_equal(altitudes, our_altitudes)
    rag, our_rag = hg.CptHierarchy.get_leaf_graph(tree), hg.CptHierarchy.get_leaf_graph(our_tree)
    for get in (hg.CptRegionAdjacencyGraph.get_vertex_map, hg.CptRegionAdjacencyGraph.get_edge_map):
        assert np.array_equal(get(rag), get(our_rag))
    assert all(np.array_equal(a, b) for a, b in zip(rag.edge_list(), our_rag.edge_list()))
    assert hg.CptRegionAdjacencyGraph.get_pre_graph(our_rag) is graph


def test_non_contiguous_maps_are_copied_not_misread(boundaries):
    strength, orientation = boundaries[0].strength, boundaries[0].orientation
    quantised = (np.floor(strength * 64) / 64).astype(np.float32)
    graph = hg.get_4_adjacency_graph(strength[:, ::2].shape)
    assert_same_trees(graph, mean_pb_hierarchy_of_maps(graph, np.ascontiguousarray(quantised[:, ::2]), np.ascontiguousarray(orientation[:, ::2])),
                      mean_pb_hierarchy_of_maps(graph, quantised[:, ::2], orientation[:, ::2]))


def test_of_maps_bad_arguments_raise():
    good = np.zeros((3, 4), dtype=np.float32)
    with pytest.raises(TypeError, match="strength must have dtype float32"):
        _native.mean_pb_hierarchy_of_maps(good.astype(np.float64), good)
    with pytest.raises(TypeError, match="orientation must be a numpy float32 array"):
        _native.mean_pb_hierarchy_of_maps(good, None)
    with pytest.raises(ValueError, match=r"orientation must have shape \(3, 4\) as strength"):
        _native.mean_pb_hierarchy_of_maps(good, np.zeros((4, 3), dtype=np.float32))
    with pytest.raises(ValueError, match=r"strength must have shape \(H, W\)"):
        _native.mean_pb_hierarchy_of_maps(np.zeros(12, dtype=np.float32), good)
    with pytest.raises(ValueError, match="the grid needs 1 <= height"):
        _native.mean_pb_hierarchy_of_maps(np.zeros((0, 4), dtype=np.float32), np.zeros((0, 4), dtype=np.float32))


def test_same_hierarchy_on_degenerate_grids():
    rng = np.random.default_rng(0)
    for shape in [(1, 2), (1, 9), (7, 1), (9, 1), (2, 2), (5, 6)]:
        assert_same_as_higra(rng.random(shape).astype(np.float32), (rng.random(shape) * np.pi).astype(np.float32))
    flat = np.zeros((6, 8), dtype=np.float32)
    assert assert_same_as_higra(flat, flat).num_leaves() == 1  # no contour: one region


def test_edge_weights_are_higras_on_unquantised_maps():
    # The native core forms higra's mean and source edge weights itself: on float32 maps of any
    # magnitude (ties, huge and tiny values, orientations beyond ±π) they must give higra's hierarchy.
    rng = np.random.default_rng(1)
    shape = (37, 53)
    strength = (rng.random(shape) * 10.0 ** rng.integers(-30, 30, shape)).astype(np.float32)
    strength[rng.random(shape) < 0.2] = 0.5
    orientation = rng.normal(scale=10, size=shape).astype(np.float32)
    graph = hg.get_4_adjacency_graph(shape)
    reference = hg.mean_pb_hierarchy(graph, hg.weight_graph(graph, strength, hg.WeightFunction.mean), shape,
                                     hg.weight_graph(graph, orientation, hg.WeightFunction.source))
    ours = mean_pb_hierarchy_of_maps(graph, strength, orientation)
    assert_same_trees(graph, reference, ours)
    assert ours[0].num_leaves() > 20


def test_releases_the_gil(boundaries, ticks_during):
    boundary = boundaries[0]
    assert ticks_during(lambda: _native.mean_pb_hierarchy_of_maps(boundary.strength, boundary.orientation), repeats=3) > 0


def test_concurrent_calls_are_safe_and_give_the_same_result(boundaries):
    # higra's binary partition tree takes its heap nodes from one process-wide pool: without the
    # native core's lock, threads calling at once crashed the process.
    strength, orientation = boundaries[0].strength, boundaries[0].orientation
    reference = _native.mean_pb_hierarchy_of_maps(strength, orientation)
    mismatches = []

    def work(_):
        for _ in range(6):
            result = _native.mean_pb_hierarchy_of_maps(strength, orientation)
            if not same_result(result, reference):
                mismatches.append(result)

    run_in_threads(work, 3)
    assert not mismatches


def same_result(result, reference):
    return all(np.array_equal(result[k], reference[k]) for k in ("parents", "altitudes", "vertex_map", "edge_map"))


def run_in_threads(work, n):
    """``work(i)`` for i in 0..n-1, each on a thread of its own, all at once; returns when all are done."""
    threads = [threading.Thread(target=work, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()


def test_threads_on_frames_of_different_shapes_share_the_grid_graph_safely(boundaries):
    # The native core keeps one grid graph, of the last shape, for all threads: a thread must keep the
    # graph it started with while another thread's shape replaces it.
    maps = [(b.strength, b.orientation) for b in boundaries[:2]]
    maps.append(tuple(np.ascontiguousarray(m[: m.shape[0] // 2, : m.shape[1] // 3]) for m in maps[0]))
    references = [_native.mean_pb_hierarchy_of_maps(s, o) for s, o in maps]
    assert len({s.shape for s, _ in maps}) >= 2
    mismatches = []

    def work(start):
        for k in range(12):
            i = (start + k) % len(maps)
            if not same_result(_native.mean_pb_hierarchy_of_maps(*maps[i]), references[i]):
                mismatches.append(i)

    run_in_threads(work, 3)
    assert not mismatches
