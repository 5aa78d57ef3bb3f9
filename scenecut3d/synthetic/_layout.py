"""Random room layouts: floor, ceiling, walls, furniture, loose objects and pictures, each an instance."""

from __future__ import annotations

import math

import numpy as np

from ._appearance import hsv_colour, make_look, object_colour, random_look
from ._meshes import (box, box_corners, box_faces, capsule, circle_points, cone, cylinder, lie_down, merge, quad,
                      rot_z, torus, unit)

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


def dist_point_rect(p, centre, yaw, half):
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
        return box(dims), 0.5 * math.hypot(dims[0], dims[1]), box_corners(dims[0], dims[1])
    if shape == "cylinder":
        if rng.random() < 0.25:  # lying on its side
            r = size * rng.uniform(0.15, 0.3)
            mesh = lie_down(cylinder(r, size))
            return mesh, 0.5 * math.hypot(size, 2 * r), box_corners(2 * r, size)
        h, r = size * rng.uniform(0.6, 1.0), size * rng.uniform(0.2, 0.5)
        return cylinder(r, h), r, circle_points(r)
    if shape == "sphere":
        r = size / 2
        return capsule(r, 0.0), r, circle_points(r)
    if shape == "cone":
        h, r = size * rng.uniform(0.6, 1.0), size * rng.uniform(0.25, 0.5)
        return cone(r, h), r, circle_points(r)
    if shape == "torus":
        minor = size / 2 * rng.uniform(0.2, 0.4)
        return torus(size / 2 - minor, minor), size / 2, circle_points(size / 2)
    if shape == "capsule":
        r = size * rng.uniform(0.15, 0.3)
        mesh = capsule(r, size - 2 * r, rings=6)
        if rng.random() < 0.5:
            return lie_down(mesh), size / 2, box_corners(2 * r, size)
        return mesh, r, circle_points(r)
    raise ValueError(shape)


_SHAPES = ("box", "cylinder", "sphere", "cone", "torus", "capsule")
_SHAPE_P = np.array([0.32, 0.22, 0.14, 0.12, 0.08, 0.12])


class Layout:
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
            floor_look = make_look("wood", hsv_colour(rng.uniform(0.05, 0.11), rng.uniform(0.35, 0.6), rng.uniform(0.45, 0.7)),
                               freq=rng.uniform(5, 9), axis=(1.0, 0.0, 0.0) if rng.random() < 0.5 else (0.0, 1.0, 0.0),
                               salt=int(rng.integers(1 << 30)))
        else:  # tiles
            base = hsv_colour(rng.random(), rng.uniform(0.0, 0.25), rng.uniform(0.45, 0.75))
            floor_look = make_look("checker", base, c2=base * rng.uniform(0.7, 0.85), freq=rng.uniform(1.5, 3.0),
                               salt=int(rng.integers(1 << 30)))
        floor = b.new_instance("plane", "floor", floor_look, plane=(0, 0, 1, 0))
        b.add(floor, quad((0, 0, 0), (lx, 0, 0), (0, ly, 0)))
        ceiling = b.new_instance("plane", "ceiling", make_look("plain", hsv_colour(0.1, 0.02, 0.93)), plane=(0, 0, -1, hz))
        b.add(ceiling, quad((0, 0, hz), (0, ly, 0), (lx, 0, 0)))
        hue = rng.random()
        walls = [  # (corner, e1, e2, plane)
            ((0, 0, 0), (0, ly, 0), (0, 0, hz), (1, 0, 0, 0)),
            ((lx, ly, 0), (0, -ly, 0), (0, 0, hz), (-1, 0, 0, lx)),
            ((lx, 0, 0), (-lx, 0, 0), (0, 0, hz), (0, 1, 0, 0)),
            ((0, ly, 0), (lx, 0, 0), (0, 0, hz), (0, -1, 0, ly)),
        ]
        self.walls = []
        for corner, e1, e2, plane in walls:
            colour = hsv_colour(hue + rng.uniform(-0.08, 0.08), rng.uniform(0.03, 0.16), rng.uniform(0.78, 0.95))
            tex = "noise" if rng.random() < 0.3 else "plain"
            look = make_look(tex, colour, freq=rng.uniform(3, 8), salt=int(rng.integers(1 << 30)))
            wid = b.new_instance("plane", "wall_", look, plane=plane)
            b.add(wid, quad(corner, e1, e2))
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
        rot, pos = rot_z(yaw), np.array([cx, cy, 0.0])
        wood = rng.random() < 0.6
        colour = hsv_colour(rng.uniform(0.05, 0.1), rng.uniform(0.4, 0.7), rng.uniform(0.3, 0.6)) if wood else \
            hsv_colour(rng.random(), rng.uniform(0.0, 0.3), rng.uniform(0.2, 0.9))
        top_look = make_look("wood" if wood else "plain", colour, freq=rng.uniform(8, 14), salt=int(rng.integers(1 << 30)))
        top = b.new_instance("plane", "table_top", top_look, plane=(0, 0, 1, -th))
        base_look = make_look("plain", np.clip(colour * rng.uniform(0.55, 0.8), 0, 1))
        base = b.new_instance("object", "table_base", base_look)
        faces = box_faces([tx / 2, ty / 2, tt / 2])
        slab_pos = pos + rot @ [0.0, 0.0, th - tt / 2]
        b.add(top, faces[5], rot, slab_pos)
        b.add(base, merge(faces[:5]), rot, slab_pos)
        if rng.random() < 0.75:  # four legs
            lw = rng.uniform(0.04, 0.07)
            inset = rng.uniform(0.03, 0.08)
            for sx in (-1, 1):
                for sy in (-1, 1):
                    p = [sx * (tx / 2 - inset - lw / 2), sy * (ty / 2 - inset - lw / 2), 0.0]
                    b.add(base, box([lw, lw, th - tt]), rot, pos + rot @ p)
        else:  # pedestal
            r = rng.uniform(0.04, 0.08)
            b.add(base, cylinder(r, th - tt - 0.03), None, pos + [0.0, 0.0, 0.03])
            b.add(base, cylinder(min(0.45 * ty, rng.uniform(0.22, 0.32)), 0.03), None, pos)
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
            centre3 = corner + unit(e1) * along + normal * (gap + dp / 2)
            centre = centre3[:2]
            yaw = math.atan2(e1[1], e1[0])
            half = np.array([w, dp]) / 2
            # keep the table (its circle) at least 0.35 m away
            if dist_point_rect(table["centre"], centre, yaw, half) > np.linalg.norm(table["half"]) + 0.35:
                break
        else:
            return
        colour = hsv_colour(rng.random(), rng.uniform(0.05, 0.5), rng.uniform(0.3, 0.85))
        look = random_look(rng, colour, ("plain", "wood", "noise"))
        rot = rot_z(yaw)
        faces = box_faces([w / 2, dp / 2, h / 2])
        pos = np.array([centre[0], centre[1], h / 2])
        body = b.new_instance("object", "cabinet", look)
        if w * dp >= 0.5:
            top = b.new_instance("plane", "cabinet_top", make_look(look["tex"], np.clip(colour * 1.08, 0, 1), freq=look["freq"],
                                                                salt=look["salt"]), plane=(0, 0, 1, -h))
            b.add(top, faces[5], rot, pos)
            b.add(body, merge(faces[:5]), rot, pos)
        else:
            b.add(body, merge(faces), rot, pos)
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
        rot_t = rot_z(table["yaw"])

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
                corners = np.vstack([box_corners(ax, ay), box_corners(bx, by) + [(ax + bx) / 2, off]])
                mid = (corners.max(0) + corners.min(0)) / 2
                corners -= mid
                yaw = rng.uniform(0, 2 * np.pi)
                pts = corners @ rot_z(yaw)[:2, :2].T
                radius = float(np.linalg.norm(pts, axis=1).max())
                c = rng.uniform(-1, 1, 2) * np.maximum(table["half"] - 0.1, 0.0)
                if table_fits(pts, c, radius):
                    break
            else:
                n_pair = 0
            if n_pair:
                on_table.append((c, radius))
                rot = rot_z(table["yaw"] + yaw)
                h1, colour1 = object_colour(rng)
                h2, colour2 = object_colour(rng, avoid=[h1])
                ids = []
                for dims, local, colour in (((ax, ay, az), -mid, colour1), ((bx, by, bz), [(ax + bx) / 2, off] - mid, colour2)):
                    inst = b.new_instance("object", "box_", random_look(rng, colour))
                    p_local = c + rot_z(yaw)[:2, :2] @ local
                    b.add(inst, box(dims), rot, world_of_table(p_local))
                    ids.append(inst)
                self.pair = tuple(ids)
                self.loose.extend(ids)
                # the visible contact: top edge of the lower box along the shared face
                r2 = rot_z(yaw)[:2, :2]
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
                pts = pts @ rot_z(yaw)[:2, :2].T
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
                    if any(dist_point_rect(c, rc, ry, rh) < radius + 0.05 for rc, ry, rh in self.rects):
                        continue
                    if any(np.linalg.norm(c - fc) < radius + fr + 0.05 for fc, fr in self.footprints):
                        continue
                    self.footprints.append((c, radius))
                    pos, rot = np.array([c[0], c[1], 0.0]), rot_z(yaw)
                else:
                    c = rng.uniform(-1, 1, 2) * table["half"]
                    if not table_fits(pts, c, radius):
                        continue
                    on_table.append((c, radius))
                    pos, rot = world_of_table(c), rot_z(table["yaw"] + yaw)
                placed = True
                break
            if not placed:
                continue
            h, colour = object_colour(rng, avoid=hues[-2:])
            hues.append(h)
            inst = b.new_instance("object", f"{shape}_", random_look(rng, colour))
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
                u = unit(e1)
                origin = corner + u * s0 + np.array([0.0, 0.0, z0]) + normal * offset
                ew, eh = u * w, np.array([0.0, 0.0, ph])
                h = rng.random()
                c1 = hsv_colour(h, rng.uniform(0.55, 0.95), rng.uniform(0.25, 0.8))
                c2 = hsv_colour(h + rng.uniform(0.25, 0.75), rng.uniform(0.55, 0.95), rng.uniform(0.2, 0.9))
                c3 = hsv_colour(h + rng.uniform(0.3, 0.7), rng.uniform(0.3, 0.9), rng.uniform(0.1, 0.95))
                tex = ("painting", "stripes", "checker")[rng.choice(3, p=[0.6, 0.2, 0.2])]
                border = None
                if rng.random() < 0.6:
                    border = (origin, u, w, ph, rng.uniform(0.015, 0.04), hsv_colour(rng.random(), rng.uniform(0, 0.5),
                                                                               rng.choice([0.12, 0.85])))
                look = make_look(tex, c1, c2=c2, c3=c3, freq=rng.uniform(4, 12), axis=rng.normal(size=3),
                             salt=int(rng.integers(1 << 30)), frame=border)
                inst = b.new_instance("object", "picture_", look)
                # the quad faces into the room
                verts, normals, tris = quad(origin, ew, eh)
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
