#!/usr/bin/env python3
"""Segmentation as a preprocessing step of a reconstruction: planar structure and objects apart.

Every frame of an RGB-D sequence with a trajectory (by default the ICL-NUIM living room copy in
``../shared/data/synthetic/iclnuim_livingroom1``; any folder :func:`open_dataset` reads whose
frames have poses) is segmented; its plane pixels are integrated into one Open3D TSDF volume
(``VoxelBlockGrid``) and its object pixels into another, each at the frame's camera-to-world
pose. Written into OUT:

* ``planes_mesh.ply``, ``objects_mesh.ply``: the two TSDF meshes (world coordinates, metres);
* ``segments_world.json``: per frame, every plane's equation ``a x + b y + c z + d = 0`` and
  area, and every object's centroid and axis-aligned bounds, all in world coordinates.

Example::

    python3 examples/reconstruct_planes_objects.py -o recon_out --max-frames 50
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import open3d as o3d
from _tsdf import TSDFVolume

from scenecut3d import SceneCut
from scenecut3d.datasets import open_dataset
from scenecut3d.export import write_json

DEFAULT_DATASET = Path(__file__).resolve().parents[2] / "shared" / "data" / "synthetic" / "iclnuim_livingroom1"


def world_summary(seg, pose: np.ndarray) -> dict:
    """Planes and objects of one segmentation in world coordinates (``pose``: camera to world)."""
    rotation, translation = pose[:3, :3], pose[:3, 3]
    planes = []
    for s in seg.planes:
        normal = rotation @ s.plane[:3]
        planes.append({"id": s.id, "plane": [*normal.tolist(), float(s.plane[3] - normal @ translation)],
                       "area_m2": s.area})
    objects = []
    for sid, cloud in seg.point_clouds("object").clouds.items():
        if cloud.is_empty():
            continue
        cloud.transform(pose)
        box = cloud.get_axis_aligned_bounding_box()
        objects.append({"id": sid, "centroid": cloud.get_center().tolist(), "min": box.min_bound.tolist(),
                        "max": box.max_bound.tolist(), "point_count": len(cloud.points)})
    return {"planes": planes, "objects": objects}


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dataset", nargs="?", type=Path, default=DEFAULT_DATASET,
                        help="sequence folder with poses (default: %(default)s)")
    parser.add_argument("-o", "--output", type=Path, default=Path("reconstruction"), help="output folder (default: %(default)s)")
    parser.add_argument("--max-frames", type=int, help="integrate only the first N frames (after --step)")
    parser.add_argument("--step", type=int, default=1, help="use every STEP-th frame (default 1)")
    parser.add_argument("--voxel", type=float, default=0.01, help="TSDF voxel size in metres (default 0.01)")
    parser.add_argument("--sdf-trunc", type=float, default=0.04, help="TSDF truncation in metres (default 0.04)")
    parser.add_argument("--depth-trunc", type=float, default=6.0, help="ignore depth beyond this, metres (default 6)")
    parser.add_argument("--min-weight", type=float, default=3.0,
                        help="keep surface seen at least this many times (default 3, Open3D's)")
    args = parser.parse_args(argv)
    if args.step < 1 or (args.max_frames is not None and args.max_frames < 1):
        parser.error("--step and --max-frames must be positive")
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

    planes, objects = (TSDFVolume(args.voxel, args.sdf_trunc, args.depth_trunc) for _ in range(2))
    cut = SceneCut()
    world = {}
    start = time.perf_counter()
    for ref in frames:
        frame = ref.frame()
        seg = cut(frame)
        kinds = seg.kind_image()
        planes.integrate(frame, kinds == 1, ref.pose)
        objects.integrate(frame, kinds == 2, ref.pose)
        world[ref.name] = world_summary(seg, ref.pose)
    for name, vol in (("planes", planes), ("objects", objects)):
        mesh = vol.mesh(args.min_weight)
        path = args.output / f"{name}_mesh.ply"
        if not o3d.io.write_triangle_mesh(str(path), mesh):
            print(f"error: cannot write {path}", file=sys.stderr)
            return 1
        print(f"wrote {path}: {len(mesh.vertices)} vertices, {len(mesh.triangles)} triangles")
    write_json(args.output / "segments_world.json", world)
    print(f"wrote {args.output / 'segments_world.json'}; {len(frames)} frames in {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
