"""SceneCutConfig: the paper's defaults, validation of every field, replace / scaled / to_dict."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from scenecut3d.config import SceneCutConfig

FIELDS = {f.name: f for f in dataclasses.fields(SceneCutConfig)}
BOOL_FIELDS = [name for name, f in FIELDS.items() if f.type in (bool, "bool")]
INT_FIELDS = [name for name, f in FIELDS.items() if f.type in (int, "int")]
FLOAT_FIELDS = [name for name, f in FIELDS.items() if f.type in (float, "float")]
PATH_FIELDS = ["boundary_model"]
OPTIONAL_FIELDS = ["boundary_fusion_weight", "objectness_scale"]  # None: the boundary detector's own choice
POSITIVE = ["sigma_d", "sigma_n", "sigma_c", "sigma_l", "min_plane_area", "min_plane_share", "min_objectness", "pcl_plane_angle",
            "normal_smoothing_size", "max_depth_change_factor", "duplicate_plane_angle", "objectness_scale"]


def test_every_field_has_a_known_type():
    assert set(BOOL_FIELDS) | set(INT_FIELDS) | set(FLOAT_FIELDS) | set(PATH_FIELDS) | set(OPTIONAL_FIELDS) == set(FIELDS)
    assert {"depth_noise", "pcl_plane_candidates"} <= set(BOOL_FIELDS)
    assert {"min_plane_inliers", "min_object_pixels", "max_object_pixels", "min_segment_pixels", "working_max_pixels"} <= set(INT_FIELDS)


def test_defaults_are_the_papers():
    c = SceneCutConfig()
    assert c.sigma_d == 0.02  # metres
    assert c.sigma_n == 0.3
    assert c.sigma_c == 0.1
    assert c.l_mid == 0.3
    assert c.sigma_l == 0.2
    assert c.min_plane_inliers == 5000
    # ours, not the paper's 0.5 m²: a small table top, or a fifth of the view, is a plane
    assert (c.min_plane_area, c.min_plane_share) == (0.25, 0.2)
    assert c.min_segment_pixels == 300  # ours: no segment smaller than a pen seen from 1 m
    # the authors' released code: object size limits and the objectness floor
    assert (c.min_object_pixels, c.max_object_pixels, c.min_objectness) == (1000, 150_000, 1e-3)
    assert c.working_max_pixels == 320 * 240


@pytest.mark.parametrize("name", FLOAT_FIELDS + INT_FIELDS)
def test_negative_values_raise_value_error(name):
    with pytest.raises(ValueError, match=name):
        SceneCutConfig(**{name: -1})


@pytest.mark.parametrize("name", POSITIVE)
def test_zero_raises_for_scales(name):
    with pytest.raises(ValueError, match=name):
        SceneCutConfig(**{name: 0.0})


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "0.1", None, [0.1], True, False])
@pytest.mark.parametrize("name", FLOAT_FIELDS + INT_FIELDS)
def test_non_numbers_raise_type_error(name, bad):
    with pytest.raises(TypeError, match=name):
        SceneCutConfig(**{name: bad})


def test_boundary_model_is_none_a_name_or_a_path(tmp_path):
    assert SceneCutConfig().boundary_model is None
    assert SceneCutConfig(boundary_model=tmp_path / "m.onnx").boundary_model == str(tmp_path / "m.onnx")
    for bad in (3, "", b"m.onnx"):
        with pytest.raises(TypeError, match="boundary_model"):
            SceneCutConfig(boundary_model=bad)


@pytest.mark.parametrize("weight", [-0.1, 1.5])
def test_fusion_weight_lies_in_the_unit_interval(weight):
    with pytest.raises(ValueError, match="boundary_fusion_weight"):
        SceneCutConfig(boundary_fusion_weight=weight)


def test_fusion_weight_is_none_or_a_number():
    assert SceneCutConfig().boundary_fusion_weight is None
    assert SceneCutConfig(boundary_fusion_weight=1).boundary_fusion_weight == 1.0
    for bad in ("0.5", True, float("nan")):
        with pytest.raises(TypeError, match="boundary_fusion_weight"):
            SceneCutConfig(boundary_fusion_weight=bad)


@pytest.mark.parametrize("name", INT_FIELDS)
def test_fractional_values_of_integer_fields_raise(name):
    with pytest.raises(TypeError, match=name):
        SceneCutConfig(**{name: getattr(SceneCutConfig(), name) + 0.5})


@pytest.mark.parametrize("bad", [1, 0, "yes", "True", None, 1.0, np.float64(1.0)])
@pytest.mark.parametrize("name", BOOL_FIELDS)
def test_non_bools_raise_type_error(name, bad):
    with pytest.raises(TypeError, match=name):
        SceneCutConfig(**{name: bad})


@pytest.mark.parametrize(("changes", "name"), [
    ({"min_plane_normal_agreement": 1.5}, "min_plane_normal_agreement"),
    ({"working_max_pixels": 63}, "working_max_pixels"),
    ({"boundary_quantization": 1}, "boundary_quantization"),
])
def test_range_checks(changes, name):
    with pytest.raises(ValueError, match=name):
        SceneCutConfig(**changes)


def test_boundary_values_are_accepted():
    c = SceneCutConfig(min_plane_normal_agreement=1.0, working_max_pixels=64, boundary_quantization=2,
                       color_spread=0.0, normal_spread=0.0, max_plane_rms=0.0, min_object_pixels=0,
                       depth_noise=False, pcl_plane_candidates=False, sigma_d=1)
    assert c.sigma_d == 1 and c.min_plane_normal_agreement == 1.0


@pytest.mark.parametrize(("name", "value"), [("min_plane_inliers", np.int64(4000)), ("sigma_d", np.float32(0.03))])
def test_numpy_scalars_are_numbers(name, value):
    assert getattr(SceneCutConfig(**{name: value}), name) == value


def test_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        SceneCutConfig().sigma_d = 0.05


def test_replace():
    base = SceneCutConfig()
    changed = base.replace(sigma_d=0.05, depth_noise=False)
    assert (changed.sigma_d, changed.depth_noise) == (0.05, False)
    assert (base.sigma_d, base.depth_noise) == (0.02, True)  # the original is untouched
    assert dataclasses.replace(changed, sigma_d=0.02, depth_noise=True) == base
    with pytest.raises(ValueError, match="sigma_n"):
        base.replace(sigma_n=-0.3)  # a replaced copy is validated too
    with pytest.raises(TypeError):
        base.replace(no_such_parameter=1)


@pytest.mark.parametrize(("name", "n_pixels", "expected"), [
    ("min_plane_inliers", 640 * 480, 5000),
    ("min_plane_inliers", 320 * 240, 1250),
    ("min_plane_inliers", 1280 * 960, 20000),
    ("min_object_pixels", 320 * 240, 250),
    ("max_object_pixels", 320 * 240, 37500),
    ("min_object_pixels", 100, 1),  # never below one pixel
    ("min_object_pixels", 0, 1),
])
def test_scaled(name, n_pixels, expected):
    value = SceneCutConfig().scaled(name, n_pixels)
    assert value == expected and isinstance(value, int)


def test_scaled_follows_the_configured_value():
    assert SceneCutConfig(min_plane_inliers=3000).scaled("min_plane_inliers", 320 * 240) == 750


def test_to_dict_round_trip():
    c = SceneCutConfig(sigma_d=0.03, pcl_plane_candidates=False, max_plane_candidates=10)
    d = c.to_dict()
    assert set(d) == set(FIELDS) and d["sigma_d"] == 0.03
    assert SceneCutConfig(**d) == c
