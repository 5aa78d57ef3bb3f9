"""Colours and procedural textures of the generated rooms: a surface's look and its albedo at 3D points."""

from __future__ import annotations

import numpy as np

from ._meshes import unit


def hsv_colour(h, s, v):
    h = (h % 1.0) * 6
    i = int(h) % 6
    f = h - int(h)
    p, q, t = v * (1 - s), v * (1 - s * f), v * (1 - s * (1 - f))
    return np.array([(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)][i])


def object_colour(rng, avoid=()):
    for _ in range(20):
        h = rng.random()
        if all(min(abs(h - a), 1 - abs(h - a)) > 0.18 for a in avoid):
            break
    return h, hsv_colour(h, rng.uniform(0.45, 0.9), rng.uniform(0.4, 0.92))


def make_look(tex="plain", albedo=(0.5, 0.5, 0.5), c2=None, c3=None, freq=1.0, axis=(1.0, 0.0, 0.0), salt=0, frame=None):
    albedo = np.asarray(albedo, dtype=float)
    return {
        "tex": tex,
        "albedo": albedo,
        "c2": albedo * 0.6 if c2 is None else np.asarray(c2, dtype=float),
        "c3": albedo if c3 is None else np.asarray(c3, dtype=float),
        "freq": float(freq),
        "axis": unit(axis),
        "salt": int(salt),
        "frame": frame,
    }


def random_look(rng, colour, allow=("plain", "noise", "stripes", "checker")):
    tex = allow[rng.integers(len(allow))]
    axis = rng.normal(size=3)
    c2 = np.clip(colour * rng.uniform(0.45, 0.75), 0, 1) if rng.random() < 0.6 else hsv_colour(rng.random(), 0.6, 0.8)
    return make_look(tex, colour, c2=c2, freq=rng.uniform(6, 14), axis=axis, salt=int(rng.integers(1 << 30)))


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


def surface_albedo(points, look):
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
