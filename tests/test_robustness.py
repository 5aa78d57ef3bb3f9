"""Every documented outcome of docs/robustness.md: bad input names the problem, odd input segments.

Rows of the tables in docs/robustness.md are the cases below, in the same order: the public
entry points (frame input, segment_pointcloud, Segmentation outputs), then the raw native
functions called directly with bad sizes, then the memory of a 1280×960 frame.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import open3d as o3d
import pytest
from PIL import Image

import scenecut3d
from scenecut3d import _native, _pcl_methods
from scenecut3d.frame import MAX_PIXELS, MIN_DEPTH_M, Frame, Intrinsics, as_frame

H, W = 24, 32
K = Intrinsics(W, H, 30.0, 30.0, (W - 1) / 2, (H - 1) / 2)


def depth_mm(h=H, w=W):
    return np.full((h, w), 2000, np.uint16)


def colour(h=H, w=W):
    return np.full((h, w, 3), 90, np.uint8)


def segment(color, depth, intrinsics=K, **kwargs):
    return scenecut3d.segment_pointcloud((color, depth), intrinsics, **kwargs)


def check_covers(seg):
    """Labels cover the frame and every segment agrees with them."""
    labels, valid = seg.labels, seg.frame.valid.ravel()
    assert labels.min() >= 1 and labels.max() == len(seg.segments)
    for s in seg.segments:
        assert s.pixel_count == int((labels == s.id).sum())
        np.testing.assert_array_equal(s.indices, np.flatnonzero((labels.ravel() == s.id) & valid))
    return seg


# -- 1. refused input: a TypeError or ValueError that names the problem -----------------------------

HUGE_SHAPE = (MAX_PIXELS // 16384 + 1, 16384)  # one row more than the limit
HUGE = np.broadcast_to(np.uint16(1000), HUGE_SHAPE)  # a view: no memory

REFUSED = [
    ("empty depth", lambda: segment(colour(0, 5), depth_mm(0, 5)), ValueError, r"depth is empty \(shape \(0, 5\)\)"),
    ("empty colour", lambda: segment(colour(0, 0), depth_mm()), ValueError, "colour is empty"),
    ("depth not H×W", lambda: segment(colour(), depth_mm().ravel()), ValueError, "depth must be H×W"),
    ("depth with 2 channels", lambda: segment(colour(), np.ones((H, W, 2))), ValueError, "depth must be H×W"),
    ("depth of bools", lambda: segment(colour(), depth_mm() > 0), TypeError, "integer or floating-point"),
    ("complex depth", lambda: segment(colour(), depth_mm().astype(complex)), TypeError, "got dtype complex128"),
    ("ragged depth", lambda: segment(colour(), [[1, 2], [3]]), TypeError, "depth must be an array"),
    ("colour of int64", lambda: segment(colour().astype(np.int64), depth_mm()), TypeError, "colour must be uint8"),
    ("colour of bools", lambda: segment(colour() > 0, depth_mm()), TypeError, "colour must be uint8"),
    ("float colour above 1", lambda: segment(colour() * 1.0, depth_mm()), ValueError, r"must lie in \[0, 1\]"),
    ("NaN colour", lambda: segment(np.full((H, W, 3), np.nan), depth_mm()), ValueError, "NaN or infinite"),
    ("colour with 2 channels", lambda: segment(np.zeros((H, W, 2), np.uint8), depth_mm()), ValueError, "H×W×3 or H×W×4"),
    ("colour and depth sizes differ", lambda: segment(colour(H, W + 1), depth_mm()), ValueError, "colour is 33×24 but depth is 32×24"),
    ("intrinsics of another size", lambda: segment(colour(), depth_mm(), Intrinsics.primesense()), ValueError,
     "depth is 32×24 but the intrinsics are 640×480"),
    ("no intrinsics, not 640×480", lambda: segment(colour(), depth_mm(), None), ValueError, "pass the camera's intrinsics"),
    ("zero focal length", lambda: Intrinsics(W, H, 0.0, 30.0, 1, 1), ValueError, "focal lengths must be positive"),
    ("NaN principal point", lambda: Intrinsics(W, H, 30.0, 30.0, np.nan, 1), ValueError, "cx must be finite"),
    ("infinite focal length", lambda: Intrinsics(W, H, np.inf, 30.0, 1, 1), ValueError, "fx must be finite"),
    ("focal length above 1e9", lambda: Intrinsics(W, H, 2e9, 30.0, 1, 1), ValueError, "fx must be at most 1e\\+09"),
    ("string focal length", lambda: Intrinsics(W, H, "30", 30.0, 1, 1), TypeError, "fx must be a number"),
    ("boolean focal length", lambda: Intrinsics(W, H, True, 30.0, 1, 1), TypeError, "fx must be a number"),
    ("zero width", lambda: Intrinsics(0, H, 30.0, 30.0, 1, 1), ValueError, "width must be a positive integer"),
    ("float height", lambda: Intrinsics(W, 24.0, 30.0, 30.0, 1, 1), ValueError, "height must be a positive integer"),
    ("intrinsics of a wrong type", lambda: segment(colour(), depth_mm(), [30, 30, 1, 1]), TypeError, "cannot use list as intrinsics"),
    ("intrinsics dict without fy", lambda: segment(colour(), depth_mm(), {"width": W, "height": H, "fx": 1, "cx": 1, "cy": 1}),
     ValueError, "missing intrinsics field 'fy'"),
    ("intrinsic_matrix of 3 numbers", lambda: segment(colour(), depth_mm(), {"width": W, "height": H, "intrinsic_matrix": [1, 2, 3]}),
     ValueError, "intrinsic_matrix must be 9 numbers"),
    ("zero depth_scale", lambda: segment(colour(), depth_mm(), depth_scale=0), ValueError, "depth_scale must be a positive number"),
    ("NaN depth_scale", lambda: segment(colour(), depth_mm(), depth_scale=np.nan), ValueError, "depth_scale must be a positive number"),
    ("infinite depth_scale", lambda: segment(colour(), depth_mm(), depth_scale=np.inf), ValueError, "depth_scale must be a positive number"),
    ("string depth_scale", lambda: segment(colour(), depth_mm(), depth_scale="1000"), TypeError, "depth_scale must be a number"),
    ("boolean depth_scale", lambda: segment(colour(), depth_mm(), depth_scale=True), TypeError, "depth_scale must be a number"),
    ("array depth_scale", lambda: segment(colour(), depth_mm(), depth_scale=np.ones(2)), TypeError, "depth_scale must be a number"),
    ("negative depth", lambda: segment(colour(), -np.ones((H, W))), ValueError, "depth contains negative values"),
    ("all depth zero", lambda: segment(colour(), np.zeros((H, W), np.uint16)), ValueError, "no valid pixel"),
    ("all depth NaN or inf", lambda: segment(colour(), np.where(np.eye(H, W) > 0, np.inf, np.nan)), ValueError, "no valid pixel"),
    ("all depth below 1 µm", lambda: segment(colour(), np.full((H, W), MIN_DEPTH_M / 2)), ValueError, "no valid pixel"),
    ("all points overflow float32", lambda: segment(colour(), np.full((H, W), 3e38), Intrinsics(W, H, 1e-3, 1e-3, -1e9, 0)),
     ValueError, "no valid pixel"),
    ("more than 2**28 pixels", lambda: segment(np.broadcast_to(np.uint8(0), HUGE.shape + (3,)), HUGE), ValueError,
     "at most 268435456"),
    ("not a frame at all", lambda: scenecut3d.segment_pointcloud(42), TypeError, "cannot segment a int"),
    ("three arrays", lambda: scenecut3d.segment_pointcloud((colour(), depth_mm(), depth_mm()), K), TypeError, "cannot segment a tuple"),
    ("config of a wrong type", lambda: scenecut3d.segment_pointcloud((colour(), depth_mm()), K, config={}), TypeError,
     "config must be a SceneCutConfig"),
    ("Frame xyz of float64", lambda: Frame(np.zeros((H, W, 3)), colour(), K), TypeError, "xyz must be an H×W×3 float32"),
    ("Frame colour of another shape", lambda: Frame(np.zeros((H, W, 3), np.float32), colour(H, 3), K), TypeError,
     r"color must be a uint8 array of shape \(24, 32, 3\)"),
    ("Frame larger than 2**28 pixels", lambda: Frame(np.broadcast_to(np.float32(1), HUGE.shape + (3,)),
                                                      np.broadcast_to(np.uint8(0), HUGE.shape + (3,)),
                                                      Intrinsics(HUGE_SHAPE[1], HUGE_SHAPE[0], 1.0, 1.0, 0, 0)), ValueError,
     "at most 268435456"),
    ("empty legacy RGBDImage", lambda: Frame.from_open3d(o3d.geometry.RGBDImage()), ValueError, "the RGBDImage is empty"),
    ("empty tensor RGBDImage", lambda: Frame.from_open3d(o3d.t.geometry.RGBDImage()), ValueError, "the RGBDImage is empty"),
    ("from_open3d of a non-image", lambda: Frame.from_open3d(np.zeros(3)), TypeError, "expected an open3d RGBDImage"),
]


@pytest.mark.parametrize("make, error, match", [r[1:] for r in REFUSED], ids=[r[0] for r in REFUSED])
def test_refused_input_names_the_problem(make, error, match):
    with pytest.raises(error, match=match):
        make()


def test_files_refused(tmp_path):
    Image.fromarray(colour()).save(tmp_path / "c.png")
    Image.fromarray(depth_mm()).save(tmp_path / "d.png")
    (tmp_path / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    with pytest.raises(ValueError, match="image file not found"):
        scenecut3d.segment_pointcloud((tmp_path / "c.png", tmp_path / "nope.png"), K)
    with pytest.raises(ValueError, match="cannot read image"):
        scenecut3d.segment_pointcloud((tmp_path / "c.png", tmp_path / "broken.png"), K)
    with pytest.raises(ValueError, match="has 3 channels"):
        Frame.from_files(tmp_path / "c.png", tmp_path / "c.png", K)
    with pytest.raises(ValueError, match="cannot read intrinsics file"):
        Frame.from_files(tmp_path / "c.png", tmp_path / "d.png", tmp_path / "missing.json")
    seg = check_covers(scenecut3d.segment_pointcloud((str(tmp_path / "c.png"), str(tmp_path / "d.png")), K))
    assert seg.frame.valid.all()


# -- 2. accepted input: a valid Segmentation ---------------------------------------------------------


@pytest.mark.parametrize("h, w", [(1, 1), (1, 2), (2, 1), (1, 57), (57, 1), (2, 2), (3, 50)])
def test_tiny_frames_segment(h, w):
    rng = np.random.default_rng(h * 100 + w)
    seg = check_covers(segment(rng.integers(0, 256, (h, w, 3), dtype=np.uint8),
                               rng.integers(500, 4000, (h, w)).astype(np.uint16), Intrinsics(w, h, 30.0, 30.0, w / 2, h / 2)))
    assert seg.labels.shape == (h, w)
    if h * w == 1:
        assert [(s.kind, s.pixel_count, s.point_count) for s in seg.segments] == [("object", 1, 1)]


def test_one_valid_pixel():
    depth = np.zeros((H, W), np.uint16)
    depth[5, 7] = 1500
    seg = check_covers(segment(colour(), depth))
    assert sum(s.point_count for s in seg.segments) == 1


def test_invalid_depth_values_are_holes_that_still_get_labels():
    depth = np.full((H, W), 2.0)
    specials = [0.0, np.nan, np.inf, -np.inf, MIN_DEPTH_M / 10, 1e300]  # 1e300 m overflows float32
    for k, value in enumerate(specials):
        depth[k, :5] = value
    seg = check_covers(segment(colour(), depth))
    holes = np.zeros((H, W), bool)
    holes[: len(specials), :5] = True
    np.testing.assert_array_equal(seg.frame.valid, ~holes)
    assert np.isnan(seg.frame.xyz[holes]).all()


def test_non_contiguous_input_is_the_same_frame():
    rng = np.random.default_rng(3)
    color = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    depth = rng.integers(800, 3000, (H, W)).astype(np.uint16)
    a = segment(color, depth)
    b = segment(np.asfortranarray(color[::-1, ::-1])[::-1, ::-1], np.asfortranarray(depth))
    np.testing.assert_array_equal(a.labels, b.labels)
    np.testing.assert_array_equal(a.frame.xyz, b.frame.xyz)


def test_frame_of_one_plane_is_one_plane():
    seg = check_covers(scenecut3d.segment_pointcloud((np.full((480, 640, 3), 128, np.uint8), np.full((480, 640), 3000, np.uint16))))
    assert [s.kind for s in seg.segments] == ["plane"]
    np.testing.assert_allclose(seg.segments[0].plane, [0, 0, -1, 3], atol=1e-4)


def test_frame_without_plane_is_objects_only():
    # A ball of radius 1 m filling the whole view from 0.6 m: a curved surface, however large in the image.
    v, u = np.mgrid[0:480, 0:640].astype(np.float64)
    rays = np.stack([(u - 319.5) / 525, (v - 239.5) / 525, np.ones_like(u)], -1)
    a, b, c = (rays * rays).sum(-1), -2 * rays[..., 2] * 1.6, 1.6**2 - 1.0**2
    depth = ((-b - np.sqrt(b * b - 4 * a * c)) / (2 * a)).astype(np.float32)
    seg = check_covers(scenecut3d.segment_pointcloud((np.full((480, 640, 3), 200, np.uint8), depth)))
    assert seg.planes == [] and len(seg.objects) >= 1


def test_frame_built_from_points_keeps_only_valid_ones():
    xyz = np.zeros((H, W, 3), np.float32)
    xyz[..., 2] = 2.0
    xyz[0, 0] = [np.inf, 0, 2]  # non-finite coordinate
    xyz[0, 1] = [0, 0, -1]  # behind the camera
    xyz[0, 2] = [0, 0, 0]  # at the camera
    original = xyz.copy()
    frame = Frame(xyz, colour(), K)
    np.testing.assert_array_equal(xyz, original)  # the caller's array is untouched
    assert not frame.valid[0, :3].any() and frame.valid.sum() == H * W - 3
    assert np.isnan(frame.xyz[0, :3]).all()
    check_covers(scenecut3d.SceneCut()(frame))


def test_frame_built_without_any_point_has_no_segment():
    """No segment is reported without a valid point: a Frame built directly with none has none, every pixel 0."""
    seg = scenecut3d.SceneCut()(Frame(np.full((H, W, 3), np.nan, np.float32), colour(), K))
    assert seg.segments == [] and (seg.labels == 0).all()
    assert seg.to_dict()["segments"] == []


def test_as_frame_passes_a_frame_through(small_frame):
    assert as_frame(small_frame) is small_frame


# -- 3. Segmentation outputs --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_segmentations():
    """Degenerate segmentations: one pixel, one row, no point at all."""
    one = segment(colour(1, 1), depth_mm(1, 1), Intrinsics(1, 1, 1.0, 1.0, 0, 0))
    row = segment(colour(1, W), depth_mm(1, W), Intrinsics(W, 1, 30.0, 30.0, W / 2, 0))
    empty = scenecut3d.SceneCut()(Frame(np.full((H, W, 3), np.nan, np.float32), colour(), K))
    return {"one pixel": one, "one row": row, "no point": empty}


@pytest.mark.parametrize("name", ["one pixel", "one row", "no point"])
def test_outputs_of_degenerate_segmentations(name, tiny_segmentations, tmp_path):
    seg = tiny_segmentations[name]
    h, w = seg.labels.shape
    assert seg.overlay().shape == (h, w, 3)
    assert seg.ucm.shape == (h, w)
    assert seg.hierarchy.horizontal_cut(0.5).shape == (h, w)
    assert seg.kind_image().shape == (h, w)
    json.dumps(seg.to_dict(), allow_nan=False)
    clouds, pixels = seg.point_clouds()
    assert sum(len(c.points) for c in clouds.values()) == int(seg.frame.valid.sum())
    assert set(seg.object_meshes()) == {s.id for s in seg.objects}
    assert set(seg.plane_meshes()) == {s.id for s in seg.planes}
    seg.export(tmp_path / "out", format="ply")
    assert (tmp_path / "out" / "segments.json").is_file()
    if name == "no point":
        with pytest.raises(ValueError, match="no segment has a valid point"):
            seg.export(tmp_path / "scene.glb")
        assert not list(tmp_path.glob("*.glb*"))
    else:
        seg.export(tmp_path / "scene.glb")
        assert (tmp_path / "scene.glb").stat().st_size > 0


@pytest.mark.parametrize(
    "call, error, match",
    [
        (lambda s: s.overlay(alpha=1.5), ValueError, r"alpha must be in \[0, 1\]"),
        (lambda s: s.overlay(alpha=float("nan")), ValueError, r"alpha must be in \[0, 1\]"),
        (lambda s: s.overlay(alpha="0.5"), TypeError, "alpha must be a number"),
        (lambda s: s[0], KeyError, "no segment 0"),
        (lambda s: s[len(s) + 1], KeyError, "ids run from 1"),
        (lambda s: s[1.0], TypeError, "segment id must be an integer"),
        (lambda s: s["1"], TypeError, "segment id must be an integer"),
        (lambda s: s.point_clouds("planes"), ValueError, "kind must be 'plane', 'object' or None"),
        (lambda s: s.object_meshes(slope_limit=0), ValueError, "slope_limit must be a positive number"),
        (lambda s: s.object_meshes(slope_limit=None), TypeError, "slope_limit must be a number"),
        (lambda s: s.hierarchy.horizontal_cut(float("nan")), ValueError, "level must be finite"),
        (lambda s: s.hierarchy.horizontal_cut("0.5"), TypeError, "level must be a number"),
        (lambda s: s.export("x", format="obj"), ValueError, "unknown export format"),
    ],
)
def test_bad_output_arguments_are_named(call, error, match, small_segmentation):
    with pytest.raises(error, match=match):
        call(small_segmentation)


# -- 4. the raw native functions, with bad sizes ------------------------------------------------------

XYZ = np.ones((6, 7, 3), np.float32)
XYZ[..., 2] = 2.0
RGB = np.zeros((6, 7, 3), np.uint8)
LABELS = np.zeros((6, 7), np.int32)
BIG = np.broadcast_to(np.float32(1), HUGE_SHAPE + (3,))  # never copied


def tsdf_call(n=2, capacity=2, keys=None, index=None, **change):
    """integrate_tsdf on buffers of ``capacity`` 4³ blocks, with any argument replaced."""
    args = dict(tsdf=np.zeros((capacity, 4, 4, 4, 1), np.float32), weight=np.zeros((capacity, 4, 4, 4, 1), np.float32),
                color=np.zeros((capacity, 4, 4, 4, 3), np.float32),
                keys=np.zeros((n, 3), np.int32) + np.arange(n, dtype=np.int32)[:, None] if keys is None else keys,
                index=np.arange(n, dtype=np.int64) if index is None else index, depth=XYZ[..., 2].copy(), rgb=RGB,
                intrinsic=np.array([[5.0, 0, 3], [0, 5, 2.5], [0, 0, 1]]), world_to_camera=np.eye(4),
                voxel_size=0.1, sdf_trunc=0.3, depth_max=5.0, threads=2)
    args.update(change)
    return lambda: _native.integrate_tsdf(**args)


def ray_labels_call(**change):
    """ray_labels on a map of two 4³ blocks in a box of 2 × 1 × 1, with any argument replaced."""
    args = dict(label=np.ones((2, 4, 4, 4, 1), np.int32), votes=np.ones((2, 4, 4, 4, 1), np.int32),
                table=np.array([0, 1], np.int32), lo=np.zeros(3, np.int64), dims=np.array([2, 1, 1], np.int64),
                points=np.full((3, 3), 0.05), rays=np.tile([0.0, 0.0, 1.0], (3, 1)), reach=2, voxel_size=0.1)
    args.update(change)
    return lambda: _native.ray_labels(**args)


def blocks_call(**change):
    """frame_blocks on the small test frame, with any argument replaced."""
    args = dict(depth=XYZ[..., 2].copy(), intrinsic=np.array([[5.0, 0, 3], [0, 5, 2.5], [0, 0, 1]]),
                camera_to_world=np.eye(4), voxel_size=0.1, resolution=4, stride=2,
                offsets=np.array([-0.1, 0.0, 0.1], np.float32), depth_max=5.0, max_mark=1 << 20)
    args.update(change)
    return lambda: _native.frame_blocks(**args)


READ_ONLY = np.zeros((2, 4, 4, 4, 1), np.float32)
READ_ONLY.flags.writeable = False

NATIVE_REFUSED = [
    # integral_normals
    ("normals: zero rows", lambda: _native.integral_normals(np.zeros((0, 7, 3), np.float32)), "at least 1x1"),
    ("normals: too many pixels", lambda: _native.integral_normals(BIG), "at most 268435456"),
    ("normals: 2 channels", lambda: _native.integral_normals(XYZ[..., :2]), r"\(H, W, 3\)"),
    ("normals: huge smoothing", lambda: _native.integral_normals(XYZ, 0.02, 1e7), "unreasonably large"),
    ("normals: NaN depth factor", lambda: _native.integral_normals(XYZ, float("nan")), "must be finite"),
    # region_moments
    ("moments: normals of another size", lambda: _native.region_moments(XYZ, XYZ[:5], XYZ, LABELS, 1), "normals must have shape"),
    ("moments: colours of another size", lambda: _native.region_moments(XYZ, XYZ, XYZ[:, :6], LABELS, 1), "colors must have shape"),
    ("moments: labels of another size", lambda: _native.region_moments(XYZ, XYZ, XYZ, LABELS[:5], 1), "labels must have shape"),
    ("moments: label -2", lambda: _native.region_moments(XYZ, XYZ, XYZ, LABELS - 2, 1), r"got -2 at pixel \(0, 0\)"),
    ("moments: label = n_regions", lambda: _native.region_moments(XYZ, XYZ, XYZ, LABELS + 3, 3), r"got 3 at pixel \(0, 0\)"),
    ("moments: label INT32_MAX", lambda: _native.region_moments(XYZ, XYZ, XYZ, np.full_like(LABELS, 2**31 - 1), 5), "got 2147483647"),
    ("moments: any label, no region", lambda: _native.region_moments(XYZ, XYZ, XYZ, LABELS, 0), r"\[0, n_regions=0\)"),
    ("moments: negative n_regions", lambda: _native.region_moments(XYZ, XYZ, XYZ, LABELS, -1), "n_regions must be >= 0"),
    ("moments: n_regions beyond 2**20 and H*W", lambda: _native.region_moments(XYZ, XYZ, XYZ, LABELS, 2**20 + 1),
     r"at most max\(H\*W, 2\*\*20\)"),
    ("moments: too many pixels", lambda: _native.region_moments(BIG, BIG, BIG, np.broadcast_to(np.int32(0), BIG.shape[:2]), 1),
     "at most 268435456"),
    # organized_edges
    ("edges: zero columns", lambda: _pcl_methods.organized_edges(np.zeros((4, 0, 3), np.float32), np.zeros((4, 0, 3), np.uint8),
                                                            np.zeros((4, 0, 3), np.float32)), "at least 1x1"),
    ("edges: rgb of another size", lambda: _pcl_methods.organized_edges(XYZ, RGB[:, :3], XYZ), "rgb must have shape"),
    ("edges: normals of another size", lambda: _pcl_methods.organized_edges(XYZ, RGB, XYZ[1:]), "normals must have shape"),
    ("edges: edge type 32", lambda: _pcl_methods.organized_edges(XYZ, RGB, XYZ, edge_types=32), "edge_types"),
    ("edges: negative edge types", lambda: _pcl_methods.organized_edges(XYZ, RGB, XYZ, edge_types=-1), "edge_types"),
    ("edges: infinite threshold", lambda: _pcl_methods.organized_edges(XYZ, RGB, XYZ, hc_canny_high=float("inf")), "must be finite"),
    # organized_planes / organized_connected_components
    ("planes: one row", lambda: _native.organized_planes(XYZ[:1], XYZ[:1]), "at least 2x2"),
    ("planes: normals of another size", lambda: _native.organized_planes(XYZ, XYZ[:, :3]), "normals must have shape"),
    ("planes: negative min_inliers", lambda: _native.organized_planes(XYZ, XYZ, -1), "min_inliers must be in"),
    ("planes: min_inliers beyond 32 bits", lambda: _native.organized_planes(XYZ, XYZ, 2**40), "min_inliers must be in"),
    ("planes: angle above 180", lambda: _native.organized_planes(XYZ, XYZ, 10, 181.0), "at most 180"),
    ("planes: zero distance", lambda: _native.organized_planes(XYZ, XYZ, 10, 3.0, 0.0), "distance_threshold must be positive"),
    ("components: one column", lambda: _pcl_methods.organized_connected_components(XYZ[:, :1], XYZ[:, :1]), "at least 2x2"),
    ("components: negative cluster size", lambda: _pcl_methods.organized_connected_components(XYZ, XYZ, min_cluster_size=-5),
     "min_cluster_size must be in"),
    ("components: NaN cluster distance", lambda: _pcl_methods.organized_connected_components(XYZ, XYZ, cluster_distance=float("nan")),
     "must be finite"),
    # lccp_segmentation
    ("lccp: zero size", lambda: _pcl_methods.lccp_segmentation(np.zeros((0, 0, 3), np.float32), np.zeros((0, 0, 3), np.uint8)),
     "at least 1x1"),
    ("lccp: rgb of another size", lambda: _pcl_methods.lccp_segmentation(XYZ, RGB[:2]), "rgb must have shape"),
    ("lccp: voxel below 1e-6", lambda: _pcl_methods.lccp_segmentation(XYZ, RGB, 1e-7, 1e-6), "at least 1e-6"),
    ("lccp: seed below voxel", lambda: _pcl_methods.lccp_segmentation(XYZ, RGB, 0.1, 0.01), "at least voxel_resolution"),
    ("lccp: point behind the camera", lambda: _pcl_methods.lccp_segmentation(-XYZ, RGB), r"in front of the camera \(z > 0\)"),
    ("lccp: too many voxels", lambda: _pcl_methods.lccp_segmentation(np.where(np.arange(7)[None, :, None] > 3, XYZ * 1e30, XYZ)
                                                                .astype(np.float32), RGB, use_single_camera_transform=False),
     "more than 2\\*\\*23 voxels"),
    # integrate_tsdf
    ("tsdf: a block twice", tsdf_call(index=np.array([1, 1])), r"index\[1\] = 1 appears twice"),
    ("tsdf: index beyond the buffer", tsdf_call(index=np.array([0, 2])), r"outside the grid's buffer \[0, 2\)"),
    ("tsdf: negative index", tsdf_call(index=np.array([-1, 0])), "outside the grid's buffer"),
    ("tsdf: index and keys differ", tsdf_call(index=np.arange(3, dtype=np.int64)), r"index must have shape \(n,\) as keys"),
    ("tsdf: key far out", tsdf_call(keys=np.array([[0, 0, 0], [2**25, 0, 0]], np.int32)), "beyond 2\\*\\*24 blocks"),
    ("tsdf: weight of other blocks", tsdf_call(weight=np.zeros((2, 8, 8, 8, 1), np.float32)), "weight must have shape"),
    ("tsdf: colour of one channel", tsdf_call(color=np.zeros((2, 4, 4, 4, 1), np.float32)), "color must have shape"),
    ("tsdf: read-only buffer", tsdf_call(tsdf=READ_ONLY), "writable C-contiguous"),
    ("tsdf: strided buffer", tsdf_call(weight=np.zeros((2, 4, 4, 4, 2), np.float32)[..., :1]), "writable C-contiguous"),
    ("tsdf: rgb of another size", tsdf_call(rgb=RGB[:3]), "rgb must have shape"),
    ("tsdf: NaN pose", tsdf_call(world_to_camera=np.full((4, 4), np.nan)), "world_to_camera must be finite"),
    ("tsdf: zero voxel", tsdf_call(voxel_size=0.0), "voxel_size must be positive"),
    ("tsdf: no thread", tsdf_call(threads=0), "threads must be >= 1"),
    # frame_blocks
    ("blocks: a pose far out", blocks_call(camera_to_world=np.diag([1.0, 1.0, 1.0, 1.0]) + np.eye(4, k=3) * 1e6),
     "2\\*\\*22 voxels or more from the origin"),
    ("blocks: NaN pose", blocks_call(camera_to_world=np.full((4, 4), np.nan)), "camera_to_world must be finite"),
    ("blocks: zero focal length", blocks_call(intrinsic=np.array([[0.0, 0, 3], [0, 5, 2.5], [0, 0, 1]])),
     "fx must be positive"),
    ("blocks: no offset", blocks_call(offsets=np.zeros(0, np.float32)), "offsets must hold 1 to 1024 depths"),
    ("blocks: zero stride", blocks_call(stride=0), "stride must be >= 1"),
    ("blocks: zero resolution", blocks_call(resolution=0), r"resolution must be in \[1, 64\]"),
    ("blocks: infinite offset", blocks_call(offsets=np.array([np.inf], np.float32)), "offsets must be finite"),
    # ray_labels
    ("rays: a table entry beyond the capacity", ray_labels_call(table=np.array([0, 2], np.int32),
                                                               points=np.array([[0.5, 0.05, 0.05]]), rays=np.ones((1, 3))),
     "buffer index 2, beyond the grid's capacity 2"),
    ("rays: table of another box", ray_labels_call(table=np.zeros(3, np.int32)), r"table must have shape \(dims"),
    ("rays: votes of other blocks", ray_labels_call(votes=np.ones((3, 4, 4, 4, 1), np.int32)), "votes must have shape"),
    ("rays: rays of other points", ray_labels_call(rays=np.ones((2, 3))), r"rays must have shape \(n, 3\) as points"),
    ("rays: NaN point", ray_labels_call(points=np.full((3, 3), np.nan)), "points must be finite"),
    ("rays: empty box", ray_labels_call(dims=np.array([2, 0, 1], np.int64)), r"dims must be in \[1, 2\*\*30\]"),
    ("rays: negative reach", ray_labels_call(reach=-1), r"reach must be in \[0, 1024\]"),
    # a raw point far out aborted PCL's octree even under the camera transform, where it voxelises x/z, y/z, log z
    ("lccp: one far point", lambda: _pcl_methods.lccp_segmentation(np.where(np.arange(7)[None, :, None] == 3, np.float32(3.4e38), XYZ)
                                                              .astype(np.float32), RGB), "more than 2\\*\\*23 voxels"),
]


@pytest.mark.parametrize("call, match", [r[1:] for r in NATIVE_REFUSED], ids=[r[0] for r in NATIVE_REFUSED])
def test_native_refuses_bad_sizes_and_ranges(call, match):
    with pytest.raises(ValueError, match=match):
        call()


@pytest.mark.parametrize(
    "call",
    [
        lambda: _native.integral_normals(None),
        lambda: _native.integral_normals(XYZ.tolist()),
        lambda: _native.integral_normals(XYZ.astype(">f4")),  # byte-swapped float32
        lambda: _native.region_moments(XYZ, XYZ, XYZ, LABELS.astype(np.uint32), 1),
        lambda: _pcl_methods.organized_edges(XYZ, RGB.astype(np.int8), XYZ),
        lambda: _native.organized_planes(XYZ, XYZ.astype(np.float16)),
        lambda: _pcl_methods.lccp_segmentation(XYZ, None),
        lambda: _pcl_methods.organized_edges(XYZ, RGB, XYZ, max_search_neighbors=2**40),  # beyond C int
        tsdf_call(tsdf=np.zeros((2, 4, 4, 4, 1))),  # float64 buffer
        tsdf_call(keys=np.zeros((2, 3), np.int64)),
        tsdf_call(rgb=RGB.astype(np.float32)),
        ray_labels_call(points=np.full((3, 3), 0.05, np.float32)),
        blocks_call(depth=XYZ[..., 2].astype(np.float64)),
        blocks_call(offsets=np.zeros(3)),
        ray_labels_call(table=np.array([0, 1], np.int64)),
    ],
)
def test_native_refuses_wrong_types(call):
    with pytest.raises(TypeError):
        call()


def test_native_zero_size_moments_and_empty_regions():
    empty = np.zeros((0, 0, 3), np.float32)
    m = _native.region_moments(empty, empty, empty, np.zeros((0, 0), np.int32), 4)
    assert m["count"].tolist() == [0, 0, 0, 0] and m["sum_xx"].shape == (4, 3, 3)
    m = _native.region_moments(XYZ, XYZ, XYZ, LABELS - 1, 0)  # every pixel ignored, no region
    assert m["count"].shape == (0,)


def native_calls(xyz, rgb, normals, labels):
    return {
        "integral_normals": lambda: _native.integral_normals(xyz, 0.02, 3.0),
        "region_moments": lambda: _native.region_moments(xyz, normals, normals, labels, 3),
        "organized_edges": lambda: _pcl_methods.organized_edges(xyz, rgb, normals),
        "organized_planes": lambda: _native.organized_planes(xyz, normals, 20),
        "organized_connected_components": lambda: _pcl_methods.organized_connected_components(xyz, normals, 20, min_cluster_size=5),
        "lccp_segmentation": lambda: _pcl_methods.lccp_segmentation(xyz, rgb),
    }


def arrays_of(result):
    if isinstance(result, dict):
        return [result[k] for k in sorted(result)]
    return list(result) if isinstance(result, tuple) else [result]


def test_native_non_contiguous_input_matches_contiguous(small_frame, small_normals):
    xyz, rgb, normals = small_frame.xyz[::2, ::2], small_frame.color[::2, ::2], small_normals[::2, ::2]
    labels = (np.arange(xyz.shape[0] * xyz.shape[1]).reshape(xyz.shape[:2]) % 3).astype(np.int32)
    strided = native_calls(xyz, rgb, normals, labels)
    fortran = native_calls(*(np.asfortranarray(a) for a in (xyz, rgb, normals, labels)))
    contiguous = native_calls(*(np.ascontiguousarray(a) for a in (xyz, rgb, normals, labels)))
    for name in contiguous:
        want = arrays_of(contiguous[name]())
        for variant in (strided, fortran):
            got = arrays_of(variant[name]())
            assert len(got) == len(want)
            for a, b in zip(got, want):
                np.testing.assert_array_equal(a, b)  # NaN == NaN here


def test_wrapper_small_frames_have_no_planes():
    labels, planes = scenecut3d.geometry.detect_planes(XYZ[:1], XYZ[:1])
    assert labels.shape == (1, 7) and not labels.any() and planes.shape == (0, 4)


# -- 5. memory -------------------------------------------------------------------------------------

CHILD = textwrap.dedent(
    """
    import json, resource, sys
    import numpy as np
    import scenecut3d
    from scenecut3d.frame import Intrinsics

    color, depth = np.load(sys.argv[1]), np.load(sys.argv[2])
    intrinsics = Intrinsics(**json.loads(sys.argv[3]))
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    seg = scenecut3d.segment_pointcloud((color, depth), intrinsics, depth_scale=1.0)
    after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({"before_kb": before, "peak_kb": after, "segments": len(seg.segments), "shape": list(seg.labels.shape)}))
    """
)


MAX_RSS_KB = 2 * 1024 * 1024  # ru_maxrss is in KiB on Linux


def test_1280x960_frame_peak_rss_below_2_gb(tmp_path):
    from scenecut3d.synthetic import generate_scene

    scene = generate_scene(0, 1280, 960)
    np.save(tmp_path / "color.npy", scene.color)
    np.save(tmp_path / "depth.npy", scene.depth)
    # Linux keeps a process's ru_maxrss across execve, and a child starts with its parent's RSS:
    # run Python from a shell that forks it (the "; exit" stops sh from exec'ing it), so the peak
    # is the child's own and not this test process's.
    command = ["/bin/sh", "-c", '"$0" "$@"; exit $?', sys.executable, "-c", CHILD, str(tmp_path / "color.npy"),
               str(tmp_path / "depth.npy"), json.dumps(scene.intrinsics.to_dict())]
    out = subprocess.run(command, capture_output=True, text=True, timeout=300, check=True)
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert report["shape"] == [960, 1280] and report["segments"] > 1
    assert report["peak_kb"] < MAX_RSS_KB, report
    assert report["peak_kb"] > report["before_kb"]  # the measurement covers the segmentation

