"""Simulated depth sensors: what a Kinect, a RealSense-type stereo camera and NYU's filled depth
make of a rendered scene's exact depth.

The Kinect model is :mod:`scenecut3d.sensor`'s (axial noise, disparity quantisation, range) plus
projector shadows and dropout blobs; the stereo model's noise grows with z², with occlusion bands
left of near surfaces, flying pixels at depth edges and speckle holes.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from .. import sensor

__all__ = ["kinect_depth", "stereo_depth", "filled_depth", "stereo_occlusion", "STEREO_BASELINE_M"]

#: Baseline (m) of the simulated RealSense-type stereo pair.
STEREO_BASELINE_M = 0.05


def kinect_depth(clean, hit, points, normals, occluded, projector, shape, rng, lifted):
    """Kinect depth (m, 0 = no depth) of the ``hit`` pixels of an exact depth image.

    Parameters
    ----------
    clean : (H·W,) float64
        Exact depth of every pixel.
    hit : (N,) int
        Flat indices of the pixels where a surface is hit.
    points, normals, lifted : (N, 3) float32
        The surface points hit, their normals (facing the camera) and the points lifted off
        their surface along the normal (the origins of shadow rays).
    occluded : callable
        ``occluded(points)`` -> (M,) bool: whether the segment from each point to the projector
        hits the scene.
    projector : (3,) float64
        The projector's position.
    shape : (int, int)
        (H, W).
    rng : numpy.random.Generator

    Returns
    -------
    (H, W) float64
    """
    h, w = shape
    z = clean[hit]
    zn = z + rng.standard_normal(len(z)) * sensor.axial_noise(z)
    fb = sensor.DISPARITY_FOCAL_PX * sensor.BASELINE_M
    step = sensor.DISPARITY_STEP_PX
    disp = np.round(fb / np.maximum(zn, 1e-3) / step) * step
    zq = fb / np.maximum(disp, 1e-9)
    # projector shadow: the projector does not see the point
    facing = np.flatnonzero(np.einsum("ij,ij->i", normals, projector.astype(np.float32) - points) > 0)
    lit = np.zeros(len(z), bool)
    lit[facing] = ~occluded(lifted[facing])
    near, far = sensor.RANGE_M
    valid = lit & (disp > 0) & (zq >= near) & (zq <= far)
    depth = np.zeros(h * w)
    depth[hit] = np.where(valid, zq, 0.0)
    depth = depth.reshape(h, w)
    # dropout in small blobs: the upper 1 % of a smoothed Gaussian field
    from scipy.ndimage import gaussian_filter

    field = gaussian_filter(rng.standard_normal((h, w), dtype=np.float32), sigma=1.5 * w / 640.0, mode="wrap")
    depth[field > 2.326 * field.std()] = 0.0
    return depth


def stereo_occlusion(z: np.ndarray, fx: float, baseline: float) -> np.ndarray:
    """Pixels the second imager (``baseline`` m along +x) cannot see: left of nearer surfaces."""
    valid = z > 0
    disp = np.where(valid, fx * baseline / np.where(valid, z, 1.0), 0.0).astype(np.float32)
    span = int(min(96, math.ceil(disp.max() - disp[valid].min()))) if valid.any() else 0
    cover = np.full(z.shape, -np.inf, np.float32)
    for k in range(1, span + 1):
        np.maximum(cover[:, :-k], disp[:, k:] - k, out=cover[:, :-k])
    return valid & (cover > disp + 0.5)


def stereo_depth(rng, scene) -> np.ndarray:
    """RealSense-type stereo depth (m, 0 = invalid) of a scene's ``clean_depth``."""
    z = scene.clean_depth.astype(np.float64)
    valid = z > 0
    h, w = z.shape
    fx = scene.intrinsics.fx
    gain = rng.uniform(0.3, 1.5)
    # stereo noise grows with z²: σz = z² σd / (f b), σd ≈ 0.08 px subpixel disparity error
    sigma = z * z * 0.08 * gain / (fx * STEREO_BASELINE_M)
    low = cv2.resize(rng.standard_normal((h // 8 + 1, w // 8 + 1)).astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
    noisy = z + sigma * (0.3 * rng.standard_normal(z.shape) + 0.9 * low)
    depth = np.where(valid, noisy, 0.0)
    depth[stereo_occlusion(np.where(valid, z, 0.0), fx, STEREO_BASELINE_M)] = 0.0
    # flying pixels: a mix of the two sides at depth edges
    jump = np.zeros((h, w), bool)
    jump[:, 1:] |= np.abs(np.diff(z, axis=1)) > 0.04 * z[:, 1:]
    jump[:, :-1] |= jump[:, 1:].copy()
    fly = jump & (rng.random((h, w)) < rng.uniform(0.2, 0.7))
    mix = rng.random((h, w))
    right = np.roll(z, -1, axis=1)
    depth[fly] = (mix * z + (1 - mix) * right)[fly]
    # speckle holes, denser far away
    depth[rng.random((h, w)) < rng.uniform(0.0, 0.001) * (1 + z)] = 0.0
    return depth


def filled_depth(rng, scene) -> np.ndarray:
    """NYU-style depth: a scene's Kinect ``depth`` with its holes inpainted (``cv2.inpaint``), none off the surfaces."""
    depth = scene.depth.astype(np.float32)
    holes = (depth <= 0).astype(np.uint8)
    if not holes.any():
        return depth
    filled = cv2.inpaint(depth, holes, float(rng.uniform(2.0, 6.0)), cv2.INPAINT_TELEA)
    return np.where(scene.clean_depth > 0, filled, 0.0)
