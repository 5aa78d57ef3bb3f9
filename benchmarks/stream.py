"""Throughput of ``SceneCut.stream`` against one frame at a time, and its memory on a long stream.

* Rate table: on N generated 640×480 frames (``generate_scene(seed)``), R interleaved rounds of
  (a) ``[cut(f) for f in frames]`` and (b) ``list(cut.stream(frames))`` (``--workers``, default
  the available cores), each round timing both on the same frames; the median frames/s of each
  and their ratio, and the CPU seconds per frame (process time: what the cores did).
* Memory table (``--memory``): a fresh subprocess streams ``--memory-frames`` [200] 640×480 frames
  (4 generated scenes, handed over in a temporary ``.npz``; new arrays every frame, as from a
  camera; results dropped), reading its resident memory every ``--memory-every`` frames: the peak
  (``ru_maxrss``) and the RSS of every block, so a leak or an unbounded queue shows as growth.

Medians of interleaved runs: the machine is usually shared, so read the ratio, not the absolute
rates. Prints tables; asserts nothing.

Usage::

    python3 benchmarks/stream.py [--frames 6] [--rounds 3] [--workers N] [--no-memory] [--memory-frames 200]
"""

from __future__ import annotations

import bench_common as bc  # first: sets OPENBLAS_NUM_THREADS before numpy is imported

import argparse  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import resource  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402


def process_seconds() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def timed_rate(run, n_frames: int) -> tuple[float, float]:
    """(frames/s, CPU seconds per frame) of one call of ``run``."""
    cpu, start = process_seconds(), time.perf_counter()
    run()
    return n_frames / (time.perf_counter() - start), (process_seconds() - cpu) / n_frames


def rate_benchmark(n_frames: int, rounds: int, workers: int | None) -> dict:
    from scenecut3d import SceneCut
    from scenecut3d.synthetic import generate_scene

    cut = SceneCut()
    frames = [generate_scene(seed).frame() for seed in range(n_frames)]
    list(cut.stream(frames[:2], workers=workers))  # warm-up: the model, the threads' first runs
    runs = {"one at a time": [], "stream": []}
    for k in range(rounds):
        runs["one at a time"].append(timed_rate(lambda: [cut(f) for f in frames], n_frames))
        runs["stream"].append(timed_rate(lambda: list(cut.stream(frames, workers=workers)), n_frames))
        print(f"  round {k}: " + ", ".join(f"{name} {r[-1][0]:.2f} frames/s" for name, r in runs.items()), flush=True)
    return {"frames": n_frames, "rounds": rounds, "workers": workers, "runs": runs}


def print_rates(result: dict) -> dict:
    fps = {name: bc.median(r[0] for r in runs) for name, runs in result["runs"].items()}
    cpu = {name: bc.median(r[1] for r in runs) for name, runs in result["runs"].items()}
    ref = fps["one at a time"]
    rows = [[name, f"{fps[name]:.2f}", f"{1e3 / fps[name]:.0f}", f"{1e3 * cpu[name]:.0f}", f"{bc.ratio(fps[name], ref):.2f}x"]
            for name in fps]
    workers = result["workers"] or "the available cores"
    bc.print_table("SceneCut.stream vs one frame at a time, 640x480 synthetic frames",
                   ["run", "frames/s", "ms/frame", "CPU ms/frame", "vs one at a time"], rows,
                   f"medians of {result['rounds']} interleaved rounds of {result['frames']} frames; stream workers: {workers}")
    return {"frames_per_second": fps, "cpu_seconds_per_frame": cpu, "stream_over_one_at_a_time": bc.ratio(fps["stream"], ref)}


def resident_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def memory_worker(path: str, n_frames: int, every: int, workers: int | None) -> None:
    """Subprocess body: stream ``n_frames`` frames made from the arrays in ``path``, print the RSS trace as JSON."""
    import numpy as np

    from scenecut3d import Frame, Intrinsics, SceneCut

    data = np.load(path)
    colors, depths = data["color"], data["depth"]
    intrinsics = Intrinsics(*(float(v) if k > 1 else int(v) for k, v in enumerate(data["camera"])))
    cut = SceneCut()

    def camera():
        for k in range(n_frames):
            yield Frame.from_arrays(colors[k % len(colors)].copy(), depths[k % len(depths)].copy(), intrinsics)

    trace = []
    for k, _ in enumerate(cut.stream(camera(), workers=workers), start=1):
        if k % every == 0:
            trace.append((k, resident_mb()))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**10
    print(json.dumps({"trace": trace, "peak_mb": peak}))


def memory_benchmark(n_frames: int, every: int, workers: int | None) -> dict:
    """Generate 4 frames here (the scene generator's memory is not the stream's), stream them in a fresh subprocess."""
    import numpy as np

    from scenecut3d.synthetic import generate_scene

    scenes = [generate_scene(seed) for seed in range(4)]
    i = scenes[0].intrinsics
    with tempfile.TemporaryDirectory(prefix="scenecut3d_stream_") as tmp:
        path = Path(tmp) / "frames.npz"
        np.savez(path, color=np.stack([s.color for s in scenes]), depth=np.stack([s.depth for s in scenes]),
                 camera=[i.width, i.height, i.fx, i.fy, i.cx, i.cy])
        cmd = [sys.executable, str(Path(__file__).resolve()), "--memory-worker", str(path), "--memory-frames", str(n_frames),
               "--memory-every", str(every)] + ([] if workers is None else ["--workers", str(workers)])
        # As in speed.py: a background job of a shell, so that ru_maxrss does not inherit this process's peak.
        proc = subprocess.run(["/bin/sh", "-c", '"$@" & wait $!', "sh", *cmd], capture_output=True, text=True, cwd=bc.REPO)
    if proc.returncode != 0:
        raise RuntimeError(f"memory worker failed:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def print_memory(result: dict, n_frames: int) -> None:
    trace = result["trace"]
    rows = [[k, f"{mb:.0f}"] for k, mb in trace]
    first, last = trace[0][1], trace[-1][1]
    bc.print_table(f"Resident memory while streaming {n_frames} 640x480 frames (fresh subprocess)",
                   ["frames done", "RSS MB"], rows,
                   f"peak RSS {result['peak_mb']:.0f} MB; last block minus first: {last - first:+.0f} MB")


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--frames", type=int, default=6, help="distinct 640x480 frames per round [6]")
    p.add_argument("--rounds", type=int, default=3, help="interleaved rounds [3]")
    p.add_argument("--workers", type=int, help="stream worker threads [the available cores]")
    p.add_argument("--memory", action=argparse.BooleanOptionalAction, default=True, help="run the memory table")
    p.add_argument("--memory-frames", type=int, default=200, help="frames of the memory stream [200]")
    p.add_argument("--memory-every", type=int, default=20, help="RSS read every this many frames [20]")
    p.add_argument("--out", default=str(bc.DEFAULT_OUT), help="folder for stream.json [benchmarks/results/]")
    p.add_argument("--memory-worker", help=argparse.SUPPRESS)  # internal: the frames' .npz, in a fresh process
    args = p.parse_args(argv)
    if args.memory_worker:
        return memory_worker(args.memory_worker, args.memory_frames, args.memory_every, args.workers)
    env = bc.environment()
    bc.print_environment(env)
    report = {"environment": env, "settings": vars(args)}
    print(f"stream: {args.frames} frames x {args.rounds} rounds ...", flush=True)
    report["rates"] = rate_benchmark(args.frames, args.rounds, args.workers)
    report["rates"]["summary"] = print_rates(report["rates"])
    if args.memory:
        print(f"\nmemory: a stream of {args.memory_frames} frames ...", flush=True)
        report["memory"] = memory_benchmark(args.memory_frames, args.memory_every, args.workers)
        print_memory(report["memory"], args.memory_frames)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    bc.write_json(out / "stream.json", report)
    print(f"\nper-run results: {out / 'stream.json'}")


if __name__ == "__main__":
    main()
