"""Checks of what a fused map is given: poses and frame sizes."""

from __future__ import annotations

import numpy as np

from .._validate import rigid_pose

__all__ = ["check_pose", "check_poses"]


def check_pose(pose, what: str = "pose") -> np.ndarray:
    """``pose`` as a (4, 4) float64 camera-to-world rigid transform (:func:`scenecut3d._validate.rigid_pose`),
    or a ValueError/TypeError naming the problem."""
    if pose is None:
        raise ValueError(f"{what} is missing: every frame needs a camera-to-world pose (a TUM sequence needs "
                         "groundtruth.txt, an ICL-NUIM/Open3D folder a trajectory.log)")
    return rigid_pose(pose, what)


def check_poses(poses, n_frames: int | None) -> list:
    """Every pose of ``poses`` checked (:func:`check_pose`); their count must be ``n_frames`` when known."""
    if poses is None:
        raise ValueError("no poses given: fusing needs one camera-to-world pose per frame")
    if isinstance(poses, np.ndarray) and poses.ndim == 3:
        poses = list(poses)
    poses = list(poses)
    if n_frames is not None and len(poses) != n_frames:
        raise ValueError(f"{len(poses)} poses for {n_frames} frames: give one camera-to-world pose per frame")
    return [check_pose(p, f"pose {k}") for k, p in enumerate(poses)]
