"""Speed and accuracy of the full SceneCut pipeline against the baselines: ``speed.py`` then ``accuracy.py`` in one run.

Speed (``--speed``): per-stage times of scenecut3d and the times of every baseline on the same
640×480 synthetic frames, then time and peak memory at 320×240, 640×480 and 1280×960 (see
``speed.py``). Accuracy (``--accuracy``): mean SSC, SC, F-region, F-op and median seconds per
frame of every method on the synthetic set and the real development frames, with bds the best
single UCM cut per set (see ``accuracy.py``). One ``pipeline.json`` holds both reports.

Usage::

    python3 benchmarks/pipeline.py [--quick] [--no-speed] [--no-accuracy] [--methods ...] [--out DIR]
"""

from __future__ import annotations

import bench_common as bc  # first: sets OPENBLAS_NUM_THREADS before numpy is imported

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import accuracy  # noqa: E402
import speed  # noqa: E402


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="Defaults in brackets are the full run's; --quick shrinks those not given explicitly.")
    p.add_argument("--speed", action=argparse.BooleanOptionalAction, default=True, help="run the speed benchmark")
    p.add_argument("--accuracy", action=argparse.BooleanOptionalAction, default=True, help="run the accuracy benchmark")
    p.add_argument("--quick", action="store_true",
                   help="smoke run: 2 frames, 1 repeat, 1 run per size, 3 synthetic, 2 real")
    p.add_argument("--methods", default=",".join(accuracy.ALL_METHODS),
                   help=f"comma-separated methods [{','.join(accuracy.ALL_METHODS)}; speed skips bds]")
    speed.add_arguments(p)
    accuracy.add_arguments(p)
    p.add_argument("--out", default=str(bc.DEFAULT_OUT), help="folder for the JSON, plot and overlays [benchmarks/results/]")
    args = p.parse_args(argv)
    speed.finish_arguments(args)
    accuracy.finish_arguments(args)
    args.methods = bc.parse_methods(args.methods, accuracy.ALL_METHODS)
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env = bc.environment()
    bc.print_environment(env)
    report = {"environment": env, "settings": dict(vars(args))}
    if args.speed:
        speed_args = argparse.Namespace(**vars(args))
        speed_args.methods = [m for m in args.methods if m in bc.SPEED_METHODS]
        report["speed"] = speed.run(speed_args)
    if args.accuracy:
        print()
        try:
            report["accuracy"] = accuracy.run(args, out)
        except (ValueError, ImportError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
    bc.write_json(out / "pipeline.json", report)
    print(f"\nper-frame results: {out / 'pipeline.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
