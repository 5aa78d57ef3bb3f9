"""scenecut3d.baselines: PCL organized connected components (Trevor et al. 2013) on a ray-cast room."""

from __future__ import annotations

import numpy as np
import pytest

from scenecut3d import _native
from scenecut3d.baselines import PCLConnectedComponents, pcl_connected_components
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
    raw_labels, raw_planes = _native.organized_connected_components(frame.xyz, normals)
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
    keeps = _native._euclidean_comparator_set_keeps_labels()
    assert isinstance(keeps, bool)
    if _native.PCL_VERSION.startswith("1.13"):
        assert keeps


def test_degenerate_frames():
    labels, planes = _native.organized_connected_components(np.full((30, 40, 3), np.nan, np.float32),
                                                            np.full((30, 40, 3), np.nan, np.float32))
    assert (labels == 0).all() and planes.shape == (0, 4)
    xyz = np.zeros((2, 2, 3), np.float32)
    xyz[..., 2] = 1
    labels, planes = _native.organized_connected_components(xyz, np.zeros_like(xyz), min_inliers=0, min_cluster_size=1)
    assert labels.shape == (2, 2)


@pytest.mark.parametrize(
    "call, error",
    [
        (lambda xyz: _native.organized_connected_components(xyz[:1], xyz[:1]), ValueError),  # 1 row
        (lambda xyz: _native.organized_connected_components(xyz, xyz[:, :5]), ValueError),
        (lambda xyz: _native.organized_connected_components(xyz.astype(np.float64), xyz), TypeError),
        (lambda xyz: _native.organized_connected_components(xyz[..., 0], xyz), ValueError),
        (lambda xyz: _native.organized_connected_components(xyz, xyz, min_inliers=-1), ValueError),
        (lambda xyz: _native.organized_connected_components(xyz, xyz, angular_threshold_deg=0.0), ValueError),
        (lambda xyz: _native.organized_connected_components(xyz, xyz, cluster_distance=float("nan")), ValueError),
        (lambda xyz: _native.organized_connected_components(xyz, xyz, min_cluster_size=2**40), ValueError),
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
