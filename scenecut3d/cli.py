"""Command line: ``scenecut3d demo | segment``.

Exit codes: 0 success, 2 bad arguments or unreadable/invalid input, 1 any other failure.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["main"]

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2


def _print_summary(seg, out_paths) -> None:
    print(f"{len(seg.planes)} planes, {len(seg.objects)} objects in a {seg.labels.shape[1]}×{seg.labels.shape[0]} frame")
    print("stage timings (ms): " + ", ".join(f"{k} {v * 1000:.0f}" for k, v in seg.timings.items())
          + f"; total {sum(seg.timings.values()) * 1000:.0f}")
    for s in seg.planes[:8]:
        a, b, c, d = s.plane
        print(f"  plane {s.id:3d}: {s.pixel_count:7d} px, {s.area:6.2f} m², {a:+.3f}x {b:+.3f}y {c:+.3f}z {d:+.3f} = 0")
    for name, path in out_paths.items():
        print(f"wrote {name}: {path}")


def _demo(args) -> int:
    from . import segment_pointcloud
    from .datasets.synthetic import default_scene
    from .evaluation import evaluate
    from .export import save_images

    scene = default_scene()
    seg = segment_pointcloud(scene.frame())
    paths = save_images(seg, args.output)
    _print_summary(seg, paths)
    scores = evaluate(seg.labels, scene.instances)
    print(f"against the scene's ground truth: SSC {scores['ssc']:.3f}, SC {scores['sc']:.3f}, "
          f"F-region {scores['fr']:.3f} ({scores['n_gt']} true instances)")
    return EXIT_OK


def _segment(args) -> int:
    from . import segment_pointcloud
    from .export import save_images
    from .frame import Frame, Intrinsics

    intrinsics = Intrinsics.primesense() if args.camera == "primesense" else args.intrinsics
    frame = Frame.from_files(args.color, args.depth, intrinsics, args.depth_scale)
    seg = segment_pointcloud(frame)
    _print_summary(seg, save_images(seg, args.output))
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="scenecut3d", description="Segment RGB-D frames into object instances and planar surfaces.")
    commands = parser.add_subparsers(dest="command", required=True)
    demo = commands.add_parser("demo", help="segment the embedded synthetic scene and write every output")
    demo.add_argument("-o", "--output", type=Path, default=Path("scenecut3d_demo"), help="output folder (default: %(default)s)")
    demo.set_defaults(run=_demo)
    segment = commands.add_parser("segment", help="segment one colour + depth image pair")
    segment.add_argument("--color", required=True, type=Path, help="8-bit colour image")
    segment.add_argument("--depth", required=True, type=Path, help="16-bit depth PNG")
    camera = segment.add_mutually_exclusive_group(required=True)
    camera.add_argument("--intrinsics", type=Path, help="intrinsics JSON (flat fx/fy/cx/cy/width/height or Open3D's)")
    camera.add_argument("--camera", choices=["primesense"], help="a known camera: Open3D's PrimeSense default")
    segment.add_argument("--depth-scale", type=float, default=1000.0, help="depth units per metre (default 1000; TUM 5000)")
    segment.add_argument("-o", "--output", type=Path, required=True, help="output folder")
    segment.set_defaults(run=_segment)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except (ValueError, TypeError) as e:
        print(f"scenecut3d {args.command}: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as e:
        print(f"scenecut3d {args.command}: error: {e}", file=sys.stderr)
        return EXIT_FAILURE


if __name__ == "__main__":
    sys.exit(main())
