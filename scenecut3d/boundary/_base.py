from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import cv2
import numpy as np

from ..frame import Frame

#: Eq. 7's objectness scale of a detector that has no calibration of its own: the hand-crafted
#: detector's (see ``SceneCutConfig.objectness_scale``).
DEFAULT_OBJECTNESS_SCALE = 0.25


@dataclass(eq=False)
class BoundaryMap:
    """A boundary probability map aligned with the frame's pixels.

    Attributes
    ----------
    strength : (H, W) float32 in [0, 1]
        Probability that a pixel lies on a boundary between two instances.
    orientation : (H, W) float32 in [0, π)
        Direction of the boundary's normal (the gradient direction across it), radians from the
        +u image axis; used by the oriented watershed.
    cues : dict of str to (H, W) arrays
        The detector's intermediate cue maps, kept for inspection.
    """

    strength: np.ndarray
    orientation: np.ndarray
    cues: dict = field(default_factory=dict)

    def __post_init__(self):
        s, o = np.asarray(self.strength), np.asarray(self.orientation)
        if s.ndim != 2 or o.shape != s.shape:
            raise ValueError(f"boundary strength and orientation must be H×W of one shape, got {s.shape} and {o.shape}")
        if not (np.isfinite(s).all() and np.isfinite(o).all()):
            raise ValueError("boundary maps must be finite")
        self.strength = np.clip(s, 0.0, 1.0).astype(np.float32, copy=False)
        self.orientation = _mod_pi(o)

    @property
    def shape(self) -> tuple[int, int]:
        return self.strength.shape


_PI32 = np.float32(np.pi)


def _mod_pi(o: np.ndarray) -> np.ndarray:
    """``np.mod(o, np.pi)`` as float32, bit for bit; for a float32 map within [-π, π] (an arctan2) without
    numpy's floor-modulo loop, which costs three times as much."""
    if o.dtype != np.float32 or o.size == 0 or not (o.min() >= -_PI32 and o.max() <= _PI32):
        return np.mod(o, np.pi).astype(np.float32, copy=False)
    # np.mod: fmod(o, π) = o here; a negative remainder gets π added; a zero one is +0.
    r = np.where(o < 0, o + _PI32, o)
    r += np.float32(0)  # -0 → +0
    r[o == _PI32] = 0
    return r


def nan_to_num_inplace(x: np.ndarray) -> np.ndarray:
    """``np.nan_to_num(x, copy=False, nan=0.0)``, in half its time when ``x`` holds no infinity."""
    if not np.issubdtype(x.dtype, np.inexact) or np.iscomplexobj(x):
        return np.nan_to_num(x, copy=False, nan=0.0)
    np.copyto(x, 0, where=np.isnan(x))
    if not np.isfinite(x).all():
        np.nan_to_num(x, copy=False, nan=0.0)
    return x


def orientation_of(strength: np.ndarray) -> np.ndarray:
    """Orientation of a boundary map's edges: the direction of its gradient after a σ = 1 px blur, radians."""
    smooth = cv2.GaussianBlur(np.asarray(strength, dtype=np.float32), (0, 0), 1.0)
    gx = cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=3)
    return np.arctan2(gy, gx)


@runtime_checkable
class BoundaryDetector(Protocol):
    """What the pipeline calls: ``detector(frame, normals) -> BoundaryMap``.

    ``frame`` is the frame at the pipeline's working resolution (``SceneCutConfig.working_max_pixels``)
    and ``normals`` its (H, W, 3) float32 normal map (NaN where undefined); the map returned must
    have the shape of that frame.

    A detector may carry its calibration of Eq. 7 as an ``objectness_scale`` attribute (f(R)
    grows with the contrast of the UCM levels its map produces); :class:`~scenecut3d.SceneCut`
    reads it once, and takes :data:`DEFAULT_OBJECTNESS_SCALE` from a detector without one.
    """

    def __call__(self, frame: Frame, normals: np.ndarray) -> BoundaryMap: ...
