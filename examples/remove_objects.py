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

import sys
import time

import cv2
import numpy as np
from _tsdf import TSDFVolume, fusion_parser, posed_frames, write_mesh

from scenecut3d import SceneCut


def static_mask(seg, dilate: int) -> np.ndarray:
    """(H, W) bool: pixels that are not objects, nor within ``dilate`` pixels of one."""
    objects = (seg.kind_image() == 2).astype(np.uint8)
    if dilate:
        objects = cv2.dilate(objects, np.ones((2 * dilate + 1, 2 * dilate + 1), np.uint8))
    return objects == 0


def main(argv=None) -> int:
    parser = fusion_parser(__doc__.split("\n\n")[0], "static_reconstruction")
    parser.add_argument("--dilate", type=int, default=2, help="grow object masks by this many pixels (default 2)")
    parser.add_argument("--full", action="store_true", help="also integrate the unmasked frames into full_mesh.ply")
    args = parser.parse_args(argv)
    if args.dilate < 0:
        parser.error("--dilate must not be negative")
    try:
        frames = posed_frames(args)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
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
        if not write_mesh(volume, args.output / f"{name}_mesh.ply", args.min_weight):
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
