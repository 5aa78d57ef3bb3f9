"""Boundary stage (scenecut3d.boundary): the default geometric detector, BoundaryMap, custom detectors."""

from __future__ import annotations

import json
from importlib import resources

import numpy as np
import pytest
from scipy import ndimage

import scenecut3d
from scenecut3d.boundary import BoundaryDetector, BoundaryMap, GeometricBoundaryDetector
from scenecut3d.boundary.geometric import CUE_NAMES
from scenecut3d.evaluation import instance_boundaries
from scenecut3d.frame import Frame, Intrinsics
from scenecut3d.geometry import estimate_normals

W, H = 320, 240
INTRINSICS = Intrinsics(W, H, 262.5, 262.5, (W - 1) / 2, (H - 1) / 2)


def detect(color, depth):
    frame = Frame.from_arrays(color, depth, INTRINSICS, depth_scale=1.0)
    normals, _ = estimate_normals(frame.xyz)
    return GeometricBoundaryDetector()(frame, normals)


@pytest.fixture(scope="module")
def scene_map(small_frame, small_normals):
    return GeometricBoundaryDetector()(small_frame, small_normals)


def test_default_detector_output(scene_map, small_frame):
    s, o = scene_map.strength, scene_map.orientation
    assert s.shape == o.shape == small_frame.shape == scene_map.shape
    assert s.dtype == o.dtype == np.float32
    assert np.isfinite(s).all() and np.isfinite(o).all()
    assert s.min() >= 0 and s.max() <= 1
    assert o.min() >= 0 and o.max() < np.pi
    assert set(CUE_NAMES) <= set(scene_map.cues)
    for name in CUE_NAMES:
        assert scene_map.cues[name].shape == small_frame.shape and (scene_map.cues[name] >= 0).all()


def test_strength_is_high_on_instance_borders(scene_map, small_scene):
    border = ndimage.binary_dilation(instance_boundaries(small_scene.instances), iterations=1)
    on, off = scene_map.strength[border].mean(), scene_map.strength[~border].mean()
    assert on > 3 * off, (on, off)
    assert on > 0.5


def test_depth_step_with_uniform_colour_is_a_boundary():
    depth = np.full((H, W), 1.0, dtype=np.float32)
    depth[:, W // 2:] = 1.5
    bmap = detect(np.full((H, W, 3), 128, dtype=np.uint8), depth)
    s = bmap.strength
    rows = slice(20, H - 20)
    step = s[rows, W // 2 - 2:W // 2 + 2]
    away = s[:, np.r_[0:W // 2 - 6, W // 2 + 6:W]]
    assert step.max(axis=1).min() > 5 * away.max()  # every row, not just on average
    assert (np.abs(np.argmax(s[rows], axis=1) - (W // 2 - 0.5)) < 3).all()
    # it is the depth cue that fires, not the (flat) colour
    assert bmap.cues["disparity"][rows, W // 2 - 1:W // 2 + 1].min() > 1
    assert max(bmap.cues[f"color_s{k}"].max() for k in (1, 2, 4)) == 0


def test_colour_step_on_a_flat_plane_is_a_boundary():
    color = np.zeros((H, W, 3), dtype=np.uint8)
    color[:, : W // 2] = (200, 40, 40)
    color[:, W // 2:] = (40, 40, 200)
    bmap = detect(color, np.full((H, W), 1.0, dtype=np.float32))
    s = bmap.strength
    edge = s[:, W // 2 - 2:W // 2 + 2]
    away = s[:, np.r_[0:W // 2 - 12, W // 2 + 12:W]]
    assert edge.max(axis=1).min() > 0.5
    assert away.max() < 0.1
    assert bmap.cues["disparity"].max() == 0
    # the gradient across a vertical edge runs along u: orientation 0 (mod π)
    o = bmap.orientation[:, W // 2 - 1:W // 2 + 1]
    assert (np.minimum(o, np.pi - o) < 0.05).all()


def test_horizontal_colour_edge_has_orientation_pi_over_two():
    color = np.zeros((H, W, 3), dtype=np.uint8)
    color[: H // 2] = (30, 160, 30)
    color[H // 2:] = (230, 230, 230)
    bmap = detect(color, np.full((H, W), 1.2, dtype=np.float32))
    assert bmap.strength[H // 2 - 2:H // 2 + 2].max(axis=0).min() > 0.5
    np.testing.assert_allclose(bmap.orientation[H // 2 - 1:H // 2 + 1, 20:-20], np.pi / 2, atol=0.05)


# -- BoundaryMap validation ------------------------------------------------------------------------


def test_boundary_map_clips_and_wraps():
    s = np.array([[-0.5, 0.25], [1.5, 1.0]])
    o = np.array([[-0.25, 0.0], [np.pi, 4.0]])
    bmap = BoundaryMap(s, o)
    assert bmap.strength.dtype == bmap.orientation.dtype == np.float32
    np.testing.assert_allclose(bmap.strength, [[0, 0.25], [1, 1]])
    np.testing.assert_allclose(bmap.orientation, [[np.pi - 0.25, 0], [0, 4.0 - np.pi]], atol=1e-6)
    assert bmap.shape == (2, 2) and bmap.cues == {}


def test_boundary_map_wraps_arctan2_orientations_bit_for_bit_as_numpy():
    # float32 orientations within [-π, π] take a shortcut that must equal np.mod(o, np.pi) exactly,
    # signed zeros and the values next to ±π included; others take np.mod itself.
    pi = np.float32(np.pi)
    special = [0.0, -0.0, pi, -pi, np.nextafter(pi, 0), np.nextafter(-pi, 0), 1e-30, -1e-30, -1e-8, -np.float32(1e-45)]
    rng = np.random.default_rng(0)
    values = np.concatenate([np.array(special, dtype=np.float32), rng.uniform(-np.pi, np.pi, 4094).astype(np.float32)])
    for o in (values, values.astype(np.float64), values * np.float32(3), np.concatenate([values, [np.float32(4.0)]])):
        o = o.reshape(1, -1)
        expected = np.mod(o, np.pi).astype(np.float32)
        got = BoundaryMap(np.zeros(o.shape), o).orientation
        assert got.dtype == np.float32 and np.array_equal(got.view(np.uint32), expected.view(np.uint32))


@pytest.mark.parametrize(("strength", "orientation"), [
    (np.zeros((4, 5)), np.zeros((5, 4))),
    (np.zeros((4, 5)), np.zeros((4, 5, 1))),
    (np.zeros((4, 5, 1)), np.zeros((4, 5, 1))),
    (np.zeros(5), np.zeros(5)),
])
def test_boundary_map_shape_mismatch(strength, orientation):
    with pytest.raises(ValueError, match="shape"):
        BoundaryMap(strength, orientation)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("where", ["strength", "orientation"])
def test_boundary_map_non_finite(bad, where):
    arrays = {"strength": np.zeros((3, 3)), "orientation": np.zeros((3, 3))}
    arrays[where][1, 2] = bad
    with pytest.raises(ValueError, match="finite"):
        BoundaryMap(**arrays)


def default_weights():
    with resources.files("scenecut3d.boundary").joinpath("geometric_weights.json").open(encoding="utf-8") as f:
        return json.load(f)


@pytest.mark.parametrize("change", [
    lambda w: w.update(features=list(reversed(w["features"]))),
    lambda w: w.update(features=w["features"][:-1] + ["curvature"]),
    lambda w: w.pop("features"),
    lambda w: w.update(weights=w["weights"][:-1]),
])
def test_weights_for_other_features_raise(change):
    weights = default_weights()
    change(weights)
    with pytest.raises(ValueError, match="boundary weights"):
        GeometricBoundaryDetector(weights)


def test_custom_weights_are_used(small_frame, small_normals):
    zero = {"features": list(CUE_NAMES), "weights": [0.0] * len(CUE_NAMES), "bias": 0.0}
    bmap = GeometricBoundaryDetector(zero)(small_frame, small_normals)
    np.testing.assert_allclose(bmap.strength, 0.5)  # sigmoid(0)
    assert GeometricBoundaryDetector(dict(zero, bias=-30.0))(small_frame, small_normals).strength.max() < 1e-6
    assert GeometricBoundaryDetector(dict(zero, bias=30.0))(small_frame, small_normals).strength.min() > 1 - 1e-6


def test_weights_select_the_cues():
    depth = np.full((H, W), 1.0, dtype=np.float32)
    depth[:, W // 2:] = 1.5
    frame = Frame.from_arrays(np.full((H, W, 3), 128, dtype=np.uint8), depth, INTRINSICS, depth_scale=1.0)
    normals, _ = estimate_normals(frame.xyz)
    def weights(**by_name):
        return dict(features=list(CUE_NAMES), weights=[by_name.get(n, 0.0) for n in CUE_NAMES], bias=-5.0)

    colour_only = weights(color_s1=5.0, color_s2=5.0, color_s4=5.0)
    depth_only = weights(disparity=5.0)
    blind = GeometricBoundaryDetector(colour_only)(frame, normals).strength
    seeing = GeometricBoundaryDetector(depth_only)(frame, normals).strength
    np.testing.assert_allclose(blind, 1 / (1 + np.exp(5.0)), rtol=1e-5)  # no colour edge anywhere
    assert seeing[20:-20, W // 2 - 1:W // 2 + 1].min() > 0.5


# -- the detector protocol and custom detectors ----------------------------------------------------


def test_detectors_satisfy_the_protocol():
    assert isinstance(GeometricBoundaryDetector(), BoundaryDetector)
    assert isinstance(lambda frame, normals: BoundaryMap(np.zeros(frame.shape), np.zeros(frame.shape)), BoundaryDetector)
    assert not isinstance(42, BoundaryDetector)


class RecordingDetector:
    """Returns a fixed strength (at the working frame's shape) and records its calls."""

    def __init__(self, strength_of_frame):
        self.strength_of_frame = strength_of_frame
        self.calls = []
        self.returned = None

    def __call__(self, frame, normals):
        self.calls.append((frame.shape, normals.shape, normals.dtype))
        s = self.strength_of_frame(frame)
        self.returned = BoundaryMap(s, np.zeros_like(s))
        return self.returned


def test_pipeline_uses_a_custom_detector(small_scene, small_frame):
    gt_borders = ndimage.binary_dilation(instance_boundaries(small_scene.instances)).astype(np.float32)
    truth = RecordingDetector(lambda frame: gt_borders)
    seg = scenecut3d.SceneCut(boundary_detector=truth)(small_frame)
    assert truth.calls == [(small_frame.shape, (*small_frame.shape, 3), np.float32)]
    assert seg.boundary is truth.returned
    assert len(seg) > 5

    nothing = RecordingDetector(lambda frame: np.zeros(frame.shape, dtype=np.float32))
    flat = scenecut3d.SceneCut(boundary_detector=nothing)(small_frame)
    assert len(nothing.calls) == 1 and flat.boundary is nothing.returned
    assert flat.hierarchy.n_leaves == 1
    assert len(flat) <= 2 < len(seg)


def test_custom_detector_runs_at_the_working_resolution(frame):
    calls = []

    def detector(work, normals):
        calls.append(work.shape)
        return BoundaryMap(np.zeros(work.shape, dtype=np.float32), np.zeros(work.shape, dtype=np.float32))

    seg = scenecut3d.SceneCut(boundary_detector=detector)(frame)
    assert calls == [(240, 320)]  # 640×480 runs at half resolution
    assert seg.labels.shape == (480, 640)
