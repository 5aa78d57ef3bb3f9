"""Sequences the tests write themselves: depth PNGs and ICL-NUIM / Open3D folders with a trajectory.log."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import open3d as o3d
from PIL import Image


def depth_png(scene, scale):
    """A scene's depth (metres, NaN invalid) as a uint16 image of ``scale`` units per metre, 0 invalid."""
    return np.clip(np.round(np.nan_to_num(scene.depth.astype(np.float64)) * scale), 0, 65535).astype(np.uint16)


def write_icl(root: Path, scenes, poses, color_ext=".png"):
    """An ICL-NUIM / Open3D folder: rgb/, depth/ (mm), intrinsics.json and the camera-to-world ``poses``
    as the trajectory.log Open3D writes; frame k shows ``scenes[k]``."""
    (root / "rgb").mkdir(parents=True)
    (root / "depth").mkdir()
    for k, scene in enumerate(scenes):
        Image.fromarray(scene.color).save(root / "rgb" / f"{k:05d}{color_ext}")
        Image.fromarray(depth_png(scene, 1000)).save(root / "depth" / f"{k:05d}.png")
    (root / "intrinsics.json").write_text(json.dumps(scenes[0].intrinsics.to_dict()))
    trajectory, parameters = o3d.camera.PinholeCameraTrajectory(), []
    for pose in poses:
        p = o3d.camera.PinholeCameraParameters()
        p.intrinsic = scenes[0].intrinsics.to_open3d()
        p.extrinsic = np.linalg.inv(pose)
        parameters.append(p)
    trajectory.parameters = parameters
    assert o3d.io.write_pinhole_camera_trajectory(str(root / "trajectory.log"), trajectory)
