"""Association of a frame's segments with the map's instances, instance births and merges.

Per frame, the map is looked up at the frame's own surface points (the map rendered through the
frame's depth; where a point's voxel has no label, along its viewing ray within the truncation
distance, since depth noise moves points along their rays): every looked-up point has its
segment and the map's instance there. From these
pairs come the segment-instance overlaps, and

1. segments take the id of the instance they overlap best, one segment per instance, greedily by
   decreasing IoU, when the IoU is at least ``match_iou`` and, for a plane segment and a plane
   instance, the two are coplanar; the IoU counts only the segment's points that met a labelled
   voxel, of which there must be 10 % (the rest is surface the map has not labelled yet);
2. a plane segment left over that lies mostly inside a coplanar plane instance takes its id (a
   plane the frame cut in pieces), and so does an object segment left over that lies flat in a
   plane instance seen in the frame, inside its extent (a floor cut into a plane and an "object");
3. other segments of at least ``min_points`` points start new instances;
4. two instances that one segment covers in a frame (each mostly inside it) gain evidence of
   being one, and so do a plane instance and the instance of an object segment that lies flat
   in it; two instances matched by different segments of a frame otherwise gain evidence against.
   They merge (the older id stays) when the evidence for is at least ``merge_frames`` frames (one
   for coplanar planes) and exceeds the evidence against; planes more than 30° apart never merge,
   and a plane and an object merge only on the evidence of flat pieces.

Each instance's kind is the majority, weighted by points, of the kinds of its segments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Registry", "FrameSegments"]

#: A segment is matched only if at least this share of its points met labelled voxels.
_MIN_LABELLED_SHARE = 0.1
#: Planes whose normals differ by more than 30° are distinct surfaces and never merge.
_DISTINCT_PLANES_COS = math.cos(math.radians(30))


@dataclass
class _Record:
    """What fusion keeps of one instance while it runs."""

    id: int
    plane_points: float = 0.0
    object_points: float = 0.0
    frames: set = field(default_factory=set)
    # moments of the world points of its plane segments: count, sum, sum of outer products
    n: float = 0.0
    s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    ss: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    # moments of the world points of all its segments
    all_n: float = 0.0
    all_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    all_ss: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    viewpoint: np.ndarray | None = None  # the camera centre it was first seen from
    lo: np.ndarray = field(default_factory=lambda: np.full(3, np.inf))  # box of its plane segments' points
    hi: np.ndarray = field(default_factory=lambda: np.full(3, -np.inf))
    # (n, plane) of the last fit: the plane moments change only with n (a merge or a frame adding plane points)
    _fitted: tuple = field(default=(-1.0, None), repr=False)

    @property
    def kind(self) -> str:
        return "plane" if self.plane_points > self.object_points else "object"

    def plane(self) -> np.ndarray | None:
        """Least-squares plane (n, d) of its plane segments' points, n towards its first viewpoint (not to be
        modified: the fit is kept until the moments change)."""
        if self._fitted[0] == self.n:
            return self._fitted[1]
        plane = None
        if self.n >= 3:
            mean = self.s / self.n
            cov = self.ss / self.n - np.outer(mean, mean)
            normal = np.linalg.eigh(cov)[1][:, 0]
            if self.viewpoint is not None and normal @ (self.viewpoint - mean) < 0:
                normal = -normal
            plane = np.array([*normal, -normal @ mean])
        self._fitted = (self.n, plane)
        return plane

    def absorb(self, other: "_Record") -> None:
        self.plane_points += other.plane_points
        self.object_points += other.object_points
        self.frames |= other.frames
        self.n += other.n
        self.s = self.s + other.s
        self.ss = self.ss + other.ss
        self.lo, self.hi = np.minimum(self.lo, other.lo), np.maximum(self.hi, other.hi)
        self.all_n += other.all_n
        self.all_s = self.all_s + other.all_s
        self.all_ss = self.all_ss + other.all_ss

    def rms_to(self, plane: np.ndarray) -> float:
        """RMS distance of all its segments' points to ``plane`` (from the moments: E[(n·p + d)²])."""
        if self.all_n == 0:
            return np.inf
        n, d = plane[:3], plane[3]
        mean_square = (n @ self.all_ss @ n + 2 * d * (n @ self.all_s)) / self.all_n + d * d
        return float(np.sqrt(max(mean_square, 0.0)))


@dataclass
class FrameSegments:
    """The looked-up points of one frame, by segment (indices 0..K-1 into ``ids``)."""

    ids: np.ndarray  # (K,) segment ids of the frame
    kinds: list  # K kinds
    planes: list  # K world planes (4,) or None
    index: np.ndarray  # (P,) segment index of every looked-up point
    points: np.ndarray  # (P, 3) world points
    viewpoint: np.ndarray  # (3,) camera centre


class _SegmentMoments:
    """Per segment of a frame: point count ``n`` (K,), sum ``s`` (K, 3), sum of outer products ``ss`` (K, 3, 3)
    and box ``lo``, ``hi`` (K, 3; ±inf for a segment without points) of its looked-up world points.

    The points are sorted by segment once and every sum is a segmented reduction (``np.add.reduceat``) of a
    coordinate column, not a gather and a product per segment.
    """

    def __init__(self, index: np.ndarray, points: np.ndarray, k: int):
        self.n = np.bincount(index, minlength=k)
        self.s, self.ss = np.zeros((k, 3)), np.zeros((k, 3, 3))
        self.lo, self.hi = np.full((k, 3), np.inf), np.full((k, 3), -np.inf)
        has = np.flatnonzero(self.n)
        if not len(has):
            return
        by_segment = np.take(points, np.argsort(index, kind="stable"), axis=0)
        columns = [by_segment[:, a] for a in range(3)]
        starts = (np.cumsum(self.n) - self.n)[has]
        for a in range(3):
            self.s[has, a] = np.add.reduceat(columns[a], starts)
            self.lo[has, a] = np.minimum.reduceat(columns[a], starts)
            self.hi[has, a] = np.maximum.reduceat(columns[a], starts)
            for b in range(a, 3):
                self.ss[has, a, b] = self.ss[has, b, a] = np.add.reduceat(columns[a] * columns[b], starts)


def coplanar(p: np.ndarray, centre_p: np.ndarray, q: np.ndarray, centre_q: np.ndarray, max_angle_deg: float,
             max_distance: float) -> bool:
    """Whether planes ``p`` and ``q`` (n, d) agree: normals within ``max_angle_deg`` (either sign) and each
    centroid within ``max_distance`` of the other plane."""
    if abs(float(p[:3] @ q[:3])) < math.cos(math.radians(max_angle_deg)):
        return False
    return abs(float(q[:3] @ centre_p + q[3])) <= max_distance and abs(float(p[:3] @ centre_q + p[3])) <= max_distance


class Registry:
    """The instances of a map: their records, merges (union-find over ids) and the association rule."""

    def __init__(self, config):
        self.config = config
        self.records: dict[int, _Record] = {}
        self.root = np.zeros(1, np.int32)  # id -> the id it was merged into (itself if not)
        self.joined: dict[tuple, int] = {}
        self.flat: dict[tuple, int] = {}  # frames in which an object segment of one lay flat in the other, a plane
        self.separated: dict[tuple, int] = {}

    def _new(self, viewpoint) -> int:
        new = len(self.root)
        self.root = np.append(self.root, np.int32(new))
        self.records[new] = _Record(new, viewpoint=viewpoint)
        return new

    def resolve(self, ids: np.ndarray) -> np.ndarray:
        return self.root[ids]

    def _centre(self, record: _Record) -> np.ndarray:
        return record.s / max(record.n, 1e-9)

    def _compatible(self, plane_s, centre_s, record: _Record) -> bool:
        """Whether a plane segment (world plane, centroid) and an instance may be one surface."""
        if plane_s is None or record.kind != "plane":
            return True
        plane_m = record.plane()
        if plane_m is None:
            return True
        return coplanar(plane_s, centre_s, plane_m, self._centre(record), self.config.plane_angle_deg,
                        self.config.plane_distance)

    def associate(self, frame_index: int, seg: FrameSegments, map_labels: np.ndarray) -> np.ndarray:
        """Global id of every segment of ``seg`` (0: too small to map), updating the registry.

        ``map_labels`` is the map's (resolved) instance at each looked-up point, 0 where it has none.
        """
        cfg = self.config
        k = len(seg.ids)
        moments = _SegmentMoments(seg.index, seg.points, k)
        n_s = moments.n
        centres = moments.s / np.maximum(n_s, 1)[:, None]
        # the instances met and each point's column among them (np.unique's, without its sort)
        met = np.bincount(map_labels) > 0
        present, column = np.flatnonzero(met), (np.cumsum(met) - 1)[map_labels]
        m = len(present)
        inter = np.bincount(seg.index * m + column, minlength=k * m).reshape(k, m)
        n_m = inter.sum(axis=0)
        labelled = present > 0
        # only points that met a labelled voxel tell whether a segment is an instance; the others
        # are surface the map has not labelled yet (new, or between the sparse votes of far surface)
        n_lab = inter[:, labelled].sum(axis=1)
        iou = inter / np.maximum(n_lab[:, None] + n_m[None, :] - inter, 1)
        iou[:, ~labelled] = 0
        iou[n_lab < _MIN_LABELLED_SHARE * n_s] = 0

        assigned = np.zeros(k, np.int64)
        taken = set()
        rows, cols = np.nonzero(iou >= cfg.match_iou)
        for r, c in sorted(zip(rows, cols), key=lambda rc: -iou[rc]):
            gid = int(present[c])
            if assigned[r] or gid in taken or n_s[r] < cfg.min_points:
                continue
            if self._compatible(seg.planes[r], centres[r], self.records[gid]):
                assigned[r] = gid
                taken.add(gid)
        flat_in = self._flat_in(seg, present, n_m, n_s, centres)
        for r in np.flatnonzero(assigned == 0):
            if n_s[r] < cfg.min_points:
                continue
            if seg.planes[r] is not None:  # a piece of a coplanar plane it lies in
                share = np.where(labelled, inter[r], 0) / max(n_lab[r], 1)
                for c in np.argsort(-share):
                    record = self.records.get(int(present[c]))
                    if share[c] < cfg.cover or record is None:
                        break
                    if record.kind == "plane" and record.plane() is not None and self._compatible(seg.planes[r], centres[r], record):
                        assigned[r] = int(present[c])
                        break
            if not assigned[r] and flat_in[r]:
                assigned[r] = flat_in[r]
            if not assigned[r]:
                assigned[r] = self._new(seg.viewpoint)

        self._record(frame_index, seg.kinds, assigned, moments)
        self._evidence(seg, assigned, present, inter, n_m, flat_in)
        return assigned

    def _record(self, frame_index: int, kinds: list, assigned: np.ndarray, moments: "_SegmentMoments") -> None:
        for r, gid in enumerate(assigned):
            if not gid:
                continue
            record = self.records[int(gid)]
            record.frames.add(frame_index)
            n, total, outer = float(moments.n[r]), moments.s[r], moments.ss[r]
            record.all_n += n
            record.all_s = record.all_s + total
            record.all_ss = record.all_ss + outer
            if kinds[r] == "plane":
                record.plane_points += moments.n[r]
                record.n += n
                record.s = record.s + total
                record.ss = record.ss + outer
                record.lo, record.hi = np.minimum(record.lo, moments.lo[r]), np.maximum(record.hi, moments.hi[r])
            else:
                record.object_points += moments.n[r]

    def _evidence(self, seg, assigned, present, inter, n_m, flat_in) -> None:
        cfg = self.config
        seen = (n_m >= cfg.min_points) & (present > 0)
        for r in range(len(assigned)):
            if not assigned[r]:
                continue
            covered = {int(present[c]) for c in np.flatnonzero(seen & (inter[r] >= cfg.cover * n_m))}
            covered.add(int(assigned[r]))
            covered = sorted(covered)
            for i, a in enumerate(covered):
                for b in covered[i + 1:]:
                    self.joined[(a, b)] = self.joined.get((a, b), 0) + 1
        flat = {(min(int(g), int(p)), max(int(g), int(p))) for g, p in zip(assigned, flat_in) if g and p and g != p}
        for pair in flat:
            self.joined[pair] = self.joined.get(pair, 0) + 1
            self.flat[pair] = self.flat.get(pair, 0) + 1
        matched = sorted({int(g) for g in assigned if g and int(g) in set(present[seen].tolist())})
        for i, a in enumerate(matched):
            for b in matched[i + 1:]:
                if (a, b) in self.joined and (a, b) not in flat:
                    self.separated[(a, b)] = self.separated.get((a, b), 0) + 1
        self._merge()

    def _flat_in(self, seg, present, n_m, n_s, centres) -> np.ndarray:
        """For each object segment, the plane instance it lies flat in (0 for none): nearly all its
        points (90 %) within ``plane_distance`` of the plane, its centroid inside the plane's
        box (10 cm margin), the plane seen in the frame; the plane holding most of its points."""
        cfg = self.config
        out, best = np.zeros(len(n_s), np.int64), np.zeros(len(n_s))
        objects = np.array([seg.kinds[r] != "plane" and n_s[r] >= cfg.min_points for r in range(len(n_s))], bool)
        if not objects.any():
            return out
        of_objects = objects[seg.index]  # only the object segments' points are tested
        points, index = seg.points[of_objects], seg.index[of_objects]
        for c in np.flatnonzero((present > 0) & (n_m >= cfg.min_points)):
            record = self.records.get(int(present[c]))
            if record is None or record.kind != "plane":
                continue
            plane = record.plane()
            if plane is None:
                continue
            near = np.abs(points @ plane[:3] + plane[3]) <= cfg.plane_distance
            share = np.bincount(index, weights=near, minlength=len(n_s)) / np.maximum(n_s, 1)
            inside = np.all((centres >= record.lo - 0.1) & (centres <= record.hi + 0.1), axis=1)
            take = objects & inside & (share >= 0.9) & (share > best)
            out[take], best[take] = record.id, share[take]
        return out

    def _merge(self) -> None:
        cfg = self.config
        for (a, b), joined in list(self.joined.items()):
            ra, rb = int(self.root[a]), int(self.root[b])
            if ra == rb:
                continue
            first, second = self.records[ra], self.records[rb]
            need = cfg.merge_frames
            if first.kind == "plane" and second.kind == "plane":
                pa, pb = first.plane(), second.plane()
                if pa is None or pb is None or abs(float(pa[:3] @ pb[:3])) < _DISTINCT_PLANES_COS:
                    continue  # a wall and a floor stay apart whatever a segment of a frame says
                if coplanar(pa, self._centre(first), pb, self._centre(second), cfg.plane_angle_deg, cfg.plane_distance):
                    need = 1
            elif first.kind == "plane" or second.kind == "plane":
                # a plane takes in an object only as flat pieces of it (not a curtain a floor segment
                # ran into), and only an object that lies in it as a whole
                plane, thing = (first, second) if first.kind == "plane" else (second, first)
                if plane.plane() is None or thing.rms_to(plane.plane()) > cfg.plane_distance / 2:
                    continue
                joined = self.flat.get((a, b), 0)
            if joined >= need and joined > self.separated.get((a, b), 0):
                keep, gone = min(ra, rb), max(ra, rb)
                self.records[keep].absorb(self.records.pop(gone))
                self.root[self.root == gone] = keep

    def instance_ids(self) -> list:
        """The ids of the instances that are not merged into another, in order."""
        return sorted(self.records)
