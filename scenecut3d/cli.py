"""Command line: ``scenecut3d demo | segment | batch | fuse``.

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
    files = ("labels", "overlay", "summary", "glb", "pcd")
    for name, path in out_paths.items():
        if name in files:
            print(f"wrote {name}: {path}")
    n_ply = sum(1 for name in out_paths if name not in files)
    if n_ply:
        print(f"wrote {n_ply} segment PLY files into {out_paths['summary'].parent}")


#: The granularity options and the SceneCutConfig field each sets.
_GRANULARITY = {"min_segment_pixels": "--min-segment-pixels", "min_plane_area": "--min-plane-area",
                "min_plane_share": "--min-plane-share"}


def _config(args):
    """The SceneCutConfig of ``--boundary-model`` and the granularity options, or None without any.

    A model path is made absolute here, as the dataset's paths are, for workers that run elsewhere.
    """
    from .config import SceneCutConfig

    changes = {name: getattr(args, name) for name in _GRANULARITY if getattr(args, name, None) is not None}
    model = args.boundary_model
    if model is not None:
        changes["boundary_model"] = model if model == "geometric" else str(Path(model).absolute())
    if not changes:
        return None
    try:
        return SceneCutConfig(**changes)
    except (TypeError, ValueError) as e:
        message = str(e)
        for name, flag in _GRANULARITY.items():  # the option the user typed, not the field
            message = message.replace(f"SceneCutConfig.{name}", flag)
        raise ValueError(message) from None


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
    if args.cloud is not None:
        if args.color is not None or args.depth is not None:
            args.usage_error("give --cloud or --color and --depth, not both")
        # a cloud's camera is fitted to its points unless one is given; its depth scale is 1 (metres) by default
        intrinsics = None if args.intrinsics is None and args.camera is None else \
            frame_camera(args.intrinsics, args.camera)[0]
    else:
        if args.color is None or args.depth is None:
            args.usage_error("give --color and --depth (a colour and a depth image), or --cloud (an organized .pcd)")
        if args.intrinsics is None and args.camera is None:
            args.usage_error("--color and --depth need the camera: --intrinsics K.json or --camera NAME")
        intrinsics, depth_scale = frame_camera(args.intrinsics, args.camera, args.depth_scale)
    with _rerun_recording(args.rerun) as recorder:
        with _warnings_to_stderr("segment"):
            if args.cloud is not None:
                frame = Frame.from_pcd(args.cloud, intrinsics, args.depth_scale, strict=args.strict)
            else:
                frame = Frame.from_files(args.color, args.depth, intrinsics, depth_scale, strict=args.strict)
            seg = segment_pointcloud(frame, config=config)
        _print_summary(seg, write_outputs(seg, args.output, ply=args.ply, glb=args.glb, pcd=args.pcd))
        if recorder is not None:
            recorder.log(0, seg)
    return EXIT_OK


@contextlib.contextmanager
def _rerun_recording(path):
    """The :class:`~scenecut3d.recording.Recorder` of ``--rerun PATH`` (None without it), written when the block succeeds."""
    if path is None:
        yield None
        return
    from .recording import Recorder

    with Recorder(path) as recorder:  # first: without rerun-sdk, nothing is segmented
        yield recorder
    print(f"wrote rerun recording: {path}")


def _batch(args) -> int:
    from tqdm import tqdm

    from .batch import SUMMARY_FILE, segment_dataset

    config = _config(args)

    record = None  # with --rerun: records each finished frame

    def report(result):
        if result.status == "failed":
            tqdm.write(f"scenecut3d batch: frame {result.id} failed: {result.message}", file=sys.stderr)
        if record is not None:
            record(result)

    dataset, reader = args.dataset, dict(kind=None if args.kind == "auto" else args.kind, intrinsics=args.intrinsics,
                                         camera=args.camera, depth_scale=args.depth_scale, **_bag_options(args))
    with _rerun_recording(args.rerun) as recorder, _warnings_to_stderr("batch"):
        if recorder is not None:  # recorded here, from each finished frame's files and its reference
            from .datasets.sequences import open_dataset
            from .recording import batch_result_logger

            dataset, reader = open_dataset(dataset, **reader), {}
            record = batch_result_logger(recorder, dataset, args.output)
        summary = segment_dataset(dataset, args.output, config=config, **reader, workers=args.workers,
                                  engine=args.engine, scheduler=args.scheduler, progress=True if args.progress else None,
                                  ply=args.ply, glb=args.glb, pcd=args.pcd, overwrite=args.overwrite, max_frames=args.max_frames,
                                  on_result=report, strict=args.strict, world_frame=args.world_frame)
    print(summary.report())
    print(f"wrote {args.output / SUMMARY_FILE}")
    return EXIT_OK if summary.ok else EXIT_FRAMES_FAILED


def _bag_options(args) -> dict:
    """The ROS bag options given on the command line (read_bag's keyword arguments)."""
    options = {"color_topic": args.color_topic, "depth_topic": args.depth_topic,
               "camera_info_topic": args.camera_info_topic, "pose_topic": args.pose_topic,
               "max_time_difference": args.max_time_difference}
    return {k: v for k, v in options.items() if v is not None}


def _add_bag_options(parser) -> None:
    bag = parser.add_argument_group("ROS bags (pip install 'scenecut3d[ros]')")
    bag.add_argument("--color-topic", metavar="TOPIC",
                     help="sensor_msgs/Image or CompressedImage colour topic (default: the bag's only one)")
    bag.add_argument("--depth-topic", metavar="TOPIC",
                     help="depth topic registered to colour, 16UC1 mm, 32FC1 m or compressedDepth PNG "
                          "(default: the bag's only one)")
    bag.add_argument("--camera-info-topic", metavar="TOPIC",
                     help="sensor_msgs/CameraInfo of the colour camera (default: camera_info beside the colour topic)")
    bag.add_argument("--pose-topic", metavar="TOPIC",
                     help="geometry_msgs/PoseStamped of the colour camera (default: /tf and /tf_static, if any)")
    bag.add_argument("--max-time-difference", type=float, metavar="SECONDS",
                     help="largest stamp difference of a paired colour and depth message (default: 0.02)")


def _fuse(args) -> int:
    from tqdm import tqdm

    from .datasets import open_dataset
    from .fusion import FusionConfig, InstanceMap

    if args.stride < 1 or args.min_frames < 1 or (args.max_frames is not None and args.max_frames < 1):
        raise ValueError("--stride, --max-frames and --min-frames must be positive integers")
    config = FusionConfig(voxel_size=args.voxel, sdf_trunc=4 * args.voxel if args.sdf_trunc is None else args.sdf_trunc,
                          depth_max=args.depth_max, min_frames=args.min_frames, color=not args.no_color)
    sequence = open_dataset(args.dataset, None if args.kind == "auto" else args.kind, intrinsics=args.intrinsics,
                            camera=args.camera, depth_scale=args.depth_scale, **_bag_options(args))
    refs = sequence.frames
    unposed = [ref for ref in refs if ref.pose is None]
    if unposed and not args.skip_unposed:
        raise ValueError(f"{len(unposed)} of {len(refs)} frames of {args.dataset} have no pose (first: {unposed[0].id}); "
                         "fusing needs a TUM groundtruth.txt, an ICL-NUIM/Open3D trajectory.log, or a bag's /tf "
                         "reaching the camera's frame or a --pose-topic (--skip-unposed leaves such frames out)")
    refs = [ref for ref in refs if ref.pose is not None][::args.stride][:args.max_frames]
    if not refs:
        raise ValueError(f"no frame of {args.dataset} has a pose")
    fused = InstanceMap(config, segmentation_config=_config(args))
    with _warnings_to_stderr("fuse"):
        fusing = fused.stream((ref.frame(strict=args.strict) for ref in refs), [ref.pose for ref in refs],
                              names=[ref.name for ref in refs])
        for _ in tqdm(fusing, total=len(refs), desc="fuse", unit="frame", disable=None if not args.progress else False,
                      file=sys.stderr):
            pass
    paths = fused.export(args.output)
    planes = sum(i.kind == "plane" for i in fused.instances)
    print(f"{len(refs)} frames fused: {len(fused.instances)} instances ({planes} planes, "
          f"{len(fused.instances) - planes} objects)")
    for name in ("mesh", "glb", "instances"):
        print(f"wrote {name}: {paths[name]}")
    print(f"wrote {len(refs)} label images into {args.output / 'labels'}")
    return EXIT_OK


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


def _add_dataset(parser, what: str, kinds: list) -> None:
    """The dataset, the output folder, the layout and the camera of ``batch`` and ``fuse``."""
    parser.add_argument("dataset", type=Path, help=what)
    parser.add_argument("-o", "--output", type=Path, required=True, help="output folder")
    parser.add_argument("--kind", choices=kinds, default="auto", help="dataset layout (default: told from its files)")
    _add_camera(parser, required=False)


def _add_granularity(parser) -> None:
    from .config import SceneCutConfig

    default = SceneCutConfig()
    group = parser.add_argument_group("granularity")
    group.add_argument("--min-segment-pixels", type=int, metavar="N",
                       help=f"no segment with fewer depth pixels than this, given at 640x480 and scaled with the "
                            f"image; 0 keeps every region (default: {default.min_segment_pixels})")
    group.add_argument("--min-plane-area", type=float, metavar="M2",
                       help=f"smallest plane in m², unless it spans --min-plane-share of the image "
                            f"(default: {default.min_plane_area})")
    group.add_argument("--min-plane-share", type=float, metavar="SHARE",
                       help=f"a surface whose pixels span this share of the image is a plane whatever its area "
                            f"(default: {default.min_plane_share})")


def _add_boundary_model(parser) -> None:
    parser.add_argument("--boundary-model", metavar="PATH",
                        help="ONNX boundary model to use instead of the shipped learned one "
                             "('geometric' names the hand-crafted detector)")


def _add_formats(parser) -> None:
    parser.add_argument("--ply", action="store_true", help="also write one PLY per segment (mesh, or points)")
    parser.add_argument("--glb", action="store_true", help="also write scene.glb, one named node per segment")
    parser.add_argument("--pcd", action="store_true",
                        help="also write scene.pcd, the organized labelled cloud (PCL PointXYZRGBL, label = segment id)")


def _add_rerun(parser) -> None:
    parser.add_argument("--rerun", type=Path, metavar="OUT.rrd",
                        help="also write a Rerun recording (open it with: rerun OUT.rrd): images, labels, segment "
                             "point clouds, plane outlines, the camera and its poses (pip install 'scenecut3d[viz]')")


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
    _add_granularity(demo)
    demo.set_defaults(run=_demo)

    segment = commands.add_parser("segment", help="segment one colour + depth image pair or organized point cloud",
                                  description="Segment one colour + depth image pair, or one organized PCD cloud, into "
                                              "labels.png, overlay.png and segments.json (and optionally PLYs, "
                                              "scene.glb and scene.pcd).", epilog=_EXIT_CODES)
    segment.add_argument("--color", type=Path, help="8-bit colour image (with --depth)")
    segment.add_argument("--depth", type=Path, help="16-bit depth PNG (with --color)")
    segment.add_argument("--cloud", type=Path, metavar="CLOUD.pcd",
                         help="an organized PCD cloud (PointXYZRGB/RGBA, height > 1) instead of --color and --depth; "
                              "its camera is fitted to its points unless --intrinsics or --camera is given")
    _add_camera(segment, required=False)
    _add_depth_checks(segment, "the intrinsics file's depth_scale, else the camera's, else 1000; a cloud's: 1 (metres)")
    segment.add_argument("-o", "--output", type=Path, required=True, help="output folder")
    _add_formats(segment)
    _add_boundary_model(segment)
    _add_granularity(segment)
    _add_rerun(segment)
    segment.set_defaults(run=_segment, usage_error=segment.error)  # argparse's exit 2 for combinations it cannot check

    batch = commands.add_parser(
        "batch", help="segment every frame of a dataset folder (resumable)",
        description="Segment every frame of a folder of frames (*_color.png/*_depth.png pairs or rgb/ + depth/), "
                    "a TUM RGB-D sequence (rgb.txt, depth.txt), an ICL-NUIM folder (rgb/, depth/, trajectory.log) "
                    "or a ROS bag (colour and depth topics paired by stamp) "
                    "into OUT/<frame id>/. Frames whose segments.json exists are skipped; a frame that fails is "
                    "reported and the batch goes on; OUT/batch_summary.json lists every frame's outcome.",
        epilog=_EXIT_CODES)
    _add_dataset(batch, "dataset folder, ROS 1 .bag file or ROS 2 bag folder", ["auto", "folder", "tum", "icl", "bag"])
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
    batch.add_argument("--world-frame", action="store_true",
                       help="write segments.json, PLYs and scene.glb in the world frame of each frame's camera pose "
                            "(TUM groundtruth.txt, trajectory.log, a bag's tf or --pose-topic); every posed frame's "
                            "segments.json has its pose either way")
    _add_bag_options(batch)
    _add_boundary_model(batch)
    _add_granularity(batch)
    _add_rerun(batch)
    batch.set_defaults(run=_batch)

    fuse = commands.add_parser(
        "fuse", help="fuse a posed sequence into one 3-D map of instances and planes",
        description="Segment every frame of a posed sequence (a TUM RGB-D sequence with groundtruth.txt, an "
                    "ICL-NUIM/Open3D folder with trajectory.log, a ROS bag with /tf or a pose topic) and fuse them "
                    "into one map whose instance ids hold "
                    "across frames: OUT/mesh.ply (per-vertex instance id and colour), OUT/scene.glb (one node per "
                    "instance), OUT/instances.json and OUT/labels/<frame>.png (every frame in the map's ids).",
        epilog=_EXIT_CODES)
    _add_dataset(fuse, "sequence folder with poses, ROS 1 .bag file or ROS 2 bag folder",
                 ["auto", "folder", "tum", "icl", "bag"])
    _add_depth_checks(fuse, "as for batch")
    fuse.add_argument("--stride", type=int, default=1, help="fuse every STRIDE-th posed frame (default 1)")
    fuse.add_argument("--max-frames", type=int, help="fuse at most N frames (after --stride)")
    fuse.add_argument("--skip-unposed", action="store_true", help="leave out frames without a pose instead of failing")
    fuse.add_argument("--voxel", type=float, default=0.01, help="voxel size in metres (default %(default)s)")
    fuse.add_argument("--sdf-trunc", type=float, help="TSDF truncation in metres (default: 4 voxels)")
    fuse.add_argument("--depth-max", type=float, default=6.0, help="ignore depth beyond this, metres (default %(default)s)")
    fuse.add_argument("--min-frames", type=int, default=2,
                      help="leave instances seen in fewer frames out of the map's mesh ids, GLB and instances.json; "
                           "the frames' labels keep every id (default %(default)s; 1 keeps all)")
    fuse.add_argument("--no-color", action="store_true",
                      help="keep no colour in the map: a grey mesh, the same surface and instances, a fifth less TSDF time")
    fuse.add_argument("--progress", action="store_true", help="show the progress bar even when stderr is not a terminal")
    _add_bag_options(fuse)
    _add_boundary_model(fuse)
    _add_granularity(fuse)
    fuse.set_defaults(run=_fuse)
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
