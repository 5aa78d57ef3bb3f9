"""The native functions run concurrently from several Python threads with the same results.

Each function of ``scenecut3d._native``, ``_pcl_methods`` and ``_pcd`` is called from 4 threads at
once (a barrier lines them up), each thread on its own input, and every result must equal the
single-threaded one bit for bit; then all functions run at once, each in its own thread. Also
checks, for every function that works long enough to tell, that the GIL is released: another
Python thread keeps running while the native call is in progress.
"""

from __future__ import annotations

import itertools
import tempfile
import threading

import numpy as np
import pytest

from scenecut3d import _native, _pcd, _pcl_methods

H, W, F, CX, CY = 240, 320, 262.5, 159.5, 119.5
N_THREADS = 4


def scene(seed: int):
    """A tilted plane with a sphere in front of it, differing per seed; returns xyz, rgb, labels."""
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    rays = np.stack([(u - CX) / F, (v - CY) / F, np.ones((H, W))], -1)
    n = np.array([rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4), -1.0])
    n /= np.linalg.norm(n)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -rng.uniform(1.5, 3.0) / (rays @ n)
        t[t <= 0] = np.inf
        c, r = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 0.2), 1.2]), rng.uniform(0.2, 0.35)
        a, b = (rays * rays).sum(-1), -2 * (rays @ c)
        disc = b * b - 4 * a * (c @ c - r * r)
        ts = np.where(disc >= 0, (-b - np.sqrt(disc)) / (2 * a), np.inf)
    depth = np.minimum(t, ts)
    depth[rng.random((H, W)) < 0.02] = np.inf  # holes
    xyz = (rays * depth[..., None]).astype(np.float32)
    xyz[~np.isfinite(depth)] = np.nan
    rgb = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    rgb[:, : W // 2] //= 4
    labels = ((v // 16) * (W // 16) + u // 16).astype(np.int32)
    labels[rng.random((H, W)) < 0.05] = -1
    return xyz, rgb, labels


@pytest.fixture(scope="module")
def inputs():
    out = []
    for seed in range(N_THREADS):
        xyz, rgb, labels = scene(seed)
        normals, _ = _native.integral_normals(xyz)
        out.append((xyz, rgb, labels, normals))
    return out


N_REGIONS = (H // 16) * (W // 16)


_PCD_FOLDER = tempfile.TemporaryDirectory(prefix="scenecut3d-threads-")  # removed at exit
_PCD_NAMES = itertools.count()


def pcd_round_trip(xyz, rgb, labels, read: bool):
    """Write the frame as a labelled PCD under a name of its own; its bytes, or PCL's reading of them."""
    path = f"{_PCD_FOLDER.name}/{next(_PCD_NAMES)}.pcd"
    _pcd.write_pcd_xyzrgbl(path, xyz, rgb, np.maximum(labels, 0).astype(np.uint32))
    return _pcd.read_pcd(path)["data"] if read else np.fromfile(path, dtype=np.uint8)


def tsdf_of(xyz, rgb):
    """The frame (camera at the origin) integrated into fresh 4³ blocks of 2 cm voxels around its points."""
    keys = np.unique(np.floor(xyz[np.isfinite(xyz[..., 2])] / 0.08).astype(np.int32), axis=0)
    buffers = [np.zeros((len(keys), 4, 4, 4, c), np.float32) for c in (1, 1, 3)]
    intrinsic = np.array([[F, 0, CX], [0, F, CY], [0, 0, 1]])
    _native.integrate_tsdf(*buffers, keys, np.arange(len(keys), dtype=np.int64), np.nan_to_num(xyz[..., 2], nan=0.0),
                           rgb, intrinsic, np.eye(4), 0.02, 0.06, 10.0, 2)
    return tuple(buffers)


def ray_labels_of(xyz, labels):
    """The labels the frame's points meet along their rays (camera at the origin) in 4³ blocks of 2 cm voxels
    around them, labelled from ``labels``."""
    points = xyz[np.isfinite(xyz[..., 2])].astype(np.float64)
    keys = np.unique(np.floor(np.rint(points / 0.02) / 4).astype(np.int64), axis=0)
    lo, dims = keys.min(axis=0), np.ptp(keys, axis=0) + 1
    table = np.full(int(np.prod(dims)), -1, np.int32)
    table[np.ravel_multi_index((keys - lo).T, dims)] = np.arange(len(keys))
    label = np.resize(labels.ravel(), (len(keys), 4, 4, 4, 1)).astype(np.int32)
    votes = (label % 3).astype(np.int32)  # a third without support
    return _native.ray_labels(label, votes, table, lo, dims, points, points / np.linalg.norm(points, axis=1)[:, None],
                              3, 0.02)


#: One plane per region of ``scene``'s labels, every third none (NaN): z = 2 tilted by the region's index.
PLANES = np.array([[np.nan] * 4 if k % 3 == 2 else [0.01 * (k % 7), 0.0, -1.0, 2.0] for k in range(N_REGIONS)])


def segment_table_of(xyz, rgb, labels):
    """The table of ``labels`` (−1 as 0) with ``PLANES``, point sums first (they differ between the inputs)."""
    table = _native.segment_table(np.maximum(labels, 0), N_REGIONS, xyz, np.isfinite(xyz[..., 2]), rgb, PLANES)
    return (table.pop("sum_x"),) + tuple(table[k] for k in sorted(table))


def kept_plane_inliers(xyz, labels):
    """``labels`` as plane labels (1 + region) of ``PLANES`` without NaN, after keep_plane_inliers at 0.5 m."""
    kept = np.maximum(labels, 0) % 40
    _native.keep_plane_inliers(kept, xyz, np.nan_to_num(PLANES[:39]).astype(np.float32), 0.5)
    return (kept,)


def contour_pairs_of(xyz, labels, normals):
    """The contours of ``labels`` (−1 as 0) grouped seven regions at a time, in the pipeline's settings."""
    groups = np.arange(N_REGIONS, dtype=np.int64) // 7
    pairs = _native.contour_pairs(np.maximum(labels, 0), groups, normals, xyz, 4, 0.01, 0.98)
    return tuple(pairs[k] for k in ("meets", "convex", "sides", "leaves", "measured", "oriented"))


#: A camera-to-world pose: a turn about y and a step.
POSE = np.array([[np.cos(0.3), 0.0, np.sin(0.3), 0.5], [0.0, 1.0, 0.0, -0.2], [-np.sin(0.3), 0.0, np.cos(0.3), 1.0],
                 [0.0, 0.0, 0.0, 1.0]])

CALLS = {
    # One thread, and three bands of rows on threads of its own.
    "integral_normals": lambda xyz, rgb, labels, normals: (
        _native.integral_normals(xyz, 0.02, 10.0, "covariance") + _native.integral_normals(xyz, 0.02, 10.0, "covariance", 3)),
    "region_moments": lambda xyz, rgb, labels, normals: _native.region_moments(
        xyz, normals, rgb.astype(np.float32) / 255, labels, N_REGIONS),
    "organized_edges": lambda xyz, rgb, labels, normals: _pcl_methods.organized_edges(xyz, rgb, normals),
    "organized_connected_components": lambda xyz, rgb, labels, normals: _pcl_methods.organized_connected_components(
        xyz, normals, min_inliers=500, min_cluster_size=300, large_plane_size=5000),
    "organized_planes": lambda xyz, rgb, labels, normals: _native.organized_planes(xyz, normals, min_inliers=500),
    # A quarter of the frame: LCCP is the slowest function by far.
    "lccp_segmentation": lambda xyz, rgb, labels, normals: _pcl_methods.lccp_segmentation(
        np.ascontiguousarray(xyz[: H // 2, : W // 2]), np.ascontiguousarray(rgb[: H // 2, : W // 2])),
    "_euclidean_comparator_set_keeps_labels": lambda xyz, rgb, labels, normals: (
        np.array(_pcl_methods._euclidean_comparator_set_keeps_labels()),),
    "write_pcd_xyzrgbl": lambda xyz, rgb, labels, normals: pcd_round_trip(xyz, rgb, labels, read=False),
    "read_pcd": lambda xyz, rgb, labels, normals: pcd_round_trip(xyz, rgb, labels, read=True),
    "integrate_tsdf": lambda xyz, rgb, labels, normals: tsdf_of(xyz, rgb),
    "ray_labels": lambda xyz, rgb, labels, normals: ray_labels_of(xyz, labels),
    "frame_points": lambda xyz, rgb, labels, normals: _native.frame_points(xyz, labels, 1, 2.5, POSE),
    "frame_blocks": lambda xyz, rgb, labels, normals: _native.frame_blocks(
        np.nan_to_num(xyz[..., 2], nan=0.0), np.array([[F, 0, CX], [0, F, CY], [0, 0, 1]]), np.eye(4), 0.01, 4, 1,
        np.linspace(-0.02, 0.02, 3, dtype=np.float32), 10.0, 1 << 26),
    "segment_table": lambda xyz, rgb, labels, normals: segment_table_of(xyz, rgb, labels),
    "keep_plane_inliers": lambda xyz, rgb, labels, normals: kept_plane_inliers(xyz, labels),
    "reliable_depth": lambda xyz, rgb, labels, normals: _native.reliable_depth(np.ascontiguousarray(xyz[..., 2]), 0.05),
    "contour_pairs": lambda xyz, rgb, labels, normals: contour_pairs_of(xyz, labels, normals),
    "mean_pb_hierarchy_of_maps": lambda xyz, rgb, labels, normals: _native.mean_pb_hierarchy_of_maps(
        (rgb[..., 0] / 255.0).astype(np.float32), (rgb[..., 1] * (np.pi / 255)).astype(np.float32)),
}
DETERMINISTIC_PER_INPUT = {"_euclidean_comparator_set_keeps_labels"}  # takes no input


def test_every_native_function_is_covered():
    public = {name for module in (_native, _pcl_methods, _pcd) for name in dir(module)
              if callable(getattr(module, name)) and not name.startswith("__")}
    assert public == set(CALLS)


def flatten(result):
    if isinstance(result, dict):
        return [result[k] for k in sorted(result)]
    if isinstance(result, tuple):
        return list(result)
    return [result]


def assert_same(a, b):
    a, b = flatten(a), flatten(b)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)  # NaN == NaN here


def run_at_once(jobs):
    """Run the zero-argument callables in one thread each, released together; their results in order."""
    barrier = threading.Barrier(len(jobs))
    results, errors = [None] * len(jobs), []

    def work(i):
        try:
            barrier.wait()
            results[i] = jobs[i]()
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(jobs))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    return results


@pytest.mark.parametrize("name", sorted(CALLS))
def test_concurrent_calls_match_serial(name, inputs):
    call = CALLS[name]
    expected = [call(*args) for args in inputs]
    if name not in DETERMINISTIC_PER_INPUT:
        assert not all(np.array_equal(flatten(expected[0])[0], flatten(e)[0], equal_nan=True) for e in expected[1:])
    for _ in range(2):
        results = run_at_once([lambda args=args: call(*args) for args in inputs])
        for got, want in zip(results, expected):
            assert_same(got, want)


def test_all_functions_at_once_match_serial(inputs):
    names = sorted(CALLS)
    jobs = [lambda name=name, i=i: CALLS[name](*inputs[i % N_THREADS]) for i, name in enumerate(names)]
    expected = [job() for job in jobs]
    for got, want in zip(run_at_once(jobs), expected):
        assert_same(got, want)


def test_errors_from_threads_are_exceptions(inputs):
    xyz = inputs[0][0]
    errors = []

    def bad():
        try:
            _native.region_moments(xyz, xyz, xyz, np.full(xyz.shape[:2], 7, np.int32), 3)
        except ValueError as e:
            errors.append(e)

    threads = [threading.Thread(target=bad) for _ in range(N_THREADS)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(errors) == N_THREADS


def test_gil_is_released_during_native_work(ticks_during):
    # A 640×480 covariance normal estimation takes tens of milliseconds in C++. If the GIL were
    # held, the ticker thread could not run at all between the call's start and end.
    u, v = np.meshgrid(np.arange(640.0), np.arange(480.0))
    xyz = np.stack([(u - 319.5) / 525 * 2, (v - 239.5) / 525 * 2, np.full(u.shape, 2.0)], -1).astype(np.float32)
    assert ticks_during(lambda: _native.integral_normals(xyz), repeats=5) > 0


@pytest.mark.parametrize("name", sorted(set(CALLS) - {"integral_normals", "_euclidean_comparator_set_keeps_labels"}))
def test_gil_is_released_by_every_function(name, inputs, ticks_during):
    # Inputs are prepared outside the timed call (numpy's own copies release the GIL too); the
    # comparator probe (two points, microseconds) is too short to observe.
    xyz, rgb, labels, normals = inputs[0]
    if name == "region_moments":  # about a millisecond per frame: 16× the pixels
        xyz, normals, labels = (np.ascontiguousarray(np.tile(a, (4, 4) + (1,) * (a.ndim - 2))) for a in (xyz, normals, labels))
        colors = np.ones_like(normals)
        call = lambda: _native.region_moments(xyz, normals, colors, labels, N_REGIONS)  # noqa: E731
    elif name == "frame_blocks":  # a few milliseconds per frame: 16× the pixels, every one, finer voxels
        depth = np.ascontiguousarray(np.tile(np.nan_to_num(xyz[..., 2], nan=0.0), (4, 4)))
        intrinsic = np.array([[4 * F, 0, 4 * CX], [0, 4 * F, 4 * CY], [0, 0, 1]])
        offsets = np.linspace(-0.02, 0.02, 5, dtype=np.float32)
        call = lambda: _native.frame_blocks(depth, intrinsic, np.eye(4), 0.005, 4, 1, offsets, 10.0, 1 << 26)  # noqa: E731
    elif name == "lccp_segmentation":
        call = lambda: _pcl_methods.lccp_segmentation(xyz, rgb)  # noqa: E731
    elif name == "frame_points":  # about a millisecond per frame: 16× the pixels
        xyz, labels = (np.ascontiguousarray(np.tile(a, (4, 4) + (1,) * (a.ndim - 2))) for a in (xyz, labels))
        call = lambda: _native.frame_points(xyz, labels, 1, 2.5, POSE)  # noqa: E731
    elif name in ("keep_plane_inliers", "segment_table", "reliable_depth", "contour_pairs"):
        # a fraction of a millisecond per frame: 64× the pixels
        xyz, rgb, labels, normals = (np.ascontiguousarray(np.tile(a, (8, 8) + (1,) * (a.ndim - 2)))
                                     for a in (xyz, rgb, labels, normals))
        call = lambda: CALLS[name](xyz, rgb, labels, normals)  # noqa: E731
    else:
        call = lambda: CALLS[name](xyz, rgb, labels, normals)  # noqa: E731
    assert ticks_during(call, repeats=3) > 0
