"""The default boundary detector: colour, depth and normal discontinuities, fused by a logistic model.

Cues (per pixel, all at full resolution, computed with OpenCV):

* ``color_s{σ}``: gradient magnitude of the CIE-Lab image smoothed at scale σ ∈ {1, 2, 4} px,
  scaled by σ√(2π) so that a step edge gives its height at every scale;
* ``color_contrast``: ``color_s1`` divided by its mean over a 21×21 window (+1): high on an isolated
  edge, low inside texture, where every pixel has a strong gradient;
* ``disparity``: the largest jump of (nominal) disparity ``fx · b / z`` to a 4-neighbour, in pixels,
  ``b = 7.5 cm``, so the cue follows the sensor's noise, which grows with z²;
* ``hole``: the pixel borders a pixel without depth;
* ``normal``: the largest ``1 - n_p · n_q`` to the pixels two steps away along u and v.

``p = sigmoid(w · phi(cues) + b)`` with ``phi = log1p`` on the unbounded cues; the weights are
fitted by class-balanced logistic regression on the project's synthetic scenes by
``tools/fit_boundary_weights.py`` and stored in ``geometric_weights.json`` beside this file.
"""

from __future__ import annotations

import json
from importlib import resources

import cv2
import numpy as np

from ..frame import Frame
from ..sensor import BASELINE_M
from ._base import DEFAULT_OBJECTNESS_SCALE, BoundaryMap, nan_to_num_inplace, orientation_of

__all__ = ["GeometricBoundaryDetector", "boundary_cues", "color_cues", "geometric_cues", "CUE_NAMES", "GEOMETRIC_CUE_NAMES"]

COLOR_SCALES = (1.0, 2.0, 4.0)
GEOMETRIC_CUE_NAMES = ("disparity", "hole", "normal")
CUE_NAMES = tuple(f"color_s{int(s)}" for s in COLOR_SCALES) + ("color_contrast",) + GEOMETRIC_CUE_NAMES
CONTRAST_WINDOW_PX = 21
CUE_SMOOTHING_PX = 1.0


def _neighbour_max(values_u: np.ndarray, values_v: np.ndarray, shape) -> np.ndarray:
    """Per pixel, the largest of the differences to its left/right (H×(W-1)) and up/down ((H-1)×W) neighbours."""
    out = np.zeros(shape, dtype=np.float32)
    np.maximum(out[:, 1:], values_u, out=out[:, 1:])
    np.maximum(out[:, :-1], values_u, out=out[:, :-1])
    np.maximum(out[1:, :], values_v, out=out[1:, :])
    np.maximum(out[:-1, :], values_v, out=out[:-1, :])
    return out


def _normal_planes(normals: np.ndarray) -> np.ndarray:
    """The (3, H, W) contiguous x, y and z planes of an (H, W, 3) normal map, 0 where undefined (``np.nan_to_num``)."""
    return nan_to_num_inplace(np.array(np.moveaxis(np.asarray(normals), 2, 0), order="C"))  # a copy


def color_cues(frame: Frame) -> dict[str, np.ndarray]:
    """The colour cue maps (``color_s1``, ``color_s2``, ``color_s4``, ``color_contrast``), (H, W) float32 ≥ 0."""
    cues: dict[str, np.ndarray] = {}
    lab = cv2.cvtColor(frame.color.astype(np.float32) * np.float32(1 / 255), cv2.COLOR_RGB2Lab)
    for sigma in COLOR_SCALES:
        smooth = cv2.GaussianBlur(lab, (0, 0), sigma)
        gx = cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=3, scale=1 / 8)
        gy = cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=3, scale=1 / 8)
        magnitude = np.sqrt((gx * gx + gy * gy).sum(axis=2))
        cues[f"color_s{int(sigma)}"] = magnitude * np.float32(sigma * np.sqrt(2 * np.pi))
    fine = cues["color_s1"]
    cues["color_contrast"] = fine / (cv2.blur(fine, (CONTRAST_WINDOW_PX, CONTRAST_WINDOW_PX)) + np.float32(1.0))
    return cues


def geometric_cues(frame: Frame, normals: np.ndarray) -> dict[str, np.ndarray]:
    """The depth and normal cue maps (``disparity``, ``hole``, ``normal``), (H, W) float32 ≥ 0."""
    h, w = frame.shape
    cues: dict[str, np.ndarray] = {}
    z = frame.depth
    valid = np.isfinite(z)
    disparity = np.where(valid, np.float32(frame.intrinsics.fx * BASELINE_M) / np.where(valid, z, 1), 0)
    disparity = disparity.astype(np.float32)
    jump_u = np.abs(disparity[:, 1:] - disparity[:, :-1]) * (valid[:, 1:] & valid[:, :-1])
    jump_v = np.abs(disparity[1:, :] - disparity[:-1, :]) * (valid[1:, :] & valid[:-1, :])
    cues["disparity"] = _neighbour_max(jump_u, jump_v, (h, w))
    hole_u = (valid[:, 1:] != valid[:, :-1]).astype(np.float32)
    hole_v = (valid[1:, :] != valid[:-1, :]).astype(np.float32)
    cues["hole"] = _neighbour_max(hole_u, hole_v, (h, w))

    nx, ny, nz = _normal_planes(normals)
    step = 2

    def bend(a, b):  # 1 - n_a · n_b, summed x + y + z in that order (as numpy sums a length-3 axis)
        dot = nx[a] * nx[b]
        dot += ny[a] * ny[b]
        dot += nz[a] * nz[b]
        return np.clip(1 - dot, 0, 2) * ((nz[a] != 0) & (nz[b] != 0))

    bend_u = bend(np.s_[:, step:], np.s_[:, :-step])
    bend_v = bend(np.s_[step:], np.s_[:-step])
    normal = np.zeros((h, w), dtype=np.float32)
    if w > step:
        normal[:, 1 : w - 1] = np.maximum(normal[:, 1 : w - 1], bend_u[:, : w - 2])
    if h > step:
        normal[1 : h - 1, :] = np.maximum(normal[1 : h - 1, :], bend_v[: h - 2, :])
    cues["normal"] = normal
    return cues


def boundary_cues(frame: Frame, normals: np.ndarray) -> dict[str, np.ndarray]:
    """The raw cue maps of the geometric detector, each (H, W) float32 and ≥ 0 (see module docstring)."""
    return color_cues(frame) | geometric_cues(frame, normals)


def cue_features(cues: dict[str, np.ndarray], names=CUE_NAMES) -> np.ndarray:
    """Stack the cues into the (H, W, F) feature array the logistic model reads (smoothed, log1p of unbounded cues)."""
    features = []
    for name in names:
        value = cues[name]
        if name not in ("hole", "color_contrast"):
            value = np.log1p(value)
        features.append(cv2.GaussianBlur(value, (0, 0), CUE_SMOOTHING_PX))
    return np.stack(features, axis=-1)


def _load_default_weights() -> dict:
    with resources.files(__package__).joinpath("geometric_weights.json").open(encoding="utf-8") as f:
        return json.load(f)


class GeometricBoundaryDetector:
    """Boundary probability from colour gradients, depth discontinuities and normal changes.

    Parameters
    ----------
    weights : dict, optional
        ``{"features": [...], "weights": [...], "bias": b}``, optionally with ``"discontinuity"``:
        the same for the depth and normal cues alone (:meth:`discontinuity_probability`); defaults
        to the weights fitted on the synthetic scenes (``geometric_weights.json``).

    Attributes
    ----------
    objectness_scale : float
        Its calibration of Eq. 7: :data:`~scenecut3d.boundary.DEFAULT_OBJECTNESS_SCALE`.

    Examples
    --------
    >>> from scenecut3d.synthetic import default_scene
    >>> from scenecut3d.geometry import estimate_normals
    >>> frame = default_scene().frame()
    >>> normals, _ = estimate_normals(frame)
    >>> bmap = GeometricBoundaryDetector()(frame, normals)
    >>> bmap.strength.shape == frame.shape
    True
    """

    objectness_scale = DEFAULT_OBJECTNESS_SCALE

    def __init__(self, weights: dict | None = None):
        weights = _load_default_weights() if weights is None else weights
        if list(weights.get("features", [])) != list(CUE_NAMES):
            raise ValueError(f"boundary weights must be for the features {list(CUE_NAMES)}, got {weights.get('features')}")
        self.weights = np.asarray(weights["weights"], dtype=np.float32)
        self.bias = np.float32(weights["bias"])
        if self.weights.shape != (len(CUE_NAMES),):
            raise ValueError(f"expected {len(CUE_NAMES)} boundary weights, got {self.weights.shape}")
        discontinuity = weights.get("discontinuity") or _load_default_weights()["discontinuity"]
        if list(discontinuity.get("features", [])) != list(GEOMETRIC_CUE_NAMES) or len(discontinuity["weights"]) != len(GEOMETRIC_CUE_NAMES):
            raise ValueError(f"discontinuity weights must be for the features {list(GEOMETRIC_CUE_NAMES)}")
        self.discontinuity_weights = np.asarray(discontinuity["weights"], dtype=np.float32)
        self.discontinuity_bias = np.float32(discontinuity["bias"])

    def __call__(self, frame: Frame, normals: np.ndarray) -> BoundaryMap:
        cues = boundary_cues(frame, normals)
        logit = cue_features(cues) @ self.weights + self.bias
        strength = 1.0 / (1.0 + np.exp(-logit))
        return BoundaryMap(strength, orientation_of(strength), cues)

    def discontinuity_probability(self, frame: Frame, normals: np.ndarray) -> tuple[np.ndarray, dict]:
        """Boundary probability from the depth and normal cues alone, and those cues.

        What a learned colour model is fused with: depth jumps, depth holes and normal bends are
        instance borders whatever the colour does. A logistic model of its own on these cues
        (``"discontinuity"`` in the weights), rescaled so that a pixel without any of them gets 0:
        ``(p - p0) / (1 - p0)``, ``p0 = sigmoid(bias)``.
        """
        cues = geometric_cues(frame, normals)
        logit = cue_features(cues, GEOMETRIC_CUE_NAMES) @ self.discontinuity_weights + self.discontinuity_bias
        p = 1.0 / (1.0 + np.exp(-logit))
        p0 = 1.0 / (1.0 + np.exp(-self.discontinuity_bias))
        return np.clip((p - p0) / (1.0 - p0), 0.0, 1.0).astype(np.float32), cues
