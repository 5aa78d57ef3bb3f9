#!/usr/bin/env python3
"""Reconstruct only the static structure of a room: object segments are removed before integration.

Every frame of an RGB-D sequence with a trajectory (by default the ICL-NUIM living room copy in
``../shared/data/synthetic/iclnuim_livingroom1``) is segmented; its object pixels, grown by
``--dilate`` pixels so that their silhouettes do not leave fringes, are dropped, and the rest
(planes and unassigned pixels) is integrated into an Open3D TSDF volume at the frame's
camera-to-world pose. Written into OUT: ``static_mesh.ply``, and with ``--full`` also
``full_mesh.ply`` from the same frames without removal, for comparison.

Example::

    python3 examples/remove_objects.py -o static_out --max-frames 50 --full
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import open3d as o3d
from _tsdf import TSDFVolume

from scenecut3d import SceneCut
from scenecut3d.datasets import open_dataset

DEFAULT_DATASET = Path(__file__).resolve().parents[2] / "shared" / "data" / "synthetic" / "iclnuim_livingroom1"


def static_mask(seg, dilate: int) -> np.ndarray:
    """(H, W) bool: pixels that are not objects, nor within ``dilate`` pixels of one."""
    objects = (seg.kind_image() == 2).astype(np.uint8)
    if dilate:
        objects = cv2.dilate(objects, np.ones((2 * dilate + 1, 2 * dilate + 1), np.uint8))
    return objects == 0


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dataset", nargs="?", type=Path, default=DEFAULT_DATASET,
                        help="sequence folder with poses (default: %(default)s)")
    parser.add_argument("-o", "--output", type=Path, default=Path("static_reconstruction"),
                        help="output folder (default: %(default)s)")
    parser.add_argument("--max-frames", type=int, help="integrate only the first N frames (after --step)")
    parser.add_argument("--step", type=int, default=1, help="use every STEP-th frame (default 1)")
    parser.add_argument("--dilate", type=int, default=2, help="grow object masks by this many pixels (default 2)")
    parser.add_argument("--full", action="store_true", help="also integrate the unmasked frames into full_mesh.ply")
    parser.add_argument("--voxel", type=float, default=0.01, help="TSDF voxel size in metres (default 0.01)")
    parser.add_argument("--sdf-trunc", type=float, default=0.04, help="TSDF truncation in metres (default 0.04)")
    parser.add_argument("--depth-trunc", type=float, default=6.0, help="ignore depth beyond this, metres (default 6)")
    parser.add_argument("--min-weight", type=float, default=3.0,
                        help="keep surface seen at least this many times (default 3, Open3D's)")
    args = parser.parse_args(argv)
    if args.step < 1 or args.dilate < 0 or (args.max_frames is not None and args.max_frames < 1):
        parser.error("--step and --max-frames must be positive, --dilate non-negative")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        sequence = open_dataset(args.dataset)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    frames = [f for f in sequence.frames[::args.step] if f.pose is not None][:args.max_frames]
    if not frames:
        print(f"error: no frame of {args.dataset} has a pose", file=sys.stderr)
        return 2
    args.output.mkdir(parents=True, exist_ok=True)

    volumes = {"static": TSDFVolume(args.voxel, args.sdf_trunc, args.depth_trunc)}
    if args.full:
        volumes["full"] = TSDFVolume(args.voxel, args.sdf_trunc, args.depth_trunc)
    cut = SceneCut()
    removed = 0
    start = time.perf_counter()
    for ref in frames:
        frame = ref.frame()
        keep = static_mask(cut(frame), args.dilate)
        removed += int((frame.valid & ~keep).sum())
        volumes["static"].integrate(frame, keep, ref.pose)
        if args.full:
            volumes["full"].integrate(frame, np.ones_like(keep), ref.pose)
    print(f"{len(frames)} frames in {time.perf_counter() - start:.1f} s; "
          f"{removed / len(frames):.0f} object pixels removed per frame")
    for name, volume in volumes.items():
        mesh = volume.mesh(args.min_weight)
        path = args.output / f"{name}_mesh.ply"
        if not o3d.io.write_triangle_mesh(str(path), mesh):
            print(f"error: cannot write {path}", file=sys.stderr)
            return 1
        print(f"wrote {path}: {len(mesh.vertices)} vertices, {len(mesh.triangles)} triangles")
    return 0


if __name__ == "__main__":
    sys.exit(main())
