"""Speed of scenecut3d, stage by stage, against the baselines measured in the same run.

* Stage table: on generated 640×480 synthetic frames (``generate_scene(seed)``, seeds 0..N-1), the
  median time of every stage in ``Segmentation.timings`` and of the whole ``SceneCut()(frame)``
  call, and, interleaved with it on the same frames, the median time of every baseline
  (``scenecut3d.evaluation.baselines``) and of Open3D ``estimate_normals`` on the same cloud.
* Size table: total time and peak resident memory of every method at 320×240, 640×480 and
  1280×960, each (size, method) measured in a fresh subprocess.
* Memory table: peak resident memory of scenecut3d on one 640×480 and one 1280×960 frame, each
  in a fresh subprocess (taken from the size table when it ran).
* Batch table: frames/s of ``scenecut3d.batch.segment_dataset`` over a folder of generated
  640×480 frames (outputs written) in one process, in the local process pool (one process per
  core) and on a two-worker Dask ``LocalCluster``; medians over interleaved runs, ratios to one
  process.

Medians everywhere: the machine is shared and noisy, so compare the ratios to the methods measured
in the same run rather than absolute times across runs. Prints tables; asserts nothing.

Usage::

    python3 benchmarks/speed.py [--quick] [--methods scenecut3d,pcl,...] [--no-sizes] [--no-memory] [--no-batch] [--out DIR]
"""

from __future__ import annotations

import bench_common as bc  # first: sets OPENBLAS_NUM_THREADS before numpy is imported

import argparse  # noqa: E402
import contextlib  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import resource  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

SIZES = ((320, 240), (640, 480), (1280, 960))
MEMORY_SIZES = ((640, 480), (1280, 960))
# (full default, --quick) for the settings --quick shrinks.
SETTINGS = {"frames": (8, 2), "repeats": (3, 1), "size_runs": (3, 1)}
# Distinct generated scenes in the batch dataset; the other frames are copies of them.
BATCH_SCENES = 8


def open3d_normals_timer(frame):
    """A callable estimating Open3D normals (KNN 30 / r 5 cm, as speed_foundation.py) on the frame's valid points."""
    import open3d as o3d

    points = frame.to_open3d_point_cloud().points
    search = o3d.geometry.KDTreeSearchParamHybrid(radius=0.05, max_nn=30)

    def run():
        cloud = o3d.geometry.PointCloud(points)  # fresh cloud: estimate_normals reuses existing normals otherwise
        cloud.estimate_normals(search)

    return run, len(points)


def build_methods(names) -> dict:
    from scenecut3d.evaluation.baselines import make_method

    return {name: make_method(name) for name in names}


def time_frame(methods: dict, frame, repeats: int) -> list[dict]:
    """``repeats`` interleaved runs of every method and of Open3D normals on one frame."""
    o3d_normals, _ = open3d_normals_timer(frame)
    runs = []
    for _ in range(repeats):
        run = {"methods": {}}
        for name, method in methods.items():
            if name == "scenecut3d":
                seg, seconds = bc.timed(method.segment, frame)
                run["stages"] = dict(seg.timings)
            else:
                _, seconds = bc.timed(method, frame)
            run["methods"][name] = seconds
        _, run["open3d_normals"] = bc.timed(o3d_normals)
        runs.append(run)
    return runs


def speed_benchmark(names, n_frames: int, repeats: int) -> dict:
    from scenecut3d.synthetic import generate_scene

    methods = build_methods(names)
    frames = [generate_scene(seed).frame() for seed in range(n_frames)]
    time_frame(methods, frames[0], 1)  # warm-up
    per_frame = []
    for seed, frame in enumerate(frames):
        runs = time_frame(methods, frame, repeats)
        per_frame.append({"seed": seed, "valid_points": int(frame.valid.sum()), "runs": runs})
        print(f"  frame {seed}: " + ", ".join(f"{m} {1e3 * bc.median(r['methods'][m] for r in runs):.0f} ms"
                                               for m in names), flush=True)
    return {"frames": n_frames, "repeats": repeats, "methods": list(names), "per_frame": per_frame}


def print_speed(result: dict) -> dict:
    runs = [r for f in result["per_frame"] for r in f["runs"]]
    names = result["methods"]
    method_median = {m: bc.median(r["methods"][m] for r in runs) for m in names}
    o3d = bc.median(r["open3d_normals"] for r in runs)
    summary = {"methods_s": method_median, "open3d_normals_s": o3d}
    if "scenecut3d" in names:
        stages = list(dict.fromkeys(k for r in runs for k in r["stages"]))  # order of first appearance
        stage_median = {k: bc.median(r["stages"].get(k) for r in runs) for k in stages}
        total = method_median["scenecut3d"]
        summed = bc.median(sum(r["stages"].values()) for r in runs)
        rows = [[k, f"{1e3 * v:.1f}", f"{100 * v / total:.0f}%"] for k, v in stage_median.items()]
        rows += [["sum of stages", f"{1e3 * summed:.1f}", f"{100 * summed / total:.0f}%"],
                 ["total (wall, SceneCut()(frame))", f"{1e3 * total:.1f}", "100%"]]
        pcl = method_median.get("pcl")
        note = (f"total / PCL baseline = {bc.ratio(total, pcl):.2f}x, " if pcl else "") + \
               (f"total / Open3D normals = {bc.ratio(total, o3d):.2f}x  (medians over {len(runs)} runs: "
                f"{result['frames']} frames x {result['repeats']} repeats)")
        bc.print_table("Speed of scenecut3d per stage, 640x480 synthetic frames (median ms)",
                       ["stage", "median ms", "of total"], rows, note)
        summary.update(stages_s=stage_median, total_s=total, sum_of_stages_s=summed,
                       total_over_pcl=bc.ratio(total, pcl) if pcl else None, total_over_open3d_normals=bc.ratio(total, o3d))
    ref = method_median.get("scenecut3d")
    rows = [[m, f"{1e3 * method_median[m]:.1f}", f"{bc.ratio(method_median[m], ref):.2f}x" if ref else ""] for m in names]
    rows.append(["Open3D estimate_normals (KNN 30 / r 5 cm)", f"{1e3 * o3d:.1f}", f"{bc.ratio(o3d, ref):.2f}x" if ref else ""])
    bc.print_table("Methods on the same frames, interleaved (median ms per 640x480 frame)",
                   ["method", "median ms", "vs scenecut3d"], rows)
    return summary


# ------------------------------------------------------------------------------------------------
# Image sizes and memory


def resident_mb() -> float:
    """Current resident set size in MB (MiB), or the peak so far where /proc is unavailable."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        return peak_mb()


def peak_mb() -> float:
    kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux, bytes on macOS
    return kib / 2**20 if sys.platform == "darwin" else kib / 2**10


def high_water_mb() -> float | None:
    """Peak RSS of this address space from /proc (VmHWM), a cross-check of ru_maxrss; None off Linux."""
    try:
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) / 2**10 for line in f if line.startswith("VmHWM:"))
    except (OSError, StopIteration):
        return None


def size_worker(path: str, method_name: str, runs: int) -> None:
    """Subprocess body: time one method on one frame, report its peak memory as JSON on stdout."""
    from scenecut3d.evaluation.baselines import make_method
    from scenecut3d.frame import Frame, Intrinsics

    data = np.load(path)

    def load(step):  # every step-th pixel, the camera scaled to match
        color, depth = data["color"][::step, ::step], data["depth"][::step, ::step]
        fx, fy, cx, cy = (float(v) / step for v in data["focal_centre"])
        return Frame.from_arrays(color, depth, Intrinsics(depth.shape[1], depth.shape[0], fx, fy, cx, cy), depth_scale=1.0)

    frame = load(1)
    tiny = load(max(1, frame.depth.shape[1] // 160))
    method = make_method(method_name)
    method(tiny)  # pulls in the modules the method imports lazily (Open3D...), so they count as imports
    del data, tiny
    base_mb = resident_mb()
    method(frame)  # warm-up
    seconds = [bc.timed(method, frame)[1] for _ in range(runs)]
    print(json.dumps({"seconds": seconds, "rss_before_mb": base_mb, "peak_mb": peak_mb(), "vm_hwm_mb": high_water_mb()}))


def measure_size(width: int, height: int, names, runs: int, workdir: Path) -> dict:
    """Generate the frame here, then measure every method on it in its own fresh subprocess."""
    from scenecut3d.synthetic import generate_scene

    scene = generate_scene(0, width, height)
    i = scene.intrinsics
    path = workdir / f"frame_{width}x{height}.npz"
    np.savez(path, color=scene.color, depth=scene.depth, focal_centre=[i.fx, i.fy, i.cx, i.cy])
    out = {"width": width, "height": height, "methods": {}}
    for name in names:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--size-worker", str(path), "--worker-method", name,
               "--size-runs", str(runs)]
        # A process started straight from this one inherits this process's peak RSS in its ru_maxrss (Linux
        # records the old address space's high-water mark at exec, and the fork/vfork copied ours); started
        # as a background job of a small shell it gets a clean count.
        if os.name == "posix" and os.path.exists("/bin/sh"):
            cmd = ["/bin/sh", "-c", '"$@" & wait $!', "sh", *cmd]
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=bc.REPO)
        if proc.returncode != 0:
            print(f"  {width}x{height} {name}: worker failed:\n{proc.stderr.strip()[-2000:]}")
            out["methods"][name] = {"error": proc.stderr.strip()[-2000:]}
            continue
        r = json.loads(proc.stdout.strip().splitlines()[-1])
        r.update(median_s=bc.median(r["seconds"]), delta_mb=r["peak_mb"] - r["rss_before_mb"])
        out["methods"][name] = r
        print(f"  {width}x{height} {name}: {1e3 * r['median_s']:.0f} ms, peak {r['peak_mb']:.0f} MB", flush=True)
    return out


def size_benchmark(names, runs: int) -> list[dict]:
    with tempfile.TemporaryDirectory(prefix="scenecut3d_bench_") as tmp:
        return [measure_size(w, h, names, runs, Path(tmp)) for w, h in SIZES]


def print_sizes(results: list[dict], runs: int) -> None:
    names = list(dict.fromkeys(m for r in results for m in r["methods"]))
    ref = {m: next((r["methods"][m]["median_s"] for r in results if (r["width"], r["height"]) == (640, 480)
                    and "error" not in r["methods"].get(m, {"error": 1})), None) for m in names}
    rows = []
    for r in results:
        sc = r["methods"].get("scenecut3d", {})
        for m in names:
            v = r["methods"].get(m)
            if v is None or "error" in v:
                rows.append([f"{r['width']}x{r['height']}", m, "failed", "", "", "", ""])
                continue
            vs_sc = f"{bc.ratio(v['median_s'], sc['median_s']):.2f}x" if "median_s" in sc and m != "scenecut3d" else ""
            rows.append([f"{r['width']}x{r['height']}", m, f"{1e3 * v['median_s']:.0f}",
                         f"{bc.ratio(v['median_s'], ref[m]):.2f}x" if ref[m] else "", vs_sc,
                         f"{v['peak_mb']:.0f}", f"{v['delta_mb']:.0f}"])
    bc.print_table("Time and memory vs image size (fresh subprocess per size and method)",
                   ["size", "method", "ms", "vs own 640x480", "vs scenecut3d", "peak RSS MB", "delta MB"], rows,
                   f"medians of {runs} run(s) after a warm-up; delta = peak RSS minus RSS after imports (a 160-px-wide "
                   "warm-up run) and frame loading")


def print_memory(results: list[dict]) -> dict:
    """Peak RSS of scenecut3d on one frame per size, from :func:`measure_size` results."""
    rows, out = [], {}
    for r in results:
        m = r["methods"].get("scenecut3d")
        if m is None or "error" in m:
            continue
        key = f"{r['width']}x{r['height']}"
        out[key] = {"peak_mb": m["peak_mb"], "rss_before_mb": m["rss_before_mb"], "delta_mb": m["delta_mb"],
                    "vm_hwm_mb": m["vm_hwm_mb"]}
        rows.append([key, f"{m['peak_mb']:.0f}", f"{m['rss_before_mb']:.0f}", f"{m['delta_mb']:.0f}"])
    base = out.get("640x480")
    for row in rows:
        row.append(f"{bc.ratio(out[row[0]]['peak_mb'], base['peak_mb']):.2f}x" if base else "")
    bc.print_table("Peak resident memory of scenecut3d on one frame (fresh subprocess per size)",
                   ["size", "peak RSS MB", "after imports MB", "delta MB", "peak vs 640x480"], rows,
                   "peak = ru_maxrss of the subprocess; delta = peak minus the RSS after imports and frame loading")
    return out


# ------------------------------------------------------------------------------------------------
# Batch engines


def write_batch_dataset(folder: Path, n_frames: int) -> None:
    """``n_frames`` 640x480 frames in the flat write_scene layout: BATCH_SCENES generated scenes, then copies."""
    from scenecut3d.synthetic import generate_scene, write_scene

    for k in range(min(n_frames, BATCH_SCENES)):
        write_scene(generate_scene(k), folder, f"{k:04d}")
    for k in range(BATCH_SCENES, n_frames):
        for suffix in ("_color.png", "_depth.png", ".json"):
            shutil.copy(folder / f"{k % BATCH_SCENES:04d}{suffix}", folder / f"{k:04d}{suffix}")


def batch_benchmark(n_frames: int, repeats: int) -> dict:
    """frames/s of segment_dataset: 1 process, the local pool, a 2-worker Dask LocalCluster (interleaved runs)."""
    from scenecut3d.batch import segment_dataset, default_workers

    pool = default_workers()
    engines = {"1 process": {"workers": 1}, f"local pool ({pool} processes)": {"workers": pool}}
    result = {"frames": n_frames, "repeats": repeats, "engines": {}}
    with contextlib.ExitStack() as stack:
        try:
            import distributed
        except ImportError:
            distributed = None
            result["dask"] = "not installed (pip install 'scenecut3d[dask]')"
        if distributed is not None:
            start = time.perf_counter()
            cluster = stack.enter_context(distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                                                   host="127.0.0.1", dashboard_address=None))
            client = stack.enter_context(distributed.Client(cluster, set_as_default=False))
            result["dask_cluster_start_s"] = time.perf_counter() - start
            engines["Dask LocalCluster (2 workers)"] = {"client": client}
        tmp = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="scenecut3d_batch_")))
        write_batch_dataset(tmp / "data", n_frames)
        for name, options in engines.items():  # warm-up: this process's pipeline, the cluster's workers
            segment_dataset(tmp / "data", tmp / "warm-up", max_frames=2, overwrite=True, **options)
        for repeat in range(repeats):
            for name, options in engines.items():
                out = tmp / f"out_{repeat}_{len(result['engines'].get(name, []))}"
                summary = segment_dataset(tmp / "data", out, **options)
                if not summary.ok:
                    raise RuntimeError(f"batch benchmark: {summary.report()}")
                result["engines"].setdefault(name, []).append({"elapsed_s": summary.elapsed,
                                                               "frames_per_second": summary.frames_per_second})
                print(f"  {name}: {summary.frames_per_second:.2f} frames/s", flush=True)
                shutil.rmtree(out)
    return result


def print_batch(result: dict) -> dict:
    fps = {name: bc.median(r["frames_per_second"] for r in runs) for name, runs in result["engines"].items()}
    ref = fps.get("1 process")
    rows = [[name, f"{v:.2f}", f"{bc.ratio(v, ref):.2f}x"] for name, v in fps.items()]
    note = (f"medians of {result['repeats']} interleaved run(s) of {result['frames']} 640x480 frames "
            f"({BATCH_SCENES} distinct scenes), outputs written; wall time of segment_dataset: the local pool "
            "starts its processes in every run, this process and the Dask workers are warm")
    if "dask_cluster_start_s" in result:
        note += f" (the cluster took {result['dask_cluster_start_s']:.1f} s to start, not counted)"
    if "dask" in result:
        note += f"; Dask: {result['dask']}"
    bc.print_table("Batch segmentation throughput (scenecut3d.batch.segment_dataset)",
                   ["engine", "frames/s", "vs 1 process"], rows, note)
    return fps


# ------------------------------------------------------------------------------------------------


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--frames", type=int, help="synthetic 640x480 frames, seeds 0..N-1 [8]")
    p.add_argument("--repeats", type=int, help="runs per frame after one warm-up [3]")
    p.add_argument("--size-runs", type=int, help="runs per image size and method after one warm-up [3]")
    p.add_argument("--sizes", action=argparse.BooleanOptionalAction, default=True, help="run the image-size table")
    p.add_argument("--memory", action=argparse.BooleanOptionalAction, default=True,
                   help="run the memory table (from the size table when it runs scenecut3d)")
    p.add_argument("--batch", action=argparse.BooleanOptionalAction, default=True, help="run the batch-engine table")
    p.add_argument("--batch-frames", type=int, help="frames in the batch dataset [4 x --frames: 32]")
    p.add_argument("--batch-repeats", type=int, help="runs per batch engine after a warm-up [--repeats: 3]")


def finish_arguments(args) -> None:
    for name, (full, quick) in SETTINGS.items():
        if getattr(args, name, None) is None:
            setattr(args, name, quick if args.quick else full)
    if getattr(args, "batch_frames", None) is None:
        args.batch_frames = 4 * args.frames
    if getattr(args, "batch_repeats", None) is None:
        args.batch_repeats = args.repeats
    for name in (*SETTINGS, "batch_frames", "batch_repeats"):
        setattr(args, name, max(1, getattr(args, name)))


def run(args) -> dict:
    """The speed benchmark with parsed arguments; returns its report."""
    print(f"speed: {', '.join(args.methods)} on {args.frames} frames x {args.repeats} repeats ...", flush=True)
    speed = speed_benchmark(args.methods, args.frames, args.repeats)
    speed["summary"] = print_speed(speed)
    if args.sizes:
        print(f"\nimage sizes: {', '.join(f'{w}x{h}' for w, h in SIZES)} ...", flush=True)
        speed["sizes"] = size_benchmark(args.methods, args.size_runs)
        print_sizes(speed["sizes"], args.size_runs)
    if args.memory:
        sizes = [r for r in speed.get("sizes", []) if (r["width"], r["height"]) in MEMORY_SIZES
                 and "scenecut3d" in r["methods"]]
        if not sizes:
            print(f"\nmemory: scenecut3d at {', '.join(f'{w}x{h}' for w, h in MEMORY_SIZES)} ...", flush=True)
            with tempfile.TemporaryDirectory(prefix="scenecut3d_bench_") as tmp:
                sizes = [measure_size(w, h, ["scenecut3d"], args.size_runs, Path(tmp)) for w, h in MEMORY_SIZES]
        speed["memory"] = print_memory(sizes)
    if args.batch:
        print(f"\nbatch engines: {args.batch_frames} frames x {args.batch_repeats} runs ...", flush=True)
        speed["batch"] = batch_benchmark(args.batch_frames, args.batch_repeats)
        speed["batch"]["summary_frames_per_second"] = print_batch(speed["batch"])
    return speed


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="Defaults in brackets are the full run's; --quick shrinks those not given explicitly.")
    p.add_argument("--quick", action="store_true", help="smoke run: 2 frames, 1 repeat, 1 run per size")
    p.add_argument("--methods", default=",".join(bc.SPEED_METHODS),
                   help=f"comma-separated methods [{','.join(bc.SPEED_METHODS)}]")
    add_arguments(p)
    p.add_argument("--out", default=str(bc.DEFAULT_OUT), help="folder for speed.json [benchmarks/results/]")
    p.add_argument("--size-worker", help=argparse.SUPPRESS)  # internal: one image size and method in a fresh process
    p.add_argument("--worker-method", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    finish_arguments(args)
    if not args.size_worker:
        args.methods = bc.parse_methods(args.methods, bc.SPEED_METHODS)
    return args


def main(argv=None) -> None:
    args = parse_args(argv)
    if args.size_worker:
        return size_worker(args.size_worker, args.worker_method, args.size_runs)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env = bc.environment()
    bc.print_environment(env)
    report = {"environment": env, "settings": {k: v for k, v in vars(args).items() if "worker" not in k},
              "speed": run(args)}
    bc.write_json(out / "speed.json", report)
    print(f"\nper-run results: {out / 'speed.json'}")


if __name__ == "__main__":
    main()
