"""Camera poses in batch outputs (segments.json "pose") and world-frame exports (batch --world-frame).

The TUM-layout and ICL-layout folders are written by the test from the generated 320×240 scene
(and its mirror image), with poses it chooses; world-frame outputs are checked against the
camera-frame outputs of the same frames and against the frames' own points.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import trimesh
from PIL import Image
from scipy.spatial.transform import Rotation

from _sequences import depth_png, write_icl
from scenecut3d.batch import segment_dataset
from scenecut3d.cli import main
from scenecut3d.datasets import open_dataset
from scenecut3d.export import pose_to_dict, write_outputs

CAMERA_TO_GLTF = np.diag([1.0, -1.0, -1.0, 1.0])


def mirrored(scene):
    flip = np.s_[:, ::-1]
    return dataclasses.replace(scene, color=np.ascontiguousarray(scene.color[flip]),
                               depth=np.ascontiguousarray(scene.depth[flip]))


def rigid(angle, axis, translation):
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_rotvec(np.asarray(axis, float) / np.linalg.norm(axis) * angle).as_matrix()
    pose[:3, 3] = translation
    return pose


POSES = [rigid(0.7, [0.2, 1.0, -0.3], [1.5, -0.4, 2.0]), rigid(-2.1, [1.0, 0.0, 0.5], [-3.0, 0.25, 0.8])]


@pytest.fixture(scope="module")
def scenes(small_scene):
    return [small_scene, mirrored(small_scene)]


@pytest.fixture(scope="module")
def tum(tmp_path_factory, scenes):
    """A TUM sequence of the two scenes with groundtruth poses, and a third frame that has none."""
    root = tmp_path_factory.mktemp("tum") / "rgbd_dataset_freiburg1_poses"
    (root / "rgb").mkdir(parents=True)
    (root / "depth").mkdir()
    stamps = [20.0, 20.5, 30.0]
    for t, scene in zip(stamps, [*scenes, scenes[0]]):
        Image.fromarray(scene.color).save(root / "rgb" / f"{t:.6f}.png")
        Image.fromarray(depth_png(scene, 5000)).save(root / "depth" / f"{t:.6f}.png")
    (root / "rgb.txt").write_text("".join(f"{t:.6f} rgb/{t:.6f}.png\n" for t in stamps))
    (root / "depth.txt").write_text("".join(f"{t + 0.004:.6f} depth/{t:.6f}.png\n" for t in stamps))
    numbers = [[*pose[:3, 3], *Rotation.from_matrix(pose[:3, :3]).as_quat()] for pose in POSES]
    lines = [f"{t + 0.003:.4f} {' '.join(f'{v:.17g}' for v in values)}\n" for t, values in zip(stamps, numbers)]
    (root / "groundtruth.txt").write_text("# timestamp tx ty tz qx qy qz qw\n" + "".join(lines))
    (root / "intrinsics.json").write_text(json.dumps(scenes[0].intrinsics.to_dict()))
    return root


@pytest.fixture(scope="module")
def icl(tmp_path_factory, scenes):
    """An ICL-NUIM / Open3D folder of the two scenes with a trajectory.log written by Open3D."""
    root = tmp_path_factory.mktemp("icl")
    write_icl(root, scenes, POSES)
    return root


def read(folder, name="segments.json"):
    return json.loads((folder / name).read_text())


def check_world_summary(camera: dict, world: dict, pose: np.ndarray, frame_xyz: np.ndarray, labels: np.ndarray):
    """``world`` is ``camera`` moved by ``pose``: every field that moves, and those that do not."""
    rotation, translation = pose[:3, :3], pose[:3, 3]
    assert camera["coordinates"]["frame"] == "camera" and world["coordinates"]["frame"] == "world"
    assert world["pose"] == camera["pose"]
    np.testing.assert_allclose(world["pose"]["camera_to_world"], pose, atol=1e-6)
    assert len(world["segments"]) == len(camera["segments"]) > 0
    for c, w in zip(camera["segments"], world["segments"]):
        for key in ("id", "kind", "pixel_count", "point_count", "color", "box_2d", "area_m2", "rms_m"):
            assert w.get(key) == c.get(key), key
        np.testing.assert_allclose(w["centroid_m"], rotation @ c["centroid_m"] + translation, atol=1e-9)
        # the axis-aligned box of the segment's own points, moved into the world
        points = frame_xyz[(labels == c["id"]) & np.isfinite(frame_xyz[:, :, 2])].astype(np.float64) @ rotation.T + translation
        np.testing.assert_allclose(w["bounds_m"]["min"], points.min(axis=0), atol=1e-9)
        np.testing.assert_allclose(w["bounds_m"]["max"], points.max(axis=0), atol=1e-9)
        box_c, box_w = c["oriented_box"], w["oriented_box"]
        np.testing.assert_allclose(box_w["center"], rotation @ box_c["center"] + translation, atol=1e-9)
        np.testing.assert_allclose(box_w["rotation"], rotation @ np.asarray(box_c["rotation"]), atol=1e-9)
        assert box_w["extent"] == box_c["extent"]
        if c["kind"] == "plane":
            normal, d = np.asarray(w["plane"][:3]), w["plane"][3]
            assert np.linalg.norm(normal) == pytest.approx(1.0)
            # signed distances are kept: of the centroid, and of the camera (at t in the world)
            assert normal @ w["centroid_m"] + d == pytest.approx(np.dot(c["plane"][:3], c["centroid_m"]) + c["plane"][3],
                                                                 abs=1e-9)
            assert normal @ translation + d == pytest.approx(c["plane"][3])


def test_tum_poses_and_world_frame_exports(tmp_path, tum):
    seq = open_dataset(tum)
    assert [f.pose is not None for f in seq] == [True, True, False]
    camera_out, world_out = tmp_path / "camera", tmp_path / "world"
    assert segment_dataset(tum, camera_out, workers=1, ply=True, glb=True, max_frames=2).ok
    summary = segment_dataset(tum, world_out, workers=1, ply=True, glb=True, world_frame=True)
    assert [r.status for r in summary.results] == ["done", "done", "failed"]  # 30.0 has no groundtruth pose
    assert "frame 30.000000 has no camera pose" in summary.failed[0].message
    assert not (world_out / "30.000000").exists()
    for ref, pose in zip(seq[:2], POSES):
        camera, world = read(camera_out / ref.name), read(world_out / ref.name)
        entry = camera["pose"]
        np.testing.assert_allclose(entry["camera_to_world"], pose, atol=1e-6)
        np.testing.assert_allclose(entry["translation_m"], pose[:3, 3], atol=1e-12)
        quaternion = Rotation.from_matrix(pose[:3, :3]).as_quat()
        np.testing.assert_allclose(entry["quaternion_xyzw"], quaternion * np.sign(quaternion[3]), atol=1e-6)
        labels = np.asarray(Image.open(world_out / ref.name / "labels.png")).astype(np.int64)
        np.testing.assert_array_equal(labels, np.asarray(Image.open(camera_out / ref.name / "labels.png")))
        exact = np.asarray(world["pose"]["camera_to_world"])
        check_world_summary(camera, world, exact, ref.frame().xyz, labels)
        # PLYs: every vertex moved by the pose
        plys = sorted(p.name for p in (camera_out / ref.name).glob("*.ply"))
        assert plys and plys == sorted(p.name for p in (world_out / ref.name).glob("*.ply"))
        for name in plys:
            v_camera = np.asarray(trimesh.load(camera_out / ref.name / name).vertices)
            v_world = np.asarray(trimesh.load(world_out / ref.name / name).vertices)
            np.testing.assert_allclose(v_world, v_camera @ exact[:3, :3].T + exact[:3, 3], atol=1e-4)
        # GLB: segment nodes under "world_frame" (the world's axes) instead of "camera_frame" (glTF's y-up)
        scene_c, scene_w = trimesh.load(camera_out / ref.name / "scene.glb"), trimesh.load(world_out / ref.name / "scene.glb")
        assert "camera_frame" in scene_c.graph.nodes and "camera_frame" not in scene_w.graph.nodes
        assert "world_frame" in scene_w.graph.nodes
        node = next(n for n in scene_w.graph.nodes_geometry)
        np.testing.assert_allclose(scene_w.graph.get(node)[0], np.eye(4), atol=1e-12)
        np.testing.assert_allclose(scene_c.graph.get(node)[0], CAMERA_TO_GLTF, atol=1e-12)
        geometry = scene_w.graph.get(node)[1]
        np.testing.assert_allclose(scene_w.geometry[geometry].vertices,
                                   scene_c.geometry[geometry].vertices @ exact[:3, :3].T + exact[:3, 3], atol=1e-4)


def test_icl_poses_and_world_frame_from_the_command_line(tmp_path, icl, capsys):
    camera_out, world_out = tmp_path / "camera", tmp_path / "world"
    assert main(["batch", str(icl), "-o", str(camera_out)]) == 0
    assert main(["batch", str(icl), "--world-frame", "-o", str(world_out)]) == 0
    seq = open_dataset(icl)
    assert seq.kind == "icl"
    for ref, pose in zip(seq, POSES):
        camera, world = read(camera_out / ref.name), read(world_out / ref.name)
        np.testing.assert_allclose(camera["pose"]["camera_to_world"], pose, atol=1e-6)  # trajectory.log's precision
        labels = np.asarray(Image.open(world_out / ref.name / "labels.png")).astype(np.int64)
        check_world_summary(camera, world, np.asarray(world["pose"]["camera_to_world"]), ref.frame().xyz, labels)


def test_world_frame_needs_poses(tmp_path, small_scene, small_segmentation, capsys):
    from scenecut3d.synthetic import write_scene

    write_scene(small_scene, tmp_path / "data", "a")
    with pytest.raises(ValueError, match="has no camera poses, which world-frame outputs need"):
        segment_dataset(tmp_path / "data", tmp_path / "out", world_frame=True)
    assert main(["batch", str(tmp_path / "data"), "--world-frame", "-o", str(tmp_path / "out")]) == 2
    assert "has no camera poses" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
    with pytest.raises(ValueError, match="world-frame outputs need the camera's pose"):
        write_outputs(small_segmentation, tmp_path / "w", world_frame=True)
    assert not (tmp_path / "w").exists()


@pytest.mark.parametrize("pose, message", [
    (np.eye(3), "4×4 matrix, got shape"),
    (np.diag([1.0, 1.0, 2.0, 1.0]), "rigid transform"),
    (np.diag([1.0, 1.0, -1.0, 1.0]), "rigid transform"),
    (np.full((4, 4), np.nan), "finite"),
])
def test_bad_poses(pose, message, small_segmentation, tmp_path):
    with pytest.raises(ValueError, match=message):
        pose_to_dict(pose)
    with pytest.raises(ValueError, match=message):
        write_outputs(small_segmentation, tmp_path / "out", pose=pose)
    assert not (tmp_path / "out").exists()


def test_pose_in_the_camera_frame_export(tmp_path, small_segmentation):
    """A pose without world_frame: recorded, the geometry stays in the camera frame."""
    pose = POSES[0]
    write_outputs(small_segmentation, tmp_path / "plain")
    write_outputs(small_segmentation, tmp_path / "posed", pose=pose)
    plain, posed = read(tmp_path / "plain"), read(tmp_path / "posed")
    assert posed.pop("pose") == pose_to_dict(pose) and "pose" not in plain
    plain.pop("timings_s"), posed.pop("timings_s")
    assert posed == plain
