"""Speed of the foundation stages on generated 640×480 frames.

Times (median and minimum over ``--runs`` runs, default 25) of: input conversion
(``Frame.from_arrays`` from uint16 millimetre depth), PCL integral-image normals, region moments
of ~2000 regions, PCL organized edges (all types), the PCL connected-components baseline, and
Open3D's ``estimate_normals`` on the same valid points as a reference. Prints a table; asserts
nothing about time.

Usage::

    python benchmarks/speed_foundation.py [--runs 25]
"""

from __future__ import annotations

import os

# numpy's OpenBLAS threads busy-wait after a matrix product and steal the cores the timed C++
# code runs on; the stages timed here do not use BLAS.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from scenecut3d import _native  # noqa: E402
from scenecut3d.evaluation.baselines import PCLConnectedComponents  # noqa: E402
from scenecut3d.frame import Frame, Intrinsics  # noqa: E402
from scenecut3d.geometry import estimate_normals, organized_edges, region_moments  # noqa: E402

H, W, F, CX, CY = 480, 640, 525.0, 319.5, 239.5


def generate_frame(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A room (floor, back and side walls) with a box and a ball, seen from 1.2 m looking down by 25°.

    Returns uint8 RGB and uint16 depth in millimetres with Kinect-like axial noise and holes.
    """
    rng = np.random.default_rng(seed)
    p = np.radians(25.0)
    rotation = np.array([[1, 0, 0], [0, np.cos(p), -np.sin(p)], [0, np.sin(p), np.cos(p)]])
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    rays = np.stack([(u - CX) / F, (v - CY) / F, np.ones((H, W))], -1) @ rotation
    best, ident = np.full((H, W), np.inf), np.full((H, W), -1)

    def keep(t, k):
        t = np.where(np.isfinite(t) & (t > 1e-9), t, np.inf)
        m = t < best
        best[m], ident[m] = t[m], k

    with np.errstate(divide="ignore", invalid="ignore"):
        for k, (n, d) in enumerate([((0, -1, 0), 1.2), ((0, 0, -1), 4.0), ((1, 0, 0), 1.6), ((-1, 0, 0), 1.8)]):
            keep(-d / (rays @ np.asarray(n, float)), k)
        lo, hi = np.array([-0.5, 0.8, 2.0]), np.array([-0.1, 1.2, 2.4])
        t1, t2 = lo / rays, hi / rays
        near, far = np.minimum(t1, t2).max(-1), np.maximum(t1, t2).min(-1)
        keep(np.where(far >= near, near, np.inf), 4)
        c, r = np.array([0.4, 0.95, 2.2]), 0.25
        a, b = (rays * rays).sum(-1), -2 * (rays @ c)
        disc = b * b - 4 * a * (c @ c - r * r)
        keep(np.where(disc >= 0, (-b - np.sqrt(disc)) / (2 * a), np.inf), 5)
    z = best + rng.normal(0, 1, best.shape) * (0.0012 + 0.0019 * (best - 0.4) ** 2)
    z[rng.random(z.shape) < 0.01] = 0
    depth = np.where(np.isfinite(z) & (z < 8), np.round(z * 1000), 0).astype(np.uint16)
    palette = rng.integers(40, 230, (7, 3))
    color = np.clip(palette[ident + 1] + rng.normal(0, 6, (H, W, 3)), 0, 255).astype(np.uint8)
    return color, depth


def timed(fn, runs: int) -> tuple[float, float]:
    fn()  # warm-up
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e3, min(times) * 1e3


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=25, help="timed runs per stage (default 25)")
    args = parser.parse_args(argv)
    runs = max(1, args.runs)

    color, depth = generate_frame()
    intrinsics = Intrinsics(W, H, F, F, CX, CY)
    frame = Frame.from_arrays(color, depth, intrinsics)
    normals, _ = estimate_normals(frame)
    hsv_like = (frame.color.astype(np.float32) / 255).astype(np.float32)
    grid_rows, grid_cols = 40, 50  # 2000 regions of 12×12.8 pixels
    labels = ((np.arange(H)[:, None] * grid_rows // H) * grid_cols + np.arange(W)[None, :] * grid_cols // W).astype(np.int32)
    labels[~frame.valid] = -1
    n_regions = grid_rows * grid_cols

    import open3d as o3d

    cloud = frame.to_open3d_point_cloud()
    search = o3d.geometry.KDTreeSearchParamHybrid(radius=0.05, max_nn=30)

    def open3d_normals():
        c = o3d.geometry.PointCloud(cloud.points)  # fresh cloud: estimate_normals reuses existing normals otherwise
        c.estimate_normals(search)

    baseline = PCLConnectedComponents()
    stages = [
        ("Frame.from_arrays (uint16 depth)", lambda: Frame.from_arrays(color, depth, intrinsics)),
        ("normals: PCL integral image (covariance)", lambda: estimate_normals(frame)),
        ("normals: PCL integral image (average_3d_gradient)", lambda: estimate_normals(frame, method="average_3d_gradient")),
        (f"region moments ({n_regions} regions)", lambda: region_moments(frame, normals, hsv_like, labels, n_regions)),
        ("organized edges (all 5 types)", lambda: organized_edges(frame, normals=normals)),
        ("organized edges (depth only)", lambda: organized_edges(frame, normals=normals, edge_types=7)),
        ("PCL connected components (normals given)", lambda: baseline(frame, normals)),
        ("PCL connected components (with normals)", lambda: baseline(frame)),
        (f"Open3D estimate_normals (KNN 30 / r 5 cm, {len(cloud.points)} pts)", open3d_normals),
    ]
    results = [(name, *timed(fn, runs)) for name, fn in stages]
    reference = results[-1][1]

    print(f"scenecut3d foundation speed: {W}x{H} frame, median/min of {runs} runs, PCL {_native.PCL_VERSION}, "
          f"{platform.machine()}, {os.cpu_count()} cores")
    width = max(len(r[0]) for r in results)
    print(f"{'stage':<{width}}  {'median ms':>9}  {'min ms':>7}  {'vs Open3D normals':>17}")
    print("-" * (width + 40))
    for name, median, minimum in results:
        print(f"{name:<{width}}  {median:9.1f}  {minimum:7.1f}  {median / reference:16.2f}x")


if __name__ == "__main__":
    main()
