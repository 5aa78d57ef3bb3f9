"""The fused instance map (scenecut3d.fusion) and the generated camera paths it is measured on.

Small frames (160×120), four-frame paths and coarse voxels keep these fast; the association is
tested with the real pipeline and with the sequence's exact instance images as the segmentation
(an oracle segmenter), which isolates the map's part: ids, births, merges, votes and outputs.
"""

from __future__ import annotations

import json
import os
from types import SimpleNamespace

import numpy as np
import pytest
import trimesh
from PIL import Image

from scenecut3d import Frame, SceneCut
from scenecut3d.evaluation import swapped_segmentation_covering
from scenecut3d.fusion import FusionConfig, InstanceMap, fuse, render
from scenecut3d.synthetic import generate_scene, sequence

SIZE = (160, 120)
CONFIG = FusionConfig(voxel_size=0.03, sdf_trunc=0.09, min_weight=1, label_stride=1)


@pytest.fixture(scope="module")
def seq():
    return sequence(0, n_frames=4, width=SIZE[0], height=SIZE[1])


def oracle(seq, split=None):
    """A segmenter giving each frame its exact instance image (``split``: {frame index: instance id}
    cut in two halves by image column in that frame), as a duck-typed Segmentation."""
    by_frame = {}

    def segment(frame):
        k = by_frame[id(frame)]
        scene = seq.scenes[k]
        labels = scene.instances.copy()
        if split and k in split:
            rows, cols = np.nonzero(labels == split[k])
            right = cols > np.median(cols)
            labels[rows[right], cols[right]] = labels.max() + 1
        segments = []
        for i in np.unique(labels[labels > 0]):
            plane = scene.planes.get(int(i))
            segments.append(SimpleNamespace(id=int(i), kind="plane" if plane is not None else "object", plane=plane))
        return SimpleNamespace(frame=frame, labels=labels, segments=segments)

    frames = []
    for k, scene in enumerate(seq.scenes):
        frame = scene.frame()
        by_frame[id(frame)] = k
        frames.append(frame)
    return segment, frames


def fuse_oracle(seq, split=None, config=CONFIG):
    segment, frames = oracle(seq, split)
    fused = InstanceMap(config, segmenter=segment)
    for frame, pose in zip(frames, seq.poses):
        fused.integrate(frame, pose)
    return fused


def majority_ids(fused, seq, name):
    """The id most pixels of the true instance ``name`` carry, in every frame that shows it."""
    t = next(i for i, n in seq.names.items() if n == name)
    out = []
    for k, scene in enumerate(seq.scenes):
        ids = fused.labels_for(k)[scene.instances == t]
        ids = ids[ids > 0]
        if len(ids) >= 20:
            out.append(int(np.bincount(ids).argmax()))
    return out


@pytest.fixture(scope="module")
def fused_scenecut(seq):
    return fuse(seq.frames, seq.poses, config=CONFIG)


def test_sequence_ids_and_poses_hold_across_frames(seq):
    first = generate_scene(0, *SIZE)
    np.testing.assert_allclose(seq.scenes[0].pose, first.pose)
    np.testing.assert_array_equal(seq.scenes[0].color, first.color)
    assert not np.allclose(seq.scenes[1].pose, seq.scenes[0].pose)
    # every frame's clean depth, back-projected through its pose, lands on the surface of its own instance
    for scene in seq.scenes:
        frame = Frame.from_arrays(scene.color, scene.clean_depth, scene.intrinsics, depth_scale=1.0)
        valid = frame.valid & (scene.instances > 0)
        world = frame.xyz[valid].astype(np.float64) @ scene.pose[:3, :3].T + scene.pose[:3, 3]
        assert np.mean(seq.instances_at(world) == scene.instances[valid]) > 0.995
        assert {seq.names[i] for i in np.unique(scene.instances) if i} == set(scene.names.values())
        for i, plane in scene.planes.items():
            assert seq.kinds[i] == "plane"


def test_exact_segments_give_one_id_per_instance(seq):
    fused = fuse_oracle(seq)
    for name in ("floor", "table_top", "wall_1", "box_1"):
        ids = majority_ids(fused, seq, name)
        assert len(ids) == len(seq.scenes) and len(set(ids)) == 1, (name, ids)
    mesh = fused.mesh()
    truth = seq.instances_at(mesh.vertices)
    covering = swapped_segmentation_covering(mesh.vertex_attributes["instance"][None], truth[None])
    assert covering > 0.9
    kinds = {i.id: i.kind for i in fused.instances}
    assert kinds[majority_ids(fused, seq, "floor")[0]] == "plane"
    assert kinds[majority_ids(fused, seq, "box_1")[0]] == "object"


def test_fragments_merge_and_earlier_frames_follow(seq):
    box = next(i for i, n in seq.names.items() if n == "table_top")
    fused = fuse_oracle(seq, split={0: box})
    first = fused.labels_for(0)[seq.scenes[0].instances == box]
    # frame 0 saw two segments; the later frames showed one surface, and the map merged them
    assert len(np.unique(first[first > 0])) == 1
    assert len(set(majority_ids(fused, seq, "table_top"))) == 1


def assert_block_list_is_the_hash_maps(voxels):
    """The map's own list of blocks and buffer indices (for the frames' block tables) is the grid's hash map."""
    active = voxels.hashmap.active_buf_indices().numpy().astype(np.int64)
    keys = voxels.hashmap.key_tensor().numpy()[active]
    assert len(active) == len(voxels._keys) > 0
    assert sorted(zip(map(tuple, keys.tolist()), active.tolist())) == \
        sorted(zip(map(tuple, voxels._keys.tolist()), voxels._index.tolist()))


def test_the_map_survives_growth_past_its_capacity(seq):
    reference = fuse_oracle(seq, config=CONFIG.replace(block_count=100_000))
    fused = fuse_oracle(seq, config=CONFIG.replace(block_count=8))  # grows (moving every block) several times
    assert_block_list_is_the_hash_maps(fused._voxels)
    capacity = fused._voxels.hashmap.capacity()
    assert capacity > 8 and capacity < reference._voxels.hashmap.capacity()
    assert fused._voxels.block_count() == reference._voxels.block_count()
    for k in range(len(seq.scenes)):
        np.testing.assert_array_equal(fused.labels_for(k), reference.labels_for(k))
    summary = [(i.id, i.kind, i.frames, i.voxel_count) for i in fused.instances]
    assert summary == [(i.id, i.kind, i.frames, i.voxel_count) for i in reference.instances] and len(summary) > 5
    # the automatic capacity, sized from the first frame, holds this short path without growing
    segment, frames = oracle(seq)
    auto = InstanceMap(CONFIG, segmenter=segment)
    auto.integrate(frames[0], seq.poses[0])
    first = auto._voxels.hashmap.capacity()
    assert first >= 3 * auto._voxels.block_count()
    for frame, pose in zip(frames[1:], seq.poses[1:]):
        auto.integrate(frame, pose)
    assert auto._voxels.hashmap.capacity() == first
    np.testing.assert_array_equal(auto.labels_for(3), reference.labels_for(3))


def test_instances_seen_in_few_frames_are_left_out_of_the_summary(seq, tmp_path):
    every = fuse_oracle(seq, config=CONFIG.replace(min_frames=1))
    fused = fuse_oracle(seq, config=CONFIG.replace(min_frames=3))
    rare = {i.id for i in every.instances if len(i.frames) < 3}
    assert rare  # the path shows at least one instance in fewer than 3 of its 4 frames
    kept = [(i.id, i.kind, i.frames, i.voxel_count) for i in every.instances if i.id not in rare]
    assert [(i.id, i.kind, i.frames, i.voxel_count) for i in fused.instances] == kept
    ids = {i.id for i in fused.instances}
    labels = fused.mesh().vertex_attributes["instance"]
    assert set(np.unique(labels)) - {0} <= ids
    assert np.isin(every.mesh().vertex_attributes["instance"], list(rare)).any()
    for k in range(len(seq.scenes)):  # the frames keep every id
        np.testing.assert_array_equal(fused.labels_for(k), every.labels_for(k))
    summary = json.loads(fused.export(tmp_path / "out")["instances"].read_text())
    assert {e["id"] for e in summary["instances"]} == ids and summary["config"]["min_frames"] == 3
    with pytest.raises(ValueError, match="min_frames must be >= 1"):
        FusionConfig(min_frames=0)


def test_frame_blocks_hold_the_surface_in_fewer_voxels_than_open3d(seq, monkeypatch):
    import open3d as o3d
    import open3d.core as o3c

    from scenecut3d.fusion import _voxels

    voxels = InstanceMap(CONFIG)._voxels  # 4³ blocks, margin half the truncation distance
    frame, pose = seq.scenes[2].frame(), seq.poses[2]
    depth, k = np.nan_to_num(frame.depth, nan=0.0), frame.intrinsics.matrix
    blocks = voxels.frame_blocks(depth, k, pose)
    assert blocks.dtype == np.int32 and len(np.unique(blocks, axis=0)) == len(blocks)  # Open3D needs them unique
    # the voxels of every second pixel's surface point, and of the points margin in front of and behind it
    xyz = frame.xyz[::2, ::2].reshape(-1, 3)
    xyz = xyz[np.isfinite(xyz[:, 2])]
    held = {tuple(b) for b in blocks}
    for offset in (-voxels.margin, 0.0, voxels.margin):
        points = xyz * ((xyz[:, 2] + offset) / xyz[:, 2])[:, None] @ pose[:3, :3].T + pose[:3, 3]
        of_points = np.floor_divide(voxels.voxels_of(points), voxels.res)
        assert np.mean([tuple(b) in held for b in of_points]) > 0.999  # float32 rounding may move a boundary point
    # Open3D's own blocks (8³, every fourth pixel's ray, the whole truncation distance) hold far more voxels
    grid = o3d.t.geometry.VoxelBlockGrid(("tsdf", "weight"), (o3c.float32, o3c.float32), (1, 1), CONFIG.voxel_size, 8, 100)
    theirs = grid.compute_unique_block_coordinates(o3d.t.geometry.Image(o3c.Tensor(depth[:, :, None].astype(np.float32))),
                                                   o3c.Tensor(k), o3c.Tensor(np.linalg.inv(pose)), 1.0, CONFIG.depth_max,
                                                   CONFIG.sdf_trunc / CONFIG.voxel_size)
    assert len(blocks) * 4 ** 3 < 0.8 * theirs.shape[0] * 8 ** 3
    # a wider margin: more blocks, among them (nearly: the samples along the rays differ) all of the default's
    wide = {tuple(b) for b in InstanceMap(CONFIG.replace(block_margin=CONFIG.sdf_trunc))._voxels.frame_blocks(depth, k, pose)}
    assert len(wide) > 1.1 * len(blocks) and len(held & wide) > 0.95 * len(held)
    # nothing within range: no blocks
    assert voxels.frame_blocks(np.zeros_like(depth), k, pose).shape == (0, 3)
    # a box too large to mark: the same blocks by sorting
    monkeypatch.setattr(_voxels, "_MAX_MARK", 0)
    np.testing.assert_array_equal(voxels.frame_blocks(depth, k, pose), blocks)


@pytest.mark.parametrize("color, resolution", [(True, 4), (False, 4), (True, 3)])
def test_tsdf_integration_is_open3ds(seq, color, resolution):
    """The native integration makes the grid Open3D's ``VoxelBlockGrid.integrate`` makes from the same blocks
    (in rows of four voxels, and one at a time where a block's rows are not a multiple of four)."""
    import open3d as o3d
    import open3d.core as o3c

    from scenecut3d.fusion._voxels import VoxelMap

    ours = VoxelMap(CONFIG.voxel_size, CONFIG.sdf_trunc, CONFIG.depth_max, resolution, block_count=8,
                    color=color)  # grows
    names = ("tsdf", "weight", "color")[:3 if color else 2]
    theirs = o3d.t.geometry.VoxelBlockGrid(names, (o3c.float32,) * len(names), (1, 1, 3)[:len(names)],
                                           CONFIG.voxel_size, ours.res, 100_000, o3c.Device("CPU:0"))
    for scene, pose in zip(seq.scenes, seq.poses):
        frame = scene.frame()
        depth, k = np.nan_to_num(frame.depth, nan=0.0).astype(np.float32), frame.intrinsics.matrix
        # Open3D takes a voxel's colour from a pixel unprojected and projected again, which in the first row
        # or column may land just outside the image and leave the colour out; no depth there, no such voxel
        depth[[0, -1]], depth[:, [0, -1]] = 0, 0
        blocks = ours.frame_blocks(depth, k, pose)
        ours.integrate(blocks, depth, frame.color, k, pose)
        images = [o3d.t.geometry.Image(o3c.Tensor(depth[:, :, None]))]
        if color:
            images.append(o3d.t.geometry.Image(o3c.Tensor(frame.color.astype(np.float32) / 255.0)))
        theirs.integrate(o3c.Tensor(blocks), *images, o3c.Tensor(k, o3c.float64), o3c.Tensor(np.linalg.inv(pose)),
                         1.0, CONFIG.depth_max, CONFIG.sdf_trunc / CONFIG.voxel_size)
    assert ours.hashmap.capacity() > 8
    assert_block_list_is_the_hash_maps(ours)
    assert theirs.hashmap().size() == ours.block_count()
    index, found = theirs.hashmap().find(o3c.Tensor(ours._keys))
    assert found.numpy().all()
    mine, reference = ours._hash_find(ours._keys), index.numpy()
    weight = ours.grid.attribute("weight").numpy()[mine]
    assert (weight > 0).sum() > 10_000 and weight.max() == len(seq.scenes)
    np.testing.assert_array_equal(weight, theirs.attribute("weight").numpy()[reference])
    # Open3D's truncation distance is voxel_size × multiplier in float32, one rounding more than ours
    np.testing.assert_allclose(ours.grid.attribute("tsdf").numpy()[mine], theirs.attribute("tsdf").numpy()[reference],
                               rtol=0, atol=1e-6)
    if color:
        np.testing.assert_array_equal(ours.grid.attribute("color").numpy()[mine],
                                      theirs.attribute("color").numpy()[reference])


def test_blocks_just_allocated_are_zeroed_by_their_integration(seq):
    """Open3D does not promise zeroed buffers: the integration zeroes the TSDF, weight and colour of the blocks
    allocate() just activated (and only those), allocate() their label channels."""
    from scenecut3d.fusion._voxels import VoxelMap

    frame, pose = seq.scenes[0].frame(), seq.poses[0]
    k = frame.intrinsics.matrix
    grids = []
    for garbage, zero_fresh in ((False, True), (True, True), (True, False)):
        voxels = VoxelMap(CONFIG.voxel_size, CONFIG.sdf_trunc, CONFIG.depth_max)
        blocks = voxels.frame_blocks(frame.depth, k, pose)
        index, fresh = voxels.allocate(blocks)
        assert fresh.all() and not voxels._channel("label")[index].any() and not voxels._channel("votes")[index].any()
        if garbage:
            for name in ("tsdf", "weight", "color"):
                voxels.grid.attribute(name).numpy()[index] = 7.0
        voxels.tsdf_update(blocks, index, fresh if zero_fresh else np.zeros_like(fresh), frame.depth, frame.color, k,
                           pose)()
        grids.append([voxels.grid.attribute(a).numpy()[index] for a in ("tsdf", "weight", "color")])
        assert not voxels.allocate(blocks)[1].any()  # allocated now: nothing fresh
    assert (grids[0][1] > 0).sum() > 1000 and (grids[0][1] == 0).sum() > 1000  # integrated voxels and others
    for clean, zeroed, kept in zip(*grids):
        np.testing.assert_array_equal(zeroed, clean)
        assert (kept == 7.0).any() and not np.array_equal(kept, clean)


def test_nan_depth_is_no_depth(seq):
    """A frame's depth goes to the block search and the TSDF as the Frame holds it: NaN where there is none."""
    from scenecut3d.fusion._voxels import VoxelMap

    frame, pose = seq.scenes[0].frame(), seq.poses[0]
    assert np.isnan(frame.depth).any()
    grids = []
    for depth in (frame.depth, np.nan_to_num(frame.depth, nan=0.0)):
        voxels = VoxelMap(CONFIG.voxel_size, CONFIG.sdf_trunc, CONFIG.depth_max)
        blocks = voxels.frame_blocks(depth, frame.intrinsics.matrix, pose)
        voxels.integrate(blocks, depth, frame.color, frame.intrinsics.matrix, pose)
        index = voxels._hash_find(blocks)
        grids.append([blocks] + [voxels.grid.attribute(a).numpy()[index] for a in ("tsdf", "weight", "color")])
    assert grids[0][2].sum() > 1000
    for with_nan, with_zero in zip(*grids):
        np.testing.assert_array_equal(with_nan, with_zero)


def test_mesh_labels_do_not_depend_on_the_face_order():
    """Unlabelled vertices take their labelled neighbours' smallest label, whatever order the faces come in."""
    from scenecut3d.fusion._outputs import _fill

    n = 41  # a strip of triangles: label 2 at its left end, 1 at its right end, nothing between
    top, bottom = np.arange(n), np.arange(n, 2 * n)
    faces = np.concatenate([np.stack([top[:-1], bottom[:-1], top[1:]], axis=1),
                            np.stack([top[1:], bottom[:-1], bottom[1:]], axis=1)])
    labels = np.zeros(2 * n, np.int32)
    labels[[0, n]], labels[[n - 1, 2 * n - 1]] = 2, 1
    filled = _fill(labels, faces, rounds=n)
    assert set(filled[:5]) == {2} and set(filled[n - 5:n]) == {1} and (filled > 0).all()
    rng = np.random.default_rng(0)
    for _ in range(8):
        shuffled = faces[rng.permutation(len(faces))][:, rng.permutation(3)]
        np.testing.assert_array_equal(_fill(labels, shuffled, rounds=n), filled)
    assert _fill(labels, faces, rounds=2)[n // 2] == 0  # only as far as the rounds reach


def test_without_colour_the_map_is_the_same_but_grey(seq):
    coloured, grey = fuse_oracle(seq), fuse_oracle(seq, config=CONFIG.replace(color=False))
    for k in range(len(seq.scenes)):
        np.testing.assert_array_equal(grey.labels_for(k), coloured.labels_for(k))
    assert [(i.id, i.kind, i.frames, i.voxel_count) for i in grey.instances] == \
        [(i.id, i.kind, i.frames, i.voxel_count) for i in coloured.instances]
    mesh, reference = grey.mesh(), coloured.mesh()
    np.testing.assert_array_equal(np.unique(mesh.vertices, axis=0), np.unique(reference.vertices, axis=0))  # any order
    assert len(np.unique(mesh.visual.vertex_colors[:, :3], axis=0)) == 1  # one grey
    assert len(np.unique(reference.visual.vertex_colors[:, :3], axis=0)) > 100
    with pytest.raises(TypeError, match="color must be True or False"):
        FusionConfig(color="yes")


def test_a_frames_block_table_answers_as_the_hash_map(seq):
    fused = fuse_oracle(seq)
    voxels = fused._voxels
    assert_block_list_is_the_hash_maps(voxels)
    frame, pose = seq.scenes[1].frame(), seq.poses[1]
    blocks = voxels.frame_blocks(np.nan_to_num(frame.depth, nan=0.0), frame.intrinsics.matrix, pose)
    voxels.begin_frame(blocks, reach=3)
    assert voxels._table is not None
    rng = np.random.default_rng(0)
    lo, hi = blocks.min(axis=0) - 3, blocks.max(axis=0) + 3  # inside and outside the table's box
    queries = np.concatenate([blocks, rng.integers(lo, hi + 1, size=(5000, 3))]).astype(np.int32)
    expected = voxels._hash_find(queries)
    assert (expected >= 0).sum() > len(blocks) // 2 and (expected < 0).sum() > 100
    np.testing.assert_array_equal(voxels._find(queries), expected)
    # the labels the frame's points meet along their rays: one native pass over the table, as the hash map gives them
    world = frame.xyz[np.isfinite(frame.xyz[..., 2])].astype(np.float64) @ pose[:3, :3].T + pose[:3, 3]
    world = np.concatenate([world, world[:500] + 2.0])  # outside the table's box as well
    rays = world - pose[:3, 3]
    rays /= np.linalg.norm(rays, axis=1)[:, None]
    flat, labels = voxels.ray_labels(world, rays, reach=3)
    outside = voxels._table.find(np.floor_divide(voxels.voxels_of(world), voxels.res)) == voxels._table.OUTSIDE
    assert outside.sum() > 100
    voxels.end_frame()
    assert voxels._table is None
    expected_flat, expected_labels = voxels.ray_labels(world, rays, reach=3)
    np.testing.assert_array_equal(flat, expected_flat)
    np.testing.assert_array_equal(labels, expected_labels)
    own, _ = voxels.labels_at(world, flat=flat, corners=False)
    assert (labels > 0).mean() > 0.5 and ((own == 0) & (labels > 0)).sum() > 20  # some found along the rays


def test_a_frames_tsdf_integration_runs_on_after_integrate_and_its_failure_names_the_frame(seq, monkeypatch):
    from scenecut3d.fusion import _voxels

    native = _voxels._native.integrate_tsdf
    calls = []

    def second_fails(*args):
        calls.append(len(calls))
        if len(calls) == 2:
            raise ValueError("boom")
        native(*args)

    monkeypatch.setattr(_voxels._native, "integrate_tsdf", second_fails)
    segment, frames = oracle(seq)
    fused = InstanceMap(CONFIG, segmenter=segment)
    fused.integrate(frames[0], seq.poses[0])
    labels = fused.integrate(frames[1], seq.poses[1])  # its integration fails on the map's thread, later
    assert labels.shape == SIZE[::-1] and (labels > 0).any()
    with pytest.raises(RuntimeError, match="the TSDF integration of frame 1 failed: boom"):
        fused.integrate(frames[2], seq.poses[2])
    assert len(fused) == 2 and "tsdf" in fused.timings[0] and "tsdf" not in fused.timings[1]
    fused.integrate(frames[2], seq.poses[2])  # the map goes on without frame 1's surface
    assert fused.mesh() is not None and len(calls) == 3 and "tsdf" in fused.timings[2]


def test_segment_moments_are_each_segments_own():
    from scenecut3d.fusion._associate import _SegmentMoments

    rng = np.random.default_rng(3)
    k = 6
    index = rng.choice([0, 1, 3, 5], size=500)  # segments 2 and 4 have no points
    points = rng.normal(size=(500, 3)) * [1.0, 2.0, 0.5] + [3.0, -1.0, 4.0]
    moments = _SegmentMoments(index, points, k)
    for r in range(k):
        own = points[index == r]
        assert moments.n[r] == len(own)
        np.testing.assert_allclose(moments.s[r], own.sum(axis=0), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(moments.ss[r], own.T @ own, rtol=1e-12, atol=1e-12)
        if len(own):
            np.testing.assert_array_equal(moments.lo[r], own.min(axis=0))
            np.testing.assert_array_equal(moments.hi[r], own.max(axis=0))
        else:
            assert np.isinf(moments.lo[r]).all() and np.isinf(moments.hi[r]).all()
    empty = _SegmentMoments(np.zeros(0, np.int64), np.zeros((0, 3)), 2)
    assert empty.n.tolist() == [0, 0] and not empty.s.any()


def test_a_frames_points_in_the_world_and_their_rays_are_numpys(seq):
    """The native pass gives the points, rays and labels numpy's arithmetic gives, bit for bit."""
    from scenecut3d import _native

    scene, pose = seq.scenes[1], seq.poses[1]
    frame = scene.frame()
    labels = scene.instances.astype(np.int32)
    labels[::7, ::5] = 0
    assert np.isnan(frame.xyz[..., 2]).any()
    middle = float(np.nanmedian(frame.xyz[..., 2])) + 0.01  # a limit some depths pass and some do not
    for stride, depth_max in ((2, 6.0), (1, middle), (3, middle)):
        world, rays, point_labels = _native.frame_points(frame.xyz, labels, stride, depth_max, pose)
        labels_s = labels[::stride, ::stride].reshape(-1)
        xyz_s = frame.xyz[::stride, ::stride].reshape(-1, 3)
        with np.errstate(invalid="ignore"):
            usable = (labels_s > 0) & (xyz_s[:, 2] <= depth_max)
        x, y, z = (xyz_s[usable][:, a].astype(np.float64) for a in range(3))
        expected = np.stack([x * pose[a, 0] + y * pose[a, 1] + z * pose[a, 2] + pose[a, 3] for a in range(3)], axis=1)
        expected_rays = expected - pose[:3, 3]
        expected_rays /= np.sqrt(expected_rays[:, 0] ** 2 + expected_rays[:, 1] ** 2 + expected_rays[:, 2] ** 2)[:, None]
        assert len(world) > 500
        np.testing.assert_array_equal(world, expected)
        np.testing.assert_array_equal(rays, expected_rays)
        np.testing.assert_array_equal(point_labels, labels_s[usable])
    assert len(world) < (labels_s > 0).sum()  # the limit left points out
    with pytest.raises(ValueError, match="stride must be >= 1"):
        _native.frame_points(frame.xyz, labels, 0, 6.0, pose)
    with pytest.raises(ValueError, match="labels must have shape"):
        _native.frame_points(frame.xyz, labels[1:], 1, 6.0, pose)


@pytest.mark.parametrize("resolution", [2, 8, 16])
def test_block_resolution(seq, resolution):
    fused = fuse_oracle(seq, config=CONFIG.replace(block_resolution=resolution))
    ids = majority_ids(fused, seq, "floor")
    assert len(ids) == len(seq.scenes) and len(set(ids)) == 1, ids
    # every labelled voxel is found again at its centre (the flat index of a voxel in blocks of this size)
    centres, labels = fused._voxels.labelled_voxels(CONFIG.min_weight)
    assert len(labels) > 100
    np.testing.assert_array_equal(fused._voxels.labels_at(centres)[0], labels)


def test_real_pipeline_keeps_the_large_surfaces(seq, fused_scenecut):
    fused = fused_scenecut
    assert len(fused) == 4 and all(t["segmentation"] > 0 and t["fusion"] > 0 for t in fused.timings)
    ids = majority_ids(fused, seq, "wall_1")
    assert len(ids) == 4 and len(set(ids)) == 1, ids
    # the floor pixels the pipeline calls plane carry one id in every frame (how much of the floor
    # it calls an object, with the table's legs, varies from frame to frame)
    cut, floor_ids = SceneCut(), []
    floor_label = next(i for i, n in seq.names.items() if n == "floor")
    for k, frame in enumerate(seq.frames):
        on_plane = (seq.scenes[k].instances == floor_label) & (cut(frame).kind_image() == 1)
        floor_ids.append(int(np.bincount(fused.labels_for(k)[on_plane]).argmax()))
    assert len(set(floor_ids)) == 1, floor_ids
    floor = next(i for i in fused.instances if i.id == floor_ids[0])
    assert floor.kind == "plane" and floor.voxel_count > 100
    # the room's floor is z = 0 in the generator's world frame
    assert abs(abs(floor.plane[2]) - 1) < 0.02 and abs(floor.plane[3]) < 0.03
    assert abs(floor.centroid[2]) < 0.03 and floor.bounds[0, 2] > -0.05
    mesh = fused.mesh()
    covering = swapped_segmentation_covering(mesh.vertex_attributes["instance"][None],
                                             seq.instances_at(mesh.vertices)[None])
    assert covering > 0.6


def test_a_stream_fuses_as_frame_by_frame(seq, fused_scenecut):
    """fuse() segments the next frames on the stream's threads while it integrates one: the same map."""
    one_by_one = InstanceMap(CONFIG)
    for frame, pose in zip(seq.frames, seq.poses):
        one_by_one.integrate(frame, pose)
    assert len(fused_scenecut) == len(one_by_one) == len(seq.scenes)
    for k in range(len(seq.scenes)):
        np.testing.assert_array_equal(fused_scenecut.labels_for(k), one_by_one.labels_for(k))
    assert [(i.id, i.kind, i.frames, i.voxel_count) for i in fused_scenecut.instances] == \
        [(i.id, i.kind, i.frames, i.voxel_count) for i in one_by_one.instances]
    assert all(t["segmentation"] > 0 for t in fused_scenecut.timings)  # timed on the segmenting threads
    # a custom segmenter's duck-typed segmentations; frames, poses and names read lazily
    segment, frames = oracle(seq)
    streamed = InstanceMap(CONFIG, segmenter=segment)
    names = (f"view{k}" for k in range(len(frames)))
    labels = list(streamed.stream(iter(frames), iter(seq.poses), names=names, workers=2))
    reference = InstanceMap(CONFIG, segmenter=segment)
    for k, (frame, pose) in enumerate(zip(frames, seq.poses)):
        np.testing.assert_array_equal(labels[k], reference.integrate(frame, pose))  # the ids as they were then
    for k in range(len(frames)):
        np.testing.assert_array_equal(streamed.labels_for(k), reference.labels_for(k))
    assert [name for *_, name in streamed._frames] == [f"view{k}" for k in range(len(frames))]


def test_a_stream_of_mismatched_lengths_or_bad_frames_stops_with_the_reason(seq):
    segment, frames = oracle(seq)
    with pytest.raises(ValueError, match="frame 3 has no pose"):
        list(InstanceMap(CONFIG, segmenter=segment).stream(frames, seq.poses[:3]))
    fused = InstanceMap(CONFIG, segmenter=segment)
    with pytest.raises(ValueError, match="more poses than the 2 frames"):
        list(fused.stream(frames[:2], seq.poses))
    assert len(fused) == 2
    with pytest.raises(ValueError, match="frame 1 has no name"):
        list(InstanceMap(CONFIG, segmenter=segment).stream(frames, seq.poses, names=["a"]))
    with pytest.raises(ValueError, match="more names than the 4 frames"):
        list(InstanceMap(CONFIG, segmenter=segment).stream(frames, seq.poses, names="abcde"))
    with pytest.raises(ValueError, match="frame 1 of the stream: cannot segment 'no frame'"):
        list(InstanceMap(CONFIG).stream([seq.frames[0], "no frame"], seq.poses[:2]))
    with pytest.raises(ValueError, match="pose of frame 1"):
        list(InstanceMap(CONFIG, segmenter=segment).stream(frames[:2], [seq.poses[0], np.full((4, 4), np.nan)]))


def test_given_segmentations_are_not_segmented_again(seq):
    cut = SceneCut()
    segs = [cut(frame) for frame in seq.frames[:2]]
    fused = fuse(segs, seq.poses[:2], config=CONFIG)
    assert [t["segmentation"] for t in fused.timings] == [0.0, 0.0]
    labels = fused.labels_for(1)
    assert labels.shape == SIZE[::-1] and labels.dtype == np.int32
    # each segment of the frame maps to one id
    for s in segs[1].segments:
        assert len(np.unique(labels[segs[1].labels == s.id])) == 1


def test_export_files(fused_scenecut, tmp_path):
    old = os.umask(0o022)
    try:
        paths = fused_scenecut.export(tmp_path / "out")
    finally:
        os.umask(old)
    out = tmp_path / "out"
    assert {p.name for p in out.iterdir()} == {"mesh.ply", "scene.glb", "instances.json", "labels"}
    assert not [p for p in out.rglob(".*")]  # no temporary file left
    assert (paths["instances"].stat().st_mode & 0o777) == 0o644
    summary = json.loads(paths["instances"].read_text())
    ids = {e["id"] for e in summary["instances"]}
    entry = summary["instances"][0]
    assert {"id", "kind", "frames_seen", "voxel_count", "centroid", "aabb", "oriented_box", "plane"} <= set(entry)
    assert summary["frames"] == ["000000", "000001", "000002", "000003"]

    ply = trimesh.load(paths["mesh"], process=False)
    instance = ply.metadata["_ply_raw"]["vertex"]["data"]["instance"]
    assert len(instance) == len(ply.vertices) and set(np.unique(instance)) - {0} <= ids
    np.testing.assert_array_equal(instance, fused_scenecut.mesh().vertex_attributes["instance"])

    glb = trimesh.load(paths["glb"])
    names = set(glb.geometry)
    planes = [i for i in fused_scenecut.instances if i.kind == "plane" and i.vertex_count > 10]
    assert {f"plane_{i.id:03d}" for i in planes} <= names
    biggest = max(planes, key=lambda i: i.voxel_count)
    flat = glb.geometry[f"plane_{biggest.id:03d}"].vertices
    assert np.abs(flat @ biggest.plane[:3] + biggest.plane[3]).max() < 1e-6  # planes are their fitted plane

    for k, name in enumerate(summary["frames"]):
        image = np.asarray(Image.open(out / "labels" / f"{name}.png"))
        assert image.dtype == np.uint16
        np.testing.assert_array_equal(image, fused_scenecut.labels_for(k))


def test_render_and_repr(fused_scenecut):
    image = render(fused_scenecut, width=80, height=60)
    assert image.shape == (60, 80, 3) and image.dtype == np.uint8
    assert (image != 255).any(axis=2).mean() > 0.2  # the room fills part of the view
    assert "4 frames" in repr(fused_scenecut)


@pytest.mark.parametrize("poses, needle", [
    (lambda p: p[:3], "3 poses for 4 frames"),
    (lambda p: [p[0], None, p[2], p[3]], "pose 1 is missing"),
    (lambda p: np.where(np.arange(4)[:, None, None] == 2, np.nan, p), "pose 2 has NaN"),
    (lambda p: p * np.where(np.arange(4)[:, None, None] == 3, 1.5, 1.0), "pose 3 is not a rigid transform"),
    (lambda p: p[:, :3], "pose 0 must be a 4×4 matrix"),
    (lambda p: None, "no poses given"),
])
def test_bad_poses(seq, poses, needle):
    with pytest.raises(ValueError, match=needle):
        fuse(seq.frames, poses(seq.poses.copy()), config=CONFIG)


def test_frames_of_different_sizes(seq):
    fused = InstanceMap(CONFIG)
    fused.integrate(seq.frames[0], seq.poses[0])
    other = generate_scene(1, 80, 60).frame()
    with pytest.raises(ValueError, match="80×60 but the map's frames are 160×120"):
        fused.integrate(other, seq.poses[1])
    with pytest.raises(IndexError):
        fused.labels_for(3)
    with pytest.raises(TypeError, match="config must be a FusionConfig"):
        InstanceMap({"voxel_size": 0.01})
    with pytest.raises(ValueError, match="sdf_trunc"):
        FusionConfig(voxel_size=0.05, sdf_trunc=0.01)
    for bad, error, needle in [(dict(block_resolution=1), ValueError, "block_resolution must be >= 2"),
                               (dict(block_resolution=32), ValueError, "block_resolution must be <= 16"),
                               (dict(block_resolution="8"), TypeError, "block_resolution must be an integer"),
                               (dict(block_count=0), ValueError, "block_count must be >= 1"),
                               (dict(block_count=2.5), TypeError, "block_count must be an integer"),
                               (dict(block_margin=0), ValueError, "block_margin must be positive"),
                               (dict(block_margin=0.05), ValueError, r"block_margin \(0.05 m\) must be at most sdf_trunc"),
                               (dict(block_margin="0.02"), TypeError, "block_margin must be a number")]:
        with pytest.raises(error, match=needle):
            FusionConfig(**bad)
    assert FusionConfig().block_count is None and FusionConfig(block_count=500).block_count == 500


def write_icl(seq, root, with_trajectory=True):
    (root / "rgb").mkdir(parents=True)
    (root / "depth").mkdir()
    lines = []
    for k, scene in enumerate(seq.scenes):
        Image.fromarray(scene.color).save(root / "rgb" / f"{k:04d}.png")
        Image.fromarray(np.round(scene.depth * 1000).astype(np.uint16)).save(root / "depth" / f"{k:04d}.png")
        lines += [f"{k} {k} {k + 1}"] + [" ".join(f"{v:.9f}" for v in row) for row in scene.pose]
    (root / "intrinsics.json").write_text(json.dumps(seq.scenes[0].intrinsics.to_dict()))
    if with_trajectory:
        (root / "trajectory.log").write_text("\n".join(lines) + "\n")


def test_cli_fuse(seq, tmp_path, capsys):
    from scenecut3d.cli import main

    write_icl(seq, tmp_path / "icl")
    out = tmp_path / "out"
    assert main(["fuse", str(tmp_path / "icl"), "-o", str(out), "--voxel", "0.03", "--max-frames", "3"]) == 0
    assert "3 frames fused" in capsys.readouterr().out
    summary = json.loads((out / "instances.json").read_text())
    assert summary["frames"] == ["0000", "0001", "0002"] and summary["n_planes"] >= 2
    assert len(list((out / "labels").iterdir())) == 3
    every = tmp_path / "every"
    assert main(["fuse", str(tmp_path / "icl"), "-o", str(every), "--voxel", "0.03", "--max-frames", "3", "--min-frames", "1"]) == 0
    capsys.readouterr()
    kept = json.loads((every / "instances.json").read_text())["instances"]
    assert {i["id"] for i in summary["instances"]} <= {i["id"] for i in kept}
    assert min(len(i["frames"]) for i in summary["instances"]) >= 2
    assert main(["fuse", str(tmp_path / "icl"), "-o", str(tmp_path / "bad"), "--min-frames", "0"]) == 2
    assert "--min-frames" in capsys.readouterr().err
    grey = tmp_path / "grey"
    assert main(["fuse", str(tmp_path / "icl"), "-o", str(grey), "--voxel", "0.03", "--max-frames", "3", "--no-color"]) == 0
    capsys.readouterr()
    without_color = json.loads((grey / "instances.json").read_text())["instances"]
    assert [(i["id"], i["kind"], i["voxel_count"]) for i in without_color] == [(i["id"], i["kind"], i["voxel_count"]) for i in summary["instances"]]

    write_icl(seq, tmp_path / "flat", with_trajectory=False)
    assert main(["fuse", str(tmp_path / "flat"), "-o", str(tmp_path / "out2")]) == 2
    assert "have no pose" in capsys.readouterr().err
    assert not (tmp_path / "out2").exists()


def test_nothing_within_range_gives_an_empty_map(seq, tmp_path):
    fused = InstanceMap(CONFIG.replace(depth_max=0.3))  # every surface of the room is farther
    assert fused.integrate(seq.frames[0], seq.poses[0]).max() == 0
    assert fused.instances == [] and fused.mesh() is None
    with pytest.raises(ValueError, match="no surface"):
        fused.export(tmp_path / "out")
    assert not (tmp_path / "out").exists()
