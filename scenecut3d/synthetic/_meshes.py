"""Triangle meshes of the generated rooms' primitives: (vertices, normals, triangles) tuples."""

from __future__ import annotations

import math

import numpy as np


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def quad(corner, e1, e2):
    """A parallelogram ``corner + a e1 + b e2``, a, b in [0, 1]: (verts, normals, tris)."""
    corner, e1, e2 = (np.asarray(x, dtype=float) for x in (corner, e1, e2))
    verts = np.array([corner, corner + e1, corner + e1 + e2, corner + e2])
    normal = unit(np.cross(e1, e2))
    return verts, np.repeat(normal[None], 4, axis=0), np.array([[0, 1, 2], [0, 2, 3]])


def box_faces(half):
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
            faces.append(quad(corner, e1, e2))
    return faces


def merge(parts):
    verts, normals, tris, offset = [], [], [], 0
    for v, n, t in parts:
        verts.append(v)
        normals.append(n)
        tris.append(t + offset)
        offset += len(v)
    return np.concatenate(verts), np.concatenate(normals), np.concatenate(tris)


def box(dims):
    """A box of size ``dims`` resting on z = 0, centred on the z axis."""
    v, n, t = merge(box_faces(np.asarray(dims) / 2))
    return v + [0.0, 0.0, dims[2] / 2], n, t


def disc(radius, z, up, segments):
    ang = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    ring = np.stack([radius * np.cos(ang), radius * np.sin(ang), np.full(segments, z)], axis=1)
    verts = np.vstack([[0.0, 0.0, z], ring])
    normal = np.array([0.0, 0.0, 1.0 if up else -1.0])
    k = np.arange(segments)
    tris = np.stack([np.zeros(segments, int), 1 + k, 1 + (k + 1) % segments], axis=1)
    return verts, np.repeat(normal[None], len(verts), axis=0), tris


def cylinder(radius, height, segments=32):
    """Upright cylinder on z = 0 with caps; smooth side normals."""
    ang = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    c, s = np.cos(ang), np.sin(ang)
    ring = np.stack([radius * c, radius * s], axis=1)
    verts = np.vstack([np.c_[ring, np.zeros(segments)], np.c_[ring, np.full(segments, height)]])
    normals = np.vstack([np.c_[c, s, np.zeros(segments)]] * 2)
    k = np.arange(segments)
    k1 = (k + 1) % segments
    tris = np.vstack([np.stack([k, k1, segments + k1], 1), np.stack([k, segments + k1, segments + k], 1)])
    return merge([(verts, normals, tris), disc(radius, 0.0, False, segments), disc(radius, height, True, segments)])


def cone(radius, height, segments=32):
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
    return merge([(verts, normals, tris), disc(radius, 0.0, False, segments)])


def capsule(radius, length, rings=8, segments=32):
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


def torus(major, minor, segments=40, rings=16):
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


def lie_down(mesh):
    """Rotate an upright mesh about x so its axis is horizontal, resting on z = 0 (round cross-section)."""
    v, n, t = mesh
    rot = rot_x(np.pi / 2)
    v = v @ rot.T
    v = v - [0.0, 0.0, v[:, 2].min()]
    v[:, 1] -= (v[:, 1].max() + v[:, 1].min()) / 2
    return v, n @ rot.T, t


def circle_points(radius, count=12):
    ang = np.linspace(0, 2 * np.pi, count, endpoint=False)
    r = radius / math.cos(np.pi / count)
    return np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)


def box_corners(sx, sy):
    return np.array([[-sx, -sy], [sx, -sy], [sx, sy], [-sx, sy]]) / 2
