"""Training data for the learned boundary detector (randomised scenes) and the training script's smoke run."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from scenecut3d import SceneCutConfig
from scenecut3d.synthetic.randomized import border_target, randomized_scene, texture_images, training_sample
from scenecut3d.synthetic import generate_scene
from scenecut3d.evaluation import instance_boundaries

SCRIPT = Path(__file__).resolve().parents[1] / "tools" / "train_boundary_model.py"


@pytest.fixture(scope="module")
def sample():
    return training_sample(11)


def test_training_sample_is_deterministic_and_at_the_working_resolution(sample):
    again = training_sample(11)
    for name in ("color", "depth", "normals", "instances"):
        np.testing.assert_array_equal(getattr(sample, name), getattr(again, name))
    h, w = sample.instances.shape
    assert h * w <= SceneCutConfig().working_max_pixels
    assert sample.color.shape == (h, w, 3) and sample.color.dtype == np.uint8
    assert sample.normals.shape == (h, w, 3) and sample.depth.dtype == np.float32
    assert (sample.intrinsics.width, sample.intrinsics.height) == (w, h)
    # whole millimetres, 0 = invalid; no normal without depth
    assert np.allclose(sample.depth * 1000, np.round(sample.depth * 1000), atol=1e-3)
    assert np.isnan(sample.normals[sample.depth == 0]).all()
    assert sample.frame().shape == (h, w)


def test_different_seeds_randomise_camera_colour_and_depth():
    samples = [training_sample(seed) for seed in range(100, 106)]
    assert len({s.camera for s in samples}) > 1 and len({s.depth_model for s in samples}) > 1
    assert len({s.color.shape for s in samples}) > 1 or len({s.intrinsics.fx for s in samples}) > 1


def test_border_target_marks_both_sides_of_every_instance_border(sample):
    target = sample.target
    instances = sample.instances
    assert target.dtype == np.bool_ and target.shape == instances.shape
    one_sided = instance_boundaries(instances) & (instances > 0)
    assert target[one_sided].all()
    assert 0.01 < target.mean() < 0.2
    small = np.array([[1, 1, 2], [1, 1, 2], [0, 0, 2]])
    expected = np.array([[0, 1, 1], [0, 1, 1], [0, 0, 0]], bool)  # void borders nothing
    np.testing.assert_array_equal(border_target(small), expected)


def test_realsense_depth_model_is_noisy_clean_depth():
    scene, _, model = randomized_scene(5, depth_model="realsense")
    assert model == "realsense"
    assert scene.color.dtype == np.uint8 and scene.depth.shape == scene.instances.shape
    valid = scene.depth > 0
    # stereo noise: the depth follows the clean depth closely, but not exactly
    error = np.abs(scene.depth[valid] - scene.clean_depth[valid])
    assert np.median(error) < 0.03 and (error > 0).mean() > 0.5
    with pytest.raises(ValueError, match="depth_model"):
        randomized_scene(5, depth_model="lidar")


def test_texture_images_come_from_the_installed_skimage():
    images = texture_images()
    assert len(images) >= 5
    assert all(im.ndim == 3 and im.shape[2] == 3 and im.dtype == np.float32 and im.max() <= 1 for im in images)


def test_relaxed_camera_keeps_the_floor_and_table_in_view():
    scene = generate_scene(3, 160, 120, relaxed_camera=True)
    names = set(scene.names.values())
    assert {"floor", "table_top"} <= names
    np.testing.assert_array_equal(generate_scene(3, 160, 120).instances, generate_scene(3, 160, 120, relaxed_camera=False).instances)


def test_training_script_smoke_run(tmp_path):
    pytest.importorskip("torch", reason="training needs PyTorch (pip install 'scenecut3d[train]')")
    pytest.importorskip("onnx", reason="the ONNX export needs the onnx package")
    ort = pytest.importorskip("onnxruntime", reason="checking the export needs onnxruntime")
    import onnx
    from onnx import numpy_helper

    def smoke_run(out, *seed):
        proc = subprocess.run([sys.executable, str(SCRIPT), "--smoke", "--workers", "1", "--data", str(tmp_path / "data"),
                               "--out", str(out), *seed], capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
        assert "wrote" in proc.stdout and len(list((tmp_path / "data" / "train").glob("*.npz"))) == 2
        model = onnx.load(out)
        return model.doc_string, [numpy_helper.to_array(w) for w in model.graph.initializer]

    out = tmp_path / "model.onnx"
    note, weights = smoke_run(out)
    session = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    meta = json.loads(session.get_modelmeta().custom_metadata_map["scenecut3d"])
    assert meta["inputs"] == "rgb+disparity+valid+normals" and len(meta["mean"]) == len(meta["std"]) == 8
    (p,) = session.run(None, {session.get_inputs()[0].name: np.zeros((1, 8, 48, 80), np.float32)})
    assert p.shape == (1, 1, 48, 80) and 0 <= p.min() and p.max() <= 1
    # another seed: other initial weights, on the same frames (kept in --data), and the model says which
    other_note, other = smoke_run(tmp_path / "seed1.onnx", "--seed", "1")
    assert "(seed 0," in note and "(seed 1," in other_note
    assert f"numpy {np.__version__}" in note and f"torch {pytest.importorskip('torch').__version__}" in note
    assert any(not np.array_equal(a, b) for a, b in zip(weights, other))
