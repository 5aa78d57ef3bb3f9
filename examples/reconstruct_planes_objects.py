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

import sys
import time

import numpy as np
from _tsdf import TSDFVolume, fusion_parser, posed_frames, write_mesh

from scenecut3d import SceneCut
from scenecut3d.export import write_json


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


def main(argv=None) -> int:
    args = fusion_parser(__doc__.split("\n\n")[0], "reconstruction").parse_args(argv)
    try:
        frames = posed_frames(args)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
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
    for name, volume in (("planes", planes), ("objects", objects)):
        if not write_mesh(volume, args.output / f"{name}_mesh.ply", args.min_weight):
            return 1
    write_json(args.output / "segments_world.json", world)
    print(f"wrote {args.output / 'segments_world.json'}; {len(frames)} frames in {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
