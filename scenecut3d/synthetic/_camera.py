"""Camera placement: rejection-sampled poses that show what the tests and benchmarks rely on."""

from __future__ import annotations

import math

import numpy as np

from ..sensor import RANGE_M
from ._layout import dist_point_rect
from ._meshes import unit

def _camera_rotation(yaw, pitch, roll):
    f = np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), -math.sin(pitch)])
    r = unit([f[1], -f[0], 0.0])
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
        view = unit(origin - p)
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


def choose_camera(layout, renderer, intr, relaxed=False):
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
        if any(dist_point_rect(pos2, rc, ry, rh) < 0.35 for rc, ry, rh in layout.rects):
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
            np.mean(t < RANGE_M[0]) < 0.005,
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
