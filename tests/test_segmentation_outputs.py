"""Segmentation outputs: point clouds, plane meshes and object meshes (scenecut3d.segmentation).

Exact geometry is checked on hand-made frames (a wall with an occluder, a step), and the
invariants on the pipeline's segmentation of the small synthetic scene.
"""

from __future__ import annotations

import json
import struct

import numpy as np
import open3d as o3d
import pytest
import trimesh

from scenecut3d.frame import Frame, Intrinsics, backproject
from scenecut3d.segmentation import Segment, Segmentation

H, W = 30, 40
K = Intrinsics(W, H, 50.0, 50.0, 19.5, 14.5)


def make_segmentation(depth, labels, kinds, planes=None):
    """A Segmentation of a hand-made frame, with only what the output methods read."""
    depth = np.asarray(depth, dtype=np.float32)
    rng = np.random.default_rng(0)
    color = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    frame = Frame(backproject(depth, K), color, K)
    flat, valid = labels.ravel(), frame.valid.ravel()
    segments = []
    for sid, kind in enumerate(kinds, start=1):
        plane = None if planes is None or sid not in planes else np.asarray(planes[sid], dtype=float)
        segments.append(Segment(sid, kind, int((flat == sid).sum()), np.flatnonzero((flat == sid) & valid),
                                color[labels == sid].mean(axis=0).astype(np.uint8), plane,
                                None if plane is None else 1.0, np.array([sid])))
    return Segmentation(labels.astype(np.int32), segments, frame, np.full((H, W, 3), np.nan, np.float32),
                        None, None, None, None)


@pytest.fixture(scope="module")
def occluded_wall():
    """A wall at z = 2 m (segment 1) with a 5×5-pixel box at z = 1 m (segment 2) in front, and
    three wall pixels without depth."""
    depth = np.full((H, W), 2.0)
    labels = np.ones((H, W), np.int32)
    depth[10:15, 15:20], labels[10:15, 15:20] = 1.0, 2
    depth[3, 4] = depth[20, 30] = depth[25, 8] = np.nan
    return make_segmentation(depth, labels, ["plane", "object"], {1: [0.0, 0.0, -1.0, 2.0]})


def pixel_of(points, k=K):
    """(row, column) of the pixel each camera-frame point projects to."""
    u = points[:, 0] / points[:, 2] * k.fx + k.cx
    v = points[:, 1] / points[:, 2] * k.fy + k.cy
    return np.rint(v).astype(int), np.rint(u).astype(int)


# -- point clouds ----------------------------------------------------------------------------------


def test_point_clouds_and_pixel_map(small_segmentation):
    seg = small_segmentation
    clouds, pixels = seg.point_clouds()
    assert sorted(clouds) == sorted(pixels) == [s.id for s in seg.segments]
    for s in seg.segments:
        cloud, rc = clouds[s.id], pixels[s.id]
        assert isinstance(cloud, o3d.geometry.PointCloud)
        assert len(cloud.points) == s.point_count == len(rc)
        np.testing.assert_array_equal(seg.labels[rc[:, 0], rc[:, 1]], s.id)
        np.testing.assert_allclose(np.asarray(cloud.points), seg.frame.xyz[rc[:, 0], rc[:, 1]], atol=1e-6)
        np.testing.assert_allclose(np.asarray(cloud.colors) * 255, seg.frame.color[rc[:, 0], rc[:, 1]], atol=1e-3)
    assert sum(len(c.points) for c in clouds.values()) == int((seg.frame.valid & (seg.labels > 0)).sum())


def test_point_clouds_of_one_kind(small_segmentation):
    seg = small_segmentation
    planes = seg.point_clouds("plane")
    assert sorted(planes.clouds) == [s.id for s in seg.planes]
    assert sorted(seg.point_clouds(kind="object").pixels) == [s.id for s in seg.objects]
    with pytest.raises(ValueError, match="kind"):
        seg.point_clouds("wall")


# -- plane meshes ----------------------------------------------------------------------------------


def test_plane_mesh_keeps_the_occluder_as_a_hole(occluded_wall):
    meshes = occluded_wall.plane_meshes()
    assert list(meshes) == [1]
    mesh = meshes[1]
    assert isinstance(mesh, trimesh.Trimesh)
    measured = (occluded_wall.labels == 1) & occluded_wall.frame.valid  # all but the box and 3 holes
    assert measured.sum() == H * W - 25 - 3
    assert len(mesh.faces) == 2 * measured.sum()  # a quad per measured pixel
    # its corners: the (H + 1) × (W + 1) grid less the 4×4 inside the box's 5×5 pixels
    assert len(mesh.vertices) == (H + 1) * (W + 1) - 16
    np.testing.assert_allclose(mesh.vertices[:, 2], 2.0, atol=1e-12)
    rows, cols = pixel_of(mesh.triangles_center)  # a triangle lies inside its pixel
    assert measured[rows, cols].all()
    assert np.bincount(rows * W + cols, minlength=H * W)[measured.ravel()].tolist() == [2] * measured.sum()
    # no triangle covers the box: face centroids stay out of the pixels' square [15, 19]×[10, 14]
    u = mesh.triangles_center[:, 0] / 2.0 * K.fx + K.cx
    v = mesh.triangles_center[:, 1] / 2.0 * K.fy + K.cy
    assert not ((u > 14.5) & (u < 19.5) & (v > 9.5) & (v < 14.5)).any()
    # facing the camera; a corner's colour is the mean of the measured wall pixels around it
    assert (mesh.face_normals[:, 2] < -0.999).all()
    corner_v, corner_u = pixel_of(mesh.vertices + np.array([0.5 * 2.0 / K.fx, 0.5 * 2.0 / K.fy, 0.0]))
    colors = occluded_wall.frame.color.astype(float)
    for vertex, (i, j) in enumerate(zip(corner_v, corner_u)):
        around = [(r, c) for r in (i - 1, i) for c in (j - 1, j) if 0 <= r < H and 0 <= c < W and measured[r, c]]
        expected = np.rint(np.mean([colors[r, c] for r, c in around], axis=0))
        np.testing.assert_array_equal(mesh.visual.vertex_colors[vertex, :3], expected)
    assert mesh.area == pytest.approx(measured.sum() * (2.0 / 50.0) ** 2)  # each pixel's footprint


def test_plane_meshes_lie_on_their_planes(small_segmentation):
    seg = small_segmentation
    meshes = seg.plane_meshes()
    assert sorted(meshes) == [s.id for s in seg.planes] and meshes
    for s in seg.planes:
        mesh = meshes[s.id]
        assert len(mesh.faces) > 0.5 * s.pixel_count
        distance = mesh.vertices @ s.plane[:3] + s.plane[3]
        assert np.abs(distance).max() < 1e-3
        rows, cols = pixel_of(mesh.triangles_center, seg.frame.intrinsics)
        assert (seg.labels[rows, cols] == s.id).all() and seg.frame.valid[rows, cols].all()
        assert len(mesh.faces) <= 2 * s.point_count
        assert (mesh.face_normals @ s.plane[:3] > 0.99).all()
        # the same visible surface as the segment's area (the points' footprints)
        assert mesh.area == pytest.approx(s.area, rel=0.02)


# -- object meshes ---------------------------------------------------------------------------------


def test_object_mesh_does_not_bridge_a_depth_step():
    # one object: a 45° slope on the left (z from 1.0 m, +1/50 m per column), a step to 1.5 m on the right
    depth = np.empty((H, W))
    depth[:, :20] = 1.0 + np.arange(20) / 50.0
    depth[:, 20:] = 1.5 + 0.38
    seg = make_segmentation(depth, np.ones((H, W), np.int32), ["object"])
    mesh = seg.object_meshes()[1]
    assert len(mesh.faces) == 2 * 29 * (39 - 1)  # every cell but the 29 across the step
    np.testing.assert_allclose(mesh.vertices, seg.frame.xyz.reshape(-1, 3)[np.unique(mesh.faces)], atol=0)
    z = mesh.vertices[mesh.faces][:, :, 2]
    assert not ((z.min(axis=1) < 1.39) & (z.max(axis=1) > 1.87)).any()
    # a stricter limit drops the 45° slope (tan 45° = 1 > 0.5) but keeps the flat part
    strict = make_segmentation(depth, np.ones((H, W), np.int32), ["object"]).object_meshes(slope_limit=0.5)[1]
    assert len(strict.faces) == 2 * 29 * 19


def test_object_meshes_skip_other_segments_and_missing_depth(occluded_wall):
    meshes = occluded_wall.object_meshes()
    assert list(meshes) == [2]
    box = meshes[2]
    assert len(box.faces) == 2 * 4 * 4 and len(box.vertices) == 25
    np.testing.assert_allclose(box.vertices[:, 2], 1.0)


def test_object_meshes_on_the_pipeline(small_segmentation):
    seg = small_segmentation
    meshes = seg.object_meshes()
    assert sorted(meshes) == [s.id for s in seg.objects]
    k = seg.frame.intrinsics
    total = 0
    for s in seg.objects:
        mesh = meshes[s.id]
        total += len(mesh.faces)
        if not len(mesh.faces):
            continue
        rows, cols = pixel_of(mesh.vertices, k)
        assert (seg.labels[rows, cols] == s.id).all()
        np.testing.assert_allclose(mesh.vertices, seg.frame.xyz[rows, cols], atol=1e-6)
        z = mesh.vertices[:, 2][mesh.edges]
        step = np.hypot(np.diff(cols[mesh.edges], axis=1)[:, 0] / k.fx, np.diff(rows[mesh.edges], axis=1)[:, 0] / k.fy)
        assert (np.abs(z[:, 0] - z[:, 1]) <= 10.0 * z.min(axis=1) * step + 1e-9).all()
    assert total > 0.5 * sum(s.point_count for s in seg.objects)


@pytest.mark.parametrize(("value", "error"), [(0, ValueError), (-1.0, ValueError), (float("nan"), ValueError),
                                              ("10", TypeError), (True, TypeError)])
def test_object_meshes_reject_bad_slope_limits(occluded_wall, value, error):
    with pytest.raises(error, match="slope_limit"):
        occluded_wall.object_meshes(slope_limit=value)


# -- exports of segments without points ------------------------------------------------------------


def test_a_segment_without_valid_points_is_an_empty_glb_node_and_no_ply(tmp_path):
    depth = np.full((H, W), 2.0)
    labels = np.ones((H, W), np.int32)
    depth[:3, :3], labels[:3, :3] = np.nan, 2  # an object seen without depth
    seg = make_segmentation(depth, labels, ["plane", "object"], {1: [0.0, 0.0, -1.0, 2.0]})
    data = seg.export(tmp_path / "scene.glb").read_bytes()
    (length,) = struct.unpack("<I", data[12:16])
    nodes = {n["name"]: n for n in json.loads(data[20:20 + length])["nodes"]}
    assert "mesh" in nodes["plane_001"] and "mesh" not in nodes["object_002"]
    assert nodes["object_002"]["extras"]["point_count"] == 0
    files = seg.export(tmp_path / "ply", format="ply")
    assert "object_002" not in files and sorted(p.name for p in (tmp_path / "ply").iterdir()) == [
        "labels.png", "overlay.png", "plane_001.ply", "segments.json"]


# -- depthless pixels ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def holey_segmentation(small_scene):
    """The small scene with its floor's depth missing in a 40×40 square inside it and in the
    bottom 25 rows beside it (a sensor's holes), through the default pipeline."""
    from scenecut3d import SceneCut

    (floor,) = [i for i, name in small_scene.names.items() if name.startswith("floor")]
    depth = small_scene.depth.copy()
    floor_mask = small_scene.instances == floor
    rows, cols = np.nonzero(floor_mask)
    r, c = int(np.median(rows)), int(np.median(cols))
    hole = np.zeros_like(floor_mask)
    hole[r - 20:r + 20, c - 20:c + 20] = True
    hole[-25:] = True
    depth[hole & floor_mask] = np.nan
    frame = Frame(backproject(depth, small_scene.intrinsics), small_scene.color, small_scene.intrinsics)
    return SceneCut()(frame)


def test_plane_mesh_is_not_extruded_over_depthless_pixels():
    # A wall tilted away upward, its top 8 rows and a 6×6 block inside without depth but labelled wall.
    n = np.array([0.0, -0.5, -1.0]) / np.linalg.norm([0.0, -0.5, -1.0])
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    depth = 2.0 / -(((u - K.cx) / K.fx) * n[0] + ((v - K.cy) / K.fy) * n[1] + n[2])
    depth[:8] = np.nan
    depth[15:21, 10:16] = np.nan
    seg = make_segmentation(depth, np.ones((H, W), np.int32), ["plane"], {1: [*n, 2.0]})
    wall = seg.segments[0]
    z = seg.frame.depth.ravel()[wall.indices].astype(np.float64)
    wall.area = float(np.sum(z ** 3) / (K.fx * K.fy * 2.0))  # the pipeline's area: the points' footprints
    mesh = seg.plane_meshes()[1]
    assert mesh.area == pytest.approx(wall.area, rel=0.01)
    points = seg.frame.xyz.reshape(-1, 3)[wall.indices]
    reach = 0.5 * points[:, 2].max() / K.fx * 2  # a pixel's footprint beyond the outermost points, at most
    assert (mesh.vertices >= points.min(axis=0) - reach).all() and (mesh.vertices <= points.max(axis=0) + reach).all()
    rows, cols = pixel_of(mesh.triangles_center)
    assert seg.frame.valid[rows, cols].all()


def test_plane_meshes_of_a_frame_with_holes(holey_segmentation):
    seg = holey_segmentation
    meshes = seg.plane_meshes()
    xyz = seg.frame.xyz.reshape(-1, 3)
    assert seg.planes
    for s in seg.planes:
        mesh, points = meshes[s.id], xyz[s.indices]
        assert mesh.area == pytest.approx(s.area, rel=0.02)
        # vertices are the points' pixels' corner rays meeting the fitted plane: within the sensor noise
        # and a pixel's footprint of them
        reach = 0.01 + points[:, 2].max() / seg.frame.intrinsics.fx
        assert (mesh.vertices >= points.min(axis=0) - reach).all() and (mesh.vertices <= points.max(axis=0) + reach).all()
        rows, cols = pixel_of(mesh.triangles_center, seg.frame.intrinsics)
        assert seg.frame.valid[rows, cols].all() and (seg.labels[rows, cols] == s.id).all()


def test_no_segment_without_points_and_labels_match_segments(holey_segmentation):
    seg = holey_segmentation
    assert all(s.point_count > 0 for s in seg.segments)
    assert [s.id for s in seg.segments] == list(range(1, len(seg) + 1))
    # every pixel still has a segment: those of regions without depth joined their neighbours
    assert set(np.unique(seg.labels).tolist()) == {s.id for s in seg.segments}
    assert sum(s.pixel_count for s in seg.segments) == seg.labels.size


def test_segment_points_pixels_colour_and_area(small_segmentation):
    seg = small_segmentation
    valid = seg.frame.valid.ravel()
    flat = seg.labels.ravel()
    K = seg.frame.intrinsics
    for s in seg.segments:
        mine = flat == s.id
        np.testing.assert_array_equal(s.indices, np.flatnonzero(mine & valid))  # raster order
        assert s.indices.dtype == np.int64
        assert s.pixel_count == np.count_nonzero(mine)
        np.testing.assert_array_equal(s.color, np.rint(seg.frame.color.reshape(-1, 3)[mine].mean(axis=0)).astype(np.uint8))
        if s.kind == "plane":
            z = seg.frame.xyz.reshape(-1, 3)[s.indices, 2].astype(np.float64)
            assert s.area == pytest.approx(np.sum(z ** 3) / (K.fx * K.fy * abs(s.plane[3])), rel=1e-9)
        else:
            assert s.area is None and s.plane is None


def test_segment_table_refuses_labels_out_of_range():
    from scenecut3d import _native

    labels = np.zeros((4, 5), np.int32)
    xyz = np.ones((4, 5, 3), np.float32)
    valid, color = np.ones((4, 5), bool), np.zeros((4, 5, 3), np.uint8)
    labels[2, 3] = 3
    with pytest.raises(ValueError, match=r"labels must be in \[0, n_segments=2\], got 3 at pixel \(2, 3\)"):
        _native.segment_table(labels, 2, xyz, valid, color, np.full((2, 4), np.nan))
    labels[2, 3] = -1
    with pytest.raises(ValueError, match="got -1"):
        _native.segment_table(labels, 2, xyz, valid, color, np.full((2, 4), np.nan))
    with pytest.raises(ValueError, match=r"planes must have shape \(n_segments, 4\)"):
        _native.segment_table(np.zeros((4, 5), np.int32), 2, xyz, valid, color, np.full((3, 4), np.nan))
    with pytest.raises(TypeError, match="valid must have dtype bool"):
        _native.segment_table(np.zeros((4, 5), np.int32), 2, xyz, valid.astype(np.uint8), color, np.full((2, 4), np.nan))


@pytest.mark.parametrize("run", [1, 5, W])
def test_segment_table_is_the_pixel_by_pixel_table_bit_for_bit(run):
    # The native pass carries a run of one label in locals: every field must be what a pass adding
    # pixel after pixel gives (float64 sums in raster order), for runs of 1, 5 pixels and whole rows.
    from scenecut3d import _native

    rng = np.random.default_rng(run)
    n = 6
    labels = np.repeat(rng.integers(0, n, size=(H, -(-W // run))), run, axis=1)[:, :W].astype(np.int32)
    labels[rng.random((H, W)) < 0.02] = 2
    labels[labels == 5] = 4  # segment 5 has no pixel
    xyz = (rng.normal(size=(H, W, 3)) * [1, 1, 0.3] + [0, 0, 2]).astype(np.float32)
    valid = rng.random((H, W)) > 0.1
    xyz[~valid] = np.nan
    valid[rng.random((H, W)) < 0.03] = False  # valid is the caller's mask, not only the finite points
    color = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    planes = np.full((n, 4), np.nan)
    planes[[0, 2, 3]] = np.column_stack([rng.normal(size=(3, 3)), rng.normal(size=3)])
    table = _native.segment_table(labels, n, xyz, valid, color, planes)

    flat, x = labels.ravel(), xyz.reshape(-1, 3).astype(np.float64)
    point = (flat > 0) & valid.ravel()
    np.testing.assert_array_equal(table["pixel_count"], np.bincount(flat, minlength=n + 1))
    color_sum = np.zeros((n + 1, 3), np.int64)
    np.add.at(color_sum, flat, color.reshape(-1, 3))
    np.testing.assert_array_equal(table["color_sum"], color_sum)
    v, u = np.divmod(np.arange(flat.size), W)
    for s in range(1, n + 1):
        here = flat == s
        box = [u[here].min(), v[here].min(), u[here].max() + 1, v[here].max() + 1] if here.any() else [W, H, 0, 0]
        np.testing.assert_array_equal(table["box"][s - 1], box)
    counts = np.bincount(flat[point], minlength=n + 1)
    np.testing.assert_array_equal(table["point_start"], np.concatenate([[0], np.cumsum(counts[1:])]))
    np.testing.assert_array_equal(table["indices"], np.flatnonzero(point)[np.argsort(flat[point], kind="stable")])
    seg = flat[point] - 1

    def sums(terms):
        out = np.zeros((n,) + terms.shape[1:])
        np.add.at(out, seg, terms[point])
        return out

    np.testing.assert_array_equal(table["sum_x"], sums(x))
    np.testing.assert_array_equal(table["sum_z3"], sums(x[:, 2] * x[:, 2] * x[:, 2]))
    p = planes[np.maximum(flat - 1, 0)]
    r = x[:, 0] * p[:, 0] + x[:, 1] * p[:, 1] + x[:, 2] * p[:, 2] + p[:, 3]
    np.testing.assert_array_equal(table["plane_sq"], np.where(np.isfinite(planes[:, 0]), np.nan_to_num(sums(r * r)), 0.0))
    low, high = np.full((n, 3), np.inf, np.float32), np.full((n, 3), -np.inf, np.float32)
    np.minimum.at(low, seg, xyz.reshape(-1, 3)[point])
    np.maximum.at(high, seg, xyz.reshape(-1, 3)[point])
    np.testing.assert_array_equal(table["low"], low)
    np.testing.assert_array_equal(table["high"], high)
    assert counts[5] == 0 and (counts[1:5] > 0).all() and (table["plane_sq"][[0, 2, 3]] > 0).all()


# -- the summary (segments.json, GLB extras) ---------------------------------------------------------


def test_segment_statistics_describe_its_points(small_segmentation):
    seg = small_segmentation
    xyz = seg.frame.xyz.reshape(-1, 3).astype(np.float64)
    boxes = seg.oriented_boxes()
    assert sorted(boxes) == [s.id for s in seg.segments]
    for s in seg.segments:
        points = xyz[s.indices]
        np.testing.assert_allclose(s.centroid, points.mean(axis=0), atol=1e-9)
        np.testing.assert_allclose(s.bounds, [points.min(axis=0), points.max(axis=0)], atol=0)
        x0, y0, x1, y1 = s.box_2d
        inside = np.zeros_like(seg.labels, dtype=bool)
        inside[y0:y1, x0:x1] = True
        mine = seg.labels == s.id
        assert not (mine & ~inside).any()  # every pixel in the box, ends exclusive
        assert mine[y0].any() and mine[y1 - 1].any() and mine[:, x0].any() and mine[:, x1 - 1].any()
        box = boxes[s.id]
        np.testing.assert_allclose(box.rotation.T @ box.rotation, np.eye(3), atol=1e-9)
        local = (points - box.center) @ box.rotation
        assert (np.abs(local) <= box.extent / 2 + 1e-6).all()
        if s.kind == "plane":
            residual = points @ s.plane[:3] + s.plane[3]
            assert s.rms == pytest.approx(np.sqrt(np.mean(residual ** 2)), rel=1e-3, abs=1e-6)
        else:
            assert s.rms is None


def test_oriented_boxes_of_flat_and_collinear_points():
    depth = np.full((H, W), 2.0)
    labels = np.ones((H, W), np.int32)
    labels[:, 20:] = 2
    depth[:, 20:] = np.nan
    depth[5, 20:30] = 1.0  # segment 2: ten points on one row at one depth
    seg = make_segmentation(depth, labels, ["plane", "object"], {1: [0.0, 0.0, -1.0, 2.0]})
    boxes = seg.oriented_boxes()
    flat = boxes[1]  # 600 points of the wall z = 2: a box of zero thickness along z
    np.testing.assert_allclose(sorted(flat.extent), [0.0, 19 * 2 / 50, 29 * 2 / 50], atol=1e-6)
    np.testing.assert_allclose(flat.rotation @ flat.rotation.T, np.eye(3), atol=1e-9)
    assert np.linalg.det(flat.rotation) == pytest.approx(1.0)
    local = (seg.frame.xyz.reshape(-1, 3)[seg.segments[0].indices] - flat.center) @ flat.rotation
    assert (np.abs(local) <= flat.extent / 2 + 1e-6).all()
    np.testing.assert_allclose(flat.center, [(0 - 19.5 + 19 - 19.5) / 2 * 2 / 50, 0.0, 2.0], atol=1e-6)
    line = boxes[2]
    np.testing.assert_allclose(line.extent, [9 / 50, 0, 0], atol=1e-7)
    np.testing.assert_array_equal(line.rotation, np.eye(3))
    assert seg.oriented_boxes("object").keys() == {2}


def test_summary_says_how_it_was_made_and_stays_small(small_segmentation):
    import scenecut3d
    from scenecut3d import SceneCut

    seg = small_segmentation
    summary = json.loads(json.dumps(seg.to_dict()))  # JSON-ready
    assert summary["coordinates"]["frame"] == "camera" and summary["coordinates"]["units"] == "m"
    assert (summary["coordinates"]["x"], summary["coordinates"]["y"], summary["coordinates"]["z"]) == ("right", "down", "forward")
    assert summary["scenecut3d_version"] == scenecut3d.__version__
    assert summary["config"] == SceneCut().config.to_dict() and summary["config"]["objectness_scale"] is not None
    assert (summary["width"], summary["height"]) == (320, 240)
    assert summary["intrinsics"] == seg.frame.intrinsics.to_dict()
    assert summary["depth_scale"] == 1.0 and summary["source"] == {}  # float metres from arrays, no files
    assert len(summary["segments"]) == len(seg) and len(json.dumps(summary)) < 1500 * len(seg) + 4000
    for s, entry in zip(seg.segments, summary["segments"]):
        assert entry["centroid_m"] == pytest.approx(s.centroid.tolist())
        assert entry["box_2d"] == s.box_2d.tolist()
        assert entry["bounds_m"] == {"min": pytest.approx(s.bounds[0].tolist()), "max": pytest.approx(s.bounds[1].tolist())}
        assert set(entry["oriented_box"]) == {"center", "extent", "rotation"}
        assert np.asarray(entry["oriented_box"]["rotation"]).shape == (3, 3)
        assert ("rms_m" in entry) == ("plane" in entry) == (s.kind == "plane")


def test_glb_extras_hold_the_summary(small_segmentation, tmp_path):
    from scenecut3d.export import segment_name

    seg = small_segmentation
    summary = json.loads(json.dumps(seg.to_dict()))
    data = seg.export(tmp_path / "scene.glb").read_bytes()
    (length,) = struct.unpack("<I", data[12:16])
    gltf = json.loads(data[20:20 + length])
    extras = gltf["scenes"][gltf.get("scene", 0)]["extras"]
    assert extras["coordinates"] == summary["coordinates"] and extras["config"] == summary["config"]
    assert extras["scenecut3d_version"] == summary["scenecut3d_version"] and "segments" not in extras
    nodes = {n["name"]: n for n in gltf["nodes"]}
    for s, entry in zip(seg.segments, summary["segments"]):
        assert nodes[segment_name(s)]["extras"] == entry


def test_reprs_are_one_short_line(small_segmentation):
    seg = small_segmentation
    assert repr(seg) == f"Segmentation(320×240, {len(seg.planes)} planes, {len(seg.objects)} objects)"
    plane = repr(seg.planes[0])
    assert plane.startswith(f"Segment(id=1, plane, {seg.planes[0].pixel_count} pixels") and "m²" in plane
    assert all("\n" not in repr(s) and len(repr(s)) < 100 for s in seg.segments)


def _contours_by_masks(frame, normals, hierarchy, group_of_leaf, reach):
    """The contour pixel pairs of ``_group_contours`` computed the direct way: boolean masks and
    2-D fancy indexing over the image, both axes."""
    from scenecut3d.segmentation import _CONCAVITY_TOLERANCE, _CONTINUOUS_STEP

    leaf, depth, xyz = hierarchy.leaf_labels, frame.depth, frame.xyz
    group = group_of_leaf[leaf]
    h, w = group.shape
    parts = []
    for axis, (a, b) in enumerate((((slice(None), slice(None, -1)), (slice(None), slice(1, None))),
                                   ((slice(None, -1), slice(None)), (slice(1, None), slice(None))))):
        contour = group[a] != group[b]
        rows, cols = np.nonzero(contour)
        za, zb = depth[a][contour], depth[b][contour]
        if axis == 0:
            first, second = (rows, np.maximum(cols - reach + 1, 0)), (rows, np.minimum(cols + reach, w - 1))
        else:
            first, second = (np.maximum(rows - reach + 1, 0), cols), (np.minimum(rows + reach, h - 1), cols)
        with np.errstate(invalid="ignore"):
            meets = np.abs(za - zb) <= _CONTINUOUS_STEP * np.minimum(za, zb)
            convexity = np.einsum("ij,ij->i", normals[first] - normals[second], xyz[first] - xyz[second])
            flat = np.einsum("ij,ij->i", normals[first], normals[second]) >= np.cos(np.deg2rad(_CONCAVITY_TOLERANCE))
        parts.append((np.stack([group[a][contour], group[b][contour]]), np.stack([leaf[a][contour], leaf[b][contour]]),
                      meets, np.isfinite(za) & np.isfinite(zb), (convexity > 0) | flat, np.isfinite(convexity)))
    return [np.concatenate([p[k] for p in parts], axis=-1) for k in range(6)]


@pytest.mark.parametrize("which", ["small", "holey"])
def test_group_contours_and_pairs_equal_the_direct_computation(small_segmentation, holey_segmentation, which):
    from scenecut3d.segmentation import _CONVEX_REACH, _contour_pairs, _group_contours

    seg = small_segmentation if which == "small" else holey_segmentation
    hierarchy, cut = seg.hierarchy, seg.cut
    node_group = np.full(hierarchy.n_nodes, -1, dtype=np.int64)
    node_group[cut.nodes] = np.arange(len(cut.nodes))
    group_of_leaf = node_group[cut.leaf_node]
    contours = _group_contours(seg.frame, seg.normals, hierarchy, group_of_leaf)
    reach = max(1, round(_CONVEX_REACH * np.sqrt(seg.labels.size / (640 * 480))))
    sides, leaves, meets, measured, convex, oriented = _contours_by_masks(seg.frame, seg.normals, hierarchy, group_of_leaf, reach)
    assert sides.shape[1] > 100
    for got, expected in ((contours.sides, sides), (contours.meets, meets), (contours.measured, measured),
                          (contours.convex, convex), (contours.oriented, oriented)):
        assert got.dtype == expected.dtype and got.tobytes() == expected.tobytes()
    level = hierarchy.altitudes[hierarchy.tree.lowest_common_ancestor(leaves[0], leaves[1])]
    assert contours.level.tobytes() == level.tobytes()
    # the pairs found by counting equal np.unique's, for several groupings; 10**4 groups: the sorting path
    n = len(cut.nodes)
    for mapping, n_groups in ((np.arange(n), n), (np.arange(n) // 2, n), (np.zeros(n, dtype=np.int64), n),
                              (np.arange(n) * 7, 10**4)):
        first, second, length, meet_share, convex_share, mean_level = _contour_pairs(contours, mapping, n_groups)
        mapped = mapping[sides]
        apart = mapped[0] != mapped[1]
        key = np.minimum(*mapped[:, apart]) * n_groups + np.maximum(*mapped[:, apart])
        pairs, index, counts = np.unique(key, return_inverse=True, return_counts=True)
        assert (first * n_groups + second).tolist() == pairs.tolist() and length.tolist() == counts.tolist()
        total = lambda values: np.bincount(index, weights=values[apart], minlength=len(pairs))
        assert meet_share.tobytes() == (total(meets) / np.maximum(total(measured), 1)).tobytes()
        assert convex_share.tobytes() == (total(convex) / np.maximum(total(oriented), 1)).tobytes()
        assert mean_level.tobytes() == (total(level) / np.maximum(counts, 1)).tobytes()
