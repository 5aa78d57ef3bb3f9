"""Helpers shared by ``accuracy.py``, ``speed.py`` and ``pipeline.py``: tables, timing, JSON, overlays.

Importing this module sets ``OPENBLAS_NUM_THREADS=1`` unless it is set (numpy's OpenBLAS threads
busy-wait after a matrix product and steal the cores the timed C++ code runs on), so import it
before numpy.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import json  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DEFAULT_OUT = REPO / "benchmarks" / "results"
DEFAULT_REAL_INDEX = REPO / ".." / "shared" / "data" / "real" / "index.json"
METRICS = ("ssc", "sc", "fr", "fop")
METRIC_NAMES = {"ssc": "SSC", "sc": "SC", "fr": "F-reg", "fop": "F-op"}
#: Baselines timed against scenecut3d (bds is the pipeline plus one cut: not timed on its own).
SPEED_METHODS = ("scenecut3d", "pcl", "fh", "open3d_ransac_dbscan", "lccp")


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


def write_overlays(folder: Path, frame_id: str, images: dict) -> None:
    from scenecut3d.export import write_png

    stem = frame_id.replace("/", "_")
    for method, image in images.items():
        write_png(folder / f"{stem}_{method}.png", image)


def environment() -> dict:
    def git(*cmd):
        try:
            return subprocess.run(["git", *cmd], cwd=REPO, capture_output=True, text=True, timeout=10).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    import scenecut3d

    return {"scenecut3d": scenecut3d.__version__, "commit": git("rev-parse", "--short", "HEAD"),
            "dirty": bool(git("status", "--porcelain", "--", "scenecut3d", "native")), "python": platform.python_version(),
            "machine": platform.machine(), "cpus": os.cpu_count(),
            "time": time.strftime("%Y-%m-%d %H:%M:%S"), "OPENBLAS_NUM_THREADS": os.environ["OPENBLAS_NUM_THREADS"]}


def print_environment(env: dict) -> None:
    print(f"scenecut3d {env['scenecut3d']} @ {env['commit']}{' (scenecut3d/ or native/ modified)' if env['dirty'] else ''}, "
          f"Python {env['python']}, {env['machine']}, {env['cpus']} cores, {env['time']}")


def write_json(path: Path, data) -> None:
    def default(x):
        if isinstance(x, np.generic):
            return x.item()
        if isinstance(x, np.ndarray):
            return x.tolist()
        return str(x)

    path.write_text(json.dumps(data, indent=1, default=default) + "\n", encoding="utf-8")


def parse_methods(text: str, allowed) -> list[str]:
    """A comma-separated list of method names, checked against ``allowed``."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in allowed]
    if bad or not names:
        raise SystemExit(f"unknown method(s) {', '.join(bad) or '(none)'}; choose from {', '.join(allowed)}")
    return list(dict.fromkeys(names))
