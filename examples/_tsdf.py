"""What the fusion examples share: arguments, posed frames, and TSDF fusion of masked frames.

Open3D's legacy ``pipelines.integration.ScalableTSDFVolume`` extracts empty meshes with the
open3d-cpu 0.20 wheel (even for a flat wall), so the examples use its tensor replacement.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import open3d as o3d
import open3d.core as o3c


from scenecut3d.datasets import open_dataset

DEFAULT_DATASET = Path(__file__).resolve().parents[2] / "shared" / "data" / "synthetic" / "iclnuim_livingroom1"


def fusion_parser(description: str, default_output: str) -> argparse.ArgumentParser:
    """The arguments every fusion example takes: the sequence, the output folder, frame selection and TSDF sizes."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("dataset", nargs="?", type=Path, default=DEFAULT_DATASET,
                        help="sequence folder with poses (default: %(default)s)")
    parser.add_argument("-o", "--output", type=Path, default=Path(default_output), help="output folder (default: %(default)s)")
    parser.add_argument("--max-frames", type=int, help="integrate only the first N frames (after --step)")
    parser.add_argument("--step", type=int, default=1, help="use every STEP-th frame (default 1)")
    parser.add_argument("--voxel", type=float, default=0.01, help="TSDF voxel size in metres (default 0.01)")
    parser.add_argument("--sdf-trunc", type=float, default=0.04, help="TSDF truncation in metres (default 0.04)")
    parser.add_argument("--depth-trunc", type=float, default=6.0, help="ignore depth beyond this, metres (default 6)")
    parser.add_argument("--min-weight", type=float, default=3.0,
                        help="keep surface seen at least this many times (default 3, Open3D's)")
    return parser


def posed_frames(args) -> list:
    """The selected frames of ``args.dataset`` that have a pose; ValueError when there are none."""
    if args.step < 1 or (args.max_frames is not None and args.max_frames < 1):
        raise ValueError("--step and --max-frames must be positive")
    frames = [f for f in open_dataset(args.dataset).frames[::args.step] if f.pose is not None][:args.max_frames]
    if not frames:
        raise ValueError(f"no frame of {args.dataset} has a pose")
    return frames


def write_mesh(volume: "TSDFVolume", path: Path, min_weight: float) -> bool:
    """Write the volume's mesh to ``path`` and say so; False (with a message) when Open3D cannot write it."""
    mesh = volume.mesh(min_weight)
    if not o3d.io.write_triangle_mesh(str(path), mesh):
        print(f"error: cannot write {path}", file=sys.stderr)
        return False
    print(f"wrote {path}: {len(mesh.vertices)} vertices, {len(mesh.triangles)} triangles")
    return True


class TSDFVolume:
    """A block-sparse TSDF volume that integrates the pixels of a frame selected by a mask.

    Parameters
    ----------
    voxel : float
        Voxel size in metres.
    sdf_trunc : float
        Truncation distance in metres.
    depth_max : float
        Depth beyond this (metres) is not integrated.
    """

    def __init__(self, voxel: float, sdf_trunc: float, depth_max: float):
        if not (voxel > 0 and sdf_trunc > 0 and depth_max > 0):
            raise ValueError("voxel, sdf_trunc and depth_max must be positive")
        self.voxel, self.depth_max = voxel, depth_max
        self.trunc_voxels = sdf_trunc / voxel
        self.grid = o3d.t.geometry.VoxelBlockGrid(
            attr_names=("tsdf", "weight", "color"), attr_dtypes=(o3c.float32, o3c.float32, o3c.float32),
            attr_channels=(1, 1, 3), voxel_size=voxel, block_resolution=8, block_count=4000,
            device=o3c.Device("CPU:0"))

    def integrate(self, frame, mask: np.ndarray, pose: np.ndarray) -> None:
        """Integrate ``frame``'s valid pixels where ``mask``; ``pose`` is camera-to-world."""
        depth = np.where(mask & frame.valid, frame.depth, 0.0).astype(np.float32)
        if not depth.any():
            return
        depth_image = o3d.t.geometry.Image(o3c.Tensor(depth[:, :, None]))
        color_image = o3d.t.geometry.Image(o3c.Tensor(frame.color.astype(np.float32) / 255.0))
        intrinsic = o3c.Tensor(frame.intrinsics.matrix, o3c.float64)
        extrinsic = o3c.Tensor(np.linalg.inv(pose), o3c.float64)
        blocks = self.grid.compute_unique_block_coordinates(depth_image, intrinsic, extrinsic, 1.0, self.depth_max,
                                                            self.trunc_voxels)
        self.grid.integrate(blocks, depth_image, color_image, intrinsic, extrinsic, 1.0, self.depth_max,
                            self.trunc_voxels)

    def mesh(self, min_weight: float):
        """The zero level set as an ``open3d.geometry.TriangleMesh`` (voxels seen with at least ``min_weight``)."""
        if self.grid.hashmap().size() == 0:
            return o3d.geometry.TriangleMesh()
        mesh = self.grid.extract_triangle_mesh(weight_threshold=min_weight).to_legacy()
        # trilinear interpolation can overshoot [0, 1] by float error
        mesh.vertex_colors = o3d.utility.Vector3dVector(np.clip(np.asarray(mesh.vertex_colors), 0.0, 1.0))
        mesh.compute_vertex_normals()
        return mesh
