"""The shipped learned boundary model (scenecut3d/boundary/models/boundary_rgbd.onnx)."""

from __future__ import annotations

import json
from importlib import resources

import numpy as np
import pytest

pytest.importorskip("onnxruntime", reason="the learned detector needs onnxruntime (onnx extra)")

from scenecut3d import SceneCut, SceneCutConfig  # noqa: E402
from scenecut3d.boundary import OnnxBoundaryDetector  # noqa: E402
from scenecut3d.boundary.onnx import METADATA_KEY  # noqa: E402
from scenecut3d.synthetic.randomized import training_sample  # noqa: E402
from scenecut3d.evaluation import boundary_pr_curve, boundary_prf  # noqa: E402
from scenecut3d.frame import Frame, Intrinsics  # noqa: E402

MODEL = resources.files("scenecut3d.boundary").joinpath("models", "boundary_rgbd.onnx")
HELD_OUT_SEED = 3_000_017  # neither a training (1 000 000 + i) nor a validation (2 000 000 + i) seed


@pytest.fixture(scope="module")
def detector():
    return OnnxBoundaryDetector(MODEL, threads=1)


@pytest.fixture(scope="module")
def held_out():
    return training_sample(HELD_OUT_SEED)


def test_shipped_model_is_small_and_describes_its_inputs(detector):
    assert MODEL.is_file() and MODEL.stat().st_size < 2 * 1024 * 1024
    meta = json.loads(detector.session.get_modelmeta().custom_metadata_map[METADATA_KEY])
    assert meta["inputs"] == detector.inputs == "rgb+disparity+valid+normals"
    assert len(meta["mean"]) == len(meta["std"]) == 8 and meta["logits"] is False
    assert detector.stride == meta["stride"] == 16


@pytest.mark.parametrize("size", [(272, 160), (251, 147)])
def test_maps_have_the_frames_shape_and_probability_range(detector, held_out, size):
    w, h = size  # a multiple of the stride, and an odd size the detector pads and crops back
    full = held_out.frame()
    k = full.intrinsics
    frame = Frame(full.xyz[:h, :w].copy(), full.color[:h, :w].copy(), Intrinsics(w, h, k.fx, k.fy, k.cx, k.cy))
    bmap = detector(frame, held_out.normals[:h, :w])
    assert bmap.shape == (h, w)
    assert bmap.strength.dtype == np.float32 and np.isfinite(bmap.strength).all()
    assert 0 <= bmap.strength.min() and bmap.strength.max() <= 1 and bmap.strength.max() > 0.5


def test_finds_the_borders_of_a_generated_scene_far_better_than_chance(detector, held_out):
    p, _ = detector.predict(held_out.frame(), held_out.normals)
    gt = held_out.instances
    chance = boundary_prf(np.ones(gt.shape, bool), gt).f  # every pixel a boundary: the best a blind guess gets
    learned = boundary_pr_curve(p, gt, thresholds=49).ods_f
    assert learned > chance + 0.5
    border = held_out.target
    assert p[border].mean() > 10 * p[~border].mean()


def test_pipeline_runs_the_shipped_model(held_out):
    config = SceneCutConfig(boundary_model=str(MODEL), boundary_fusion_weight=0.0)
    seg = SceneCut(config)(held_out.frame())
    assert seg.labels.shape == held_out.instances.shape
    assert "learned" in seg.boundary.cues and seg.hierarchy.n_leaves > 10
