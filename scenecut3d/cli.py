"""Command line: ``scenecut3d demo | segment | batch``.

Exit codes: 0 success, 2 bad arguments or unreadable/invalid input (for ``batch``: an unreadable
dataset; a missing boundary model file), 3 ``batch`` finished but some frames failed, 1 any other
failure (a missing optional package, an unreachable Dask scheduler, a full disk), 130 interrupted
(Ctrl-C, SIGINT), 143 terminated (SIGTERM; ``batch`` ends its workers and writes the summary of the
frames that finished first, and a rerun resumes).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata
import sys
import warnings
from pathlib import Path

from ._cameras import CAMERA_NAMES
from ._signals import Terminated

__all__ = ["main"]

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT, EXIT_FRAMES_FAILED, EXIT_INTERRUPTED, EXIT_TERMINATED = 0, 1, 2, 3, 130, 143

_EXIT_CODES = ("exit status: 0 success, 2 bad arguments or unreadable/invalid input, "
               "3 (batch) some frames failed, 1 other failures, 130 interrupted (SIGINT), 143 terminated (SIGTERM)")


def _print_summary(seg, out_paths: dict) -> None:
    print(f"{len(seg.planes)} planes, {len(seg.objects)} objects in a {seg.labels.shape[1]}×{seg.labels.shape[0]} frame")
    print("stage timings (ms): " + ", ".join(f"{k} {v * 1000:.0f}" for k, v in seg.timings.items())
          + f"; total {sum(seg.timings.values()) * 1000:.0f}")
    for s in seg.planes[:8]:
        a, b, c, d = s.plane
        print(f"  plane {s.id:3d}: {s.pixel_count:7d} px, {s.area:6.2f} m², {a:+.3f}x {b:+.3f}y {c:+.3f}z {d:+.3f} = 0")
    files = ("labels", "overlay", "summary", "glb")
    for name, path in out_paths.items():
        if name in files:
            print(f"wrote {name}: {path}")
    n_ply = sum(1 for name in out_paths if name not in files)
    if n_ply:
        print(f"wrote {n_ply} segment PLY files into {out_paths['summary'].parent}")


def _config(args):
    """The SceneCutConfig of ``--boundary-model``, or None without it.

    A model path is made absolute here, as the dataset's paths are, for workers that run elsewhere.
    """
    from .config import SceneCutConfig

    model = args.boundary_model
    if model is None:
        return None
    return SceneCutConfig(boundary_model=model if model == "geometric" else str(Path(model).absolute()))


def _demo(args) -> int:
    from . import segment_pointcloud
    from .synthetic import default_scene
    from .evaluation import evaluate
    from .export import write_outputs

    config = _config(args)
    scene = default_scene()
    seg = segment_pointcloud(scene.frame(), config=config)
    _print_summary(seg, write_outputs(seg, args.output, ply=True, glb=True))
    scores = evaluate(seg.labels, scene.instances)
    print(f"against the scene's ground truth: SSC {scores['ssc']:.3f}, SC {scores['sc']:.3f}, "
          f"F-region {scores['fr']:.3f} ({scores['n_gt']} true instances)")
    return EXIT_OK


@contextlib.contextmanager
def _warnings_to_stderr(command: str):
    """Print every warning raised inside as one line, ``scenecut3d <command>: warning: <message>``, on stderr."""
    from tqdm import tqdm

    def show(message, category, filename, lineno, file=None, line=None):
        tqdm.write(f"scenecut3d {command}: warning: {message}", file=sys.stderr)  # above a progress bar

    with warnings.catch_warnings():
        warnings.simplefilter("always")  # one line per frame, even for repeated messages
        warnings.showwarning = show
        yield


def _segment(args) -> int:
    from . import segment_pointcloud
    from .datasets.sequences import frame_camera
    from .export import write_outputs
    from .frame import Frame

    config = _config(args)
    intrinsics, depth_scale = frame_camera(args.intrinsics, args.camera, args.depth_scale)
    with _warnings_to_stderr("segment"):
        frame = Frame.from_files(args.color, args.depth, intrinsics, depth_scale, strict=args.strict)
        seg = segment_pointcloud(frame, config=config)
    _print_summary(seg, write_outputs(seg, args.output, ply=args.ply, glb=args.glb))
    return EXIT_OK


def _batch(args) -> int:
    from tqdm import tqdm

    from .batch import SUMMARY_FILE, segment_dataset

    config = _config(args)

    def report(result):
        if result.status == "failed":
            tqdm.write(f"scenecut3d batch: frame {result.id} failed: {result.message}", file=sys.stderr)

    with _warnings_to_stderr("batch"):
        summary = segment_dataset(args.dataset, args.output, config=config,
                                  kind=None if args.kind == "auto" else args.kind, intrinsics=args.intrinsics,
                                  camera=args.camera, depth_scale=args.depth_scale, workers=args.workers,
                                  engine=args.engine, scheduler=args.scheduler, progress=True if args.progress else None,
                                  ply=args.ply, glb=args.glb, overwrite=args.overwrite, max_frames=args.max_frames,
                                  on_result=report, strict=args.strict)
    print(summary.report())
    print(f"wrote {args.output / SUMMARY_FILE}")
    return EXIT_OK if summary.ok else EXIT_FRAMES_FAILED


def _add_camera(parser, required: bool) -> None:
    camera = parser.add_mutually_exclusive_group(required=required)
    camera.add_argument("--intrinsics", type=Path,
                        help="intrinsics JSON: flat fx/fy/cx/cy/width/height, Open3D's camera intrinsic or parameters, "
                             "or ROS CameraInfo (width, height, K); its depth_scale, if any, is the depth scale")
    camera.add_argument("--camera", choices=list(CAMERA_NAMES),
                        help="a known camera: Open3D's PrimeSense default (depth scale 1000) or TUM's fr1/fr2/fr3 "
                             "calibration (depth scale 5000)")


def _add_depth_checks(parser, default: str) -> None:
    parser.add_argument("--depth-scale", type=float, help=f"depth units per metre (default: {default})")
    parser.add_argument("--strict", action="store_true",
                        help="refuse implausible depth (8-bit, median depth outside 0.1-20 m: a wrong depth scale, "
                             "under 5%% valid pixels) instead of warning")


def _add_boundary_model(parser) -> None:
    parser.add_argument("--boundary-model", metavar="PATH",
                        help="ONNX boundary model to use instead of the shipped learned one "
                             "('geometric' names the hand-crafted detector)")


def _add_formats(parser) -> None:
    parser.add_argument("--ply", action="store_true", help="also write one PLY per segment (mesh, or points)")
    parser.add_argument("--glb", action="store_true", help="also write scene.glb, one named node per segment")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="scenecut3d", description="Segment RGB-D frames into object instances and planar surfaces.",
                                     epilog=_EXIT_CODES)
    parser.add_argument("--version", action="version", version=f"scenecut3d {importlib.metadata.version('scenecut3d')}")
    commands = parser.add_subparsers(dest="command", required=True)
    demo = commands.add_parser("demo", help="segment the embedded synthetic scene and write every output",
                               description="Segment the embedded synthetic scene and write labels.png, overlay.png, "
                                           "segments.json, scene.glb and one PLY per segment.", epilog=_EXIT_CODES)
    demo.add_argument("-o", "--output", type=Path, default=Path("scenecut3d_demo"), help="output folder (default: %(default)s)")
    _add_boundary_model(demo)
    demo.set_defaults(run=_demo)

    segment = commands.add_parser("segment", help="segment one colour + depth image pair",
                                  description="Segment one colour + depth image pair into labels.png, overlay.png "
                                              "and segments.json (and optionally PLYs and scene.glb).", epilog=_EXIT_CODES)
    segment.add_argument("--color", required=True, type=Path, help="8-bit colour image")
    segment.add_argument("--depth", required=True, type=Path, help="16-bit depth PNG")
    _add_camera(segment, required=True)
    _add_depth_checks(segment, "the intrinsics file's depth_scale, else the camera's, else 1000")
    segment.add_argument("-o", "--output", type=Path, required=True, help="output folder")
    _add_formats(segment)
    _add_boundary_model(segment)
    segment.set_defaults(run=_segment)

    batch = commands.add_parser(
        "batch", help="segment every frame of a dataset folder (resumable)",
        description="Segment every frame of a folder of frames (*_color.png/*_depth.png pairs or rgb/ + depth/), "
                    "a TUM RGB-D sequence (rgb.txt, depth.txt) or an ICL-NUIM folder (rgb/, depth/, trajectory.log) "
                    "into OUT/<frame id>/. Frames whose segments.json exists are skipped; a frame that fails is "
                    "reported and the batch goes on; OUT/batch_summary.json lists every frame's outcome.",
        epilog=_EXIT_CODES)
    batch.add_argument("dataset", type=Path, help="dataset folder")
    batch.add_argument("-o", "--output", type=Path, required=True, help="output folder")
    batch.add_argument("--kind", choices=["auto", "folder", "tum", "icl"], default="auto",
                       help="dataset layout (default: told from its files)")
    _add_camera(batch, required=False)
    _add_depth_checks(batch, "each frame's sidecar's depth_scale, else the intrinsics file's, else the camera's, "
                             "else 5000 for a TUM sequence and 1000 otherwise")
    batch.add_argument("--workers", type=int,
                       help="frames segmented in parallel processes (default: one per CPU core, at most one per 16 "
                            "frames to segment); with --engine dask and no --scheduler, the worker processes of a "
                            "local Dask cluster started for the run")
    batch.add_argument("--engine", choices=["local", "dask"],
                       help="local: this machine's processes; dask: tasks on a Dask cluster (pip install "
                            "'scenecut3d[dask]'); default: dask with --scheduler, else local")
    batch.add_argument("--scheduler", metavar="ADDRESS",
                       help="Dask scheduler address (tcp://HOST:8786); its workers read the inputs and write the "
                            "outputs by path, so both must be on a filesystem they share")
    batch.add_argument("--max-frames", type=int, help="only the first N frames")
    batch.add_argument("--overwrite", action="store_true", help="segment finished frames again")
    batch.add_argument("--progress", action="store_true", help="show the progress bar even when stderr is not a terminal")
    _add_formats(batch)
    _add_boundary_model(batch)
    batch.set_defaults(run=_batch)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except (ValueError, TypeError) as e:
        print(f"scenecut3d {args.command}: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (OSError, ImportError) as e:
        # the writers' errors name their file in strerror: "cannot write segments.json in OUT: ..."
        message = e.strerror if isinstance(e, OSError) and e.strerror and e.filename is None else e
        print(f"scenecut3d {args.command}: error: {message}", file=sys.stderr)
        return EXIT_FAILURE
    # files are written atomically: what is finished stays, and a batch resumes from there
    except Terminated:
        print(f"scenecut3d {args.command}: terminated", file=sys.stderr)
        return EXIT_TERMINATED
    except KeyboardInterrupt:
        print(f"scenecut3d {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
