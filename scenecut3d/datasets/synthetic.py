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
import math
import os
from dataclasses import dataclass, replace

import numpy as np

from ..frame import Frame, Intrinsics

__all__ = ["SyntheticScene", "generate_scene", "default_scene", "write_scene"]

# Kinect-like sensor model.
_SENSOR_FOCAL = 575.0  # px, of the disparity sensor (independent of the rendered resolution)
_SENSOR_BASELINE = 0.075  # m, projector offset along the camera's +x axis
_DISPARITY_STEP = 1.0 / 8.0  # px
_MIN_RANGE, _MAX_RANGE = 0.4, 8.0  # m
_DROPOUT_FRACTION = 0.01


def _axial_sigma(z):
    """Axial depth noise standard deviation (m) at depth ``z`` (m)."""
    return 0.0012 + 0.0019 * (z - 0.4) ** 2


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


# ------------------------------------------------------------------------------------------------
# Small geometry helpers


def _rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _quad(corner, e1, e2):
    """A parallelogram ``corner + a e1 + b e2``, a, b in [0, 1]: (verts, normals, tris)."""
    corner, e1, e2 = (np.asarray(x, dtype=float) for x in (corner, e1, e2))
    verts = np.array([corner, corner + e1, corner + e1 + e2, corner + e2])
    normal = _unit(np.cross(e1, e2))
    return verts, np.repeat(normal[None], 4, axis=0), np.array([[0, 1, 2], [0, 2, 3]])


def _box_faces(half):
    """The 6 faces of an axis-aligned box centred at the origin, outward normals.

    Returns a list of (verts, normals, tris) in the order -x, +x, -y, +y, -z, +z.
    """
    half = np.asarray(half, dtype=float)
    faces = []
    for axis in range(3):
        b, c = (axis + 1) % 3, (axis + 2) % 3
        for sign in (-1.0, 1.0):
            e1, e2 = np.zeros(3), np.zeros(3)
            e1[b], e2[c] = 2 * half[b], 2 * half[c]
            if sign < 0:
                e1, e2 = e2, e1
            corner = np.zeros(3)
            corner[axis] = sign * half[axis]
            corner[b], corner[c] = -half[b], -half[c]
            faces.append(_quad(corner, e1, e2))
    return faces


def _merge(parts):
    verts, normals, tris, offset = [], [], [], 0
    for v, n, t in parts:
        verts.append(v)
        normals.append(n)
        tris.append(t + offset)
        offset += len(v)
    return np.concatenate(verts), np.concatenate(normals), np.concatenate(tris)


def _box(dims):
    """A box of size ``dims`` resting on z = 0, centred on the z axis."""
    v, n, t = _merge(_box_faces(np.asarray(dims) / 2))
    return v + [0.0, 0.0, dims[2] / 2], n, t


def _disc(radius, z, up, segments):
    ang = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    ring = np.stack([radius * np.cos(ang), radius * np.sin(ang), np.full(segments, z)], axis=1)
    verts = np.vstack([[0.0, 0.0, z], ring])
    normal = np.array([0.0, 0.0, 1.0 if up else -1.0])
    k = np.arange(segments)
    tris = np.stack([np.zeros(segments, int), 1 + k, 1 + (k + 1) % segments], axis=1)
    return verts, np.repeat(normal[None], len(verts), axis=0), tris


def _cylinder(radius, height, segments=32):
    """Upright cylinder on z = 0 with caps; smooth side normals."""
    ang = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    c, s = np.cos(ang), np.sin(ang)
    ring = np.stack([radius * c, radius * s], axis=1)
    verts = np.vstack([np.c_[ring, np.zeros(segments)], np.c_[ring, np.full(segments, height)]])
    normals = np.vstack([np.c_[c, s, np.zeros(segments)]] * 2)
    k = np.arange(segments)
    k1 = (k + 1) % segments
    tris = np.vstack([np.stack([k, k1, segments + k1], 1), np.stack([k, segments + k1, segments + k], 1)])
    return _merge([(verts, normals, tris), _disc(radius, 0.0, False, segments), _disc(radius, height, True, segments)])


def _cone(radius, height, segments=32):
    """Upright cone on z = 0 with its base cap; smooth side normals."""
    ang = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    mid = ang + np.pi / segments
    slope = math.hypot(radius, height)
    ring = np.stack([radius * np.cos(ang), radius * np.sin(ang), np.zeros(segments)], axis=1)
    apex = np.tile([0.0, 0.0, height], (segments, 1))
    verts = np.vstack([ring, apex])
    nr = np.stack([np.cos(ang) * height, np.sin(ang) * height, np.full(segments, radius)], 1) / slope
    na = np.stack([np.cos(mid) * height, np.sin(mid) * height, np.full(segments, radius)], 1) / slope
    normals = np.vstack([nr, na])
    k = np.arange(segments)
    tris = np.stack([k, (k + 1) % segments, segments + k], axis=1)
    return _merge([(verts, normals, tris), _disc(radius, 0.0, False, segments)])


def _capsule(radius, length, rings=8, segments=32):
    """Capsule along z (a sphere when ``length == 0``), lowest point on z = 0; smooth normals."""
    lat = np.concatenate([np.linspace(0, np.pi / 2, rings + 1), np.linspace(np.pi / 2, np.pi, rings + 1)])
    shift = np.concatenate([np.full(rings + 1, length / 2), np.full(rings + 1, -length / 2)])
    lon = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    sl, cl = np.sin(lat)[:, None], np.cos(lat)[:, None]
    normals = np.stack([sl * np.cos(lon), sl * np.sin(lon), np.broadcast_to(cl, (len(lat), segments))], axis=2)
    verts = radius * normals + np.stack([0 * sl, 0 * sl, shift[:, None] + 0 * sl], axis=2)
    verts = verts.reshape(-1, 3) + [0.0, 0.0, radius + length / 2]
    normals = normals.reshape(-1, 3)
    i, j = np.meshgrid(np.arange(len(lat) - 1), np.arange(segments), indexing="ij")
    a, b = i * segments + j, i * segments + (j + 1) % segments
    c, d = a + segments, b + segments
    tris = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)])
    area = np.linalg.norm(np.cross(verts[tris[:, 1]] - verts[tris[:, 0]], verts[tris[:, 2]] - verts[tris[:, 0]]), axis=1)
    return verts, normals, tris[area > 1e-12]


def _torus(major, minor, segments=40, rings=16):
    """Torus lying flat on z = 0; smooth normals."""
    th = np.linspace(0, 2 * np.pi, segments, endpoint=False)[:, None]
    ph = np.linspace(0, 2 * np.pi, rings, endpoint=False)[None, :]
    normals = np.stack(np.broadcast_arrays(np.cos(ph) * np.cos(th), np.cos(ph) * np.sin(th), np.sin(ph)), axis=2)
    centre = np.stack(np.broadcast_arrays(major * np.cos(th), major * np.sin(th), 0 * ph), axis=2)
    verts = (centre + minor * normals).reshape(-1, 3) + [0.0, 0.0, minor]
    i, j = np.meshgrid(np.arange(segments), np.arange(rings), indexing="ij")
    a = i * rings + j
    b = ((i + 1) % segments) * rings + j
    c = ((i + 1) % segments) * rings + (j + 1) % rings
    d = i * rings + (j + 1) % rings
    tris = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return verts, normals.reshape(-1, 3), tris


def _lie_down(mesh):
    """Rotate an upright mesh about x so its axis is horizontal, resting on z = 0 (round cross-section)."""
    v, n, t = mesh
    rot = _rot_x(np.pi / 2)
    v = v @ rot.T
    v = v - [0.0, 0.0, v[:, 2].min()]
    v[:, 1] -= (v[:, 1].max() + v[:, 1].min()) / 2
    return v, n @ rot.T, t


def _circle_points(radius, count=12):
    ang = np.linspace(0, 2 * np.pi, count, endpoint=False)
    r = radius / math.cos(np.pi / count)
    return np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)


def _box_corners(sx, sy):
    return np.array([[-sx, -sy], [sx, -sy], [sx, sy], [-sx, sy]]) / 2


# ------------------------------------------------------------------------------------------------
# Colours


def _hsv(h, s, v):
    h = (h % 1.0) * 6
    i = int(h) % 6
    f = h - int(h)
    p, q, t = v * (1 - s), v * (1 - s * f), v * (1 - s * (1 - f))
    return np.array([(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)][i])


def _object_colour(rng, avoid=()):
    for _ in range(20):
        h = rng.random()
        if all(min(abs(h - a), 1 - abs(h - a)) > 0.18 for a in avoid):
            break
    return h, _hsv(h, rng.uniform(0.45, 0.9), rng.uniform(0.4, 0.92))


# ------------------------------------------------------------------------------------------------
# Scene description


class _Builder:
    """Accumulates triangles and per-instance metadata (ids are provisional, 1-based)."""

    def __init__(self):
        self.verts, self.normals, self.tris, self.tri_inst = [], [], [], []
        self.offset = 0
        self.kinds, self.names, self.world_planes, self.looks = [None], [None], [None], [None]
        self.counters = {}

    def new_instance(self, kind, name, look, plane=None):
        """Register an instance; a name ending in ``_`` gets the next number of that prefix (1-based)."""
        if name.endswith("_"):
            self.counters[name] = self.counters.get(name, 0) + 1
            name = f"{name}{self.counters[name]}"
        self.kinds.append(kind)
        self.names.append(name)
        self.world_planes.append(None if plane is None else np.asarray(plane, dtype=float))
        self.looks.append(look)
        return len(self.kinds) - 1

    def add(self, inst, mesh, rotation=None, translation=(0.0, 0.0, 0.0)):
        v, n, t = mesh
        if rotation is not None:
            v, n = v @ rotation.T, n @ rotation.T
        v = v + np.asarray(translation, dtype=float)
        self.verts.append(v)
        self.normals.append(n)
        self.tris.append(t + self.offset)
        self.tri_inst.append(np.full(len(t), inst, np.int32))
        self.offset += len(v)

    def arrays(self):
        return (
            np.concatenate(self.verts),
            np.concatenate(self.normals),
            np.concatenate(self.tris),
            np.concatenate(self.tri_inst),
        )


def _look(tex="plain", albedo=(0.5, 0.5, 0.5), c2=None, c3=None, freq=1.0, axis=(1.0, 0.0, 0.0), salt=0, frame=None):
    albedo = np.asarray(albedo, dtype=float)
    return {
        "tex": tex,
        "albedo": albedo,
        "c2": albedo * 0.6 if c2 is None else np.asarray(c2, dtype=float),
        "c3": albedo if c3 is None else np.asarray(c3, dtype=float),
        "freq": float(freq),
        "axis": _unit(axis),
        "salt": int(salt),
        "frame": frame,
    }


def _random_look(rng, colour, allow=("plain", "noise", "stripes", "checker")):
    tex = allow[rng.integers(len(allow))]
    axis = rng.normal(size=3)
    c2 = np.clip(colour * rng.uniform(0.45, 0.75), 0, 1) if rng.random() < 0.6 else _hsv(rng.random(), 0.6, 0.8)
    return _look(tex, colour, c2=c2, freq=rng.uniform(6, 14), axis=axis, salt=int(rng.integers(1 << 30)))


def _dist_point_rect(p, centre, yaw, half):
    """Distance from 2D point(s) to an oriented rectangle (0 inside)."""
    c, s = math.cos(yaw), math.sin(yaw)
    d = np.asarray(p, dtype=float) - centre
    local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
    q = np.maximum(np.abs(local) - half, 0.0)
    return float(np.hypot(q[0], q[1]))


def _shape_mesh(shape, size, rng):
    """Mesh of a loose object of the given max dimension, resting on z = 0 (local frame)
    plus its footprint radius and footprint polygon (2D points)."""
    if shape == "box":
        dims = size * rng.uniform(0.45, 1.0, 3)
        dims[rng.integers(3)] = size
        return _box(dims), 0.5 * math.hypot(dims[0], dims[1]), _box_corners(dims[0], dims[1])
    if shape == "cylinder":
        if rng.random() < 0.25:  # lying on its side
            r = size * rng.uniform(0.15, 0.3)
            mesh = _lie_down(_cylinder(r, size))
            return mesh, 0.5 * math.hypot(size, 2 * r), _box_corners(2 * r, size)
        h, r = size * rng.uniform(0.6, 1.0), size * rng.uniform(0.2, 0.5)
        return _cylinder(r, h), r, _circle_points(r)
    if shape == "sphere":
        r = size / 2
        return _capsule(r, 0.0), r, _circle_points(r)
    if shape == "cone":
        h, r = size * rng.uniform(0.6, 1.0), size * rng.uniform(0.25, 0.5)
        return _cone(r, h), r, _circle_points(r)
    if shape == "torus":
        minor = size / 2 * rng.uniform(0.2, 0.4)
        return _torus(size / 2 - minor, minor), size / 2, _circle_points(size / 2)
    if shape == "capsule":
        r = size * rng.uniform(0.15, 0.3)
        mesh = _capsule(r, size - 2 * r, rings=6)
        if rng.random() < 0.5:
            return _lie_down(mesh), size / 2, _box_corners(2 * r, size)
        return mesh, r, _circle_points(r)
    raise ValueError(shape)


_SHAPES = ("box", "cylinder", "sphere", "cone", "torus", "capsule")
_SHAPE_P = np.array([0.32, 0.22, 0.14, 0.12, 0.08, 0.12])


class _Layout:
    """Random room layout: the builder's geometry plus what the camera needs to know."""

    def __init__(self, seed, n_objects, variant=0):
        rng = np.random.default_rng([seed, 0x5CE7E, variant])
        self.seed, self.variant, self.rng = seed, variant, rng
        self.b = _Builder()
        lx, ly, hz = rng.uniform(3.0, 6.0), rng.uniform(3.0, 6.0), rng.uniform(2.4, 3.0)
        self.room = (lx, ly, hz)
        self._room(lx, ly, hz)
        self.footprints = []  # floor obstacles: (centre, radius)
        self.rects = []  # oriented rectangles on the floor: (centre, yaw, half)
        self._table()
        self._cabinet()
        if n_objects is None:
            n_objects = int(rng.integers(5, 10))
        self.loose, self.floor_objects = [], []
        self.pair = self.contact = None
        self._objects(int(n_objects))
        self._pictures()
        self._lights()

    # -- room ---------------------------------------------------------------------------------
    def _room(self, lx, ly, hz):
        b, rng = self.b, self.rng
        if rng.random() < 0.6:  # wood
            floor_look = _look("wood", _hsv(rng.uniform(0.05, 0.11), rng.uniform(0.35, 0.6), rng.uniform(0.45, 0.7)),
                               freq=rng.uniform(5, 9), axis=(1.0, 0.0, 0.0) if rng.random() < 0.5 else (0.0, 1.0, 0.0),
                               salt=int(rng.integers(1 << 30)))
        else:  # tiles
            base = _hsv(rng.random(), rng.uniform(0.0, 0.25), rng.uniform(0.45, 0.75))
            floor_look = _look("checker", base, c2=base * rng.uniform(0.7, 0.85), freq=rng.uniform(1.5, 3.0),
                               salt=int(rng.integers(1 << 30)))
        floor = b.new_instance("plane", "floor", floor_look, plane=(0, 0, 1, 0))
        b.add(floor, _quad((0, 0, 0), (lx, 0, 0), (0, ly, 0)))
        ceiling = b.new_instance("plane", "ceiling", _look("plain", _hsv(0.1, 0.02, 0.93)), plane=(0, 0, -1, hz))
        b.add(ceiling, _quad((0, 0, hz), (0, ly, 0), (lx, 0, 0)))
        hue = rng.random()
        walls = [  # (corner, e1, e2, plane)
            ((0, 0, 0), (0, ly, 0), (0, 0, hz), (1, 0, 0, 0)),
            ((lx, ly, 0), (0, -ly, 0), (0, 0, hz), (-1, 0, 0, lx)),
            ((lx, 0, 0), (-lx, 0, 0), (0, 0, hz), (0, 1, 0, 0)),
            ((0, ly, 0), (lx, 0, 0), (0, 0, hz), (0, -1, 0, ly)),
        ]
        self.walls = []
        for corner, e1, e2, plane in walls:
            colour = _hsv(hue + rng.uniform(-0.08, 0.08), rng.uniform(0.03, 0.16), rng.uniform(0.78, 0.95))
            tex = "noise" if rng.random() < 0.3 else "plain"
            look = _look(tex, colour, freq=rng.uniform(3, 8), salt=int(rng.integers(1 << 30)))
            wid = b.new_instance("plane", "wall_", look, plane=plane)
            b.add(wid, _quad(corner, e1, e2))
            self.walls.append((np.array(corner, float), np.array(e1, float), np.array(plane[:3], float)))

    # -- furniture ----------------------------------------------------------------------------
    def _table(self):
        b, rng = self.b, self.rng
        lx, ly, _ = self.room
        tx, ty = rng.uniform(0.8, 1.6), rng.uniform(0.6, 1.0)
        if tx * ty < 0.5:
            ty = 0.5 / tx
        th, tt = rng.uniform(0.70, 0.78), rng.uniform(0.03, 0.05)
        yaw = rng.uniform(-0.5, 0.5) + (np.pi / 2 if rng.random() < 0.5 else 0.0)
        radius = 0.5 * math.hypot(tx, ty)
        cx = rng.uniform(min(radius + 0.35, lx / 2), max(lx - radius - 0.35, lx / 2))
        cy = rng.uniform(min(radius + 0.35, ly / 2), max(ly - radius - 0.35, ly / 2))
        self.table = {"centre": np.array([cx, cy]), "yaw": yaw, "half": np.array([tx, ty]) / 2, "height": th}
        rot, pos = _rot_z(yaw), np.array([cx, cy, 0.0])
        wood = rng.random() < 0.6
        colour = _hsv(rng.uniform(0.05, 0.1), rng.uniform(0.4, 0.7), rng.uniform(0.3, 0.6)) if wood else \
            _hsv(rng.random(), rng.uniform(0.0, 0.3), rng.uniform(0.2, 0.9))
        top_look = _look("wood" if wood else "plain", colour, freq=rng.uniform(8, 14), salt=int(rng.integers(1 << 30)))
        top = b.new_instance("plane", "table_top", top_look, plane=(0, 0, 1, -th))
        base_look = _look("plain", np.clip(colour * rng.uniform(0.55, 0.8), 0, 1))
        base = b.new_instance("object", "table_base", base_look)
        faces = _box_faces([tx / 2, ty / 2, tt / 2])
        slab_pos = pos + rot @ [0.0, 0.0, th - tt / 2]
        b.add(top, faces[5], rot, slab_pos)
        b.add(base, _merge(faces[:5]), rot, slab_pos)
        if rng.random() < 0.75:  # four legs
            lw = rng.uniform(0.04, 0.07)
            inset = rng.uniform(0.03, 0.08)
            for sx in (-1, 1):
                for sy in (-1, 1):
                    p = [sx * (tx / 2 - inset - lw / 2), sy * (ty / 2 - inset - lw / 2), 0.0]
                    b.add(base, _box([lw, lw, th - tt]), rot, pos + rot @ p)
        else:  # pedestal
            r = rng.uniform(0.04, 0.08)
            b.add(base, _cylinder(r, th - tt - 0.03), None, pos + [0.0, 0.0, 0.03])
            b.add(base, _cylinder(min(0.45 * ty, rng.uniform(0.22, 0.32)), 0.03), None, pos)
        self.rects.append((self.table["centre"], yaw, self.table["half"]))

    def _cabinet(self):
        b, rng = self.b, self.rng
        lx, ly, _ = self.room
        if rng.random() >= 0.6:
            return
        w, dp, h = rng.uniform(0.5, 1.5), rng.uniform(0.35, 0.6), rng.uniform(0.5, 1.0)
        table = self.table
        for _ in range(30):
            wall = int(rng.integers(4))
            corner, e1, normal = self.walls[wall]
            length = np.linalg.norm(e1)
            if length < w + 0.3:
                continue
            along = rng.uniform(0.1 + w / 2, length - 0.1 - w / 2)
            gap = rng.uniform(0.01, 0.03)
            centre3 = corner + _unit(e1) * along + normal * (gap + dp / 2)
            centre = centre3[:2]
            yaw = math.atan2(e1[1], e1[0])
            half = np.array([w, dp]) / 2
            # keep the table (its circle) at least 0.35 m away
            if _dist_point_rect(table["centre"], centre, yaw, half) > np.linalg.norm(table["half"]) + 0.35:
                break
        else:
            return
        colour = _hsv(rng.random(), rng.uniform(0.05, 0.5), rng.uniform(0.3, 0.85))
        look = _random_look(rng, colour, ("plain", "wood", "noise"))
        rot = _rot_z(yaw)
        faces = _box_faces([w / 2, dp / 2, h / 2])
        pos = np.array([centre[0], centre[1], h / 2])
        body = b.new_instance("object", "cabinet", look)
        if w * dp >= 0.5:
            top = b.new_instance("plane", "cabinet_top", _look(look["tex"], np.clip(colour * 1.08, 0, 1), freq=look["freq"],
                                                                salt=look["salt"]), plane=(0, 0, 1, -h))
            b.add(top, faces[5], rot, pos)
            b.add(body, _merge(faces[:5]), rot, pos)
        else:
            b.add(body, _merge(faces), rot, pos)
        self.rects.append((centre, yaw, half))

    # -- loose objects ------------------------------------------------------------------------
    def _objects(self, n):
        b, rng = self.b, self.rng
        table = self.table
        on_table = []  # (centre_local, radius)
        n_pair = 2 if n >= 2 else 0
        rest = n - n_pair
        n_table = min(rest - (1 if rest >= 2 else 0), int(rng.integers(1, 4))) if rest > 0 else 0
        n_floor = n - n_pair - n_table

        def table_fits(points_local, centre_local, radius):
            if np.any(np.abs(points_local + centre_local) > table["half"] - 0.02):
                return False
            return all(np.linalg.norm(centre_local - c) > radius + r + 0.02 for c, r in on_table)

        tx, ty = 2 * table["half"]
        rot_t = _rot_z(table["yaw"])

        def world_of_table(local):
            return np.array([*(table["centre"] + rot_t[:2, :2] @ local), table["height"]])

        if n_pair:
            for _ in range(50):
                ax, bx = rng.uniform(0.08, min(0.3, 0.3 * tx), 2)
                ay, by = rng.uniform(0.08, min(0.35, 0.45 * ty), 2)
                az = rng.uniform(0.06, 0.22)  # one box lower than the other, so its top meets the other's side
                bz = az + rng.uniform(0.04, 0.2)
                if rng.random() < 0.5:
                    az, bz = bz, az
                off = rng.uniform(-1, 1) * ((ay + by) / 2 - 0.04)
                corners = np.vstack([_box_corners(ax, ay), _box_corners(bx, by) + [(ax + bx) / 2, off]])
                mid = (corners.max(0) + corners.min(0)) / 2
                corners -= mid
                yaw = rng.uniform(0, 2 * np.pi)
                pts = corners @ _rot_z(yaw)[:2, :2].T
                radius = float(np.linalg.norm(pts, axis=1).max())
                c = rng.uniform(-1, 1, 2) * np.maximum(table["half"] - 0.1, 0.0)
                if table_fits(pts, c, radius):
                    break
            else:
                n_pair = 0
            if n_pair:
                on_table.append((c, radius))
                rot = _rot_z(table["yaw"] + yaw)
                h1, colour1 = _object_colour(rng)
                h2, colour2 = _object_colour(rng, avoid=[h1])
                ids = []
                for dims, local, colour in (((ax, ay, az), -mid, colour1), ((bx, by, bz), [(ax + bx) / 2, off] - mid, colour2)):
                    inst = b.new_instance("object", "box_", _random_look(rng, colour))
                    p_local = c + _rot_z(yaw)[:2, :2] @ local
                    b.add(inst, _box(dims), rot, world_of_table(p_local))
                    ids.append(inst)
                self.pair = tuple(ids)
                self.loose.extend(ids)
                # the visible contact: top edge of the lower box along the shared face
                r2 = _rot_z(yaw)[:2, :2]
                y0, y1 = max(-ay / 2, off - by / 2), min(ay / 2, off + by / 2)
                ends = [world_of_table(c + r2 @ (np.array([ax / 2, y]) - mid)) for y in (y0, y1)]
                lower_a = az < bz
                toward = rot @ [-1.0 if lower_a else 1.0, 0.0, 0.0]
                z = table["height"] + min(az, bz)
                self.contact = {
                    "ends": [e + [0.0, 0.0, z - e[2]] for e in ends],
                    "toward_lower": toward,
                    "lower": ids[0] if lower_a else ids[1],
                    "upper": ids[1] if lower_a else ids[0],
                }

        hues = []
        for i in range(n_table + n_floor):
            floor = i >= n_table
            placed = False
            for _ in range(60):
                shape = _SHAPES[rng.choice(len(_SHAPES), p=_SHAPE_P)]
                size = math.exp(rng.uniform(math.log(0.15), math.log(1.0))) if floor else \
                    math.exp(rng.uniform(math.log(0.08), math.log(min(0.5, 0.8 * ty))))
                mesh, radius, pts = _shape_mesh(shape, size, rng)
                yaw = rng.uniform(0, 2 * np.pi)
                pts = pts @ _rot_z(yaw)[:2, :2].T
                if floor:
                    lx, ly, _ = self.room
                    if rng.random() < 0.7:  # most near the table, where the camera looks
                        ang, dist = rng.uniform(0, 2 * np.pi), rng.uniform(0.0, 1.3) + np.linalg.norm(table["half"])
                        c = table["centre"] + dist * np.array([math.cos(ang), math.sin(ang)])
                    else:
                        c = np.array([rng.uniform(0, lx), rng.uniform(0, ly)])
                    q = c + pts
                    if q.min() < 0.03 or q[:, 0].max() > lx - 0.03 or q[:, 1].max() > ly - 0.03:
                        continue
                    if any(_dist_point_rect(c, rc, ry, rh) < radius + 0.05 for rc, ry, rh in self.rects):
                        continue
                    if any(np.linalg.norm(c - fc) < radius + fr + 0.05 for fc, fr in self.footprints):
                        continue
                    self.footprints.append((c, radius))
                    pos, rot = np.array([c[0], c[1], 0.0]), _rot_z(yaw)
                else:
                    c = rng.uniform(-1, 1, 2) * table["half"]
                    if not table_fits(pts, c, radius):
                        continue
                    on_table.append((c, radius))
                    pos, rot = world_of_table(c), _rot_z(table["yaw"] + yaw)
                placed = True
                break
            if not placed:
                continue
            h, colour = _object_colour(rng, avoid=hues[-2:])
            hues.append(h)
            inst = b.new_instance("object", f"{shape}_", _random_look(rng, colour))
            b.add(inst, mesh, rot, pos)
            self.loose.append(inst)
            if floor:
                self.floor_objects.append(inst)

    # -- pictures -----------------------------------------------------------------------------
    def _pictures(self):
        b, rng = self.b, self.rng
        _, _, hz = self.room
        self.pictures = []
        for corner, e1, normal in self.walls:
            length = np.linalg.norm(e1)
            count = 2 if (length > 4.0 and rng.random() < 0.5) else 1
            if rng.random() < 0.1:
                count = 0
            for k in range(count):
                seg0, seg1 = length * k / count + 0.25, length * (k + 1) / count - 0.25
                w = rng.uniform(0.3, min(1.0, seg1 - seg0))
                ph = rng.uniform(0.3, 0.9)
                z0 = rng.uniform(1.05, max(1.05, min(1.7, hz - 0.15 - ph)))
                s0 = rng.uniform(seg0, seg1 - w)
                offset = rng.uniform(0.002, 0.005)
                u = _unit(e1)
                origin = corner + u * s0 + np.array([0.0, 0.0, z0]) + normal * offset
                ew, eh = u * w, np.array([0.0, 0.0, ph])
                h = rng.random()
                c1 = _hsv(h, rng.uniform(0.55, 0.95), rng.uniform(0.25, 0.8))
                c2 = _hsv(h + rng.uniform(0.25, 0.75), rng.uniform(0.55, 0.95), rng.uniform(0.2, 0.9))
                c3 = _hsv(h + rng.uniform(0.3, 0.7), rng.uniform(0.3, 0.9), rng.uniform(0.1, 0.95))
                tex = ("painting", "stripes", "checker")[rng.choice(3, p=[0.6, 0.2, 0.2])]
                border = None
                if rng.random() < 0.6:
                    border = (origin, u, w, ph, rng.uniform(0.015, 0.04), _hsv(rng.random(), rng.uniform(0, 0.5),
                                                                               rng.choice([0.12, 0.85])))
                look = _look(tex, c1, c2=c2, c3=c3, freq=rng.uniform(4, 12), axis=rng.normal(size=3),
                             salt=int(rng.integers(1 << 30)), frame=border)
                inst = b.new_instance("object", "picture_", look)
                # the quad faces into the room
                verts, normals, tris = _quad(origin, ew, eh)
                normals = np.repeat(normal[None], 4, axis=0)
                b.add(inst, (verts, normals, tris))
                self.pictures.append(inst)

    def _lights(self):
        rng = self.rng
        lx, ly, hz = self.room
        n = 1 if rng.random() < 0.4 else 2
        self.lights = []
        for i in range(n):
            pos = np.array([rng.uniform(0.25, 0.75) * lx, rng.uniform(0.25, 0.75) * ly, hz - rng.uniform(0.05, 0.3)])
            self.lights.append((pos, rng.uniform(0.7, 1.1) / n ** 0.5))
        self.ambient = rng.uniform(0.28, 0.4)


# ------------------------------------------------------------------------------------------------
# Rendering


class _Renderer:
    def __init__(self, layout):
        import open3d as o3d

        self.o3d = o3d
        verts, normals, tris, tri_inst = layout.b.arrays()
        self.tris, self.tri_inst = tris, tri_inst
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(
            o3d.core.Tensor(verts.astype(np.float32)), o3d.core.Tensor(tris.astype(np.uint32))
        )
        v0, v1, v2 = verts[tris[:, 0]], verts[tris[:, 1]], verts[tris[:, 2]]
        fn = np.cross(v1 - v0, v2 - v0)
        fn /= np.linalg.norm(fn, axis=1, keepdims=True)
        self.face_n = fn
        self.face_d = -np.einsum("ij,ij->i", fn, v0)
        self.face_n32 = fn.astype(np.float32)
        # per-triangle vertex normals, and which triangles are smooth (not flat-shaded)
        self.tri_normals = normals[tris].astype(np.float32)  # (T, 3, 3)
        self.smooth = np.abs(self.tri_normals - self.face_n32[:, None, :]).max(axis=(1, 2)) > 1e-4

    def cast(self, origin, dirs):
        """Cast (N, 3) float64 world directions from ``origin``.

        Returns (triangle index, -1 where nothing is hit), the exact float64 ray parameter (inf
        where nothing is hit; recomputed from the plane of the triangle hit) and the barycentric uv.
        """
        rays = np.empty((len(dirs), 6), np.float32)
        rays[:, :3] = origin
        rays[:, 3:] = dirs
        ans = self.scene.cast_rays(self.o3d.core.Tensor.from_numpy(rays))
        prim = ans["primitive_ids"].numpy().astype(np.int64)
        hit = np.isfinite(ans["t_hit"].numpy())
        prim[~hit] = -1
        t = np.full(len(dirs), np.inf)
        idx = prim[hit]
        n = self.face_n[idx]
        t[hit] = -(n @ origin + self.face_d[idx]) / np.einsum("ij,ij->i", n, dirs[hit])
        return prim, t, ans["primitive_uvs"].numpy()

    def occluded(self, origins, target):
        """Whether the segments from ``origins`` (N, 3) to the point ``target`` hit anything."""
        rays = np.empty((len(origins), 6), np.float32)
        rays[:, :3] = origins
        np.subtract(target, origins, out=rays[:, 3:], casting="unsafe")
        return self.scene.test_occlusions(self.o3d.core.Tensor.from_numpy(rays), tnear=0.0, tfar=0.999).numpy()


def _camera_rotation(yaw, pitch, roll):
    f = np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), -math.sin(pitch)])
    r = _unit([f[1], -f[0], 0.0])
    d = np.cross(f, r)
    c, s = math.cos(roll), math.sin(roll)
    r, d = c * r + s * d, -s * r + c * d
    return np.stack([r, d, f], axis=1)  # columns: camera x (right), y (down), z (forward)


def _field_of_view(intr):
    """Normalised image-plane extents (x0, x1, y0, y1) of the pixel area, rounded so that the default
    intrinsics give the same numbers at every resolution."""
    return (
        round(-(intr.cx + 0.5) / intr.fx, 6),
        round((intr.width - 0.5 - intr.cx) / intr.fx, 6),
        round(-(intr.cy + 0.5) / intr.fy, 6),
        round((intr.height - 0.5 - intr.cy) / intr.fy, 6),
    )


def _contact_visible(layout, renderer, fov, rot, origin):
    """Whether the contact line of the touching boxes is seen unoccluded from both boxes' sides."""
    contact = layout.contact
    p0, p1 = contact["ends"]
    seen = 0
    for a in np.linspace(0.15, 0.85, 5):
        p = p0 + a * (p1 - p0)
        points = np.array([p + 0.006 * contact["toward_lower"], p + [0.0, 0.0, 0.006]])
        cam = (points - origin) @ rot  # camera coordinates
        if (cam[:, 2] <= 0.1).any():
            continue
        x, y = cam[:, 0] / cam[:, 2], cam[:, 1] / cam[:, 2]
        x0, x1, y0, y1 = fov
        margin = 0.01 * (x1 - x0)
        if ((x < x0 + margin) | (x > x1 - margin) | (y < y0 + margin) | (y > y1 - margin)).any():
            continue
        # not grazing: the lower box's top and the upper box's side must both face the camera well
        view = _unit(origin - p)
        if view[2] < math.sin(math.radians(14)) or view @ contact["toward_lower"] < 0.25:
            continue
        dirs = cam / cam[:, 2:3]
        prim, t, _ = renderer.cast(origin, dirs @ rot.T)
        if (prim < 0).any():
            continue
        good = (renderer.tri_inst[prim] == [contact["lower"], contact["upper"]]) & (np.abs(t - cam[:, 2]) < 2e-3)
        seen += bool(good.all())
    return seen >= 2


def _fragmented(mask):
    """Whether a (coarse) region is robustly fragmented: split into several sizeable pieces even
    after closing gaps of 2 samples, or with a hole enclosed by a ring at least 3 samples thick.

    The margins make it very likely that the full-resolution region is fragmented as well.
    """
    from scipy import ndimage

    grown = ndimage.binary_dilation(mask)
    labels, count = ndimage.label(grown)
    if count > 1:
        sizes = np.bincount(labels[mask], minlength=count + 1)[1:]
        if np.sort(sizes)[-2] >= 10:
            return True
    core = ndimage.binary_erosion(mask, border_value=1)
    return bool((ndimage.binary_fill_holes(core) & ~mask).any())


def _choose_camera(layout, renderer, intr, relaxed=False):
    """Rejection-sample a camera pose whose coarse view shows what the tests rely on.

    ``relaxed``: take the first pose that sees enough floor and table top, nothing too near.
    """
    rng = np.random.default_rng([layout.seed, 0xCA3, layout.variant])
    lx, ly, _ = layout.room
    table = layout.table
    b = layout.b
    kinds, names = b.kinds, b.names
    wall_ids = [i for i, n in enumerate(names) if n and n.startswith("wall_")]
    floor_id = names.index("floor")
    top_id = names.index("table_top")
    # coarse rays spanning the field of view (rounded so the layout is resolution-independent)
    fov = x0, x1, y0, y1 = _field_of_view(intr)
    gx, gy = np.meshgrid(np.linspace(x0, x1, 80), np.linspace(y0, y1, 60))
    dirs_c = np.stack([gx, gy, np.ones_like(gx)], axis=-1).reshape(-1, 3)
    n_inst = len(kinds)
    best, best_score, passed = None, -1.0, False
    contact = layout.contact
    contact_mid = None if contact is None else (contact["ends"][0][:2] + contact["ends"][1][:2]) / 2
    evaluated = 0
    for attempt in range(1000):
        if evaluated == 60:
            break
        pos2 = rng.uniform([0.3, 0.3], [lx - 0.3, ly - 0.3])
        if not 1.1 <= np.linalg.norm(pos2 - table["centre"]) <= 3.2:
            continue
        if contact is not None and attempt % 3 and (pos2 - contact_mid) @ contact["toward_lower"][:2] < 0:
            continue  # mostly look from the side where the touching boxes' contact is visible
        if any(_dist_point_rect(pos2, rc, ry, rh) < 0.35 for rc, ry, rh in layout.rects):
            continue
        if any(np.linalg.norm(pos2 - fc) < fr + 0.35 for fc, fr in layout.footprints):
            continue
        height = rng.uniform(1.0, 1.8)
        target = np.array([*(table["centre"] + rng.uniform(-0.2, 0.2, 2)), table["height"]])
        delta = target - np.array([pos2[0], pos2[1], height])
        yaw = math.atan2(delta[1], delta[0]) + math.radians(rng.uniform(-12, 12))
        pitch = math.atan2(-delta[2], np.linalg.norm(delta[:2])) + math.radians(rng.uniform(-5, 5))
        pitch = min(max(pitch, math.radians(10)), math.radians(35))
        roll = math.radians(rng.uniform(-3, 3))
        rot = _camera_rotation(yaw, pitch, roll)
        origin = np.array([pos2[0], pos2[1], height])
        prim, t, _ = renderer.cast(origin, dirs_c @ rot.T)
        evaluated += 1
        inst = np.where(prim >= 0, renderer.tri_inst[prim], 0)
        counts = np.bincount(inst.ravel(), minlength=n_inst)
        frac = counts / inst.size
        loose_seen = sum(counts[i] >= 3 for i in layout.loose)
        floor_seen = sum(counts[i] >= 3 for i in layout.floor_objects)
        checks = [
            frac[floor_id] >= 0.05,
            sum(frac[w] >= 0.02 for w in wall_ids) >= 2,
            frac[top_id] >= 0.03,
            loose_seen >= min(3, len(layout.loose)),
            layout.pair is None or (all(counts[i] >= 6 for i in layout.pair)
                                    and _contact_visible(layout, renderer, fov, rot, origin)),
            not layout.pictures or max(frac[i] for i in layout.pictures) >= 0.005,
            np.mean(t < _MIN_RANGE) < 0.005,
            _fragmented(inst.reshape(gx.shape) == floor_id),
        ]
        wanted = not layout.floor_objects or floor_seen >= 1  # nice to have
        score = sum(checks) + 0.3 * wanted + 0.1 * min(loose_seen, 6) / 6 + 0.05 * min(frac[top_id], 0.2)
        if score > best_score:
            best, best_score = (rot, origin), score
        if relaxed and checks[0] and checks[2] and checks[6]:
            return rot, origin, True, score
        if all(checks):
            if not passed:
                best, best_score, passed, passed_at = (rot, origin), score, True, evaluated
            if wanted or evaluated >= passed_at + 20:
                break
    if best is None:  # pathological layout: look at the table from a corner
        origin = np.array([0.4, 0.4, 1.5])
        delta = np.array([*table["centre"], table["height"]]) - origin
        rot = _camera_rotation(math.atan2(delta[1], delta[0]), math.radians(25), 0.0)
        best = (rot, origin)
    return best[0], best[1], passed, best_score


def _mix32(h):
    """Finalise a uint32 hash (in place) and map it to [0, 1) as float32."""
    h ^= h >> np.uint32(15)
    h *= np.uint32(0x2C1B3C6D)
    h ^= h >> np.uint32(12)
    h *= np.uint32(0x297A2D39)
    h ^= h >> np.uint32(15)
    return (h >> np.uint32(8)).astype(np.float32) * np.float32(1.0 / (1 << 24))


def _value_noise(p, salt):
    """Smooth value noise in [0, 1) at points p (N, 3) (float32 result)."""
    p = np.asarray(p, dtype=np.float32) + np.float32(1024.0)
    i = np.floor(p)
    f = p - i
    f = f * f * (3 - 2 * f)
    i = i.astype(np.int64).astype(np.uint32)
    primes = (np.uint32(0x8DA6B343), np.uint32(0xD8163841), np.uint32(0xCB1AB31F))
    # per axis: (hash term, weight) for the lower and the upper lattice coordinate
    terms = []
    for a in range(3):
        lo = i[:, a] * primes[a]
        terms.append(((lo, 1 - f[:, a]), (lo + primes[a], f[:, a])))
    salt = np.uint32(salt & 0xFFFFFFFF)
    out = np.zeros(len(p), np.float32)
    for hx, wx in terms[0]:
        hx = hx ^ salt
        for hy, wy in terms[1]:
            hxy, wxy = hx ^ hy, wx * wy
            for hz, wz in terms[2]:
                out += wxy * wz * _mix32(hxy ^ hz)
    return out


def _fbm(p, salt):
    return (_value_noise(p, salt) * 2 + _value_noise(p * 2.03 + 7.1, salt + 1)) / 3


def _albedo(points, look):
    """Albedo (N, 3) of the points of one instance."""
    tex, a, c2, c3 = look["tex"], look["albedo"], look["c2"], look["c3"]
    freq, axis, salt = look["freq"], look["axis"], look["salt"]
    n = len(points)
    if tex == "plain":
        out = np.broadcast_to(a, (n, 3)).copy()
    elif tex == "noise":
        out = a * (0.82 + 0.36 * _fbm(points * freq, salt))[:, None]
    elif tex == "stripes":
        s = 0.5 + 0.5 * np.sin(2 * np.pi * freq * (points @ axis))
        s = np.clip((s - 0.35) / 0.3, 0, 1)[:, None]
        out = a * (1 - s) + c2 * s
    elif tex == "checker":
        parity = (np.floor(points * freq).astype(np.int64).sum(axis=1) & 1)[:, None]
        out = np.where(parity == 1, c2, a)
        out = out * (0.94 + 0.12 * _value_noise(points * freq * 3, salt))[:, None]
    elif tex == "wood":
        t = freq * (points @ axis) + 1.5 * _value_noise(points * [1.5, 1.5, 1.5] * (1 + 2 * abs(axis)), salt)
        ring = (t - np.floor(t))
        grain = 0.8 + 0.28 * ring + 0.08 * _value_noise(points * 40 * (1 - 0.9 * abs(axis)), salt + 3)
        out = a * grain[:, None]
    elif tex == "painting":
        n1 = _fbm(points * freq * 0.5, salt)[:, None]
        n2 = _value_noise(points * freq + 11.3, salt + 5)[:, None]
        out = a * (1 - n1) + c2 * n1
        blob = np.clip((n2 - 0.55) / 0.1, 0, 1)
        out = out * (1 - blob) + c3 * blob
    else:  # pragma: no cover
        raise ValueError(tex)
    frame = look["frame"]
    if frame is not None:
        origin, u, w, h, bw, colour = frame
        d = points - origin
        s, z = d @ u, d[:, 2]
        edge = (s < bw) | (s > w - bw) | (z < bw) | (z > h - bw)
        out[edge] = colour
    return np.clip(out, 0, 1)


def _render(layout, renderer, intr, pose, noise, rng_noise):
    h, w = intr.height, intr.width
    rot, origin = pose[:3, :3], pose[:3, 3]
    xs = (np.arange(w) - intr.cx) / intr.fx
    ys = (np.arange(h) - intr.cy) / intr.fy
    # rays through the integer pixel coordinates, unit z in the camera frame (t is the depth)
    dirs = xs[None, :, None] * rot[:, 0] + ys[:, None, None] * rot[:, 1] + rot[:, 2]
    dirs = dirs.reshape(-1, 3)
    prim, t, uv = renderer.cast(origin, dirs)
    hi = np.flatnonzero(prim >= 0)
    idx = prim[hi]
    inst_prov = np.zeros(h * w, np.int32)
    inst_prov[hi] = renderer.tri_inst[idx]
    clean = np.zeros(h * w)
    clean[hi] = t[hi]

    # surface points and normals (interpolated vertex normals on smooth triangles), facing the camera
    dh = dirs[hi].astype(np.float32)
    pts = (origin + t[hi][:, None] * dirs[hi]).astype(np.float32)
    nrm = renderer.face_n32[idx]
    smooth = np.flatnonzero(renderer.smooth[idx])
    if len(smooth):
        tn = renderer.tri_normals[idx[smooth]]
        bu, bv = uv[hi[smooth], 0:1], uv[hi[smooth], 1:2]
        ns = (1 - bu - bv) * tn[:, 0] + bu * tn[:, 1] + bv * tn[:, 2]
        nrm[smooth] = ns / np.maximum(np.linalg.norm(ns, axis=1, keepdims=True), 1e-12)
    nrm *= np.where(np.einsum("ij,ij->i", nrm, dh) > 0, -1.0, 1.0).astype(np.float32)[:, None]
    lifted = pts + np.float32(1e-3) * nrm

    # albedo per instance
    inst_hit = inst_prov[hi]
    albedo = np.empty((len(pts), 3), np.float32)
    order = np.argsort(inst_hit, kind="stable")
    bounds = np.flatnonzero(np.diff(inst_hit[order])) + 1
    for group in np.split(order, bounds):
        if len(group):
            albedo[group] = _albedo(pts[group].astype(np.float64), layout.b.looks[inst_hit[group[0]]])

    # Lambertian shading from point lights (with cast shadows) + ambient
    shade = np.full(len(pts), layout.ambient, np.float32)
    for lpos, power in layout.lights:
        l = lpos.astype(np.float32) - pts
        r = np.sqrt(np.einsum("ij,ij->i", l, l))
        cos = np.einsum("ij,ij->i", nrm, l) / r
        lit = np.flatnonzero(cos > 0)
        free = ~renderer.occluded(lifted[lit], lpos)
        shade[lit[free]] += power * cos[lit[free]] / (1 + (r[lit[free]] / 3.5) ** 2)
    colour = np.zeros((h * w, 3), np.float32)
    colour[hi] = albedo * shade[:, None]
    if noise:
        colour += rng_noise.standard_normal(colour.shape, dtype=np.float32) * np.float32(2.0 / 255.0)
    np.clip(colour, 0, 1, out=colour)
    colour *= 255
    colour8 = np.rint(colour).astype(np.uint8).reshape(h, w, 3)

    # Kinect-like depth
    if noise:
        z = clean[hi]
        zn = z + rng_noise.standard_normal(len(z)) * _axial_sigma(z)
        fb = _SENSOR_FOCAL * _SENSOR_BASELINE
        disp = np.round(fb / np.maximum(zn, 1e-3) / _DISPARITY_STEP) * _DISPARITY_STEP
        zq = fb / np.maximum(disp, 1e-9)
        # projector shadow: the projector (offset along the camera x axis) does not see the point
        projector = origin + rot[:, 0] * _SENSOR_BASELINE
        facing = np.flatnonzero(np.einsum("ij,ij->i", nrm, projector.astype(np.float32) - pts) > 0)
        lit = np.zeros(len(z), bool)
        lit[facing] = ~renderer.occluded(lifted[facing], projector)
        valid = lit & (disp > 0) & (zq >= _MIN_RANGE) & (zq <= _MAX_RANGE)
        depth = np.zeros(h * w)
        depth[hi] = np.where(valid, zq, 0.0)
        depth = depth.reshape(h, w)
        # dropout in small blobs: the upper 1 % of a smoothed Gaussian field
        from scipy.ndimage import gaussian_filter

        field = gaussian_filter(rng_noise.standard_normal((h, w), dtype=np.float32), sigma=1.5 * w / 640.0, mode="wrap")
        depth[field > 2.326 * field.std()] = 0.0
    else:
        depth = clean.reshape(h, w)
    return colour8, depth.astype(np.float32), clean.reshape(h, w).astype(np.float32), inst_prov.reshape(h, w)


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
        layout = _Layout(seed, n_objects, variant)
        renderer = _Renderer(layout)
        rot, origin, passed, score = _choose_camera(layout, renderer, intrinsics, relaxed_camera)
        if passed:
            chosen = (layout, renderer, rot, origin)
            break
        if score > chosen_score:
            chosen, chosen_score = (layout, renderer, rot, origin), score
    layout, renderer, rot, origin = chosen
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rot, origin
    rng_noise = np.random.default_rng([seed, 0x4015E])
    color, depth, clean, inst_prov = _render(layout, renderer, intrinsics, pose, bool(noise), rng_noise)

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
