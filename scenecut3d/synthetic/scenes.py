"""Procedural indoor RGB-D scenes with exact ground truth, rendered with Open3D's ``RaycastingScene``.

Every scene is a closed room (floor, ceiling and four walls, each its own planar instance) with a
table whose top is a planar instance, sometimes a cabinet against a wall, loose objects of several
shapes on the floor and on the table (always including a pair of touching boxes when at least two
objects are requested), and flat pictures hanging a few millimetres in front of the walls. The
camera stands inside the room, 1.0–1.8 m high, pitched down 10–35° towards the table.

Rays go through the integer pixel coordinates ``(u, v)``, exactly as :func:`scenecut3d.frame.backproject`
inverts them, and the depth of every hit is recomputed in float64 from the plane of the triangle
hit, so the clean depth of a plane instance back-projects onto its plane equation to float32
precision. ``noise=True`` adds Kinect-like depth noise (axial noise, disparity quantisation, small
dropout blobs, projector shadows beside occluding edges, 0.4–8 m range) and mild colour noise.

Everything is deterministic by seed: the layout and the camera do not depend on the resolution
(for the default intrinsics) nor on ``noise``.
"""

from __future__ import annotations

import functools
import json
import os
from dataclasses import dataclass, replace

import numpy as np

from ..frame import Frame, Intrinsics
from ._camera import choose_camera
from ._layout import Layout
from ._render import Renderer, render

__all__ = ["SyntheticScene", "generate_scene", "default_scene", "write_scene", "SyntheticItem", "synthetic_dataset",
           "DEFAULT_SYNTHETIC_SEEDS"]


@dataclass(eq=False)
class SyntheticScene:
    """One rendered synthetic RGB-D frame and its ground truth.

    Attributes
    ----------
    color : (H, W, 3) uint8
        Shaded, textured colour image.
    depth : (H, W) float32
        Depth (z, metres) as the sensor gives it; 0 where there is no depth (dropout, projector
        shadow, out of the 0.4–8 m range, nothing hit). Equal to ``clean_depth`` when ``noise=False``.
    intrinsics : Intrinsics
        The pinhole camera.
    instances : (H, W) int32
        Ground-truth instance 1..N of every pixel (also where ``depth`` is a hole); 0 = void
        (no surface hit). Only instances visible in the frame are numbered, in creation order
        (floor, ceiling, walls, furniture, objects, pictures).
    kinds : dict[int, str]
        Instance id -> ``"plane"`` or ``"object"``.
    names : dict[int, str]
        Instance id -> unique name, e.g. ``"floor"``, ``"wall_2"``, ``"table_top"``, ``"box_3"``,
        ``"picture_1"``.
    planes : dict[int, (4,) float64]
        For every plane instance, ``(nx, ny, nz, d)`` with ``n . x + d = 0`` in the camera frame,
        ``|n| = 1`` and ``d > 0`` (the camera is on the positive side).
    pose : (4, 4) float64
        Camera-to-world transform (world: z up, floor at z = 0).
    clean_depth : (H, W) float32
        Noise-free depth in metres, 0 only where nothing is hit (no range limits applied).
    """

    color: np.ndarray
    depth: np.ndarray
    intrinsics: Intrinsics
    instances: np.ndarray
    kinds: dict
    names: dict
    planes: dict
    pose: np.ndarray
    clean_depth: np.ndarray

    def frame(self) -> Frame:
        """The scene as a :class:`~scenecut3d.frame.Frame` (from ``color`` and the sensor ``depth``)."""
        return Frame.from_arrays(self.color, self.depth, self.intrinsics, depth_scale=1.0)

    def copy(self) -> "SyntheticScene":
        """A deep copy (arrays and dicts)."""
        return replace(
            self,
            color=self.color.copy(),
            depth=self.depth.copy(),
            instances=self.instances.copy(),
            kinds=dict(self.kinds),
            names=dict(self.names),
            planes={k: v.copy() for k, v in self.planes.items()},
            pose=self.pose.copy(),
            clean_depth=self.clean_depth.copy(),
        )


def _default_intrinsics(width, height):
    f = 525.0 * width / 640.0
    return Intrinsics(width, height, f, f, (width - 1) / 2, (height - 1) / 2)


def generate_scene(
    seed: int = 0,
    width: int = 640,
    height: int = 480,
    intrinsics: Intrinsics | None = None,
    *,
    noise: bool = True,
    n_objects: int | None = None,
    relaxed_camera: bool = False,
) -> SyntheticScene:
    """Generate one synthetic indoor RGB-D frame with exact ground truth.

    Parameters
    ----------
    seed : int
        Seed of everything random; the same arguments give bit-identical arrays.
    width, height : int
        Image size, used when ``intrinsics`` is not given.
    intrinsics : Intrinsics, optional
        The camera; defaults to ``fx = fy = 525 * width / 640``, ``cx = (width - 1) / 2``,
        ``cy = (height - 1) / 2``. When given, it defines the image size.
    noise : bool
        Kinect-like depth noise and holes, and colour noise. ``False`` gives the clean depth
        and noise-free (still shaded) colour; the layout and camera are the same either way.
    n_objects : int, optional
        Number of loose objects to place (on the floor and the table); random 5–9 by default.
        From 2 on, two of them are a pair of touching boxes on the table. Objects that do not fit
        are dropped, so this is an upper bound.
    relaxed_camera : bool
        Accept the first camera pose that sees at least 5 % floor and 3 % table top, and almost
        nothing nearer than the sensor's 0.4 m, from the first layout variant (faster, more varied views; the touching
        boxes, pictures and walls may be out of view). ``False`` (default) applies every check
        listed in the notes.

    Returns
    -------
    SyntheticScene

    Notes
    -----
    Instance names (numbered per prefix from 1, in creation order; only visible instances are
    kept, so numbers may skip): planes ``floor``, ``ceiling``, ``wall_1``..``wall_4``,
    ``table_top`` (the top face only) and ``cabinet_top`` (only when the cabinet top is at least
    0.5 m²); objects ``table_base`` (legs or pedestal plus the slab's rim and underside),
    ``cabinet``, ``box_k``, ``cylinder_k``, ``sphere_k``, ``cone_k``, ``torus_k``, ``capsule_k``
    and ``picture_k`` (a quad 2–5 mm in front of a wall).

    The camera pose is rejection-sampled (on a coarse 80×60 ray grid, then over up to six layout
    variants of the same seed) so that the view shows the floor robustly fragmented, at least two
    walls, the table top, three loose objects, a picture, and the touching boxes' contact line
    from a non-grazing angle. If no candidate satisfies all of this (not seen in seeds 0–149 at
    640×480) the best candidate is used.
    """
    if intrinsics is None:
        intrinsics = _default_intrinsics(int(width), int(height))
    elif not isinstance(intrinsics, Intrinsics):
        raise TypeError(f"intrinsics must be an Intrinsics, got {type(intrinsics).__name__}")
    elif (width, height) not in ((640, 480), (intrinsics.width, intrinsics.height)):
        raise ValueError(
            f"width/height {width}×{height} disagree with the intrinsics {intrinsics.width}×{intrinsics.height}"
        )
    if n_objects is not None and n_objects < 0:
        raise ValueError(f"n_objects must be >= 0, got {n_objects}")
    seed = int(seed)
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    # a few layout variants in case no camera pose shows everything the tests rely on
    chosen, chosen_score = None, -1.0
    for variant in range(1 if relaxed_camera else 6):
        layout = Layout(seed, n_objects, variant)
        renderer = Renderer(layout)
        rot, origin, passed, score = choose_camera(layout, renderer, intrinsics, relaxed_camera)
        if passed:
            chosen = (layout, renderer, rot, origin)
            break
        if score > chosen_score:
            chosen, chosen_score = (layout, renderer, rot, origin), score
    layout, renderer, rot, origin = chosen
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rot, origin
    rng_noise = np.random.default_rng([seed, 0x4015E])
    color, depth, clean, inst_prov = render(layout, renderer, intrinsics, pose, bool(noise), rng_noise)

    # compact ids over the visible instances, in creation order
    visible = np.flatnonzero(np.bincount(inst_prov.ravel(), minlength=len(layout.b.kinds)))
    visible = visible[visible > 0]
    lut = np.zeros(len(layout.b.kinds), np.int32)
    lut[visible] = np.arange(1, len(visible) + 1, dtype=np.int32)
    instances = lut[inst_prov]
    kinds, names, planes = {}, {}, {}
    for new, old in enumerate(visible, start=1):
        kinds[new] = layout.b.kinds[old]
        names[new] = layout.b.names[old]
        wp = layout.b.world_planes[old]
        if wp is not None:
            n_c = rot.T @ wp[:3]
            d_c = float(wp[:3] @ origin + wp[3])
            plane = np.array([*n_c, d_c]) / np.linalg.norm(n_c)
            planes[new] = plane if d_c > 0 else -plane
    return SyntheticScene(color, depth, intrinsics, instances, kinds, names, planes, pose, clean)


@functools.lru_cache(maxsize=1)
def _default_scene_cached() -> SyntheticScene:
    return generate_scene(seed=0)


def default_scene() -> SyntheticScene:
    """The embedded demo scene, ``generate_scene(seed=0)`` at 640×480 (cached; returns a fresh copy)."""
    return _default_scene_cached().copy()


def write_scene(scene: SyntheticScene, folder, stem: str) -> dict:
    """Write a scene as image files plus a JSON sidecar.

    Files: ``{stem}_color.png`` (8-bit RGB), ``{stem}_depth.png`` (16-bit, millimetres, 0 = no
    depth), ``{stem}_labels.png`` (16-bit instance ids) and ``{stem}.json`` (``intrinsics``,
    ``depth_scale`` = 1000, ``kinds``, ``names``, ``planes``, ``pose``, and the file names).
    The folder is created if needed.

    Returns
    -------
    dict
        ``{"color", "depth", "labels", "json"}`` -> path (str).
    """
    from PIL import Image

    folder = os.fspath(folder)
    os.makedirs(folder, exist_ok=True)
    paths = {
        "color": os.path.join(folder, f"{stem}_color.png"),
        "depth": os.path.join(folder, f"{stem}_depth.png"),
        "labels": os.path.join(folder, f"{stem}_labels.png"),
        "json": os.path.join(folder, f"{stem}.json"),
    }
    if scene.instances.max() > 65535:
        raise ValueError("more than 65535 instances cannot be stored in a 16-bit label image")
    Image.fromarray(np.ascontiguousarray(scene.color, dtype=np.uint8)).save(paths["color"])
    depth_mm = np.round(np.nan_to_num(scene.depth.astype(np.float64), nan=0.0) * 1000.0)
    Image.fromarray(np.clip(depth_mm, 0, 65535).astype(np.uint16)).save(paths["depth"])
    Image.fromarray(scene.instances.astype(np.uint16)).save(paths["labels"])
    meta = {
        "intrinsics": scene.intrinsics.to_dict(),
        "depth_scale": 1000.0,
        "kinds": {str(k): v for k, v in scene.kinds.items()},
        "names": {str(k): v for k, v in scene.names.items()},
        "planes": {str(k): [float(x) for x in v] for k, v in scene.planes.items()},
        "pose": scene.pose.tolist(),
        "files": {k: os.path.basename(v) for k, v in paths.items() if k != "json"},
    }
    with open(paths["json"], "w", encoding="utf-8") as f:
        json.dump(meta, f, indent=1)
    return paths


#: The synthetic evaluation set of the benchmarks and the README: seeds 1000..1019 (disjoint from the
#: seeds the boundary weights are fitted on and from the tests' seed 0).
DEFAULT_SYNTHETIC_SEEDS = tuple(range(1000, 1020))


@functools.lru_cache(maxsize=2)
def _scene(seed: int, width: int, height: int, noise: bool) -> SyntheticScene:
    return generate_scene(seed, width, height, noise=noise)


@dataclass(frozen=True)
class SyntheticItem:
    """A generated scene as a dataset item (rendered on first use; the two most recent are cached)."""

    seed: int
    width: int = 640
    height: int = 480
    noise: bool = True

    @property
    def id(self) -> str:
        size = "" if (self.width, self.height) == (640, 480) else f"@{self.width}x{self.height}"
        return f"synthetic/{self.seed}{size}{'' if self.noise else '/clean'}"

    def scene(self) -> SyntheticScene:
        """The :class:`SyntheticScene` (shared cache: treat as read-only)."""
        return _scene(int(self.seed), int(self.width), int(self.height), bool(self.noise))

    def frame(self) -> Frame:
        return self.scene().frame()

    def ground_truth(self) -> np.ndarray:
        """(H, W) int32 instances, 0 = void (nothing hit)."""
        return self.scene().instances.copy()

    def kinds(self) -> dict[int, str]:
        return dict(self.scene().kinds)


def synthetic_dataset(seeds=DEFAULT_SYNTHETIC_SEEDS, width: int = 640, height: int = 480, *,
                      noise: bool = True) -> list[SyntheticItem]:
    """Generated scenes of the given seeds as items (``generate_scene(seed, width, height, noise=noise)``)."""
    seeds = [int(s) for s in seeds]
    if any(s < 0 for s in seeds):
        raise ValueError("seeds must be >= 0")
    return [SyntheticItem(s, int(width), int(height), bool(noise)) for s in seeds]
