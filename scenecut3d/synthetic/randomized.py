"""Domain-randomised training frames for the learned boundary detector.

Each frame is a :func:`~scenecut3d.synthetic.generate_scene` room seen by a randomly
chosen camera (Kinect, NYU-cropped Kinect, RealSense D4xx at 640×480 or 848×480, a 320×240
stream; focal length and principal point jittered), then post-processed image-space:

* colour: instances re-textured (procedural noise, stripes, checkers, wood grain, and crops of
  the images that ship in ``skimage.data``) under the rendered shading; exposure, gamma, white
  balance, vignetting and a smooth illumination field; specular highlights; sensor noise,
  defocus or motion blur; JPEG compression (``cv2.imencode``);
* depth, one of: the generator's Kinect model (axial noise, disparity quantisation, dropout,
  projector shadows), a RealSense-like stereo model (noise growing with z², occlusion bands on
  the left of near objects, flying pixels at depth edges, speckle holes), NYU-style filled depth
  (Kinect holes inpainted with ``cv2.inpaint``) or clean depth with mild noise; then random
  extra holes, a range cut-off, a colour-to-depth misregistration of up to 2 px, millimetres.

:func:`training_sample` reduces the frame to the pipeline's working resolution exactly as
:class:`~scenecut3d.SceneCut` does (``Frame.reduced``, PCL normals of the reduced frame) and
marks the ground-truth boundary: every pixel with a 4-neighbour of another instance (objects
and each plane, both sides of the border).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from importlib import resources

import cv2
import numpy as np

from ..config import SceneCutConfig
from ..frame import Frame, Intrinsics, reduction_factor
from ..geometry import estimate_normals
from ..labels import label_borders
from .scenes import SyntheticScene, generate_scene
from .sensors import filled_depth, stereo_depth

__all__ = ["TrainingSample", "randomized_scene", "training_sample", "border_target", "texture_images"]

# (name, width, height, focal range px, probability)
_CAMERAS = (
    ("kinect", 640, 480, (510.0, 590.0), 0.35),
    ("nyu", 640, 480, (505.0, 535.0), 0.2),
    ("realsense", 640, 480, (590.0, 640.0), 0.25),
    ("realsense_wide", 848, 480, (410.0, 440.0), 0.1),
    ("qvga", 320, 240, (255.0, 300.0), 0.1),
)
_DEPTH_MODELS = ("kinect", "realsense", "nyu_filled", "clean")
_HALF_RES_P = 0.7  # probability of rendering a ≥ 640-wide camera at half its resolution
_IMAGE_FILES = ("astronaut.png", "brick.png", "camera.png", "chelsea.png", "coffee.png", "coins.png",
                "color.png", "grass.png", "gravel.png", "hubble_deep_field.jpg", "ihc.png", "moon.png",
                "motorcycle_left.png", "page.png", "retina.jpg", "rocket.jpg", "text.png")


@dataclass(eq=False)
class TrainingSample:
    """One randomised frame at the pipeline's working resolution, with its boundary target.

    Attributes
    ----------
    color : (h, w, 3) uint8
    depth : (h, w) float32
        Metres, 0 where invalid (whole millimetres, as a 16-bit sensor image gives them).
    intrinsics : Intrinsics
        Of the reduced frame.
    normals : (h, w, 3) float32
        PCL normals of the reduced frame, NaN where undefined (as the pipeline computes them).
    instances : (h, w) int32
        Ground-truth instances, 0 = void.
    camera, depth_model : str
        Which camera and depth model were drawn.
    """

    color: np.ndarray
    depth: np.ndarray
    intrinsics: Intrinsics
    normals: np.ndarray
    instances: np.ndarray
    camera: str
    depth_model: str

    def frame(self) -> Frame:
        """The reduced frame as the pipeline's boundary detector receives it."""
        return Frame.from_arrays(self.color, self.depth, self.intrinsics, depth_scale=1.0)

    @property
    def target(self) -> np.ndarray:
        """(h, w) bool boundary target: both sides of every border between two instances."""
        return border_target(self.instances)


def border_target(instances: np.ndarray) -> np.ndarray:
    """The boundary model's target: pixels with a 4-neighbour of another non-void instance
    (:func:`scenecut3d.labels.label_borders`, both sides, 0 void)."""
    return label_borders(instances, void=0, both_sides=True)


@functools.lru_cache(maxsize=1)
def texture_images() -> tuple[np.ndarray, ...]:
    """The RGB float32 [0, 1] images of ``skimage.data`` that are installed with scikit-image (no download)."""
    images = []
    try:
        folder = resources.files("skimage.data")
    except ModuleNotFoundError as e:
        raise ImportError("the randomised frames' photographic textures come with scikit-image: "
                          "pip install 'scenecut3d[train]'") from e
    for name in _IMAGE_FILES:
        path = folder.joinpath(name)
        if not path.is_file():
            continue
        image = cv2.imdecode(np.frombuffer(path.read_bytes(), np.uint8), cv2.IMREAD_COLOR)
        if image is None or min(image.shape[:2]) < 64:
            continue
        images.append(cv2.cvtColor(image, cv2.COLOR_BGR2RGB).astype(np.float32) / 255)
    return tuple(images)


# ------------------------------------------------------------------------------------------------
# Camera


def _draw_camera(rng) -> tuple[str, Intrinsics, tuple[int, int, int, int]]:
    """A camera name, its intrinsics for rendering, and the (top, bottom, left, right) crop applied afterwards."""
    p = np.array([c[4] for c in _CAMERAS])
    name, w, h, (f0, f1), _ = _CAMERAS[rng.choice(len(_CAMERAS), p=p / p.sum())]
    f = rng.uniform(f0, f1)
    fy = f * rng.uniform(0.995, 1.005)
    cx = (w - 1) / 2 + rng.uniform(-0.03, 0.03) * w
    cy = (h - 1) / 2 + rng.uniform(-0.03, 0.03) * h
    crop = (0, 0, 0, 0)
    if name == "nyu":  # NYU's labelled frames drop the margin without depth: about 560×425 remain
        crop = tuple(int(v) for v in (rng.integers(35, 50), rng.integers(5, 20), rng.integers(30, 45), rng.integers(30, 45)))
    return name, Intrinsics(w, h, f, fy, cx, cy), crop


def _crop(scene: SyntheticScene, crop) -> SyntheticScene:
    top, bottom, left, right = crop
    if not any(crop):
        return scene
    h, w = scene.instances.shape
    rows, cols = slice(top, h - bottom), slice(left, w - right)
    k = scene.intrinsics
    intr = Intrinsics(w - left - right, h - top - bottom, k.fx, k.fy, k.cx - left, k.cy - top)
    return SyntheticScene(scene.color[rows, cols].copy(), scene.depth[rows, cols].copy(), intr,
                          scene.instances[rows, cols].copy(), scene.kinds, scene.names, scene.planes, scene.pose,
                          scene.clean_depth[rows, cols].copy())


# ------------------------------------------------------------------------------------------------
# Colour


def _masked_blur(values: np.ndarray, mask: np.ndarray, sigma: float) -> np.ndarray:
    m = mask.astype(np.float32)
    num = cv2.GaussianBlur(values * m, (0, 0), sigma)
    den = cv2.GaussianBlur(m, (0, 0), sigma)
    return num / np.maximum(den, 1e-4)


def _procedural_texture(rng, shape) -> np.ndarray:
    """An (h, w, 3) float32 albedo in [0, 1]: noise, stripes, checker or wood grain, random colours and scale."""
    h, w = shape
    kind = rng.choice(("noise", "stripes", "checker", "wood"))
    c1 = rng.uniform(0.05, 1.0, 3).astype(np.float32)
    c2 = np.clip(c1 * rng.uniform(0.3, 0.8), 0, 1) if rng.random() < 0.6 else rng.uniform(0.05, 1.0, 3).astype(np.float32)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    angle = rng.uniform(0, np.pi)
    along = xx * math.cos(angle) + yy * math.sin(angle)
    period = rng.uniform(3.0, 40.0)
    if kind == "noise":
        small = rng.random((max(2, int(h / period) + 2), max(2, int(w / period) + 2))).astype(np.float32)
        s = cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)
    elif kind == "stripes":
        s = (np.sin(2 * np.pi * along / period) > rng.uniform(-0.5, 0.5)).astype(np.float32)
    elif kind == "checker":
        across = -xx * math.sin(angle) + yy * math.cos(angle)
        s = ((np.floor(along / period) + np.floor(across / period)) % 2).astype(np.float32)
    else:
        warp = rng.random((max(2, h // 24 + 2), max(2, w // 24 + 2))).astype(np.float32)
        warp = cv2.resize(warp, (w, h), interpolation=cv2.INTER_CUBIC) * rng.uniform(2.0, 8.0)
        t = along / period + warp
        s = (t - np.floor(t)) ** rng.uniform(0.5, 3.0)
    s = np.clip(s, 0, 1)[..., None]
    return c1 * (1 - s) + c2 * s


def _image_texture(rng, shape) -> np.ndarray:
    """An (h, w, 3) crop of a ``skimage.data`` image, randomly scaled, rotated, recoloured."""
    h, w = shape
    images = texture_images()
    image = images[rng.integers(len(images))]
    scale = rng.uniform(0.4, 2.0)
    angle = rng.uniform(-180, 180)
    ih, iw = image.shape[:2]
    centre = (rng.uniform(0, iw), rng.uniform(0, ih))
    m = cv2.getRotationMatrix2D(centre, angle, scale)
    m[:, 2] += (w / 2 - centre[0], h / 2 - centre[1])
    out = cv2.warpAffine(image, m, (w, h), borderMode=cv2.BORDER_REFLECT)
    if rng.random() < 0.5:
        out = out[..., rng.permutation(3)]
    return np.clip(out * rng.uniform(0.6, 1.3, 3).astype(np.float32), 0, 1)


def _retexture(rng, color: np.ndarray, instances: np.ndarray) -> np.ndarray:
    """Give some instances a new albedo under their rendered shading (the original's smoothed luminance)."""
    out = color.copy()
    lum = color.mean(axis=2)
    p = rng.uniform(0.15, 0.6)
    for inst in np.unique(instances):
        if inst == 0 or rng.random() >= p:
            continue
        mask = instances == inst
        rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
        if len(rows) < 3 or len(cols) < 3:
            continue
        box = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
        m = mask[box]
        shading = _masked_blur(lum[box], m, rng.uniform(3.0, 10.0))
        shape = m.shape
        albedo = _image_texture(rng, shape) if rng.random() < 0.45 else _procedural_texture(rng, shape)
        level = max(float(albedo[m].mean()), 0.05)
        new = albedo * (shading / level * rng.uniform(0.7, 1.2))[..., None]
        out[box][m] = new[m]
    return out


def _lighting(rng, color: np.ndarray, instances: np.ndarray) -> np.ndarray:
    """Exposure, white balance, gamma, vignetting, a smooth illumination field and specular highlights."""
    h, w = instances.shape
    out = color * np.float32(rng.uniform(0.55, 1.5)) * rng.uniform(0.85, 1.15, 3).astype(np.float32)
    field = cv2.resize(rng.random((3, 4)).astype(np.float32), (w, h), interpolation=cv2.INTER_CUBIC)
    out *= (1 + rng.uniform(0.0, 0.6) * (field - 0.5))[..., None]
    if rng.random() < 0.5:
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        r2 = ((xx - w / 2) ** 2 + (yy - h / 2) ** 2) / (0.25 * (w * w + h * h))
        out *= (1 - rng.uniform(0.1, 0.45) * r2)[..., None]
    ids = np.unique(instances)
    ids = ids[ids > 0]
    for _ in range(int(rng.integers(0, 6))):
        inst = ids[rng.integers(len(ids))]
        vs, us = np.nonzero(instances == inst)
        k = rng.integers(len(vs))
        radius = rng.uniform(1.5, 0.04 * w)
        x0, x1 = max(0, int(us[k] - 3 * radius)), min(w, int(us[k] + 3 * radius) + 1)
        y0, y1 = max(0, int(vs[k] - 3 * radius)), min(h, int(vs[k] + 3 * radius) + 1)
        yy, xx = np.mgrid[y0:y1, x0:x1].astype(np.float32)
        blob = np.exp(-((xx - us[k]) ** 2 + (yy - vs[k]) ** 2 * rng.uniform(0.3, 3.0)) / (2 * radius * radius))
        blob *= instances[y0:y1, x0:x1] == inst
        out[y0:y1, x0:x1] += (rng.uniform(0.3, 1.2) * blob)[..., None]
    out = np.clip(out, 0, 1) ** np.float32(rng.uniform(0.7, 1.4))
    return out


def _sensor(rng, color: np.ndarray) -> np.ndarray:
    """Blur, shot and read noise, 8-bit quantisation and JPEG artefacts; returns uint8."""
    choice = rng.random()
    if choice < 0.35:
        color = cv2.GaussianBlur(color, (0, 0), rng.uniform(0.4, 1.6))
    elif choice < 0.5:
        length = int(rng.integers(3, 9))
        kernel = np.zeros((length, length), np.float32)
        kernel[length // 2, :] = 1 / length
        rot = cv2.getRotationMatrix2D(((length - 1) / 2, (length - 1) / 2), rng.uniform(0, 180), 1.0)
        kernel = cv2.warpAffine(kernel, rot, (length, length))
        color = cv2.filter2D(color, -1, kernel / max(kernel.sum(), 1e-6))
    read, shot = rng.uniform(0.0, 0.025), rng.uniform(0.0, 0.03)
    sigma = np.sqrt(read * read + shot * shot * color)
    color = color + sigma * rng.standard_normal(color.shape, dtype=np.float32)
    color8 = np.clip(np.rint(color * 255), 0, 255).astype(np.uint8)
    if rng.random() < 0.6:
        ok, data = cv2.imencode(".jpg", color8[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, int(rng.integers(35, 96))])
        color8 = cv2.imdecode(data, cv2.IMREAD_COLOR)[..., ::-1]
    return np.ascontiguousarray(color8)


# ------------------------------------------------------------------------------------------------
# Depth


def _depth(rng, scene: SyntheticScene, model: str) -> np.ndarray:
    """The sensor depth in metres (0 = invalid) under ``model``, plus extra holes, range cut-off and misregistration."""
    if model == "kinect":
        depth = scene.depth.astype(np.float64)
    elif model == "realsense":
        depth = stereo_depth(rng, scene)
    elif model == "nyu_filled":
        depth = filled_depth(rng, scene).astype(np.float64)
    else:
        z = scene.clean_depth.astype(np.float64)
        depth = z + rng.uniform(0.0, 0.003) * z * z * rng.standard_normal(z.shape)
    h, w = depth.shape
    if model != "nyu_filled" and rng.random() < 0.5:
        field = cv2.GaussianBlur(rng.standard_normal((h, w)).astype(np.float32), (0, 0), rng.uniform(1.0, 6.0) * w / 640)
        depth[field > rng.uniform(2.0, 3.0) * field.std()] = 0.0
    far = rng.uniform(3.5, 10.0)
    depth[depth > far] = 0.0
    if rng.random() < 0.7:
        shift = np.float32([[1, 0, rng.uniform(-2, 2)], [0, 1, rng.uniform(-2, 2)]])
        depth = cv2.warpAffine(depth.astype(np.float32), shift, (w, h), flags=cv2.INTER_NEAREST)
    return np.round(np.maximum(depth, 0.0) * 1000.0) / 1000.0


# ------------------------------------------------------------------------------------------------
# Public


def randomized_scene(seed: int, depth_model: str | None = None) -> tuple[SyntheticScene, str, str]:
    """One domain-randomised frame at its camera's full resolution.

    Parameters
    ----------
    seed : int
        Seed of everything (the room layout, the camera, every randomisation).
    depth_model : {"kinect", "realsense", "nyu_filled", "clean"}, optional
        Forces a depth model; drawn at random (0.35, 0.3, 0.25, 0.1) by default.

    Returns
    -------
    scene : SyntheticScene
        ``color`` and ``depth`` randomised; ``clean_depth``, ``instances`` and the metadata as generated.
    camera, depth_model : str
    """
    if depth_model is not None and depth_model not in _DEPTH_MODELS:
        raise ValueError(f"depth_model must be one of {_DEPTH_MODELS}, got {depth_model!r}")
    rng = np.random.default_rng([int(seed), 0xD0A1])
    camera, intrinsics, crop = _draw_camera(rng)
    if intrinsics.width >= 640 and rng.random() < _HALF_RES_P:
        # rendered directly at the working resolution (4× cheaper): the pipeline's factor is then 1
        k = intrinsics
        intrinsics = Intrinsics(k.width // 2, k.height // 2, k.fx / 2, k.fy / 2, (k.cx - 0.5) / 2, (k.cy - 0.5) / 2)
        crop = tuple(v // 2 for v in crop)
        camera += "/2"
    n_objects = int(rng.integers(2, 13))
    scene = _crop(generate_scene(int(seed), intrinsics=intrinsics, n_objects=n_objects, relaxed_camera=True), crop)
    if depth_model is None:
        depth_model = _DEPTH_MODELS[rng.choice(len(_DEPTH_MODELS), p=[0.35, 0.3, 0.25, 0.1])]
    color = scene.color.astype(np.float32) / 255
    color = _retexture(rng, color, scene.instances)
    color = _lighting(rng, color, scene.instances)
    scene.color = _sensor(rng, color)
    scene.depth = _depth(rng, scene, depth_model).astype(np.float32)
    return scene, camera, depth_model


def training_sample(seed: int, config: SceneCutConfig | None = None, depth_model: str | None = None) -> TrainingSample:
    """A :func:`randomized_scene` reduced to the working resolution, with the pipeline's normals.

    Parameters
    ----------
    seed : int
    config : SceneCutConfig, optional
        Supplies ``working_max_pixels`` and the normal estimation parameters.
    depth_model : str, optional
        See :func:`randomized_scene`.

    Returns
    -------
    TrainingSample
    """
    config = config or SceneCutConfig()
    scene, camera, model = randomized_scene(seed, depth_model)
    frame = scene.frame()
    factor = reduction_factor(frame.shape, config.working_max_pixels)
    work = frame.reduced(factor)
    normals, _ = estimate_normals(work.xyz, max_depth_change_factor=config.max_depth_change_factor,
                                  smoothing_size=config.normal_smoothing_size)
    depth = np.nan_to_num(work.depth, nan=0.0).astype(np.float32)
    return TrainingSample(work.color, depth, work.intrinsics, normals,
                          np.ascontiguousarray(scene.instances[::factor, ::factor]), camera, model)
