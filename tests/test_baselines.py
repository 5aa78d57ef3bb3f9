"""scenecut3d.evaluation.baselines: every method on a ray-cast room and on generated scenes; the registry; LCCP's native checks."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from scenecut3d import _native, _pcl_methods
from scenecut3d.evaluation import swapped_segmentation_covering
from scenecut3d.evaluation.baselines import (
    LCCP,
    METHODS,
    FelzenszwalbHuttenlocher,
    Method,
    Open3DRansacDBSCAN,
    PCLConnectedComponents,
    SceneCutMethod,
    make_method,
    method_names,
    pcl_connected_components,
)
from scenecut3d.evaluation.bds import BDS_LEVELS, HorizontalCut, best_level, horizontal_cut_scores
from scenecut3d.frame import Frame, Intrinsics
from scenecut3d.geometry import estimate_normals

H, W, F, CX, CY = 480, 640, 525.0, 319.5, 239.5


def camera_rotation(pitch_deg: float) -> np.ndarray:
    """World→camera rotation of a camera at the world origin looking down by ``pitch_deg`` (both frames x right, y down, z forward)."""
    p = np.radians(pitch_deg)
    return np.array([[1.0, 0.0, 0.0], [0.0, np.cos(p), -np.sin(p)], [0.0, np.sin(p), np.cos(p)]])


def render(planes=(), boxes=(), rotation=np.eye(3)):
    """Ray-cast world planes ((n, d): n·x + d = 0) and axis-aligned boxes ((lo, hi)) through the pixel centres.

    Returns the float32 depth (0 where nothing is hit) and the index of the primitive seen at each pixel (-1: none).
    """
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    rays = np.stack([(u - CX) / F, (v - CY) / F, np.ones((H, W))], -1) @ rotation  # world directions; parameter = camera z
    best, ident = np.full((H, W), np.inf), np.full((H, W), -1)

    def keep(t, k):
        t = np.where(np.isfinite(t) & (t > 1e-9), t, np.inf)
        closer = t < best
        best[closer], ident[closer] = t[closer], k

    with np.errstate(divide="ignore", invalid="ignore"):
        for k, (n, d) in enumerate(planes):
            keep(-d / (rays @ np.asarray(n, float)), k)
        for k, (lo, hi) in enumerate(boxes, start=len(planes)):
            t1, t2 = np.asarray(lo, float) / rays, np.asarray(hi, float) / rays
            near, far = np.minimum(t1, t2).max(-1), np.maximum(t1, t2).min(-1)
            keep(np.where(far >= near, near, np.inf), k)
    return np.where(np.isfinite(best), best, 0).astype(np.float32), ident


# A room seen from 1.2 m above the floor, looking down by 30°: floor, back wall 4 m ahead, left
# wall 1.5 m to the left, and a 25 cm box on the floor.
PITCH = 30.0
ROOM_PLANES = [((0.0, -1.0, 0.0), 1.2), ((0.0, 0.0, -1.0), 4.0), ((1.0, 0.0, 0.0), 1.5)]
BOX = ((-0.15, 0.95, 1.6), (0.1, 1.2, 1.85))


@pytest.fixture(scope="module")
def room():
    rotation = camera_rotation(PITCH)
    depth, ident = render(ROOM_PLANES, [BOX], rotation)
    frame = Frame.from_arrays(np.full((H, W, 3), 128, np.uint8), depth, Intrinsics(W, H, F, F, CX, CY), depth_scale=1.0)
    # The planes in the camera frame: n_cam = R n_world (the camera is at the world origin, so d is unchanged).
    truth = [(rotation @ np.asarray(n), d) for n, d in ROOM_PLANES]
    return frame, ident, truth


@pytest.fixture(scope="module")
def room_result(room):
    frame, _, _ = room
    return PCLConnectedComponents().segment(frame)


def test_room_planes_and_box(room, room_result):
    frame, ident, truth = room
    labels, planes = room_result
    assert labels.shape == (H, W) and labels.dtype == np.int32
    assert planes.dtype == np.float64 and planes.ndim == 2 and planes.shape[1] == 4
    n_planes = len(planes)
    assert labels.max() >= n_planes + 1  # at least one object
    np.testing.assert_allclose(np.linalg.norm(planes[:, :3], axis=1), 1, atol=1e-9)
    assert (planes[:, 3] >= 0).all()

    seen = set()
    for k, (n_true, d_true) in enumerate(truth):
        values, counts = np.unique(labels[ident == k], return_counts=True)
        label = values[np.argmax(counts)]
        assert 1 <= label <= n_planes, f"surface {k} is not a plane"
        assert counts.max() > 0.95 * (ident == k).sum(), f"surface {k} is split"
        assert label not in seen
        seen.add(label)
        n, d = planes[label - 1, :3], planes[label - 1, 3]
        assert np.degrees(np.arccos(min(1.0, n @ n_true))) < 0.5
        assert abs(d - d_true) < 0.01
        # The plane's label is (almost) only on that surface (refinement grows it a little into the creases).
        assert (labels == label).sum() < 1.05 * counts.max()

    box = ident == len(ROOM_PLANES)
    values, counts = np.unique(labels[box], return_counts=True)
    label = values[np.argmax(counts)]
    assert label > n_planes, "the box is not an object"
    assert counts.max() > 0.95 * box.sum()
    assert (labels == label).sum() < 1.05 * box.sum()  # and the floor it stands on was excluded


def test_interfaces_agree(room, room_result):
    frame, _, _ = room
    labels, planes = room_result
    np.testing.assert_array_equal(pcl_connected_components(frame), labels)
    method = PCLConnectedComponents()
    np.testing.assert_array_equal(method(frame), labels)
    normals, _ = estimate_normals(frame, smoothing_size=method.normal_smoothing_size)
    np.testing.assert_array_equal(method(frame, normals), labels)
    np.testing.assert_array_equal(method(frame.xyz, normals), labels)
    raw_labels, raw_planes = _pcl_methods.organized_connected_components(frame.xyz, normals)
    np.testing.assert_array_equal(raw_labels, labels)
    np.testing.assert_array_equal(raw_planes, planes)


def test_parameters_take_effect(room):
    frame, ident, _ = room
    # No plane can have a million points: everything is clustered, the room becomes one object.
    labels, planes = PCLConnectedComponents(min_inliers=10**6).segment(frame)
    assert len(planes) == 0 and labels.max() >= 1
    # Objects must be larger than the box: no object, the box's faces stay (small) planes.
    labels, planes = PCLConnectedComponents(min_cluster_size=10**5).segment(frame)
    assert labels.max() <= len(planes) and len(planes) > len(ROOM_PLANES)
    room_labels = [np.bincount(labels[ident == k]).argmax() for k in range(len(ROOM_PLANES))]
    box_labels = labels[ident == len(ROOM_PLANES)]
    assert ((box_labels > 0) & ~np.isin(box_labels, room_labels)).mean() > 0.9


def test_comparator_exclude_set_quirk():
    # PCL 1.13's EuclideanClusterComparator keeps (not excludes) the labels of its "exclude" set,
    # so the demo's plane masking inverts. Our implementation removes the large planes' points
    # from the clustered cloud instead and does not depend on it (test_room_planes_and_box);
    # this records which way the installed PCL reads the set.
    keeps = _pcl_methods._euclidean_comparator_set_keeps_labels()
    assert isinstance(keeps, bool)
    if _native.PCL_VERSION.startswith("1.13"):
        assert keeps


def test_degenerate_frames():
    labels, planes = _pcl_methods.organized_connected_components(np.full((30, 40, 3), np.nan, np.float32),
                                                            np.full((30, 40, 3), np.nan, np.float32))
    assert (labels == 0).all() and planes.shape == (0, 4)
    xyz = np.zeros((2, 2, 3), np.float32)
    xyz[..., 2] = 1
    labels, planes = _pcl_methods.organized_connected_components(xyz, np.zeros_like(xyz), min_inliers=0, min_cluster_size=1)
    assert labels.shape == (2, 2)


@pytest.mark.parametrize(
    "call, error",
    [
        (lambda xyz: _pcl_methods.organized_connected_components(xyz[:1], xyz[:1]), ValueError),  # 1 row
        (lambda xyz: _pcl_methods.organized_connected_components(xyz, xyz[:, :5]), ValueError),
        (lambda xyz: _pcl_methods.organized_connected_components(xyz.astype(np.float64), xyz), TypeError),
        (lambda xyz: _pcl_methods.organized_connected_components(xyz[..., 0], xyz), ValueError),
        (lambda xyz: _pcl_methods.organized_connected_components(xyz, xyz, min_inliers=-1), ValueError),
        (lambda xyz: _pcl_methods.organized_connected_components(xyz, xyz, angular_threshold_deg=0.0), ValueError),
        (lambda xyz: _pcl_methods.organized_connected_components(xyz, xyz, cluster_distance=float("nan")), ValueError),
        (lambda xyz: _pcl_methods.organized_connected_components(xyz, xyz, min_cluster_size=2**40), ValueError),
        (lambda xyz: pcl_connected_components(xyz.astype(np.int16)), TypeError),
        (lambda xyz: pcl_connected_components(xyz, normals=xyz[:5]), ValueError),
        (lambda xyz: pcl_connected_components(xyz, min_cluster_size=-5), ValueError),
        (lambda xyz: pcl_connected_components(xyz, min_cluster_size=10.5), TypeError),
        (lambda xyz: pcl_connected_components(xyz, angular_threshold_deg=200), ValueError),
        (lambda xyz: pcl_connected_components(xyz, no_such_parameter=1), TypeError),
    ],
)
def test_bad_input_raises(call, error):
    xyz = np.zeros((20, 30, 3), np.float32)
    xyz[..., 2] = 1.0
    with pytest.raises(error):
        call(xyz)


# ------------------------------------------------------------------------------------------------
# The registry and the common interface


def test_registry_builds_every_method(small_frame):
    assert method_names() == ["scenecut3d", "pcl", "fh", "open3d_ransac_dbscan", "bds", "lccp"]
    for name in method_names():
        method = make_method(name)
        assert isinstance(method, Method) and isinstance(method, METHODS[name]) and method.name == name
        labels = method(small_frame)
        assert labels.shape == small_frame.shape and labels.dtype == np.int32, name
        assert labels.min() >= 0 and labels.max() >= 1, name
    with pytest.raises(ValueError, match="unknown method"):
        make_method("nosuch")
    with pytest.raises(TypeError):
        make_method("fh", no_such_parameter=1)


def test_methods_accept_what_as_frame_accepts(scene, frame):
    # a (colour, depth) pair: 640x480 with the generator's default camera, which is Open3D's PrimeSense default
    np.testing.assert_array_equal(FelzenszwalbHuttenlocher()((scene.color, scene.depth)), FelzenszwalbHuttenlocher()(frame))
    with pytest.raises(ValueError):
        FelzenszwalbHuttenlocher()((scene.color[:240], scene.depth[:240]))  # no camera for 640x240


def dominant_labels(labels, ident, n):
    """Per primitive k < n: (its most frequent label, the fraction of its pixels with it)."""
    out = []
    for k in range(n):
        values, counts = np.unique(labels[ident == k], return_counts=True)
        out.append((values[np.argmax(counts)], counts.max() / counts.sum()))
    return out


@pytest.mark.parametrize("method", [Open3DRansacDBSCAN(), LCCP()], ids=lambda m: m.name)
def test_room_surfaces_and_box_separated(room, method):
    frame, ident, _ = room
    labels = method(frame)
    found = dominant_labels(labels, ident, len(ROOM_PLANES) + 1)
    assert len({label for label, _ in found}) == len(found), found  # floor, walls and box: four segments
    assert all(label > 0 and share > 0.9 for label, share in found), found


# ------------------------------------------------------------------------------------------------
# Felzenszwalb & Huttenlocher


def test_fh_follows_colour_not_depth():
    depth = np.full((120, 160), 2.0, np.float32)
    color = np.zeros((120, 160, 3), np.uint8)
    color[:, :80] = (200, 30, 30)
    color[:, 80:] = (30, 30, 200)
    frame = Frame.from_arrays(color, depth, Intrinsics(160, 120, 130.0, 130.0, 79.5, 59.5))
    labels = FelzenszwalbHuttenlocher()(frame)
    assert len(np.unique(labels[:, :72])) == 1 and len(np.unique(labels[:, 88:])) == 1  # sigma blurs the edge
    assert labels[0, 0] != labels[0, -1]
    full = FelzenszwalbHuttenlocher(working_max_pixels=None)(frame)
    assert swapped_segmentation_covering(full, labels) > 0.95


def test_fh_working_resolution(frame):
    labels = FelzenszwalbHuttenlocher()(frame)  # 640x480 reduced by 2 to FH's 320x240
    assert labels.shape == (480, 640)
    np.testing.assert_array_equal(labels[::2, ::2], labels[1::2, 1::2])  # 2x2 blocks
    with pytest.raises(ValueError):
        FelzenszwalbHuttenlocher(scale=0)
    with pytest.raises(TypeError):
        FelzenszwalbHuttenlocher(min_size=2.5)


# ------------------------------------------------------------------------------------------------
# Open3D RANSAC + DBSCAN


def test_open3d_is_deterministic(frame):
    import open3d as o3d

    threads = o3d.utility.get_max_threads()
    runs = [Open3DRansacDBSCAN()(frame) for _ in range(3)]
    for labels in runs[1:]:
        np.testing.assert_array_equal(labels, runs[0])
    assert o3d.utility.get_max_threads() == threads  # restored


def test_open3d_planes(room):
    frame, ident, truth = room
    method = Open3DRansacDBSCAN()
    labels, planes = method.segment(frame)
    assert len(planes) == len(ROOM_PLANES)
    np.testing.assert_allclose(np.linalg.norm(planes[:, :3], axis=1), 1, atol=1e-9)
    for n_true, d_true in truth:  # every room plane is found
        assert min(np.degrees(np.arccos(min(1.0, abs(p[:3] @ n_true)))) + 100 * abs(p[3] - d_true) for p in planes) < 1
    np.testing.assert_array_equal(method(frame), labels)
    # invalid pixels stay 0
    holed = frame.xyz.copy()
    holed[:50] = np.nan
    holed_frame = Frame(holed, frame.color, frame.intrinsics)
    assert (method(holed_frame)[:50] == 0).all()
    assert Open3DRansacDBSCAN(max_planes=0).segment(frame)[1].shape == (0, 4)
    for bad in ({"distance_threshold": 0}, {"ransac_n": 2}, {"ransac_points": 2}, {"voxel_size": -1.0}):
        with pytest.raises(ValueError):
            Open3DRansacDBSCAN(**bad)


# ------------------------------------------------------------------------------------------------
# BDS: horizontal cuts of scenecut3d's UCM


def test_horizontal_cut_reuses_the_hierarchy(small_frame, small_segmentation):
    cut = HorizontalCut(0.3)
    np.testing.assert_array_equal(cut.cut(small_segmentation), small_segmentation.hierarchy.horizontal_cut(0.3))
    np.testing.assert_array_equal(cut.cut(small_segmentation.hierarchy), cut(small_frame))
    coarse, fine = HorizontalCut(1.0).cut(small_segmentation), HorizontalCut(0.0).cut(small_segmentation)
    assert coarse.max() <= fine.max() and (coarse == 1).all()
    assert fine.max() == small_segmentation.hierarchy.n_leaves
    for bad in (-0.1, 1.5):
        with pytest.raises(ValueError):
            HorizontalCut(bad)
    np.testing.assert_array_equal(SceneCutMethod()(small_frame), small_segmentation.labels)


def test_best_level(small_scene, small_segmentation):
    scores = horizontal_cut_scores(small_segmentation, small_scene.instances, BDS_LEVELS)
    assert len(scores) == len(BDS_LEVELS) and BDS_LEVELS[0] == 0.02 and BDS_LEVELS[-1] == 0.9
    level, curve = best_level([scores, scores])
    assert curve == pytest.approx([s["ssc"] for s in scores])
    assert level == BDS_LEVELS[int(np.argmax(curve))]
    made = [[{"ssc": v} for v in row] for row in ([0.1, 0.5, 0.4], [0.3, 0.2, 0.6])]
    assert best_level(made, levels=(0.1, 0.2, 0.3)) == (0.3, pytest.approx([0.2, 0.35, 0.5]))
    with pytest.raises(ValueError):
        best_level([])
    with pytest.raises(ValueError):
        best_level(made, levels=(0.1, 0.2))


# ------------------------------------------------------------------------------------------------
# LCCP: native validation, degenerate clouds, threads


def test_lccp_labels_and_supervoxels(room):
    frame, _, _ = room
    segments, supervoxels = LCCP().segment(frame)
    assert segments.dtype == supervoxels.dtype == np.int32
    # segments are unions of supervoxels, numbered 1..K in order of first appearance
    assert supervoxels.max() > segments.max() > 1
    pairs = np.unique(np.stack([supervoxels.ravel(), segments.ravel()]), axis=1)
    assert len(np.unique(pairs[0])) == pairs.shape[1]
    first = np.unique(segments.ravel(), return_index=True)[1]
    assert (np.diff(segments.ravel()[np.sort(first)]) > 0).all()
    assert (LCCP(use_single_camera_transform=False)(frame) > 0).mean() > 0.5


def test_lccp_degenerate_clouds():
    nan = np.full((30, 40, 3), np.nan, np.float32)
    rgb = np.zeros((30, 40, 3), np.uint8)
    segments, supervoxels = _pcl_methods.lccp_segmentation(nan, rgb)
    assert (segments == 0).all() and (supervoxels == 0).all()
    one = nan.copy()
    one[5, 5] = (0.0, 0.0, 1.0)
    segments, _ = _pcl_methods.lccp_segmentation(one, rgb)
    assert segments.shape == (30, 40) and (segments[np.isnan(one[..., 2])] == 0).all()


@pytest.mark.parametrize(
    "kwargs, error",
    [
        ({"xyz": np.zeros((20, 30, 3), np.float64)}, TypeError),
        ({"rgb": np.zeros((20, 30, 3), np.float32)}, TypeError),
        ({"rgb": np.zeros((20, 31, 3), np.uint8)}, ValueError),
        ({"xyz": np.zeros((20, 30), np.float32)}, ValueError),
        ({"voxel_resolution": 0.0}, ValueError),
        ({"voxel_resolution": float("nan")}, ValueError),
        ({"seed_resolution": 0.001}, ValueError),  # below voxel_resolution
        ({"normal_importance": -1.0}, ValueError),
        ({"concavity_tolerance_deg": 200.0}, ValueError),
        ({"min_segment_size": -1}, ValueError),
        ({"voxel_resolution": 1e-7, "seed_resolution": 1e-7}, ValueError),  # PCL's octree asserts near float epsilon
        ({"use_single_camera_transform": False, "voxel_resolution": 2e-6, "seed_resolution": 2e-6, "case": "wide"},
         ValueError),  # 10 km / 2 µm: more than 2**23 voxels from the origin along x
        ({"voxel_resolution": 2e-6, "seed_resolution": 2e-6, "case": "wide"}, ValueError),  # the same in x/z
        ({"case": "far"}, ValueError),  # a point 1000 km away: too many voxels
        ({"case": "behind"}, ValueError),  # camera transform with z <= 0
    ],
)
def test_lccp_bad_input_raises(kwargs, error):
    xyz = np.zeros((20, 30, 3), np.float32)
    xyz[..., 2] = 1.0
    xyz[..., 0] = np.linspace(0, 0.1, 30)
    args = {"xyz": xyz, "rgb": np.zeros((20, 30, 3), np.uint8)}
    kwargs = dict(kwargs)
    case = kwargs.pop("case", None)
    if case == "wide":
        xyz[0, 0, 0] = -1e4
    elif case == "far":
        xyz[0, 0, 0], kwargs = -1e6, {"use_single_camera_transform": False}
    elif case == "behind":
        xyz[0, 0, 2], kwargs = -1.0, {}
    args.update(kwargs)
    with pytest.raises(error):
        _pcl_methods.lccp_segmentation(**args)


@pytest.mark.parametrize("kwargs", [{"seed_resolution": 0.001}, {"use_sanity_criterion": 1},
                                    {"concavity_tolerance_deg": 181}, {"min_segment_size": 1.5}])
def test_lccp_python_checks(kwargs):
    with pytest.raises((TypeError, ValueError)):
        LCCP(**kwargs)


def test_lccp_threads_and_gil(small_frame, room, ticks_during):
    frames = [small_frame, room[0]]
    expected = [_pcl_methods.lccp_segmentation(f.xyz, f.color) for f in frames]
    results, errors = [None] * 4, []
    barrier = threading.Barrier(4)

    def work(i):
        try:
            barrier.wait()
            f = frames[i % 2]
            results[i] = _pcl_methods.lccp_segmentation(f.xyz, f.color)
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    for i, got in enumerate(results):
        for a, b in zip(got, expected[i % 2]):
            np.testing.assert_array_equal(a, b)
    # The GIL is released: a ticker thread keeps running during the call.
    assert ticks_during(lambda: _pcl_methods.lccp_segmentation(room[0].xyz, room[0].color), margin=0.005) > 0
