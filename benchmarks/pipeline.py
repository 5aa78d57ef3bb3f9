"""Speed and accuracy of the full SceneCut pipeline, against baselines measured in the same run.

Speed (``--speed``): on generated 640×480 synthetic frames (``generate_scene(seed)``, seeds
0..N-1), the median time of every stage in ``Segmentation.timings`` and of the whole call, the
median time of the PCL connected-components baseline and of Open3D ``estimate_normals`` on the
same cloud, and the ratio total / baseline. Then the total time and peak resident memory at
320×240, 640×480 and 1280×960, each size measured in a fresh subprocess.

Accuracy (``--accuracy``): mean SSC, SC, F-region and F-op and median seconds per frame of
``scenecut3d`` (the pipeline), ``pcl`` (the baseline) and ``bds`` (the best single horizontal cut
of the pipeline's own UCM for the whole set, an oracle: the paper's "BDS" row) on a fixed
synthetic set (seeds 1000..1000+M-1) and on the real frames with development labels (skipped
when the index is absent). Saves a plot, per-frame JSON and label overlays of the real frames.

Medians everywhere: the machine is shared and noisy, so compare the ratios to the baselines
rather than absolute times across runs. Prints tables; asserts nothing.

Usage::

    python3 benchmarks/pipeline.py [--quick] [--no-speed] [--no-accuracy] [--out DIR]
"""

from __future__ import annotations

import os

# Same convention as benchmarks/speed_foundation.py: numpy's OpenBLAS threads busy-wait after a
# matrix product and steal the cores the timed C++ code runs on.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DEFAULT_OUT = REPO / "benchmarks" / "results"
DEFAULT_REAL_INDEX = REPO / ".." / "shared" / "data" / "real" / "index.json"
METHODS = ("scenecut3d", "pcl", "bds")
METRICS = ("ssc", "sc", "fr", "fop")
BDS_LEVELS = np.round(np.arange(0.02, 0.9 + 1e-9, 0.02), 2)
SIZES = ((320, 240), (640, 480), (1280, 960))
# (full default, --quick) for the settings --quick shrinks.
SETTINGS = {"frames": (8, 2), "repeats": (3, 1), "synthetic": (20, 3), "real_limit": (None, 2), "size_runs": (3, 1)}


# ------------------------------------------------------------------------------------------------
# Small helpers


def median(values) -> float:
    values = [v for v in values if v is not None]
    return float(statistics.median(values)) if values else float("nan")


def timed(fn, *args):
    """(result, seconds) of one call."""
    start = time.perf_counter()
    result = fn(*args)
    return result, time.perf_counter() - start


def ratio(a: float, b: float) -> float:
    return a / b if b else float("nan")


def print_table(title: str, header: list, rows: list, note: str | None = None) -> None:
    """Print one table: the first column left-aligned, the others right-aligned."""
    cells = [[str(c) for c in header]] + [[str(c) for c in row] for row in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]

    def line(row):
        return "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths)))

    print(f"\n{title}")
    print(line(cells[0]))
    print("-" * (sum(widths) + 2 * (len(widths) - 1)))
    for row in cells[1:]:
        print(line(row))
    if note:
        print(note)


def palette(n: int) -> np.ndarray:
    """(n, 3) uint8 distinct colours (golden-ratio hues), entry 0 black."""
    import colorsys

    colours = np.array([colorsys.hsv_to_rgb((i * 0.618033988749895) % 1.0, 0.85, 0.95) for i in range(n)]) * 255
    colours[0] = 0
    return colours.astype(np.uint8)


def colour_labels(color: np.ndarray, labels: np.ndarray, alpha: float = 0.55) -> np.ndarray:
    """The colour image tinted by a palette colour per label (0 left untinted), borders black."""
    _, index = np.unique(labels, return_inverse=True)
    index = index.reshape(labels.shape)
    tint = palette(int(index.max()) + 2)[index + 1].astype(np.float32)
    out = (1 - alpha) * color.astype(np.float32) + alpha * tint
    out[labels == 0] = color[labels == 0]
    border = np.zeros(labels.shape, dtype=bool)
    border[:, 1:] |= labels[:, 1:] != labels[:, :-1]
    border[1:, :] |= labels[1:, :] != labels[:-1, :]
    out[border] = 0
    return np.clip(out, 0, 255).astype(np.uint8)


def environment() -> dict:
    def git(*cmd):
        try:
            return subprocess.run(["git", *cmd], cwd=REPO, capture_output=True, text=True, timeout=10).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    import scenecut3d

    return {"scenecut3d": scenecut3d.__version__, "commit": git("rev-parse", "--short", "HEAD"),
            "dirty": bool(git("status", "--porcelain", "--", "scenecut3d")), "python": platform.python_version(),
            "machine": platform.machine(), "cpus": os.cpu_count(),
            "time": time.strftime("%Y-%m-%d %H:%M:%S"), "OPENBLAS_NUM_THREADS": os.environ["OPENBLAS_NUM_THREADS"]}


def write_json(path: Path, data) -> None:
    def default(x):
        if isinstance(x, np.generic):
            return x.item()
        if isinstance(x, np.ndarray):
            return x.tolist()
        return str(x)

    path.write_text(json.dumps(data, indent=1, default=default) + "\n", encoding="utf-8")


# ------------------------------------------------------------------------------------------------
# Speed


def open3d_normals_timer(frame):
    """A callable estimating Open3D normals (KNN 30 / r 5 cm, as speed_foundation.py) on the frame's valid points."""
    import open3d as o3d

    points = frame.to_open3d_point_cloud().points
    search = o3d.geometry.KDTreeSearchParamHybrid(radius=0.05, max_nn=30)

    def run():
        cloud = o3d.geometry.PointCloud(points)  # fresh cloud: estimate_normals reuses existing normals otherwise
        cloud.estimate_normals(search)

    return run, len(points)


def time_frame(pipeline, frame, repeats: int) -> list[dict]:
    """``repeats`` interleaved runs of pipeline, PCL baseline and Open3D normals on one frame."""
    from scenecut3d.baselines import pcl_connected_components

    o3d_normals, _ = open3d_normals_timer(frame)
    runs = []
    for _ in range(repeats):
        seg, total = timed(pipeline, frame)
        _, pcl = timed(pcl_connected_components, frame)
        _, o3d = timed(o3d_normals)
        runs.append({"stages": dict(seg.timings), "total": total, "pcl": pcl, "open3d_normals": o3d})
    return runs


def speed_benchmark(n_frames: int, repeats: int) -> dict:
    from scenecut3d import SceneCut
    from scenecut3d.datasets.synthetic import generate_scene

    pipeline = SceneCut()
    frames = [generate_scene(seed).frame() for seed in range(n_frames)]
    time_frame(pipeline, frames[0], 1)  # warm-up
    per_frame = []
    for seed, frame in enumerate(frames):
        runs = time_frame(pipeline, frame, repeats)
        per_frame.append({"seed": seed, "valid_points": int(frame.valid.sum()), "runs": runs})
    return {"frames": n_frames, "repeats": repeats, "per_frame": per_frame}


def print_speed(result: dict) -> dict:
    runs = [r for f in result["per_frame"] for r in f["runs"]]
    stages = list(dict.fromkeys(k for r in runs for k in r["stages"]))  # order of first appearance
    stage_median = {k: median(r["stages"].get(k) for r in runs) for k in stages}
    total, pcl, o3d = (median(r[key] for r in runs) for key in ("total", "pcl", "open3d_normals"))
    summed = median(sum(r["stages"].values()) for r in runs)
    rows = [[k, f"{1e3 * v:.1f}", f"{100 * v / total:.0f}%"] for k, v in stage_median.items()]
    rows += [["sum of stages", f"{1e3 * summed:.1f}", f"{100 * summed / total:.0f}%"],
             ["total (wall, SceneCut()(frame))", f"{1e3 * total:.1f}", "100%"],
             ["PCL connected components (baseline)", f"{1e3 * pcl:.1f}", ""],
             ["Open3D estimate_normals (KNN 30 / r 5 cm)", f"{1e3 * o3d:.1f}", ""]]
    note = (f"total / PCL baseline = {ratio(total, pcl):.2f}x, total / Open3D normals = {ratio(total, o3d):.2f}x  "
            f"(medians over {len(runs)} runs: {result['frames']} frames x {result['repeats']} repeats)")
    print_table("Speed, 640x480 synthetic frames (median ms)", ["stage", "median ms", "of total"], rows, note)
    summary = {"stages_s": stage_median, "total_s": total, "sum_of_stages_s": summed, "pcl_s": pcl,
               "open3d_normals_s": o3d, "total_over_pcl": ratio(total, pcl), "total_over_open3d_normals": ratio(total, o3d)}
    return summary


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


def size_worker(path: str, runs: int) -> None:
    """Subprocess body: time the pipeline (and the baseline) on one frame, report peak memory as JSON."""
    from scenecut3d import SceneCut
    from scenecut3d.baselines import pcl_connected_components
    from scenecut3d.frame import Frame, Intrinsics

    data = np.load(path)
    def load(step):  # every step-th pixel, the camera scaled to match
        color, depth = data["color"][::step, ::step], data["depth"][::step, ::step]
        fx, fy, cx, cy = (float(v) / step for v in data["focal_centre"])
        return Frame.from_arrays(color, depth, Intrinsics(depth.shape[1], depth.shape[0], fx, fy, cx, cy), depth_scale=1.0)

    frame = load(1)
    tiny = load(max(1, frame.depth.shape[1] // 160))
    pipeline = SceneCut()
    pipeline(tiny)  # pulls in the modules the pipeline imports lazily (Open3D...), so they count as imports
    pcl_connected_components(tiny)
    del data, tiny
    base_mb = resident_mb()
    pipeline(frame)  # warm-up
    totals = [timed(pipeline, frame)[1] for _ in range(runs)]
    peak, hwm = peak_mb(), high_water_mb()  # before the baseline runs, so only the pipeline counts
    pcl_connected_components(frame)  # warm-up
    pcl = [timed(pcl_connected_components, frame)[1] for _ in range(runs)]
    print(json.dumps({"totals_s": totals, "pcl_s": pcl, "rss_before_mb": base_mb, "peak_mb": peak,
                      "vm_hwm_mb": hwm}))


def measure_size(width: int, height: int, runs: int, workdir: Path) -> dict:
    """Generate the frame here, then measure it in a fresh subprocess (scene generation's own memory peak stays out)."""
    from scenecut3d.datasets.synthetic import generate_scene

    scene = generate_scene(0, width, height)
    i = scene.intrinsics
    path = workdir / f"frame_{width}x{height}.npz"
    np.savez(path, color=scene.color, depth=scene.depth, focal_centre=[i.fx, i.fy, i.cx, i.cy])
    cmd = [sys.executable, str(Path(__file__).resolve()), "--size-worker", str(path), "--size-runs", str(runs)]
    # A process started straight from this one inherits this process's peak RSS in its ru_maxrss (Linux
    # records the old address space's high-water mark at exec, and the fork/vfork copied ours); started
    # as a background job of a small shell it gets a clean count.
    if os.name == "posix" and os.path.exists("/bin/sh"):
        cmd = ["/bin/sh", "-c", '"$@" & wait $!', "sh", *cmd]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO)
    if proc.returncode != 0:
        print(f"  {width}x{height}: worker failed:\n{proc.stderr.strip()[-2000:]}")
        return {"width": width, "height": height, "error": proc.stderr.strip()[-2000:]}
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    out.update(width=width, height=height, total_s=median(out["totals_s"]), pcl_median_s=median(out["pcl_s"]),
               delta_mb=out["peak_mb"] - out["rss_before_mb"])
    return out


def size_benchmark(runs: int) -> list[dict]:
    with tempfile.TemporaryDirectory(prefix="scenecut3d_bench_") as tmp:
        return [measure_size(w, h, runs, Path(tmp)) for w, h in SIZES]


def print_sizes(results: list[dict], runs: int) -> None:
    ok = [r for r in results if "error" not in r]
    ref = next((r["total_s"] for r in ok if (r["width"], r["height"]) == (640, 480)), None)
    rows = [[f"{r['width']}x{r['height']}", f"{1e3 * r['total_s']:.0f}", f"{ratio(r['total_s'], ref):.2f}x",
             f"{1e3 * r['pcl_median_s']:.0f}", f"{ratio(r['total_s'], r['pcl_median_s']):.2f}x",
             f"{r['peak_mb']:.0f}", f"{r['delta_mb']:.0f}"] for r in ok]
    print_table("Total time and memory vs image size (fresh subprocess per size)",
                ["size", "total ms", "vs 640x480", "PCL ms", "total/PCL", "peak RSS MB", "delta MB"], rows,
                f"medians of {runs} run(s) after a warm-up; delta = peak RSS minus RSS after imports (a 160-px-wide warm-up run) and frame loading")


# ------------------------------------------------------------------------------------------------
# Accuracy


def synthetic_set(n: int):
    from scenecut3d.datasets.synthetic import generate_scene

    for seed in range(1000, 1000 + n):
        scene = generate_scene(seed)
        yield f"seed_{seed}", scene.frame(), scene.instances


def real_set(index: Path, limit: int | None):
    from scenecut3d.datasets.folder import read_index

    entries = read_index(index, with_gt=True)
    for entry in entries[:limit]:
        yield entry.id, entry.frame(), entry.ground_truth()


def evaluate_frame(pipeline, frame, gt) -> dict:
    """Every method's metrics and seconds on one frame; bds as metrics at every level of BDS_LEVELS."""
    from scenecut3d.baselines import pcl_connected_components
    from scenecut3d.evaluation import evaluate

    seg, t_sc = timed(pipeline, frame)
    pcl_labels, t_pcl = timed(pcl_connected_components, frame)
    levels, cut_times = [], []
    for level in BDS_LEVELS:
        labels, t_cut = timed(seg.hierarchy.horizontal_cut, level)
        levels.append(evaluate(labels, gt))
        cut_times.append(t_cut)
    return {"scenecut3d": {**evaluate(seg.labels, gt), "seconds": t_sc, "planes": len(seg.planes), "objects": len(seg.objects)},
            "pcl": {**evaluate(pcl_labels, gt), "seconds": t_pcl},
            "bds_levels": levels, "bds_seconds": t_sc + median(cut_times), "seg": seg, "pcl_labels": pcl_labels}


def run_set(name: str, frames, pipeline, overlay_dir: Path | None) -> dict:
    """Evaluate a set; pick the BDS level maximising mean SSC; write overlays when ``overlay_dir``."""
    rows, kept = [], []
    for frame_id, frame, gt in frames:
        r = evaluate_frame(pipeline, frame, gt)
        seg, pcl_labels = r.pop("seg"), r.pop("pcl_labels")
        if overlay_dir is not None:  # keep what the BDS overlay needs once the level is known
            kept.append((frame_id, seg.hierarchy, frame.color, gt))
            write_overlays(overlay_dir, frame_id, {"scenecut3d": seg.overlay(), "pcl": colour_labels(frame.color, pcl_labels),
                                                   "gt": colour_labels(frame.color, gt)})
        rows.append({"id": frame_id, **r})
        print(f"  {name}: {frame_id}  ssc scenecut3d {r['scenecut3d']['ssc']:.3f}  pcl {r['pcl']['ssc']:.3f}", flush=True)
    if not rows:
        return {"name": name, "frames": []}
    curve = [float(np.mean([r["bds_levels"][i]["ssc"] for r in rows])) for i in range(len(BDS_LEVELS))]
    best = int(np.argmax(curve))
    for r in rows:
        r["bds"] = {**r["bds_levels"][best], "seconds": r.pop("bds_seconds")}
        r["bds_ssc_by_level"] = [lv["ssc"] for lv in r.pop("bds_levels")]
    for frame_id, hierarchy, color, _ in kept:
        write_overlays(overlay_dir, frame_id, {"bds": colour_labels(color, hierarchy.horizontal_cut(BDS_LEVELS[best]))})
    return {"name": name, "bds_level": float(BDS_LEVELS[best]), "bds_mean_ssc_by_level": dict(zip(BDS_LEVELS.tolist(), curve)),
            "frames": rows}


def write_overlays(folder: Path, frame_id: str, images: dict) -> None:
    from scenecut3d.export import write_png

    stem = frame_id.replace("/", "_")
    for method, image in images.items():
        write_png(folder / f"{stem}_{method}.png", image)


def summarise(result: dict) -> dict:
    frames = result["frames"]
    out = {m: {k: float(np.mean([f[m][k] for f in frames])) for k in METRICS} for m in METHODS}
    for m in METHODS:
        out[m]["seconds"] = median(f[m]["seconds"] for f in frames)
        out[m]["ssc_over_pcl"] = ratio(out[m]["ssc"], out["pcl"]["ssc"])
    return out


def print_accuracy(sets: list[dict]) -> None:
    rows = []
    for s in sets:
        for m, v in s["summary"].items():
            label = f"{m} (level {s['bds_level']:.2f})" if m == "bds" else m
            rows.append([f"{s['name']} ({len(s['frames'])})", label, *(f"{v[k]:.3f}" for k in METRICS),
                         f"{v['ssc_over_pcl']:.2f}x", f"{v['seconds']:.3f}"])
    print_table("Accuracy (mean over frames; s/frame is the median)",
                ["set (frames)", "method", "SSC", "SC", "F-reg", "F-op", "SSC/pcl", "s/frame"], rows,
                "bds: one horizontal UCM cut per set at the level maximising mean SSC over that set "
                "(an oracle on the labels); its s/frame = pipeline call + one cut")


def print_per_frame(result: dict) -> None:
    rows = [[f["id"], *(f"{f[m]['ssc']:.3f}" for m in METHODS), f"{f['scenecut3d']['n_gt']}",
             f"{f['scenecut3d']['n_segments']}"] for f in result["frames"]]
    print_table(f"Per-frame SSC, {result['name']} set", ["frame", *METHODS, "gt regions", "scenecut3d segs"], rows)


def plot_accuracy(sets: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    real = next((s for s in sets if s["name"] == "real" and s["frames"]), None)
    fig, axes = plt.subplots(1, 2, figsize=(14, 4.8), gridspec_kw={"width_ratios": [1, 2.4]})
    width = 0.8 / len(METHODS)
    for i, m in enumerate(METHODS):
        x = np.arange(len(sets)) + (i - (len(METHODS) - 1) / 2) * width
        axes[0].bar(x, [s["summary"][m]["ssc"] for s in sets], width, label=m)
    axes[0].set_xticks(np.arange(len(sets)), [f"{s['name']} ({len(s['frames'])})" for s in sets])
    axes[0].set_ylabel("mean SSC")
    axes[0].set_ylim(0, 1)
    axes[0].set_title("Mean SSC per set")
    axes[0].legend()
    if real:
        for i, m in enumerate(METHODS):
            x = np.arange(len(real["frames"])) + (i - (len(METHODS) - 1) / 2) * width
            axes[1].bar(x, [f[m]["ssc"] for f in real["frames"]], width, label=m)
        axes[1].set_xticks(np.arange(len(real["frames"])), [f["id"] for f in real["frames"]], rotation=35, ha="right",
                           fontsize=8)
        axes[1].set_title(f"Per-frame SSC, real set (bds level {real['bds_level']:.2f})")
    else:
        axes[1].text(0.5, 0.5, "real set skipped", ha="center", va="center", transform=axes[1].transAxes)
    axes[1].set_ylim(0, 1)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def accuracy_benchmark(args, out: Path) -> list[dict]:
    from scenecut3d import SceneCut

    pipeline = SceneCut()
    sets = [run_set("synthetic", synthetic_set(args.synthetic), pipeline, None)]
    index = Path(args.real_index)
    if index.is_file():
        overlays = out / "overlays"
        overlays.mkdir(parents=True, exist_ok=True)
        sets.append(run_set("real", real_set(index, args.real_limit), pipeline, overlays))
    else:
        print(f"  real set skipped: no index at {index}")
    sets = [s for s in sets if s["frames"]]
    for s in sets:
        s["summary"] = summarise(s)
    if sets:
        print_accuracy(sets)
        for s in sets:
            if s["name"] == "real":
                print_per_frame(s)
        plot_accuracy(sets, out / "pipeline_accuracy.png")
        print(f"\nplot: {out / 'pipeline_accuracy.png'}" + (f"; overlays: {out / 'overlays'}" if len(sets) > 1 else ""))
    return sets


# ------------------------------------------------------------------------------------------------


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="Defaults in brackets are the full run's; --quick shrinks those not given explicitly.")
    p.add_argument("--speed", action=argparse.BooleanOptionalAction, default=True, help="run the speed benchmark")
    p.add_argument("--accuracy", action=argparse.BooleanOptionalAction, default=True, help="run the accuracy benchmark")
    p.add_argument("--quick", action="store_true", help="smoke run: 2 frames, 1 repeat, 3 synthetic, 2 real, 1 run per size")
    p.add_argument("--frames", type=int, help="speed: synthetic 640x480 frames, seeds 0..N-1 [8]")
    p.add_argument("--repeats", type=int, help="speed: runs per frame after one warm-up [3]")
    p.add_argument("--size-runs", type=int, help="speed: runs per image size after one warm-up [3]")
    p.add_argument("--synthetic", type=int, help="accuracy: synthetic frames, seeds 1000..1000+M-1 [20]")
    p.add_argument("--real-index", default=str(DEFAULT_REAL_INDEX),
                   help="accuracy: index.json of the real frames [../shared/data/real/index.json from the repo root]")
    p.add_argument("--real-limit", type=int, help="accuracy: at most this many real frames [all]")
    p.add_argument("--out", default=str(DEFAULT_OUT), help="folder for the JSON, plot and overlays [benchmarks/results/]")
    p.add_argument("--size-worker", help=argparse.SUPPRESS)  # internal: one image size in a fresh process
    args = p.parse_args(argv)
    for name, (full, quick) in SETTINGS.items():
        if getattr(args, name) is None:
            setattr(args, name, quick if args.quick else full)
    for name in ("frames", "repeats", "size_runs", "synthetic"):
        setattr(args, name, max(1, getattr(args, name)))
    return args


def main(argv=None) -> None:
    args = parse_args(argv)
    if args.size_worker:
        return size_worker(args.size_worker, args.size_runs)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env = environment()
    print(f"scenecut3d {env['scenecut3d']} @ {env['commit']}{' (scenecut3d/ modified)' if env['dirty'] else ''}, "
          f"Python {env['python']}, {env['machine']}, {env['cpus']} cores, {env['time']}")
    report = {"environment": env, "settings": {k: v for k, v in vars(args).items() if k != "size_worker"}}
    if args.speed:
        print(f"speed: {args.frames} frames x {args.repeats} repeats ...", flush=True)
        speed = speed_benchmark(args.frames, args.repeats)
        speed["summary"] = print_speed(speed)
        print(f"\nimage sizes: {', '.join(f'{w}x{h}' for w, h in SIZES)} ...", flush=True)
        speed["sizes"] = size_benchmark(args.size_runs)
        print_sizes(speed["sizes"], args.size_runs)
        report["speed"] = speed
    if args.accuracy:
        print(f"\naccuracy: {args.synthetic} synthetic frames, real frames from {args.real_index} ...", flush=True)
        report["accuracy"] = accuracy_benchmark(args, out)
    write_json(out / "pipeline.json", report)
    print(f"\nper-frame results: {out / 'pipeline.json'}")


if __name__ == "__main__":
    main()
