"""Property tests: random shapes, dtypes, NaN/inf/zero patterns and intrinsics never crash or hang.

Every call either raises a ``ValueError``/``TypeError`` (only for the inputs docs/robustness.md
says are refused) or returns a result whose invariants hold: labels cover the frame, segment
statistics agree with the labels, native outputs have their documented shapes and ranges.

Hypothesis runs derandomized (the same examples every run) with a per-example deadline; a
watchdog ends the process with a traceback if a call hangs.
"""

from __future__ import annotations

import faulthandler
import json
from datetime import timedelta

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import scenecut3d
from scenecut3d import _native, _pcl_methods
from scenecut3d.frame import MIN_DEPTH_M, Frame, Intrinsics

SETTINGS = settings(
    derandomize=True,
    database=None,
    deadline=timedelta(seconds=5),
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


@pytest.fixture(autouse=True)
def watchdog():
    """A hung native call ends the run with every thread's traceback instead of blocking it."""
    faulthandler.dump_traceback_later(240, exit=True)
    yield
    faulthandler.cancel_dump_traceback_later()


def float32_values(*values):
    """Sampled float32 array elements, given as float32 already: hypothesis (>= 6.175) refuses a
    Python float that the cast to float32 changes (1e-30), and flags subnormals (1e-40) that do."""
    return st.sampled_from([np.float32(v) for v in values])


sides = st.integers(1, 40)
DEPTH_DTYPES = [np.uint8, np.uint16, np.int32, np.int64, np.float16, np.float32, np.float64]
SPECIALS = [0.0, np.nan, np.inf, -np.inf, 1e-45, 1e-30, 1e30, 3e38, 1e300]


@st.composite
def depth_images(draw, h, w):
    """Depth of a random dtype: a smooth surface, random noise or a constant, with special values sprinkled in."""
    dtype = np.dtype(draw(st.sampled_from(DEPTH_DTYPES)))
    kind = draw(st.sampled_from(["plane", "noise", "constant", "steps"]))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    if kind == "plane":
        metres = 1.0 + rng.uniform(-0.05, 0.05) * u + rng.uniform(-0.05, 0.05) * v + rng.uniform(0, 3)
    elif kind == "noise":
        metres = rng.uniform(0.3, 8.0, (h, w))
    elif kind == "constant":
        metres = np.full((h, w), rng.uniform(0.1, 10.0))
    else:
        metres = np.where(u < w / 2, 1.0, 2.5) + np.where(v < h / 2, 0.0, 0.7)
    if np.issubdtype(dtype, np.integer):
        scale = 1000.0 if dtype.itemsize > 1 else 20.0
        info = np.iinfo(dtype)
        depth = np.clip(np.rint(metres * scale), 0, info.max).astype(dtype)
    else:
        scale = draw(st.sampled_from([None, 1.0, 1000.0]))
        depth = (metres * (scale or 1.0)).astype(dtype)
    pattern = draw(st.sampled_from(["none", "holes", "specials", "all_invalid", "one_valid", "row"]))
    invalid = 0 if np.issubdtype(dtype, np.integer) else np.nan
    if pattern == "holes":
        depth[rng.random((h, w)) < draw(st.floats(0.0, 0.9))] = invalid
    elif pattern == "specials" and not np.issubdtype(dtype, np.integer):
        for value in draw(st.lists(st.sampled_from(SPECIALS), min_size=1, max_size=4)):
            with np.errstate(over="ignore"):
                depth[rng.random((h, w)) < 0.2] = dtype.type(value)
    elif pattern == "all_invalid":
        depth[:] = invalid
    elif pattern == "one_valid":
        keep = depth.flat[0]
        depth[:] = invalid
        depth.flat[rng.integers(depth.size)] = keep
    elif pattern == "row":
        depth[rng.integers(h)] = invalid
    return depth, scale


@st.composite
def intrinsics_for(draw, h, w):
    f = draw(st.sampled_from([1e-3, 1.0, 50.0, 525.0, 1e6, 1e9]))
    fy = min(f * draw(st.sampled_from([1.0, 0.5, 2.0])), 1e9)
    cx = draw(st.sampled_from([(w - 1) / 2, 0.0, -1e4, 1e9]))
    cy = draw(st.sampled_from([(h - 1) / 2, 0.0, float(h)]))
    return Intrinsics(w, h, f, fy, cx, cy)


@st.composite
def colours(draw, h, w):
    kind = draw(st.sampled_from(["uint8", "grey", "rgba", "uint16", "float"]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    rgb = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    if draw(st.booleans()):
        rgb[:] = rgb[0, 0]
    if kind == "grey":
        return rgb[:, :, 0]
    if kind == "rgba":
        return np.concatenate([rgb, np.full((h, w, 1), 255, np.uint8)], axis=2)
    if kind == "uint16":
        return rgb.astype(np.uint16) * 257
    if kind == "float":
        return rgb.astype(np.float32) / 255
    return rgb


@st.composite
def frames_input(draw):
    h, w = draw(sides), draw(sides)
    depth, scale = draw(depth_images(h, w))
    color = draw(colours(h, w))
    if draw(st.booleans()):  # non-contiguous views of the same pixels
        depth = np.asfortranarray(depth)
        color = np.asfortranarray(color)
    return color, depth, draw(intrinsics_for(h, w)), scale


def check_segmentation(seg, frame):
    h, w = frame.shape
    labels = seg.labels
    assert labels.shape == (h, w) and labels.dtype == np.int32
    n = len(seg.segments)
    if not frame.valid.any():  # no segment without a valid point: none at all
        assert n == 0 and (labels == 0).all()
    else:
        assert n >= 1 and labels.min() >= 1 and labels.max() == n  # every pixel is in a segment
    counts = np.bincount(labels.ravel(), minlength=n + 1)
    valid = frame.valid.ravel()
    assert valid.sum() == np.isfinite(frame.xyz).all(axis=2).sum()  # valid pixels have finite points
    kinds = [s.kind for s in seg.segments]
    assert set(kinds) <= {"plane", "object"}
    assert kinds == sorted(kinds, key=lambda k: k != "plane")  # planes first
    for i, s in enumerate(seg.segments):
        assert s.id == i + 1
        assert s.pixel_count == counts[s.id] >= 1 and s.point_count >= 1
        np.testing.assert_array_equal(s.indices, np.flatnonzero((labels.ravel() == s.id) & valid))
        mean = frame.color.reshape(-1, 3)[labels.ravel() == s.id].mean(axis=0)
        assert np.abs(s.color.astype(float) - mean).max() <= 0.5 + 1e-9
        if s.kind == "plane":
            assert np.isfinite(s.plane).all() and abs(np.linalg.norm(s.plane[:3]) - 1) < 1e-6 and s.plane[3] >= 0
            assert np.isfinite(s.area) and s.area > 0
        else:
            assert s.plane is None and s.area is None
        assert len(s.nodes) >= 1
    for group in (seg.planes, seg.objects):
        sizes = [s.pixel_count for s in group]
        assert sizes == sorted(sizes, reverse=True)
    json.dumps(seg.to_dict(), allow_nan=False)


@settings(SETTINGS, max_examples=250)
@given(frames_input())
def test_segment_pointcloud_any_frame(args):
    color, depth, intrinsics, scale = args
    try:
        frame = Frame.from_arrays(color, depth, intrinsics, scale)
    except ValueError as e:
        # The only refusals for these inputs: negative depth, or nothing valid left.
        with np.errstate(all="ignore"):
            raw = depth.astype(np.float64)
            metres = raw / (scale or (1000.0 if depth.dtype.kind in "iu" else 1.0))
        if "negative" in str(e):
            assert (raw[np.isfinite(raw)] < 0).any()
        else:
            assert "no valid pixel" in str(e)
            # Nothing in range, or every point in range back-projects beyond float32.
            v, u = np.mgrid[0 : depth.shape[0], 0 : depth.shape[1]]
            with np.errstate(all="ignore"):
                x = (u - intrinsics.cx) / intrinsics.fx * metres
                y = (v - intrinsics.cy) / intrinsics.fy * metres
            limit = 0.99 * np.finfo(np.float32).max
            assert not (np.isfinite(metres) & (metres >= MIN_DEPTH_M) & (metres < limit)
                        & (np.abs(x) < limit) & (np.abs(y) < limit)).any()
        return
    seg = scenecut3d.segment_pointcloud(frame)
    check_segmentation(seg, frame)


@settings(SETTINGS, max_examples=12)
@given(st.integers(241, 520), st.integers(321, 700), st.data())
def test_segment_reduced_frames(h, w, data):
    """Frames above the working resolution (reduced by 2 or 3, odd sizes cropped on upsampling)."""
    depth, scale = data.draw(depth_images(h, w))
    color = data.draw(colours(h, w))
    try:
        frame = Frame.from_arrays(color, depth, Intrinsics(w, h, 525.0, 525.0, w / 2, h / 2), scale)
    except ValueError as e:
        assert "negative" in str(e) or "no valid pixel" in str(e)
        return
    check_segmentation(scenecut3d.SceneCut()(frame), frame)


@SETTINGS
@given(st.integers(1, 24), st.integers(1, 24), st.data())
def test_frame_of_any_points(h, w, data):
    """Frame(xyz, ...) from arbitrary float32 points, including inf, NaN, zero and negative depth."""
    elements = float32_values(np.nan, np.inf, -np.inf, 0.0, -1.0, 1e-40, 1e-30, 1e30, 3e38, 0.5, 1.0, 2.0, 7.0)
    xyz = data.draw(hnp.arrays(np.float32, (h, w, 3), elements=elements))
    smooth = data.draw(st.booleans())
    if smooth:  # mostly a real surface, a few hostile points
        v, u = np.mgrid[0:h, 0:w].astype(np.float32)
        base = np.stack([(u - w / 2) * 0.01, (v - h / 2) * 0.01, np.full((h, w), 2.0, np.float32)], -1)
        mask = data.draw(hnp.arrays(bool, (h, w)))
        xyz = np.where(mask[..., None], xyz, base)
    frame = Frame(xyz, np.zeros((h, w, 3), np.uint8), Intrinsics(w, h, 50.0, 50.0, w / 2, h / 2))
    good = np.isfinite(xyz).all(axis=2) & (xyz[..., 2] >= MIN_DEPTH_M)
    np.testing.assert_array_equal(frame.valid, good)
    assert np.isnan(frame.xyz[~good]).all()
    check_segmentation(scenecut3d.SceneCut()(frame), frame)


# -- the native functions --------------------------------------------------------------------------

FLOAT_ELEMENTS = float32_values(np.nan, np.inf, -np.inf, 0.0, -2.0, 1e-30, 1e30, 0.5, 1.0, 1.5, 3.0)


@st.composite
def clouds(draw, min_side=0, max_side=24):
    h, w = draw(st.integers(min_side, max_side)), draw(st.integers(min_side, max_side))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    z = np.float32(rng.uniform(0.5, 4)) + np.float32(rng.uniform(-0.05, 0.05)) * u
    xyz = np.stack([(u - w / 2) * z / 30, (v - h / 2) * z / 30, z], -1).astype(np.float32)
    hostile = draw(hnp.arrays(np.float32, (h, w, 3), elements=FLOAT_ELEMENTS))
    mask = draw(hnp.arrays(bool, (h, w)))
    xyz = np.where(mask[..., None], hostile, xyz)
    if draw(st.booleans()):
        xyz = np.asfortranarray(xyz)
    return xyz


NATIVE_ERRORS = (ValueError, TypeError)


def unit_or_nan(normals):
    finite = np.isfinite(normals).all(axis=2)
    assert (np.isnan(normals[~finite])).all()
    np.testing.assert_allclose(np.linalg.norm(normals[finite], axis=1), 1, atol=1e-3)
    return finite


@SETTINGS
@given(clouds(min_side=1), st.sampled_from(["covariance", "average_3d_gradient", "average_depth_change", "simple_3d_gradient"]),
       st.floats(1e-3, 1.0), st.sampled_from([1.0, 2.5, 10.0, 1e5]))
def test_native_integral_normals(xyz, method, factor, smoothing):
    normals, curvature = _native.integral_normals(xyz, factor, smoothing, method)
    assert normals.shape == xyz.shape and curvature.shape == xyz.shape[:2]
    finite = unit_or_nan(normals)
    assert not (finite & ~np.isfinite(xyz).all(axis=2)).any()  # no normal without a point
    assert (normals[finite] * xyz[finite]).sum(axis=1).max(initial=-1) <= 1e-3 * np.abs(xyz[finite]).max(initial=1)


@SETTINGS
@given(clouds(), st.data())
def test_native_region_moments(xyz, data):
    h, w = xyz.shape[:2]
    n_regions = data.draw(st.integers(0, 12))
    labels = data.draw(hnp.arrays(np.int32, (h, w), elements=st.integers(-3, 14)))
    normals = data.draw(hnp.arrays(np.float32, (h, w, 3), elements=FLOAT_ELEMENTS))
    colors = data.draw(hnp.arrays(np.float32, (h, w, 3), elements=st.floats(0, 1, width=32)))
    in_range = (labels == -1) | ((labels >= 0) & (labels < n_regions))
    if not in_range.all():
        with pytest.raises(ValueError, match="labels must be -1"):
            _native.region_moments(xyz, normals, colors, labels, n_regions)
        return
    m = _native.region_moments(xyz, normals, colors, labels, n_regions)
    point = np.isfinite(xyz).all(axis=2) & (labels >= 0)
    with_normal = point & np.isfinite(normals).all(axis=2)
    np.testing.assert_array_equal(m["count"], np.bincount(labels[point], minlength=n_regions))
    np.testing.assert_array_equal(m["count_n"], np.bincount(labels[with_normal], minlength=n_regions))
    for r in range(n_regions):
        sel = point & (labels == r)
        np.testing.assert_allclose(m["sum_c"][r], colors[sel].astype(np.float64).sum(axis=0), rtol=1e-9, atol=1e-9)
    assert m["sum_xx"].shape == (n_regions, 3, 3) and m["sum_nn"].shape == (n_regions, 3, 3)


@SETTINGS
@given(clouds(min_side=1), st.integers(0, 31), st.sampled_from([0, 1, 5, 10**6]), st.data())
def test_native_organized_edges(xyz, edge_types, search, data):
    h, w = xyz.shape[:2]
    rgb = data.draw(hnp.arrays(np.uint8, (h, w, 3)))
    normals = data.draw(hnp.arrays(np.float32, (h, w, 3), elements=FLOAT_ELEMENTS))
    edges = _pcl_methods.organized_edges(xyz, rgb, normals, 0.02, search, edge_types)
    assert edges.shape == (h, w) and edges.dtype == np.uint8
    assert not (edges & ~np.uint8(edge_types)).any()


@SETTINGS
@given(clouds(min_side=2), st.integers(0, 50), st.floats(0.5, 180), st.floats(1e-3, 1.0), st.booleans(), st.data())
def test_native_planes_and_components(xyz, min_inliers, angle, distance, pcl_normals, data):
    if pcl_normals:
        normals, _ = _native.integral_normals(xyz, 0.02, 2.0)
    else:  # any normals at all, not unit, not facing the camera
        normals = data.draw(hnp.arrays(np.float32, xyz.shape, elements=FLOAT_ELEMENTS))
    labels, planes = _native.organized_planes(xyz, normals, min_inliers, angle, distance, 0.01)
    assert labels.shape == xyz.shape[:2] and labels.min() >= 0 and labels.max() <= len(planes)
    assert planes.shape == (len(planes), 4)
    assert set(np.unique(labels[labels > 0])) == set(range(1, len(planes) + 1))
    assert not (labels > 0)[~np.isfinite(xyz).all(axis=2)].any()
    if len(planes):
        np.testing.assert_allclose(np.linalg.norm(planes[:, :3], axis=1), 1, atol=1e-6)
        assert (planes[:, 3] >= 0).all()
    labels, planes = _pcl_methods.organized_connected_components(xyz, normals, min_inliers, angle, distance, 0.01,
                                                            0.05, min_inliers, 10)
    assert labels.shape == xyz.shape[:2] and labels.min() >= 0
    assert not (labels > 0)[~np.isfinite(xyz).all(axis=2)].any()


@SETTINGS
@given(clouds(min_side=1, max_side=16), st.sampled_from([0.005, 0.02, 0.1]), st.booleans())
def test_native_lccp(xyz, voxel, camera_transform):
    rgb = np.full(xyz.shape, 100, np.uint8)
    try:
        segments, supervoxels = _pcl_methods.lccp_segmentation(xyz, rgb, voxel, 4 * voxel,
                                                          use_single_camera_transform=camera_transform)
    except ValueError as e:  # the refusals the binding documents
        assert "z > 0" in str(e) or "2**23 voxels" in str(e)
        return
    invalid = ~np.isfinite(xyz).all(axis=2)
    for out in (segments, supervoxels):
        assert out.shape == xyz.shape[:2] and out.min() >= 0
        assert not out[invalid].any()
    assert ((segments > 0) == (supervoxels > 0)).all()


@SETTINGS
@given(st.sampled_from(["integral_normals", "region_moments", "organized_edges", "organized_planes",
                        "organized_connected_components", "lccp_segmentation"]),
       st.sampled_from([np.float64, np.float16, np.int32, np.uint8, np.bool_, object]),
       st.tuples(st.integers(0, 5), st.integers(0, 5), st.integers(1, 4)))
def test_native_wrong_dtype_or_shape_raises(name, dtype, shape):
    """Any array of the wrong dtype or shape is a TypeError or ValueError, never a crash."""
    bad = np.ones(shape, dtype=dtype)
    good = np.ones((4, 4, 3), np.float32)
    rgb = np.ones((4, 4, 3), np.uint8)
    labels = np.zeros((4, 4), np.int32)
    calls = {
        "integral_normals": [lambda: _native.integral_normals(bad)],
        "region_moments": [lambda: _native.region_moments(bad, good, good, labels, 1),
                           lambda: _native.region_moments(good, bad, good, labels, 1),
                           lambda: _native.region_moments(good, good, bad, labels, 1),
                           lambda: _native.region_moments(good, good, good, bad, 1)],
        "organized_edges": [lambda: _pcl_methods.organized_edges(bad, rgb, good),
                            lambda: _pcl_methods.organized_edges(good, bad, good),
                            lambda: _pcl_methods.organized_edges(good, rgb, bad)],
        "organized_planes": [lambda: _native.organized_planes(bad, good), lambda: _native.organized_planes(good, bad)],
        "organized_connected_components": [lambda: _pcl_methods.organized_connected_components(bad, good),
                                           lambda: _pcl_methods.organized_connected_components(good, bad)],
        "lccp_segmentation": [lambda: _pcl_methods.lccp_segmentation(bad, rgb), lambda: _pcl_methods.lccp_segmentation(good, bad)],
    }
    for call in calls[name]:
        with pytest.raises(NATIVE_ERRORS):
            call()
