"""TSDF fusion of masked scenecut3d frames with Open3D's VoxelBlockGrid (shared by the examples).

Open3D's legacy ``pipelines.integration.ScalableTSDFVolume`` extracts empty meshes with the
open3d-cpu 0.20 wheel (even for a flat wall), so the examples use its tensor replacement.
"""

from __future__ import annotations

import numpy as np
import open3d as o3d
import open3d.core as o3c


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
