"""HHA encoding of depth (Gupta, Girshick, Arbeláez and Malik, ECCV 2014).

Three 8-bit-range channels per pixel, computed from the frame's points and normals:

* **H**\\ orizontal disparity: ``310 / z`` with z in metres (the authors' ``31000 / z`` in cm);
* **H**\\ eight above the ground: centimetres above the lowest point of the frame along the
  gravity direction (the 0.5th percentile, so that one noisy point does not move the ground);
* **A**\\ ngle with gravity: the angle between the normal and "up", in degrees, plus 38 (the
  authors' ``angle + 128 - 90``: floor 38, walls 128, ceiling 218).

Each is clipped to [0, 255]; pixels without depth (or, for A, without a normal) are 0.

Gravity is estimated as in Gupta, Arbeláez and Malik (CVPR 2013): starting from the camera's up
axis, repeatedly take the normals within ``d`` degrees of parallel (floor, ceiling, table tops) and
within ``d`` of perpendicular (walls) to the current estimate, and choose the direction most
aligned with the first and most orthogonal to the second,
``g = argmin_{|g|=1} Σ_⊥ (nᵀg)² + Σ_∥ (1 - (nᵀg)²)``: the eigenvector of the smallest
eigenvalue of ``Σ_⊥ n nᵀ - Σ_∥ n nᵀ``; ``d`` is 45° for 5 rounds, then 15° for 5.
"""

from __future__ import annotations

import numpy as np

from ..frame import Frame, all_finite

__all__ = ["gravity_direction", "hha_encoding"]

_CAMERA_UP = np.array([0.0, -1.0, 0.0])  # image rows grow downwards: y points down
_ROUNDS = ((45.0, 5), (15.0, 5))
_GROUND_PERCENTILE = 0.5


def gravity_direction(normals: np.ndarray) -> np.ndarray:
    """The "up" direction in camera coordinates from a normal map (Gupta et al. 2013).

    Parameters
    ----------
    normals : (H, W, 3) float array
        Unit normals, NaN where undefined.

    Returns
    -------
    (3,) float64
        Unit vector pointing up (away from gravity); the camera's up axis ``(0, -1, 0)`` when
        the normals do not determine it (no normal near it, or too few).
    """
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    n = n[all_finite(n)]
    up = _CAMERA_UP.copy()
    if len(n) < 3:
        return up
    for degrees, rounds in _ROUNDS:
        near_parallel = np.cos(np.radians(degrees))
        near_perpendicular = np.sin(np.radians(degrees))
        for _ in range(rounds):
            cosine = np.abs(n @ up)
            parallel, perpendicular = n[cosine > near_parallel], n[cosine < near_perpendicular]
            if len(parallel) == 0:
                break
            scatter = perpendicular.T @ perpendicular - parallel.T @ parallel
            estimate = np.linalg.eigh(scatter)[1][:, 0]
            up = estimate if estimate @ up >= 0 else -estimate
    return up / np.linalg.norm(up)


def hha_encoding(frame: Frame, normals: np.ndarray, up: np.ndarray | None = None) -> np.ndarray:
    """The (H, W, 3) float32 HHA image of a frame, each channel in [0, 255] (see the module docstring).

    Parameters
    ----------
    frame : Frame
    normals : (H, W, 3) float array
        The frame's normals (NaN where undefined), e.g. from :func:`scenecut3d.geometry.estimate_normals`.
    up : (3,) array, optional
        The up direction in camera coordinates; estimated from ``normals`` by default.

    References
    ----------
    S. Gupta, R. Girshick, P. Arbeláez, J. Malik, "Learning Rich Features from RGB-D Images for
    Object Detection and Segmentation", ECCV 2014.

    Examples
    --------
    >>> from scenecut3d.synthetic import generate_scene
    >>> from scenecut3d.geometry import estimate_normals
    >>> frame = generate_scene(0, 160, 120).frame()
    >>> hha = hha_encoding(frame, estimate_normals(frame)[0])
    >>> hha.shape, float(hha.min()) >= 0, float(hha.max()) <= 255
    ((120, 160, 3), True, True)
    """
    normals = np.asarray(normals)
    if normals.shape != frame.xyz.shape:
        raise ValueError(f"normals must have the frame's shape {frame.xyz.shape}, got {normals.shape}")
    up = gravity_direction(normals) if up is None else np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
    valid = frame.valid
    hha = np.zeros(frame.shape + (3,), dtype=np.float32)
    if not valid.any():
        return hha
    z = frame.depth
    hha[..., 0] = np.where(valid, 310.0 / np.where(valid, z, 1.0), 0.0)
    height = frame.xyz @ up.astype(np.float32)
    ground = np.percentile(height[valid], _GROUND_PERCENTILE)
    hha[..., 1] = np.where(valid, (height - ground) * 100.0, 0.0)
    has_normal = all_finite(normals)
    cosine = np.clip(np.nan_to_num(normals, nan=0.0) @ up.astype(np.float32), -1.0, 1.0)
    hha[..., 2] = np.where(has_normal, np.degrees(np.arccos(cosine)) + 38.0, 0.0)
    return np.clip(hha, 0.0, 255.0, out=hha)
