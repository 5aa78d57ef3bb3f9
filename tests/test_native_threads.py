"""The native functions run concurrently from several Python threads with the same results.

Each function is called from 4 threads at once (a barrier lines them up), each thread on its own
input, and every result must equal the single-threaded one bit for bit. Also checks that the GIL
is released: another Python thread keeps running while a native call is in progress.
"""

from __future__ import annotations

import threading

import numpy as np
import pytest

from scenecut3d import _native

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

CALLS = {
    "integral_normals": lambda xyz, rgb, labels, normals: _native.integral_normals(xyz, 0.02, 10.0, "covariance"),
    "region_moments": lambda xyz, rgb, labels, normals: _native.region_moments(
        xyz, normals, rgb.astype(np.float32) / 255, labels, N_REGIONS),
    "organized_edges": lambda xyz, rgb, labels, normals: _native.organized_edges(xyz, rgb, normals),
    "organized_connected_components": lambda xyz, rgb, labels, normals: _native.organized_connected_components(
        xyz, normals, min_inliers=500, min_cluster_size=300, large_plane_size=5000),
}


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


@pytest.mark.parametrize("name", sorted(CALLS))
def test_concurrent_calls_match_serial(name, inputs):
    call = CALLS[name]
    expected = [call(*args) for args in inputs]
    assert not all(np.array_equal(flatten(expected[0])[0], flatten(e)[0], equal_nan=True) for e in expected[1:])
    for _ in range(2):
        barrier = threading.Barrier(N_THREADS)
        results, errors = [None] * N_THREADS, []

        def work(i):
            try:
                barrier.wait()
                results[i] = call(*inputs[i])
            except BaseException as e:  # noqa: BLE001 - reported below
                errors.append(e)

        threads = [threading.Thread(target=work, args=(i,)) for i in range(N_THREADS)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert not errors, errors
        for got, want in zip(results, expected):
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
