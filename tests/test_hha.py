"""HHA encoding (Gupta et al. 2014) and the gravity estimate it rests on, against generated scenes' known poses."""

from __future__ import annotations

import numpy as np
import pytest

from scenecut3d.boundary.hha import gravity_direction, hha_encoding
from scenecut3d.synthetic import generate_scene
from scenecut3d.frame import Frame, Intrinsics
from scenecut3d.geometry import estimate_normals


def true_up(scene) -> np.ndarray:
    """World +z (up) in the camera frame of a generated scene."""
    return scene.pose[:3, :3].T @ np.array([0.0, 0.0, 1.0])


@pytest.mark.parametrize("seed", [0, 3, 7])
def test_gravity_matches_the_scenes_pose(seed):
    scene = generate_scene(seed, 320, 240)
    normals, _ = estimate_normals(scene.frame())
    up = gravity_direction(normals)
    angle = np.degrees(np.arccos(np.clip(up @ true_up(scene), -1, 1)))
    # the camera's own up axis is 10-35° off (the camera is pitched): the estimate must do better
    camera_axis = np.degrees(np.arccos(np.clip(np.array([0, -1, 0]) @ true_up(scene), -1, 1)))
    assert angle < 5.0 < 2 * 5.0 <= camera_axis, (angle, camera_axis)
    assert abs(np.linalg.norm(up) - 1) < 1e-9


def test_gravity_without_normals_is_the_camera_up_axis():
    np.testing.assert_array_equal(gravity_direction(np.full((4, 4, 3), np.nan)), [0.0, -1.0, 0.0])


def test_hha_channels_on_a_generated_room(small_scene, small_frame, small_normals):
    hha = hha_encoding(small_frame, small_normals, up=true_up(small_scene))
    assert hha.shape == small_frame.shape + (3,) and hha.dtype == np.float32
    assert hha.min() >= 0 and hha.max() <= 255
    valid = small_frame.valid
    # horizontal disparity: 310 / z, saturating at 255 (z < 1.22 m)
    np.testing.assert_allclose(hha[..., 0][valid], np.minimum(310 / small_frame.depth[valid], 255), rtol=1e-5)
    assert (hha[~valid] == 0).all()
    names = {v: k for k, v in small_scene.names.items()}
    floor = (small_scene.instances == names["floor"]) & valid & np.isfinite(small_normals).all(axis=2)
    walls = np.isin(small_scene.instances, [names[n] for n in names if n.startswith("wall")]) & valid
    walls &= np.isfinite(small_normals).all(axis=2)
    # height: the floor is the ground (a few cm of noise), the walls reach higher
    assert np.median(hha[..., 1][floor]) < 5
    assert np.percentile(hha[..., 1][walls], 90) > 50
    # angle with gravity + 38: floor 38 (normal up), walls 128; noisy normals only add to an angle
    floor_angle, wall_angle = np.median(hha[..., 2][floor]), np.median(hha[..., 2][walls])
    assert 38 <= floor_angle < 55 and abs(wall_angle - 128) < 10


def test_estimated_gravity_gives_the_same_encoding_as_the_true_one(small_scene, small_frame, small_normals):
    estimated = hha_encoding(small_frame, small_normals)
    exact = hha_encoding(small_frame, small_normals, up=true_up(small_scene))
    assert np.median(np.abs(estimated - exact)[small_frame.valid]) < 3


def test_frames_without_depth_encode_to_zero():
    frame = Frame(np.full((6, 8, 3), np.nan, np.float32), np.zeros((6, 8, 3), np.uint8), Intrinsics(8, 6, 5, 5, 3.5, 2.5))
    assert (hha_encoding(frame, np.full((6, 8, 3), np.nan)) == 0).all()
    with pytest.raises(ValueError, match="normals"):
        hha_encoding(frame, np.zeros((6, 7, 3)))
