"""Result stage: the Segmentation every output reads from.

The selected nodes of the cut become segments: nodes labelled with the same candidate plane merge
into one surface (a floor split by chairs is one segment), every other selected node is an object.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .boundary import BoundaryMap
from .config import SceneCutConfig
from .energies import NodeScores
from .frame import Frame
from .hierarchy import Hierarchy
from .treecut import Cut

__all__ = ["Segment", "Segmentation", "SegmentClouds", "assemble_segmentation"]


@dataclass(eq=False)
class Segment:
    """One object instance or planar surface.

    Attributes
    ----------
    id : int
        Its value in :attr:`Segmentation.labels` (1-based).
    kind : {"plane", "object"}
    pixel_count : int
        Pixels of the label image carrying this id (with or without depth).
    indices : (M,) int64
        Flat indices ``v * W + u`` of its pixels that have a valid point: indices into the H·W
        organized cloud (Open3D's ``project_valid_depth_only=False`` order).
    color : (3,) uint8
        Mean RGB colour of its pixels.
    plane : (4,) float64 or None
        For planes, ``(a, b, c, d)`` with ``a x + b y + c z + d = 0``, unit normal toward the camera
        (``d > 0``), refitted on all of the segment's points.
    area : float or None
        For planes, the area of the visible surface in m².
    nodes : (k,) int64
        The hierarchy nodes that make up the segment.
    """

    id: int
    kind: str
    pixel_count: int
    indices: np.ndarray
    color: np.ndarray
    plane: np.ndarray | None
    area: float | None
    nodes: np.ndarray

    @property
    def point_count(self) -> int:
        return int(len(self.indices))

    def to_dict(self) -> dict:
        out = {"id": self.id, "kind": self.kind, "pixel_count": self.pixel_count, "point_count": self.point_count,
               "color": [int(c) for c in self.color]}
        if self.kind == "plane":
            out["plane"] = [float(v) for v in self.plane]
            out["area_m2"] = float(self.area)
        return out


@dataclass(eq=False)
class Segmentation:
    """The segmentation of one frame, with the intermediate products kept for inspection.

    Attributes
    ----------
    labels : (H, W) int32
        Segment id of every pixel, aligned with the input images; 0 only where nothing could be assigned.
    segments : list of Segment
        Planes first, then objects, each group by decreasing size; ``segments[i].id == i + 1``.
    frame : Frame
    normals : (H, W, 3) float32
    boundary : BoundaryMap
    hierarchy : Hierarchy
    scores : NodeScores
    cut : Cut
    timings : dict of str to float
        Seconds spent in each stage.
    """

    labels: np.ndarray
    segments: list
    frame: Frame
    normals: np.ndarray
    boundary: BoundaryMap
    hierarchy: Hierarchy
    scores: NodeScores
    cut: Cut
    timings: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.segments)

    def __getitem__(self, segment_id: int) -> Segment:
        if isinstance(segment_id, (bool, np.bool_)):
            raise TypeError("segment id must be an integer, got bool")
        try:
            segment_id = operator.index(segment_id)
        except TypeError:
            raise TypeError(f"segment id must be an integer, got {type(segment_id).__name__}") from None
        if not 1 <= segment_id <= len(self.segments):
            raise KeyError(f"no segment {segment_id}: ids run from 1 to {len(self.segments)}")
        return self.segments[segment_id - 1]

    @property
    def planes(self) -> list:
        return [s for s in self.segments if s.kind == "plane"]

    @property
    def objects(self) -> list:
        return [s for s in self.segments if s.kind == "object"]

    @property
    def ucm(self) -> np.ndarray:
        """The (H, W) Ultrametric Contour Map the tree was cut from."""
        return self.hierarchy.ucm()

    def kind_image(self) -> np.ndarray:
        """(H, W) uint8: 0 unassigned, 1 plane, 2 object."""
        lut = np.zeros(len(self.segments) + 1, dtype=np.uint8)
        for s in self.segments:
            lut[s.id] = 1 if s.kind == "plane" else 2
        return lut[self.labels]

    def overlay(self, alpha: float = 0.55) -> np.ndarray:
        """(H, W, 3) uint8 picture: the colour image with every segment tinted and outlined.

        Objects get saturated tints; planes get pale tints with diagonal stripes, so the two
        kinds are told apart at a glance. Segment borders are drawn in black. ``alpha`` in [0, 1]
        is the weight of the tint.
        """
        if isinstance(alpha, (bool, np.bool_)) or not isinstance(alpha, (int, float, np.integer, np.floating)):
            raise TypeError(f"alpha must be a number, got {alpha!r}")
        if not 0 <= alpha <= 1:
            raise ValueError(f"alpha must be in [0, 1], got {alpha}")
        h, w = self.labels.shape
        palette = segment_palette(len(self.segments) + 1)
        kinds = self.kind_image()
        tint = palette[self.labels].astype(np.float32)
        plane = kinds == 1
        v, u = np.mgrid[0:h, 0:w]
        stripes = ((u + v) // 3) % 4 == 0
        tint[plane] = 0.5 * tint[plane] + 127.5
        tint[plane & stripes] *= 0.6
        out = (1 - alpha) * self.frame.color.astype(np.float32) + alpha * tint
        out[kinds == 0] = self.frame.color[kinds == 0]
        border = np.zeros((h, w), dtype=bool)
        border[:, 1:] |= self.labels[:, 1:] != self.labels[:, :-1]
        border[1:, :] |= self.labels[1:, :] != self.labels[:-1, :]
        out[border] = 0
        return np.clip(out, 0, 255).astype(np.uint8)

    def to_dict(self) -> dict:
        """A JSON-ready summary: image size, intrinsics, timings and every segment's statistics."""
        h, w = self.labels.shape
        return {"width": w, "height": h, "intrinsics": self.frame.intrinsics.to_dict(),
                "n_planes": len(self.planes), "n_objects": len(self.objects),
                "timings_s": dict(self.timings), "segments": [s.to_dict() for s in self.segments]}

    def point_clouds(self, kind: str | None = None) -> "SegmentClouds":
        """One coloured ``open3d.geometry.PointCloud`` per segment, in camera coordinates (metres).

        Parameters
        ----------
        kind : {"plane", "object"}, optional
            Only segments of this kind; all segments by default.

        Returns
        -------
        SegmentClouds
            ``clouds[id]``: the segment's valid points, in the order of :attr:`Segment.indices`;
            ``pixels[id]``: (M, 2) int64 ``(row, column)`` of every point's pixel, so point ``i``
            of ``clouds[id]`` is ``frame.xyz[pixels[id][i, 0], pixels[id][i, 1]]``.
        """
        import open3d as o3d

        xyz = self.frame.xyz.reshape(-1, 3)
        rgb = self.frame.color.reshape(-1, 3)
        w = self.labels.shape[1]
        clouds, pixels = {}, {}
        for s in self._of_kind(kind):
            cloud = o3d.geometry.PointCloud()
            cloud.points = o3d.utility.Vector3dVector(xyz[s.indices].astype(np.float64))
            cloud.colors = o3d.utility.Vector3dVector(rgb[s.indices].astype(np.float64) / 255.0)
            clouds[s.id] = cloud
            pixels[s.id] = np.stack(np.divmod(s.indices, w), axis=1)
        return SegmentClouds(clouds, pixels)

    def plane_meshes(self) -> dict:
        """One ``trimesh.Trimesh`` per planar segment, lying on its fitted plane.

        Every pixel of the segment (in :attr:`labels`, with or without depth) becomes the vertex
        where its ray ``((u - cx) / fx, (v - cy) / fy, 1)`` meets :attr:`Segment.plane`, coloured
        with the pixel's colour. Grid cells with all four corners in the segment become two
        triangles, cells with three corners one, so what occludes the plane stays a hole. Pixels
        whose ray meets the plane behind the camera, at a grazing angle, or more than 1.25 times
        beyond the segment's farthest measured point (depthless pixels near the horizon) are left
        out. Triangles face the camera (their normals agree with the plane's).

        Returns
        -------
        dict of int to trimesh.Trimesh
            Keyed by segment id, in camera coordinates (metres); a mesh without faces when no grid
            cell of the segment qualifies.
        """
        k = self.frame.intrinsics
        h, w = self.labels.shape
        planes = np.zeros((len(self.segments) + 1, 4))
        far = np.zeros(len(self.segments) + 1)
        depth = self.frame.depth.ravel()
        for s in self.planes:
            planes[s.id] = s.plane
            if s.point_count:
                far[s.id] = _PLANE_MESH_REACH * float(np.max(depth[s.indices]))
        rays = np.empty((h, w, 3))
        rays[:, :, 0] = (np.arange(w) - k.cx) / k.fx
        rays[:, :, 1] = ((np.arange(h) - k.cy) / k.fy)[:, None]
        rays[:, :, 2] = 1.0
        rays = rays.reshape(-1, 3)
        flat = self.labels.ravel()
        plane = planes[flat]
        facing = np.einsum("ij,ij->i", rays, plane[:, :3])
        with np.errstate(divide="ignore", invalid="ignore"):
            # Ray-plane intersection depth; unit normal, so cos(angle to the ray) = -facing / |ray|.
            z = -plane[:, 3] / facing
            usable = (-facing > _MIN_RAY_COSINE * np.linalg.norm(rays, axis=1)) & (z > 0) & (z <= far[flat])
        triangles, tri_labels = _grid_triangles(self.labels, usable.reshape(h, w))
        points = rays * np.where(usable, z, 0.0)[:, None]
        return self._meshes(self.planes, triangles, tri_labels, points)

    def object_meshes(self, slope_limit: float = 10.0) -> dict:
        """The visible surface of each object, triangulated on the organized grid.

        Grid cells whose corners are valid points of the same object become triangles (two for
        four corners, one for three); a triangle is dropped when one of its edges jumps in depth
        by more than ``slope_limit · z · s``, ``z`` the nearer endpoint's depth and
        ``s = hypot(Δu / fx, Δv / fy)`` the edge's angular length, so silhouettes are not bridged
        to what lies behind them.

        Parameters
        ----------
        slope_limit : float
            Tangent of the steepest angle between a surface and the image plane that is still
            triangulated: 10 (the default) keeps surfaces up to 84° away from facing the camera,
            and the axial noise of Kinect-type sensors (1–3 cm at 2–4 m) between neighbours.

        Returns
        -------
        dict of int to trimesh.Trimesh
            Keyed by segment id; vertices are the measured points (camera coordinates, metres)
            with their pixels' colours; a mesh without faces when nothing qualifies.
        """
        if isinstance(slope_limit, bool) or not isinstance(slope_limit, (int, float, np.integer, np.floating)):
            raise TypeError(f"slope_limit must be a number, got {slope_limit!r}")
        if not np.isfinite(slope_limit) or slope_limit <= 0:
            raise ValueError(f"slope_limit must be a positive number, got {slope_limit}")
        k = self.frame.intrinsics
        w = self.labels.shape[1]
        usable = self.frame.valid & (self.kind_image() == 2)
        triangles, tri_labels = _grid_triangles(self.labels, usable)
        z = self.frame.depth.ravel().astype(np.float64)
        keep = np.ones(len(triangles), dtype=bool)
        for a, b in ((0, 1), (1, 2), (2, 0)):
            p, q = triangles[:, a], triangles[:, b]
            step = np.hypot((p % w - q % w) / k.fx, (p // w - q // w) / k.fy)
            keep &= np.abs(z[p] - z[q]) <= slope_limit * np.minimum(z[p], z[q]) * step
        points = self.frame.xyz.reshape(-1, 3).astype(np.float64)
        return self._meshes(self.objects, triangles[keep], tri_labels[keep], points)

    def export(self, path, format: str | None = None):
        """Write the segmentation to disk; see :func:`scenecut3d.export.export_segmentation`.

        ``seg.export("scene.glb")`` writes a glTF binary scene with one node per segment;
        ``seg.export("segments/", format="ply")`` one PLY per segment plus the label image, the
        overlay and the JSON summary.
        """
        from .export import export_segmentation

        return export_segmentation(self, path, format)

    def _of_kind(self, kind: str | None) -> list:
        if kind is None:
            return list(self.segments)
        if kind not in ("plane", "object"):
            raise ValueError(f"kind must be 'plane', 'object' or None, got {kind!r}")
        return [s for s in self.segments if s.kind == kind]

    def _meshes(self, segments, triangles, tri_labels, points) -> dict:
        """Split grid triangles by segment into ``trimesh.Trimesh`` with per-vertex colours."""
        import trimesh

        rgba = np.concatenate([self.frame.color.reshape(-1, 3), np.full((self.labels.size, 1), 255, np.uint8)], axis=1)
        order = np.argsort(tri_labels, kind="stable")
        bounds = np.searchsorted(tri_labels[order], [[s.id, s.id + 1] for s in segments]) if segments else []
        meshes = {}
        for s, (lo, hi) in zip(segments, bounds):
            pixel, faces = np.unique(triangles[order[lo:hi]], return_inverse=True)
            meshes[s.id] = trimesh.Trimesh(vertices=points[pixel], faces=faces.reshape(-1, 3),
                                           vertex_colors=rgba[pixel], process=False)
        return meshes


def segment_palette(n: int) -> np.ndarray:
    """(n, 3) uint8 distinct colours (golden-ratio hues), entry 0 black."""
    import colorsys

    hues = (np.arange(n) * 0.618033988749895) % 1.0
    colors = np.array([colorsys.hsv_to_rgb(h, 0.85, 0.95) for h in hues]) * 255
    colors[0] = 0
    return colors.astype(np.uint8)


# Plane-mesh vertices whose ray meets the plane at less than ~2.9° are dropped as grazing, and
# those beyond 1.25 times the segment's farthest measured depth as extrapolated too far.
_MIN_RAY_COSINE = 0.05
_PLANE_MESH_REACH = 1.25


class SegmentClouds(NamedTuple):
    """What :meth:`Segmentation.point_clouds` returns: clouds and the pixel of every point, by segment id."""

    clouds: dict
    pixels: dict


def _grid_triangles(labels: np.ndarray, usable: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Triangles of the organized grid whose three corners are usable pixels of one label.

    A cell with corners ``a = (v, u)``, ``b = (v + 1, u)``, ``c = (v, u + 1)``, ``d = (v + 1, u + 1)``
    gives ``(a, b, c)`` and ``(c, b, d)`` when all four share a label, or the one triangle of the
    three that do. Every triangle winds counter-clockwise as seen in the image, i.e. faces the camera.

    Returns
    -------
    triangles : (T, 3) int64
        Flat pixel indices ``v * W + u``.
    labels : (T,) int
        The label of each triangle.
    """
    h, w = labels.shape
    lab = np.where(usable, labels, 0)
    idx = np.arange(h * w, dtype=np.int64).reshape(h, w)
    a, b, c, d = lab[:-1, :-1], lab[1:, :-1], lab[:-1, 1:], lab[1:, 1:]
    ia, ib, ic, id_ = idx[:-1, :-1], idx[1:, :-1], idx[:-1, 1:], idx[1:, 1:]
    abc, cbd = (a == b) & (b == c), (c == b) & (b == d)
    cases = [
        ((a != 0) & abc, (ia, ib, ic), a),
        ((d != 0) & cbd, (ic, ib, id_), d),
        ((a != 0) & (a == b) & (b == d) & (c != a), (ia, ib, id_), a),
        ((a != 0) & (a == c) & (c == d) & (b != a), (ia, id_, ic), a),
    ]
    triangles = np.concatenate([np.stack([corner[mask] for corner in corners], axis=1) for mask, corners, _ in cases])
    tri_labels = np.concatenate([label[mask] for mask, _, label in cases])
    return triangles, tri_labels


def assemble_segmentation(frame: Frame, normals: np.ndarray, boundary: BoundaryMap, hierarchy: Hierarchy,
                          scores: NodeScores, cut: Cut, config: SceneCutConfig | None = None,
                          timings: dict | None = None) -> Segmentation:
    """Turn the selected nodes of a cut into labelled segments.

    Nodes that took the same candidate plane become one surface, refitted on all its points; a
    surface that ends up with fewer than ``min_plane_inliers`` points or less than
    ``min_plane_area`` m² is discarded as a plane, as the paper's size filters discard small
    planes, and reported as an object.
    """
    config = config or SceneCutConfig()
    nodes = cut.nodes
    node_label = scores.node_label[nodes]
    # Group key: candidate plane index for planes, P + node for objects.
    n_candidates = len(scores.candidates)
    keys, group_of_node = np.unique(np.where(node_label >= 0, node_label, n_candidates + nodes), return_inverse=True)
    n_groups = len(keys)
    group_moments = scores.moments.take(nodes).sum_groups(group_of_node, n_groups)
    group_normals, group_offsets, _ = group_moments.fit_planes()
    group_z3 = np.bincount(group_of_node, weights=scores.sum_z3[nodes], minlength=n_groups)
    with np.errstate(invalid="ignore", divide="ignore"):
        group_area = group_z3 / (frame.intrinsics.fx * frame.intrinsics.fy * np.abs(group_offsets))
    is_plane = ((keys < n_candidates) & (group_moments.count >= config.scaled("min_plane_inliers", frame.valid.size))
                & (group_area >= config.min_plane_area))
    group_pixels = np.bincount(group_of_node, weights=scores.pixels[nodes], minlength=n_groups)
    order = np.lexsort((-group_pixels, ~is_plane))
    segment_of_group = np.empty(n_groups, dtype=np.int32)
    segment_of_group[order] = np.arange(1, n_groups + 1, dtype=np.int32)

    segment_of_node = np.zeros(hierarchy.n_nodes, dtype=np.int32)
    segment_of_node[nodes] = segment_of_group[group_of_node]
    labels = segment_of_node[cut.leaf_node][hierarchy.leaf_labels]

    flat_labels = labels.ravel()
    pixel_count = np.bincount(flat_labels, minlength=n_groups + 1)
    rgb = frame.color.reshape(-1, 3).astype(np.float64)
    color_sum = np.stack([np.bincount(flat_labels, weights=rgb[:, c], minlength=n_groups + 1) for c in range(3)], axis=1)
    mean_color = np.rint(color_sum / np.maximum(pixel_count, 1)[:, None]).astype(np.uint8)
    valid_index = np.flatnonzero(frame.valid.ravel())
    valid_labels = flat_labels[valid_index]
    by_segment = valid_index[np.argsort(valid_labels, kind="stable")]
    splits = np.searchsorted(np.sort(valid_labels), np.arange(1, n_groups + 2))

    node_order = np.argsort(group_of_node, kind="stable")
    node_splits = np.searchsorted(group_of_node[node_order], np.arange(n_groups + 1))
    segments = []
    for g in order:
        sid = int(segment_of_group[g])
        plane = area = None
        if is_plane[g]:
            plane = np.append(group_normals[g], group_offsets[g])
            area = float(group_area[g])
        segments.append(Segment(sid, "plane" if is_plane[g] else "object", int(pixel_count[sid]),
                                by_segment[splits[sid - 1]:splits[sid]], mean_color[sid], plane, area,
                                nodes[node_order[node_splits[g]:node_splits[g + 1]]]))
    return Segmentation(labels, segments, frame, normals, boundary, hierarchy, scores, cut, dict(timings or {}))
