"""Camera paths through one procedural room, with instance ids that hold across frames.

:func:`sequence` renders a short camera path around the table of a :func:`~scenecut3d.synthetic.generate_scene`
room: the first pose is the scene's own (so frame 0 equals ``generate_scene(seed)``'s view), the
next ones turn it about the vertical axis through the table centre, a few degrees per frame,
turning back where the camera would leave the room or enter furniture. Every frame's instance
image uses the same ids, numbered over the instances seen in any frame of the path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..frame import Intrinsics
from ._camera import choose_camera
from ._layout import Layout, dist_point_rect
from ._render import Renderer, render
from .scenes import SyntheticScene, _default_intrinsics

__all__ = ["SyntheticSequence", "sequence"]


@dataclass(eq=False)
class SyntheticSequence:
    """Frames of a camera path through one generated room, with exact instance ids.

    Attributes
    ----------
    scenes : list of SyntheticScene
        One per frame; ``scenes[k].instances`` holds the sequence's ids (the same instance has
        the same id in every frame), ``scenes[k].pose`` its camera-to-world pose.
    kinds, names : dict[int, str]
        Sequence id -> ``"plane"`` / ``"object"``, and -> name (``"floor"``, ``"box_2"``).
    seed : int
    """

    scenes: list
    kinds: dict
    names: dict
    seed: int
    _renderer: Renderer
    _lut: np.ndarray  # provisional (layout) id -> sequence id

    def __len__(self) -> int:
        return len(self.scenes)

    @property
    def frames(self) -> list:
        """The :class:`~scenecut3d.Frame` of every scene."""
        return [s.frame() for s in self.scenes]

    @property
    def poses(self) -> np.ndarray:
        """(N, 4, 4) camera-to-world poses (world: z up, floor at z = 0)."""
        return np.stack([s.pose for s in self.scenes])

    @property
    def instances(self) -> list:
        """The (H, W) int32 instance image of every frame (0 = nothing hit)."""
        return [s.instances for s in self.scenes]

    def instances_at(self, points, max_distance: float = 0.03) -> np.ndarray:
        """Sequence instance id of the room surface nearest to each world point (0 beyond ``max_distance`` m).

        Open3D's ``RaycastingScene.compute_closest_points`` on the room's triangles, for scoring 3-D maps.
        """
        o3d = self._renderer.o3d
        points = np.asarray(points, dtype=np.float32).reshape(-1, 3)
        if not len(points):
            return np.zeros(0, np.int32)
        closest = self._renderer.scene.compute_closest_points(o3d.core.Tensor(points))
        ids = self._lut[self._renderer.tri_inst[closest["primitive_ids"].numpy().astype(np.int64)]]
        far = np.linalg.norm(closest["points"].numpy() - points, axis=1) > max_distance
        ids[far] = 0
        return ids


def _rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _free(layout, position) -> bool:
    """Whether a camera at ``position`` stays 0.3 m inside the room and 0.35 m from the furniture."""
    lx, ly, _ = layout.room
    p2 = position[:2]
    if not (0.3 <= p2[0] <= lx - 0.3 and 0.3 <= p2[1] <= ly - 0.3):
        return False
    if any(dist_point_rect(p2, c, yaw, half) < 0.35 for c, yaw, half in layout.rects):
        return False
    return all(np.linalg.norm(p2 - c) >= r + 0.35 for c, r in layout.footprints)


def sequence(seed: int = 0, n_frames: int = 8, width: int = 640, height: int = 480,
             intrinsics: Intrinsics | None = None, *, noise: bool = True, n_objects: int | None = None,
             step_deg: float = 4.0) -> SyntheticSequence:
    """Render ``n_frames`` views of one generated room along a camera path around its table.

    Parameters
    ----------
    seed : int
        The room and first camera pose of :func:`~scenecut3d.synthetic.generate_scene` (its first
        layout variant whose camera check passes, as there); noise per frame from ``seed`` and the frame index.
    n_frames : int
        Number of frames (>= 1).
    width, height, intrinsics, noise, n_objects
        As :func:`~scenecut3d.synthetic.generate_scene`.
    step_deg : float
        Turn about the table's vertical axis between consecutive frames, in degrees.

    Returns
    -------
    SyntheticSequence

    Examples
    --------
    >>> from scenecut3d.synthetic import sequence
    >>> seq = sequence(0, n_frames=3, width=160, height=120)
    >>> len(seq), seq.poses.shape, seq.names[1]
    (3, (3, 4, 4), 'floor')
    """
    from .._validate import integer, number

    seed, n_frames = integer(seed, "seed"), integer(n_frames, "n_frames", minimum=1)
    step = math.radians(number(step_deg, "step_deg"))
    if intrinsics is None:
        intrinsics = _default_intrinsics(int(width), int(height))
    elif not isinstance(intrinsics, Intrinsics):
        raise TypeError(f"intrinsics must be an Intrinsics, got {type(intrinsics).__name__}")
    chosen = None
    for variant in range(6):
        layout = Layout(seed, n_objects, variant)
        renderer = Renderer(layout)
        rot, origin, passed, _ = choose_camera(layout, renderer, intrinsics)
        if passed or chosen is None:
            chosen = (layout, renderer, rot, origin)
        if passed:
            break
    layout, renderer, rot, origin = chosen
    centre = np.array([*layout.table["centre"], 0.0])

    # turn about the table's axis; reverse where the next pose is not free
    angles, angle, direction = [0.0], 0.0, 1.0
    for _ in range(n_frames - 1):
        for _ in range(2):
            candidate = angle + direction * step
            if _free(layout, centre + _rot_z(candidate) @ (origin - centre)):
                angle = candidate
                break
            direction = -direction
        angles.append(angle)

    provisional, poses = [], []
    for k, angle in enumerate(angles):
        turn = _rot_z(angle)
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = turn @ rot, centre + turn @ (origin - centre)
        color, depth, clean, inst = render(layout, renderer, intrinsics, pose, noise, np.random.default_rng([seed, 0x4015E, k]))
        provisional.append((color, depth, clean, inst))
        poses.append(pose)

    seen = np.zeros(len(layout.b.kinds), bool)
    for *_, inst in provisional:
        seen[np.unique(inst)] = True
    seen[0] = False
    visible = np.flatnonzero(seen)
    lut = np.zeros(len(layout.b.kinds), np.int32)
    lut[visible] = np.arange(1, len(visible) + 1, dtype=np.int32)
    kinds = {int(lut[v]): layout.b.kinds[v] for v in visible}
    names = {int(lut[v]): layout.b.names[v] for v in visible}
    scenes = []
    for (color, depth, clean, inst), pose in zip(provisional, poses):
        rot_k, origin_k = pose[:3, :3], pose[:3, 3]
        instances = lut[inst]
        planes = {}
        for v in np.unique(inst):
            wp = layout.b.world_planes[v] if v else None
            if wp is not None:
                n_c = rot_k.T @ wp[:3]
                d_c = float(wp[:3] @ origin_k + wp[3])
                plane = np.array([*n_c, d_c]) / np.linalg.norm(n_c)
                planes[int(lut[v])] = plane if d_c > 0 else -plane
        present = [int(i) for i in np.unique(instances) if i]
        scenes.append(SyntheticScene(color, depth, intrinsics, instances, {i: kinds[i] for i in present},
                                     {i: names[i] for i in present}, planes, pose, clean))
    return SyntheticSequence(scenes, kinds, names, seed, renderer, lut)
