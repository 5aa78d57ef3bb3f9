"""OnnxBoundaryDetector: models built at test time with onnx.helper, run by the real onnxruntime."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from scipy import ndimage

pytest.importorskip("onnxruntime", reason="the ONNX detector needs onnxruntime (onnx extra)")

import _onnx_models as models  # noqa: E402

import scenecut3d  # noqa: E402
from scenecut3d import SceneCut, SceneCutConfig  # noqa: E402
from scenecut3d.boundary import DEFAULT_OBJECTNESS_SCALE, GeometricBoundaryDetector, OnnxBoundaryDetector, detector_from_config  # noqa: E402
from scenecut3d.boundary.onnx import encode_inputs  # noqa: E402
from scenecut3d.evaluation import evaluate, instance_boundaries  # noqa: E402
from scenecut3d.frame import Frame  # noqa: E402


@pytest.fixture(scope="module")
def sobel(tmp_path_factory):
    return models.sobel_model(tmp_path_factory.mktemp("models") / "sobel.onnx")


def test_sobel_model_output_matches_the_frame_and_finds_borders(sobel, small_frame, small_normals, small_scene):
    bmap = OnnxBoundaryDetector(sobel, fusion_weight=0)(small_frame, small_normals)
    assert bmap.shape == small_frame.shape
    assert bmap.strength.dtype == np.float32 and 0 <= bmap.strength.min() and bmap.strength.max() <= 1
    assert 0 <= bmap.orientation.min() and bmap.orientation.max() < np.pi
    assert set(bmap.cues) == {"learned"}
    border = ndimage.binary_dilation(instance_boundaries(small_scene.instances))
    assert bmap.strength[border].mean() > 3 * bmap.strength[~border].mean()


def test_normalisation_and_channel_order(tmp_path, small_frame, small_normals):
    red = models.channel_model(tmp_path / "c0.onnx", 3, 0)
    expected = small_frame.color[..., 0] / 255.0
    p, _ = OnnxBoundaryDetector(red, std=255.0).predict(small_frame, small_normals)
    np.testing.assert_allclose(p, expected, atol=1e-6)
    p, _ = OnnxBoundaryDetector(red, mean=(-100.0, 0, 0), std=(355.0, 1, 1)).predict(small_frame, small_normals)
    np.testing.assert_allclose(p, (small_frame.color[..., 0] + 100.0) / 355.0, atol=1e-6)
    # bgr: the model's first channel is blue
    p, _ = OnnxBoundaryDetector(red, std=255.0, bgr=True).predict(small_frame, small_normals)
    np.testing.assert_allclose(p, small_frame.color[..., 2] / 255.0, atol=1e-6)


def test_depth_channel_in_metres_with_zero_for_holes(tmp_path):
    depth = np.full((40, 50), 2.0, dtype=np.float32)
    depth[10:20, 10:20] = 0  # hole
    depth[:, 30:] = 4.0
    frame = Frame.from_arrays(np.zeros((40, 50, 3), np.uint8), depth, depth_scale=1.0,
                              intrinsics=scenecut3d.Intrinsics(50, 40, 50.0, 50.0, 24.5, 19.5))
    model = models.channel_model(tmp_path / "d.onnx", 4, 3)
    p, _ = OnnxBoundaryDetector(model, inputs="rgb+depth", std=(1, 1, 1, 8.0)).predict(frame, np.full((40, 50, 3), np.nan))
    np.testing.assert_allclose(p, np.where(depth > 0, depth / 8.0, 0.0), atol=1e-6)


def test_encode_inputs_groups(small_frame, small_normals):
    x = encode_inputs(small_frame, small_normals, "rgb+depth+disparity+valid+normals+hha")
    assert x.shape == (12,) + small_frame.shape and x.dtype == np.float32 and np.isfinite(x).all()
    valid = small_frame.valid
    np.testing.assert_array_equal(x[5], valid)
    np.testing.assert_allclose(x[3][valid] * x[4][valid], 1.0, rtol=1e-5)
    assert (x[3][~valid] == 0).all() and (x[4][~valid] == 0).all()
    np.testing.assert_allclose(np.linalg.norm(x[6:9], axis=0)[np.isfinite(small_normals).all(axis=2)], 1.0, rtol=1e-4)
    np.testing.assert_array_equal(encode_inputs(small_frame, small_normals, "rgb", bgr=True), x[2::-1][:3])
    with pytest.raises(ValueError, match="unknown input channel"):
        encode_inputs(small_frame, small_normals, "rgb+lidar")
    with pytest.raises(ValueError, match="repeat"):
        encode_inputs(small_frame, small_normals, "rgb+rgb")
    with pytest.raises(ValueError, match="normals"):
        encode_inputs(small_frame, small_normals[:10], "rgb")


def test_encode_inputs_normals_replace_nan_and_inf_in_their_own_precision(small_frame, small_normals):
    # NaN → 0 and ±inf → the largest finite value of the normals' dtype, then float32 (a float64
    # normal map's ±inf becomes ±inf again), as np.nan_to_num(normals).astype(np.float32)
    normals = small_normals.copy()
    normals[::7, ::5, 0], normals[::11, ::3, 2] = np.inf, -np.inf
    for n in (normals, normals.astype(np.float64)):
        with np.errstate(over="ignore"):  # float64 max → float32 overflows to inf, as intended
            x = encode_inputs(small_frame, n, "valid+normals")
            expected = np.moveaxis(np.nan_to_num(n, nan=0.0).astype(np.float32), 2, 0)
        assert np.array_equal(x[1:].view(np.uint32), expected.view(np.uint32))
        assert np.array_equal(x[0], small_frame.valid)


def test_logit_models_get_a_sigmoid_and_probabilities_are_checked(tmp_path, small_frame, small_normals):
    model = models.channel_model(tmp_path / "logit.onnx", 3, 1)
    p, _ = OnnxBoundaryDetector(model, mean=128.0, std=16.0, logits=True).predict(small_frame, small_normals)
    expected = 1 / (1 + np.exp(-(small_frame.color[..., 1] - 128.0) / 16.0))
    np.testing.assert_allclose(p, expected, atol=1e-6)
    with pytest.raises(ValueError, match="logits=True"):
        OnnxBoundaryDetector(model, mean=128.0, std=16.0)(small_frame, small_normals)


def test_choice_of_output(tmp_path, small_frame, small_normals):
    model = models.two_output_model(tmp_path / "two.onnx")
    side, _ = OnnxBoundaryDetector(model, std=255.0).predict(small_frame, small_normals)
    fused, _ = OnnxBoundaryDetector(model, std=255.0, output="fused").predict(small_frame, small_normals)
    by_index, _ = OnnxBoundaryDetector(model, std=255.0, output=1).predict(small_frame, small_normals)
    np.testing.assert_allclose(side, small_frame.color[..., 0] / 255.0, atol=1e-6)
    np.testing.assert_allclose(fused, small_frame.color[..., 1] / 255.0, atol=1e-6)
    np.testing.assert_array_equal(fused, by_index)
    for bad in ("sideways", 2, -3, True):
        with pytest.raises(ValueError, match="output"):
            OnnxBoundaryDetector(model, output=bad)


def test_multi_channel_output_needs_a_channel(tmp_path, small_frame, small_normals):
    model = models.multi_channel_model(tmp_path / "multi.onnx")
    with pytest.raises(ValueError, match="output_channel"):
        OnnxBoundaryDetector(model, std=255.0).predict(small_frame, small_normals)
    p, _ = OnnxBoundaryDetector(model, std=255.0, output_channel=2).predict(small_frame, small_normals)
    np.testing.assert_allclose(p, small_frame.color[..., 2] / 255.0, atol=1e-6)
    with pytest.raises(ValueError, match="out of range"):
        OnnxBoundaryDetector(model, std=255.0, output_channel=3).predict(small_frame, small_normals)


@pytest.mark.parametrize("size", [(240, 320), (101, 77), (2, 5)])
def test_inputs_are_padded_to_the_models_stride(tmp_path, size, small_frame):
    model = models.stride_model(tmp_path / "s3.onnx", 3)
    h, w = size
    frame = Frame(small_frame.xyz[:h, :w].copy(), small_frame.color[:h, :w].copy(),
                  scenecut3d.Intrinsics(w, h, 262.5, 262.5, (w - 1) / 2, (h - 1) / 2))
    normals = np.zeros((h, w, 3), np.float32)
    if h % 3 or w % 3:
        with pytest.raises(ValueError, match="failed on a"):
            OnnxBoundaryDetector(model, std=255.0).predict(frame, normals)
    p, _ = OnnxBoundaryDetector(model, std=255.0, stride=3).predict(frame, normals)
    assert p.shape == (h, w)
    np.testing.assert_allclose(p, frame.color.mean(axis=2) / 255.0, atol=1e-5)


def test_lower_resolution_outputs_are_resized(tmp_path, small_frame, small_normals):
    p, _ = OnnxBoundaryDetector(models.half_resolution_model(tmp_path / "half.onnx"), std=255.0, stride=2).predict(
        small_frame, small_normals)
    assert p.shape == small_frame.shape
    red = small_frame.color[..., 0] / 255.0
    flat = ndimage.uniform_filter(red, 5) == ndimage.uniform_filter(red, 5)  # all pixels
    assert np.abs(p - red)[flat].mean() < 0.05


def test_tiling_matches_the_whole_frame(sobel, small_frame, small_normals):
    whole, _ = OnnxBoundaryDetector(sobel).predict(small_frame, small_normals)
    tiled, _ = OnnxBoundaryDetector(sobel, tile_size=96, tile_overlap=4).predict(small_frame, small_normals)
    np.testing.assert_allclose(tiled, whole, atol=1e-6)
    with pytest.raises(ValueError, match="multiple of the stride"):
        OnnxBoundaryDetector(sobel, stride=8, tile_size=100)
    with pytest.raises(ValueError, match="tile_overlap"):
        OnnxBoundaryDetector(sobel, tile_size=64, tile_overlap=40)


def test_oriented_output(tmp_path, small_frame, small_normals):
    model = models.oriented_model(tmp_path / "oriented.onnx")
    # channel 0 = red / 255; (cos 2θ, sin 2θ) = (green, blue) - 128, so θ is known per pixel
    detector = OnnxBoundaryDetector(model, mean=(0, 128, 128), std=(255, 1, 1), orientation_output="orientation",
                                    fusion_weight=0)
    p, theta = detector.predict(small_frame, small_normals)
    c = small_frame.color.astype(np.float64)
    np.testing.assert_allclose(theta, 0.5 * np.arctan2(c[..., 2] - 128, c[..., 1] - 128), atol=1e-5)
    bmap = detector(small_frame, small_normals)
    np.testing.assert_allclose(bmap.orientation, np.mod(theta, np.pi), atol=1e-5)


def test_fusion_with_geometric_cues(sobel, small_frame, small_normals):
    learned = OnnxBoundaryDetector(sobel, fusion_weight=0)(small_frame, small_normals)
    fused = OnnxBoundaryDetector(sobel, fusion_weight=0.7)(small_frame, small_normals)
    assert OnnxBoundaryDetector(sobel).fusion_weight == 0.5  # no metadata: the default for colour models
    g = fused.cues["geometric"]
    np.testing.assert_allclose(fused.cues["learned"], learned.strength)
    np.testing.assert_allclose(fused.strength, 1 - (1 - learned.strength) * (1 - 0.7 * g), atol=1e-6)
    assert (fused.strength >= learned.strength - 1e-6).all()
    # the geometric probability is high on depth jumps and low inside surfaces
    jumps = fused.cues["disparity"] > 2
    assert g[jumps].mean() > 0.8 > 2 * g[fused.cues["disparity"] == 0].mean()
    with pytest.raises(ValueError, match="fusion_weight"):
        OnnxBoundaryDetector(sobel, fusion_weight=1.5)


def test_geometric_probability_ignores_colour_and_is_zero_without_cues(small_frame, small_normals):
    detector = GeometricBoundaryDetector()
    g, _ = detector.discontinuity_probability(small_frame, small_normals)
    grey = Frame(small_frame.xyz, np.full_like(small_frame.color, 90), small_frame.intrinsics)
    np.testing.assert_array_equal(g, detector.discontinuity_probability(grey, small_normals)[0])
    # a fronto-parallel wall with a depth step: 0 on the wall, high on the step
    depth = np.full((120, 160), 1.0, dtype=np.float32)
    depth[:, 80:] = 2.0  # a 4.9 px jump of nominal disparity
    wall = Frame.from_arrays(np.random.default_rng(0).integers(0, 255, (120, 160, 3), dtype=np.uint8), depth,
                             scenecut3d.Intrinsics(160, 120, 130.0, 130.0, 79.5, 59.5), depth_scale=1.0)
    from scenecut3d.geometry import estimate_normals

    g, _ = detector.discontinuity_probability(wall, estimate_normals(wall)[0])
    assert g[10:-10, 10:60].max() < 1e-3 and g[10:-10, 100:150].max() < 1e-3
    assert g[10:-10, 78:82].max(axis=1).min() > 0.8


def test_metadata_sets_the_preprocessing_and_keywords_override_it(tmp_path, small_frame, small_normals):
    meta = {"inputs": "rgb+depth", "mean": [0, 0, 0, 0], "std": [1, 255, 1, 1], "stride": 4, "logits": False,
            "fusion_weight": 0.2}
    model = models.channel_model(tmp_path / "meta.onnx", 4, 1, metadata=meta)
    detector = OnnxBoundaryDetector(model)
    assert (detector.inputs, detector.stride, detector.logits, detector.fusion_weight) == ("rgb+depth", 4, False, 0.2)
    assert OnnxBoundaryDetector(model, fusion_weight=0.0).fusion_weight == 0.0
    p, _ = detector.predict(small_frame, small_normals)
    np.testing.assert_allclose(p, small_frame.color[..., 1] / 255.0, atol=1e-6)
    assert OnnxBoundaryDetector(model, stride=1).stride == 1
    with pytest.raises(ValueError, match="mean"):
        OnnxBoundaryDetector(model, mean=[0, 0])
    with pytest.raises(ValueError, match="std must be positive"):
        OnnxBoundaryDetector(model, std=0.0)


@pytest.mark.parametrize("metadata, match", [("not json{", "not JSON"), (json.dumps({"colour": 1}), "keys among"),
                                             (json.dumps([1, 2]), "keys among")])
def test_bad_metadata_is_a_clear_error(tmp_path, metadata, match):
    import onnx

    path = models.sobel_model(tmp_path / "m.onnx")
    model = onnx.load(str(path))
    onnx.helper.set_model_props(model, {"scenecut3d": metadata})
    onnx.save(model, str(path))
    with pytest.raises(ValueError, match=match):
        OnnxBoundaryDetector(path)


def test_unusable_models_are_clear_errors(tmp_path, sobel):
    with pytest.raises(ValueError, match="does not exist"):
        OnnxBoundaryDetector(tmp_path / "missing.onnx")
    garbage = tmp_path / "garbage.onnx"
    garbage.write_bytes(b"\x00not a model" * 10)
    with pytest.raises(ValueError, match="cannot load"):
        OnnxBoundaryDetector(garbage)
    with pytest.raises(ValueError, match="takes 3 channels"):
        OnnxBoundaryDetector(sobel, inputs="rgb+depth")
    with pytest.raises(TypeError, match="path"):
        OnnxBoundaryDetector(3)
    with pytest.raises(ValueError, match="threads"):
        OnnxBoundaryDetector(sobel, threads=0)


def test_session_runs_each_shape_without_a_kept_memory_plan(sobel, small_frame, small_normals):
    detector = OnnxBoundaryDetector(sobel, threads=2)
    options = detector.session.get_session_options()
    assert options.intra_op_num_threads == 2 and not options.enable_mem_pattern
    # frames of different sizes through the one session
    for step in (1, 2):
        frame = small_frame.reduced(step)
        assert detector(frame, small_normals[::step, ::step]).strength.shape == frame.shape


def test_missing_onnxruntime_says_what_to_install(monkeypatch, sobel):
    monkeypatch.setitem(sys.modules, "onnxruntime", None)
    with pytest.raises(ImportError, match=r"needs onnxruntime: pip install onnxruntime"):
        OnnxBoundaryDetector(sobel)
    # the rest of the package does not need it
    assert isinstance(detector_from_config(SceneCutConfig(boundary_model="geometric")), GeometricBoundaryDetector)


def test_config_selects_the_detector(sobel):
    detector = detector_from_config(SceneCutConfig(boundary_model=str(sobel), boundary_fusion_weight=0.25))
    assert isinstance(detector, OnnxBoundaryDetector) and detector.fusion_weight == 0.25
    assert detector_from_config(SceneCutConfig(boundary_model=str(sobel))).fusion_weight == 0.5
    default = detector_from_config(SceneCutConfig())
    assert isinstance(default, OnnxBoundaryDetector) and default.path.name == "boundary_rgbd.onnx"
    assert default.fusion_weight == 0.5  # the shipped model's metadata
    assert isinstance(SceneCut(SceneCutConfig(boundary_model="geometric")).boundary_detector, GeometricBoundaryDetector)
    with pytest.raises(ValueError, match="does not exist"):
        SceneCut(SceneCutConfig(boundary_model="/nonexistent/model.onnx"))


def test_pipeline_end_to_end_with_an_onnx_model(sobel, small_scene, small_frame):
    seg = SceneCut(SceneCutConfig(boundary_model=str(sobel)))(small_frame)
    assert seg.labels.shape == small_frame.shape and (seg.labels > 0).all()
    assert set(seg.boundary.cues) >= {"learned", "geometric"}
    assert sum(s.pixel_count for s in seg.segments) == seg.labels.size
    # colour gradients fused with depth and normal cues segment the scene well
    assert evaluate(seg.labels, small_scene.instances)["ssc"] > 0.6
    assert len(seg.planes) >= 3


def test_accuracy_benchmark_has_a_row_for_the_model_in_the_environment(tmp_path, sobel, small_scene, monkeypatch):
    from test_benchmarks import run

    from scenecut3d.synthetic import write_scene

    write_scene(small_scene, tmp_path / "frames", "room")
    monkeypatch.setenv("SCENECUT3D_BOUNDARY_MODEL", str(sobel))
    proc = run("accuracy.py", "--dataset", tmp_path / "frames", "--methods", "scenecut3d,scenecut3d_model",
               "--out", tmp_path / "out", cwd=tmp_path)
    report = json.loads((tmp_path / "out" / "accuracy.json").read_text())
    frame = report["sets"][0]["frames"][0]
    assert frame["scenecut3d_model"]["ssc"] != frame["scenecut3d"]["ssc"]
    assert "scenecut3d_model" in proc.stdout


def test_the_detector_calibrates_the_objectness_unless_the_config_does(tmp_path):
    model = models.sobel_model(tmp_path / "cal.onnx", metadata={"objectness_scale": 0.05})
    assert SceneCut(SceneCutConfig(boundary_model=str(model))).config.objectness_scale == 0.05
    assert SceneCut(SceneCutConfig(boundary_model=str(model), objectness_scale=0.5)).config.objectness_scale == 0.5
    assert SceneCut(SceneCutConfig(boundary_model="geometric")).config.objectness_scale == GeometricBoundaryDetector.objectness_scale == 0.25
    assert SceneCut(boundary_detector=lambda frame, normals: None).config.objectness_scale == DEFAULT_OBJECTNESS_SCALE  # no calibration
    assert SceneCut().config.objectness_scale == 0.02  # the shipped model's metadata
    with pytest.raises(ValueError, match="objectness_scale"):
        OnnxBoundaryDetector(model, objectness_scale=0.0)
