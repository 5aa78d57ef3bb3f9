"""scenecut3d._owt.mean_pb_hierarchy: higra's C++ run from the native core gives higra's own result
(tree, altitudes, region adjacency graph) on the pipeline's boundary maps, and releases the GIL."""

from __future__ import annotations

from pathlib import Path

import higra as hg
import numpy as np
import pytest

from scenecut3d import SceneCut, _native
from scenecut3d._owt import mean_pb_hierarchy
from scenecut3d.synthetic import generate_scene

INDEX = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real" / "index.json"


def graph_weights(strength, orientation, levels=64):
    strength = (np.floor(strength * levels) / levels).astype(np.float32)
    graph = hg.get_4_adjacency_graph(strength.shape)
    return (graph, hg.weight_graph(graph, strength, hg.WeightFunction.mean),
            hg.weight_graph(graph, orientation, hg.WeightFunction.source))


def assert_same_as_higra(graph, weights, shape, orientations):
    tree, altitudes = hg.mean_pb_hierarchy(graph, weights, shape, orientations)
    ours, our_altitudes = mean_pb_hierarchy(graph, weights, shape, orientations)
    assert np.array_equal(tree.parents(), ours.parents())
    assert np.array_equal(altitudes, our_altitudes)
    rag, our_rag = hg.CptHierarchy.get_leaf_graph(tree), hg.CptHierarchy.get_leaf_graph(ours)
    assert np.array_equal(hg.CptRegionAdjacencyGraph.get_vertex_map(rag), hg.CptRegionAdjacencyGraph.get_vertex_map(our_rag))
    assert np.array_equal(hg.CptRegionAdjacencyGraph.get_edge_map(rag), hg.CptRegionAdjacencyGraph.get_edge_map(our_rag))
    assert all(np.array_equal(a, b) for a, b in zip(rag.edge_list(), our_rag.edge_list()))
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
        graph, weights, orientations = graph_weights(boundary.strength, boundary.orientation)
        tree = assert_same_as_higra(graph, weights, boundary.shape, orientations)
        assert tree.num_leaves() > 20


def test_same_hierarchy_on_degenerate_grids():
    rng = np.random.default_rng(0)
    for shape in [(1, 2), (1, 9), (7, 1), (2, 2), (5, 6)]:
        graph, weights, orientations = graph_weights(rng.random(shape), rng.random(shape) * np.pi)
        assert_same_as_higra(graph, weights, shape, orientations)
    graph, weights, orientations = graph_weights(np.zeros((6, 8)), np.zeros((6, 8)))
    assert_same_as_higra(graph, weights, (6, 8), orientations)  # no contour: one region


def test_bad_arguments_raise():
    good = np.zeros(17)  # a 3x4 grid has 3*3 + 2*4 = 17 edges
    with pytest.raises(ValueError, match=r"edge_weights must have shape \(17,\)"):
        _native.mean_pb_hierarchy(np.zeros(16), good, 3, 4)
    with pytest.raises(ValueError, match=r"edge_orientations must have shape \(17,\)"):
        _native.mean_pb_hierarchy(good, np.zeros(18), 3, 4)
    with pytest.raises(TypeError, match="edge_weights must have dtype float64"):
        _native.mean_pb_hierarchy(good.astype(np.float32), good, 3, 4)
    with pytest.raises(TypeError, match="edge_orientations must be a numpy float64 array"):
        _native.mean_pb_hierarchy(good, None, 3, 4)
    with pytest.raises(ValueError, match="the grid needs 1 <= height"):
        _native.mean_pb_hierarchy(np.zeros(0), np.zeros(0), 0, 4)


def test_releases_the_gil(boundaries, ticks_during):
    boundary = boundaries[0]
    _, weights, orientations = graph_weights(boundary.strength, boundary.orientation)
    assert ticks_during(lambda: _native.mean_pb_hierarchy(weights, orientations, *boundary.shape), repeats=3) > 0


def test_concurrent_calls_are_safe_and_give_the_same_result(boundaries):
    # higra's binary partition tree takes its heap nodes from one process-wide pool: without the
    # native core's lock, threads calling at once crashed the process.
    import threading

    _, weights, orientations = graph_weights(boundaries[0].strength, boundaries[0].orientation)
    reference = _native.mean_pb_hierarchy(weights, orientations, *boundaries[0].shape)
    mismatches = []

    def work():
        for _ in range(6):
            result = _native.mean_pb_hierarchy(weights, orientations, *boundaries[0].shape)
            if not all(np.array_equal(result[k], reference[k]) for k in ("parents", "altitudes", "vertex_map", "edge_map")):
                mismatches.append(result)

    threads = [threading.Thread(target=work) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not mismatches

