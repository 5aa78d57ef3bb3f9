"""Result stage: the Segmentation every output reads from.

The selected nodes of the cut become segments: nodes labelled with the same candidate plane merge
into one surface (a floor split by chairs is one segment), and so does a node that continues such a
surface across a weak contour (a table's far end, bent away from the plane by the sensor's depth
distortion, or a table top cut in two planes by a band of texture); every other selected node is
an object.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass, field
from typing import NamedTuple

import cv2
import numpy as np
from scipy import ndimage as ndi

from . import _native
from ._validate import positive_number
from .boundary import BoundaryMap
from .config import SceneCutConfig
from .energies import NodeScores, flat_enough, large_enough_plane, visible_area
from .frame import Frame, all_finite
from .geometry import RegionMoments
from .hierarchy import Hierarchy
from .labels import tint_labels
from .sensor import axial_noise
from .treecut import Cut

__all__ = ["Segment", "Segmentation", "SegmentClouds", "OrientedBox", "COORDINATES", "assemble_segmentation"]

# What segments.json and the GLB extras say about the quantities they hold.
COORDINATES = {
    "frame": "camera", "units": "m", "x": "right", "y": "down", "z": "forward",
    "plane": "a x + b y + c z + d = 0, unit normal (a, b, c) toward the camera (d > 0)",
    "box_2d": "[x0, y0, x1, y1] pixel columns x and rows y, x1 and y1 exclusive: labels[y0:y1, x0:x1]",
    "oriented_box": "points p = center + rotation @ q with |q_i| <= extent_i / 2; rotation's columns are the box axes",
}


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
        For planes, the area of the measured surface in m²: its points' footprints on the plane
        (pixels without depth, which the plane-size test counts, are left out).
    nodes : (k,) int64
        The hierarchy nodes that make up the segment.
    centroid : (3,) float64 or None
        Mean of its valid points (camera frame, metres).
    bounds : (2, 3) float64 or None
        Axis-aligned box of its valid points: ``bounds[0]`` the minimum, ``bounds[1]`` the maximum corner.
    box_2d : (4,) int64 or None
        ``(x0, y0, x1, y1)``: the columns ``x0 <= u < x1`` and rows ``y0 <= v < y1`` that hold all its
        pixels (ends exclusive, so ``labels[y0:y1, x0:x1]`` is the box).
    rms : float or None
        For planes, the root-mean-square distance of its points to :attr:`plane`, in metres.

    The last four are None for a segment built by hand without them.
    """

    id: int
    kind: str
    pixel_count: int
    indices: np.ndarray
    color: np.ndarray
    plane: np.ndarray | None
    area: float | None
    nodes: np.ndarray
    centroid: np.ndarray | None = None
    bounds: np.ndarray | None = None
    box_2d: np.ndarray | None = None
    rms: float | None = None

    @property
    def point_count(self) -> int:
        return int(len(self.indices))

    def __repr__(self) -> str:
        extra = f", area={self.area:.3g} m²" if self.kind == "plane" and self.area is not None else ""
        return f"Segment(id={self.id}, {self.kind}, {self.pixel_count} pixels, {self.point_count} points{extra})"

    def to_dict(self) -> dict:
        """Its statistics as JSON-ready values (no per-point data); see :data:`COORDINATES` for the conventions.

        :meth:`Segmentation.to_dict` adds ``oriented_box``, which needs the frame's points.
        """
        out = {"id": self.id, "kind": self.kind, "pixel_count": self.pixel_count, "point_count": self.point_count,
               "color": [int(c) for c in self.color], "centroid_m": _list(self.centroid),
               "box_2d": _list(self.box_2d, int),
               "bounds_m": None if self.bounds is None else {"min": _list(self.bounds[0]), "max": _list(self.bounds[1])}}
        if self.kind == "plane":
            out["plane"] = [float(v) for v in self.plane]
            out["area_m2"] = float(self.area)
            out["rms_m"] = None if self.rms is None else float(self.rms)
        return out


class OrientedBox(NamedTuple):
    """A box around a segment's points: ``p = center + rotation @ q`` with ``|q_i| <= extent_i / 2``."""

    center: np.ndarray
    extent: np.ndarray
    rotation: np.ndarray

    def to_dict(self) -> dict:
        return {"center": _list(self.center), "extent": _list(self.extent), "rotation": self.rotation.tolist()}


def _list(values, cast=float):
    return None if values is None else [cast(v) for v in values]


@dataclass(eq=False)
class Segmentation:
    """The segmentation of one frame, with the intermediate products kept for inspection.

    Attributes
    ----------
    labels : (H, W) int32
        Segment id of every pixel, aligned with the input images; 0 only where nothing could be
        assigned. No segment is without a valid point: the pixels of a region of the cut that has
        none join the nearest segments (see :func:`assemble_segmentation`).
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
    config : SceneCutConfig or None
        The parameters that made it (with the boundary detector's ``objectness_scale`` filled in).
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
    config: SceneCutConfig | None = None

    def __len__(self) -> int:
        return len(self.segments)

    @property
    def source(self) -> dict:
        """What the frame was made from (:attr:`Frame.source`): depth scale and image files, when known."""
        return self.frame.source

    def __repr__(self) -> str:
        h, w = self.labels.shape
        return f"Segmentation({w}×{h}, {len(self.planes)} planes, {len(self.objects)} objects)"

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
        return tint_labels(self.frame.color, self.labels, alpha=float(alpha), planes=self.kind_image() == 1)

    def to_dict(self) -> dict:
        """A JSON-ready summary (``segments.json``): how it was made and every segment's statistics.

        Returns
        -------
        dict
            ``coordinates`` (:data:`COORDINATES`: camera frame, metres, the conventions of the
            fields below), ``scenecut3d_version``, ``width``, ``height``, ``intrinsics``,
            ``depth_scale`` (the raw units per metre the depth was divided by; None for a
            :class:`Frame` built from points), ``source`` (``color`` and ``depth``
            paths when known), ``config`` (:class:`SceneCutConfig` fields, None when unknown),
            ``n_planes``, ``n_objects``, ``timings_s`` and ``segments``:
            every :meth:`Segment.to_dict` with its ``oriented_box`` (:meth:`oriented_boxes`).
        """
        h, w = self.labels.shape
        boxes = self.oriented_boxes()
        source = {k: v for k, v in self.source.items() if k != "depth_scale"}
        return {"coordinates": dict(COORDINATES), "scenecut3d_version": _version(), "width": w, "height": h,
                "intrinsics": self.frame.intrinsics.to_dict(), "depth_scale": self.source.get("depth_scale"),
                "source": source, "config": None if self.config is None else self.config.to_dict(),
                "n_planes": len(self.planes), "n_objects": len(self.objects), "timings_s": dict(self.timings),
                "segments": [{**s.to_dict(), "oriented_box": None if s.id not in boxes else boxes[s.id].to_dict()}
                             for s in self.segments]}

    def oriented_boxes(self, kind: str | None = None) -> dict:
        """An oriented box around each segment's valid points.

        Points that span three dimensions get Open3D's ``OrientedBoundingBox.create_from_points``:
        aligned with the principal axes of their convex hull (fast; not the minimum-volume box).
        Flat ones (a plane seen without noise, a patch at one quantised depth), whose hull Qhull
        cannot build in 3-D, get the minimum-area rectangle in their plane (trimesh's
        ``bounds.oriented_bounds_2D``), of zero thickness; collinear ones their axis-aligned box,
        with the identity rotation.

        Parameters
        ----------
        kind : {"plane", "object"}, optional
            Only segments of this kind; all segments by default.

        Returns
        -------
        dict of int to OrientedBox
            Keyed by segment id, in camera coordinates (metres); segments without valid points are left out.
        """
        import open3d as o3d
        import trimesh

        xyz = self.frame.xyz.reshape(-1, 3)
        out = {}
        for s in self._of_kind(kind):
            if not s.point_count:
                continue
            points = xyz[s.indices].astype(np.float64)
            mean = points.mean(axis=0)
            _, spread, axes = np.linalg.svd(points - mean, full_matrices=False)
            # float32 points of a flat surface keep a relative thickness of ~1e-7 from rounding
            rank = int(np.count_nonzero(spread > _FLAT_SPREAD * spread[0]))
            if rank == 3:
                box = o3d.geometry.OrientedBoundingBox.create_from_points(o3d.utility.Vector3dVector(points))
                out[s.id] = OrientedBox(np.asarray(box.center), np.asarray(box.extent), np.asarray(box.R))
            elif rank == 2:
                # The minimum-area rectangle of the points in their plane (spanned by axes[0], axes[1]).
                to_origin, size = trimesh.bounds.oriented_bounds_2D((points - mean) @ axes[:2].T)
                pose = np.linalg.inv(to_origin)
                first, second = (axes[:2].T @ pose[:2, :2]).T  # the box axes in 3-D
                out[s.id] = OrientedBox(mean + axes[:2].T @ pose[:2, 2], np.array([size[0], size[1], 0.0]),
                                        np.column_stack([first, second, np.cross(first, second)]))
            else:
                lo, hi = points.min(axis=0), points.max(axis=0)
                out[s.id] = OrientedBox((lo + hi) / 2, hi - lo, np.eye(3))
        return out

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
        """One ``trimesh.Trimesh`` per planar segment: the footprints of its measured pixels on its plane.

        Every pixel of the segment with a valid point becomes the quad where the rays through its
        four corners ``((u ± 1/2 - cx) / fx, (v ± 1/2 - cy) / fy, 1)`` meet :attr:`Segment.plane`
        (two triangles; neighbouring pixels share corners), so the mesh covers exactly what was
        measured, as :attr:`Segment.area` does: what occludes the plane and where it has no depth
        stay holes, and it reaches no farther than the segment's points. A pixel one of whose
        corner rays meets the plane behind the camera, at a grazing angle or more than 25 % away
        from the pixel's measured depth (near the horizon) is left out. Each
        vertex has the mean colour of the segment's pixels around it; triangles face the camera
        (their normals agree with the plane's).

        Returns
        -------
        dict of int to trimesh.Trimesh
            Keyed by segment id, in camera coordinates (metres); a mesh without faces when no
            pixel of the segment qualifies.
        """
        import trimesh

        k = self.frame.intrinsics
        h, w = self.labels.shape
        # corner (i, j) of the (H + 1) × (W + 1) grid is the image point (u, v) = (j - 1/2, i - 1/2)
        cu = (np.arange(w + 1) - 0.5 - k.cx) / k.fx
        cv = (np.arange(h + 1) - 0.5 - k.cy) / k.fy
        corner_rays = np.stack(np.broadcast_arrays(cu[None, :], cv[:, None], 1.0), axis=-1).reshape(-1, 3)
        colors = self.frame.color.reshape(-1, 3).astype(np.float64)
        meshes = {}
        for s in self.planes:
            pixels = s.indices  # the segment's pixels with a valid point
            v, u = np.divmod(pixels, w)
            a = v * (w + 1) + u
            quads = np.stack([a, a + w + 1, a + 1, a + w + 2], axis=1)  # (v, u), (v+1, u), (v, u+1), (v+1, u+1)
            rays = corner_rays[quads]
            facing = rays @ s.plane[:3]
            with np.errstate(divide="ignore", invalid="ignore"):
                # ray-plane intersection depth; unit normal, so cos(angle to the ray) = -facing / |ray|
                z = -s.plane[3] / facing
                measured = self.frame.xyz.reshape(-1, 3)[pixels, 2].astype(np.float64)[:, None]
                usable = ((-facing > _MIN_RAY_COSINE * np.linalg.norm(rays, axis=2)) & (z > 0)
                          & (np.abs(z - measured) <= _MAX_CORNER_DEPARTURE * measured)).all(axis=1)
            corners, faces = np.unique(quads[usable], return_inverse=True)
            faces = faces.reshape(-1, 4)
            # corner depth from its ray, the same for every pixel around it
            depth = -s.plane[3] / (corner_rays[corners] @ s.plane[:3])
            around = np.bincount(faces.ravel(), minlength=len(corners))
            mean = np.stack([np.bincount(faces.ravel(), weights=np.repeat(colors[pixels[usable], c], 4),
                                         minlength=len(corners)) for c in range(3)], axis=1) / np.maximum(around, 1)[:, None]
            rgba = np.concatenate([np.rint(mean), np.full((len(corners), 1), 255.0)], axis=1).astype(np.uint8)
            # (a, b, c) and (c, b, d) wind counter-clockwise in the image: they face the camera
            triangles = np.concatenate([faces[:, [0, 1, 2]], faces[:, [2, 1, 3]]])
            meshes[s.id] = trimesh.Trimesh(vertices=corner_rays[corners] * depth[:, None], faces=triangles,
                                           vertex_colors=rgba, process=False)
        return meshes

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
        slope_limit = positive_number(slope_limit, "slope_limit")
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

    def to_open3d(self, organized: bool = False):
        """The labelled frame as one ``open3d.t.geometry.PointCloud``.

        Parameters
        ----------
        organized : bool
            False (the default): the valid points only, in row-major pixel order. True: one point
            per pixel, row by row (``labels.ravel()``'s order), NaN positions where the depth is
            invalid: what :meth:`scenecut3d.Frame.from_open3d` reads back with the frame's intrinsics.

        Returns
        -------
        open3d.t.geometry.PointCloud
            ``positions`` (N, 3) float32 in the camera frame (metres; x right, y down, z forward),
            ``colors`` (N, 3) float32 RGB in [0, 1], ``normals`` (N, 3) float32
            (:meth:`point_normals`) and ``labels`` (N, 1) int32, the segment id (0 unassigned).

        Examples
        --------
        >>> from scenecut3d import SceneCut
        >>> from scenecut3d.synthetic import default_scene
        >>> seg = SceneCut()(default_scene().frame())
        >>> cloud = seg.to_open3d()
        >>> sorted(cloud.point), len(cloud.point.positions) == int(seg.frame.valid.sum())
        (['colors', 'labels', 'normals', 'positions'], True)
        """
        import open3d as o3d

        keep = slice(None) if organized else self.frame.valid.ravel()
        cloud = o3d.t.geometry.PointCloud()
        attributes = {"positions": self.frame.xyz.reshape(-1, 3), "colors": self.frame.color.reshape(-1, 3) / np.float32(255),
                      "normals": self.point_normals().reshape(-1, 3), "labels": self.labels.reshape(-1, 1).astype(np.int32)}
        for name, values in attributes.items():
            cloud.point[name] = o3d.core.Tensor(np.ascontiguousarray(values[keep]))
        return cloud

    def point_normals(self) -> np.ndarray:
        """(H, W, 3) float32 unit normals of the points, facing the camera, for exports.

        :attr:`normals` (PCL's integral-image normals) where PCL gives one; where it does not (near
        depth jumps and in noisy depth: about a third of the points of a Kinect-like frame), a
        plane's pixel takes its plane's normal and an object's pixel the normal of the nearest
        pixel of the same segment that has one; (0, 0, 0) where neither exists (pixels without a
        valid point, segments without any normal).
        """
        normals = self.normals.astype(np.float32, copy=True)
        defined = all_finite(normals)
        plane_normals = np.zeros((len(self.segments) + 1, 3), np.float32)
        for s in self.planes:
            plane_normals[s.id] = s.plane[:3]
        on_plane = ~defined & (self.kind_image() == 1)
        normals[on_plane] = plane_normals[self.labels[on_plane]]
        defined |= on_plane
        if defined.any() and not defined.all():
            rows, cols = ndi.distance_transform_edt(~defined, return_distances=False, return_indices=True)
            same = ~defined & (self.labels[rows, cols] == self.labels)
            normals[same] = normals[rows[same], cols[same]]
            defined |= same
        normals[~defined | ~self.frame.valid] = 0
        return normals

    def export(self, path, format: str | None = None):
        """Write the segmentation to disk; see :func:`scenecut3d.export.export_segmentation`.

        ``seg.export("scene.glb")`` writes a glTF binary scene with one node per segment;
        ``seg.export("scene.ply")`` the labelled cloud (points, colours, normals, segment ids) as
        one PLY file and ``seg.export("scene.pcd")`` as one organized PCD file (PCL's
        ``PointXYZRGBL``); ``seg.export("segments/", format="ply")`` one PLY per segment plus the
        label image, the overlay and the JSON summary.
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


# A plane-mesh pixel is left out when a corner ray meets the plane at less than ~2.9° (grazing),
# or farther than 25 % from the pixel's measured depth (near the horizon, where a half-pixel step
# runs far along the plane, and where the fit departs from far noisy depth).
_MIN_RAY_COSINE = 0.05
_MAX_CORNER_DEPARTURE = 0.25
# A segment's points are flat (or collinear) when their spread across is below this share of
# their largest spread (singular values of the centred points).
_FLAT_SPREAD = 1e-6


def _version() -> str:
    from . import __version__

    return __version__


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


#: Depth step across a contour, relative to the depth, up to which the surfaces on its sides meet.
_CONTINUOUS_STEP = 0.01
#: Share of a contour's pixel pairs that must meet for one side to continue the other.
_CONTINUOUS_SHARE = 0.5
#: UCM level up to which a contour is weak: texture or shading, not the outline of a thing.
_WEAK_CONTOUR = 0.3
#: Share of an object's normals within ``duplicate_plane_angle`` of a plane's, or of its points within
#: the plane's tolerance, for it to lie on the plane's surface.
_ALIGNED_SHARE = 0.8
#: Points within this many σ of Eq. 8's distance term lie on a plane: the band holding 95 % of a
#: Gaussian's samples, so that a surface whose noise is the sensor model's passes the share above.
_ON_PLANE_SIGMAS = 2.0
#: Distance (px at 640 × 480) to either side of a contour at which convexity is measured.
_CONVEX_REACH = 4
#: A point of an absorbed small region farther than this many σ of Eq. 8's distance term from the
#: plane that took it is off the plane (the band holding 99.7 % of a Gaussian's samples).
_OFF_PLANE_SIGMAS = 3.0
#: Angle (degrees) between normals within which a concave connection counts as convex: LCCP's
#: concavity tolerance (its default in PCL), for the noise of nearly flat connections.
_CONCAVITY_TOLERANCE = 10.0
#: Share of a contour's oriented pixel pairs that must meet convexly for two objects to be one.
_CONVEX_SHARE = 0.5
#: UCM level (mean boundary probability) below which a contour is more likely no boundary than one.
_EVEN_ODDS = 0.5
#: Fewest pixel pairs of a contour whose shares decide a union.
_MIN_CONTOUR = 10


class _Contours(NamedTuple):
    """The pixel pairs (4-neighbours) on the contours between groups, one column each."""

    sides: np.ndarray  # (2, M) group on either side
    level: np.ndarray  # (M,) UCM level of the contour: altitude of the two leaves' lowest common ancestor
    meets: np.ndarray  # (M,) depth continuous: a step of at most _CONTINUOUS_STEP of the depth
    measured: np.ndarray  # (M,) depth on both sides
    convex: np.ndarray  # (M,) the surfaces _CONVEX_REACH px to either side meet convexly
    oriented: np.ndarray  # (M,) points and normals on both of those sides


def _group_contours(frame: Frame, normals: np.ndarray, hierarchy: Hierarchy, group_of_leaf: np.ndarray) -> _Contours:
    """Every contour pixel pair between the groups of ``group_of_leaf`` (leaf → group), with its
    UCM level, depth continuity and convexity.

    Convexity is LCCP's criterion (Stein et al. 2014, Eq. 3 and its concavity tolerance): points
    x₁, x₂ with normals n₁, n₂ toward the camera meet convexly when ``(n₁ − n₂)·(x₁ − x₂) > 0`` or
    the normals are within ``_CONCAVITY_TOLERANCE`` degrees, taken ``_CONVEX_REACH`` px (at
    640 × 480) to either side of the contour, beyond the normals smoothed across it. One native pass
    over the image (``_native.contour_pairs``, float32 as numpy computes it).
    """
    leaf = hierarchy.leaf_labels
    h, w = leaf.shape
    reach = max(1, round(_CONVEX_REACH * np.sqrt(h * w / (640 * 480))))
    pairs = _native.contour_pairs(leaf, np.ascontiguousarray(group_of_leaf, dtype=np.int64),
                                  np.ascontiguousarray(normals, dtype=np.float32), frame.xyz, reach, _CONTINUOUS_STEP,
                                  float(np.cos(np.deg2rad(_CONCAVITY_TOLERANCE))))
    sides, leaves = pairs["sides"], pairs["leaves"]
    meets, measured, convex, oriented = pairs["meets"], pairs["measured"], pairs["convex"], pairs["oriented"]
    level = hierarchy.altitudes[hierarchy.tree.lowest_common_ancestor(leaves[0], leaves[1])] if sides.shape[1] else np.zeros(0)
    return _Contours(sides, level, meets, measured, convex, oriented)


def _contour_pairs(contours: _Contours, group_id: np.ndarray, n_groups: int):
    """The group pairs that share a contour under the mapping ``group_id`` (old → current group):
    ``(first, second, length, meet share, convex share, mean level)``, one entry per pair."""
    sides = group_id[contours.sides]
    apart = sides[0] != sides[1]
    sides = sides[:, apart]
    key = np.minimum(sides[0], sides[1]).astype(np.int64) * n_groups + np.maximum(sides[0], sides[1])
    if n_groups * n_groups <= 8 * len(key) + 4096:  # np.unique's result by counting: O(pairs + groups²), no sort
        counts = np.bincount(key, minlength=n_groups * n_groups)
        pairs = np.flatnonzero(counts)
        rank = np.cumsum(counts > 0) - 1
        index, length = rank[key], counts[pairs]
    else:
        pairs, index, length = np.unique(key, return_inverse=True, return_counts=True)
    total = lambda values: np.bincount(index, weights=values[apart], minlength=len(pairs))
    meet_share = total(contours.meets) / np.maximum(total(contours.measured), 1)
    convex_share = total(contours.convex) / np.maximum(total(contours.oriented), 1)
    first, second = np.divmod(pairs, n_groups)
    return first, second, length, meet_share, convex_share, total(contours.level) / np.maximum(length, 1)


def _fringes_off_planes(frame: Frame, labels: np.ndarray, scored_labels: np.ndarray, planes: np.ndarray,
                        config: SceneCutConfig) -> np.ndarray:
    """``labels`` (ids 1 to ``len(planes)``) with the points of absorbed small regions that lie off
    the plane which took them given to a segment near them that they fit.

    Small regions are absorbed into a neighbouring leaf before the cut (:attr:`Hierarchy.scored_labels`
    −1) and never enter a fit. Along a depth edge they are the sensor's mixed pixels and shadow
    fringes, whose depth lies between the two surfaces: a plane that took them would report points
    farther than ``_OFF_PLANE_SIGMAS`` σ (Eq. 8's σ = ``sqrt(σd² + noise(z)²)``) off its surface.
    Such a point joins the segment of highest, else of lowest, id within half the side of a square
    of ``min_segment_pixels`` (the largest region absorbed; 9 px at the default 300) that is not its
    plane and that it fits: an object (the outline of the thing in front), or a plane it lies on.
    Without one, it stays.
    """
    # The highest and lowest ids within the reach: the segments on either side of a border (ids, 1 to
    # len(planes), fit 16 bits, which OpenCV's morphology takes, unless a frame keeps 65 536 segments).
    reach = max(1, round(np.sqrt(config.scaled("min_segment_pixels", labels.size)) / 2))
    window = (2 * reach + 1, 2 * reach + 1)
    if len(planes) < 2**16:
        ids, kernel = labels.astype(np.uint16), np.ones(window, np.uint8)
        highest, lowest = cv2.dilate(ids, kernel), cv2.erode(ids, kernel)
    else:
        highest, lowest = ndi.grey_dilation(labels, size=window), ndi.grey_erosion(labels, size=window)
    # Only the points of absorbed pixels with another segment within the reach can move.
    candidates = np.flatnonzero((highest != lowest) & (scored_labels < 0))
    points = np.take(frame.xyz.reshape(-1, 3), candidates, axis=0).astype(np.float64)
    own = labels.ravel()[candidates]
    keep = np.isfinite(points[:, 2]) & ~np.isnan(planes[own - 1, 0])  # a point, in a plane
    candidates, own, points = candidates[keep], own[keep], points[keep]
    if not len(candidates):
        return labels
    tolerance = _OFF_PLANE_SIGMAS * np.sqrt(config.sigma_d**2 + axial_noise(points[:, 2]) ** 2)

    def fits(segment, index):  # objects take any point; a plane, those within its tolerance
        plane = planes[segment - 1]
        with np.errstate(invalid="ignore"):
            distance = np.abs(np.einsum("ij,ij->i", points[index], plane[:, :3]) + plane[:, 3])
            return np.isnan(plane[:, 0]) | (distance <= tolerance[index])

    off = np.flatnonzero(~fits(own, slice(None)))
    target = own[off]
    for near in (lowest, highest):  # the highest, where both fit
        candidate = near.ravel()[candidates[off]].astype(labels.dtype)
        take = (candidate != own[off]) & fits(candidate, off)
        target[take] = candidate[take]
    moved = target != own[off]
    if not moved.any():
        return labels
    labels = labels.copy()
    labels.ravel()[candidates[off[moved]]] = target[moved]
    return labels


def _plane_continuations(frame: Frame, normals: np.ndarray, contours: _Contours, group_of_leaf: np.ndarray,
                         leaf_labels: np.ndarray, moments: RegionMoments, planes: np.ndarray, is_plane: np.ndarray,
                         config: SceneCutConfig) -> np.ndarray:
    """(G,) the group whose segment each group's pixels join: its own, or the plane it continues.

    An object group, or a plane group smaller than its neighbour, continues a plane group it borders
    (directly, or through groups that continue it) when their common contour is weak (mean UCM
    level at most ``_WEAK_CONTOUR``), the depth across it is continuous (at least
    ``_CONTINUOUS_SHARE`` of its pixel pairs with depth on both sides step by at most
    ``_CONTINUOUS_STEP`` of the depth) and, on every second row and column, ``_ALIGNED_SHARE`` of
    the object's points have a normal within ``config.duplicate_plane_angle`` of the plane's or lie
    within ``_ON_PLANE_SIGMAS`` σ of it, σ = ``sqrt(σd² + noise(z)²)`` as in Eq. 8's distance term:
    the same surface, cut off the plane's fit by the sensor's low-frequency depth error. A plane
    group also continues a plane when the union of their points (``moments``, with every group already
    joined to it) is itself flat enough for a plane (:func:`~scenecut3d.energies.flat_enough`): pieces
    of a far wall whose fits the sensor's quantisation tilts apart. A thing on the surface keeps its
    own segment: its outline is a strong contour, or a depth step.
    """
    n_groups = len(is_plane)
    target = np.arange(n_groups)
    if not is_plane.any() or is_plane.all() or not contours.sides.shape[1]:
        return target
    first, second, length, meet_share, _, mean_level = _contour_pairs(contours, target, n_groups)
    candidate = (meet_share >= _CONTINUOUS_SHARE) & (mean_level <= _WEAK_CONTOUR)
    first, second = first[candidate], second[candidate]
    by_length = np.argsort(-length[candidate], kind="stable")
    first, second = first[by_length], second[by_length]
    sampled_group = group_of_leaf[leaf_labels[::2, ::2]].ravel()
    size = np.bincount(sampled_group, minlength=n_groups)  # a plane continues a larger one only
    movable = np.zeros(n_groups, dtype=bool)
    for g, h in ((first, second), (second, first)):
        movable[g[~is_plane[g] | (is_plane[h] & (size[g] < size[h]))]] = True
    if not movable.any():
        return target
    # On every second row and column of the groups that may move: their share of normals aligned
    # with, and of points on, each plane.
    plane_groups = np.flatnonzero(is_plane)
    column = np.full(n_groups, -1)
    column[plane_groups] = np.arange(len(plane_groups))
    sampled = np.flatnonzero(movable[sampled_group])
    sampled_group = sampled_group[sampled]
    # The sampled pixels' flat indices in the full image: gathered without copying the sampled grid.
    rows, cols = np.divmod(sampled, (leaf_labels.shape[1] + 1) // 2)
    pixel = 2 * rows * leaf_labels.shape[1] + 2 * cols
    sampled_normals = np.take(normals.reshape(-1, 3), pixel, axis=0)
    sampled_points = np.take(frame.xyz.reshape(-1, 3), pixel, axis=0).astype(np.float64)
    cos_min = np.cos(np.deg2rad(config.duplicate_plane_angle))
    with np.errstate(invalid="ignore"):  # NaN normals and points are neither aligned nor on a plane
        tolerance = _ON_PLANE_SIGMAS * np.sqrt(config.sigma_d**2 + axial_noise(sampled_points[:, 2]) ** 2)
        share = np.zeros((n_groups, len(plane_groups)))
        for j, p in enumerate(plane_groups):
            aligned = sampled_normals @ planes[p, :3] >= cos_min
            on_plane = np.abs(sampled_points @ planes[p, :3] + planes[p, 3]) <= tolerance
            share[:, j] = np.maximum(np.bincount(sampled_group, weights=aligned, minlength=n_groups),
                                     np.bincount(sampled_group, weights=on_plane, minlength=n_groups))
    with_point = all_finite(sampled_points)
    points = np.maximum(np.bincount(sampled_group, weights=with_point, minlength=n_groups), 1)
    same_surface = share / points[:, None] >= _ALIGNED_SHARE

    def flat_union(g, plane):
        members = np.flatnonzero((target == plane) | (np.arange(n_groups) == g))
        union = moments.take(members).sum_groups(np.zeros(len(members), np.int64), 1)
        return bool(flat_enough(union, union.fit_planes()[2], config)[0])

    changed = True
    while changed:  # an object joined to a plane lets the objects beyond it join too
        changed = False
        for g, h in zip(np.concatenate([first, second]), np.concatenate([second, first])):
            plane = target[h]
            if (target[g] == g and movable[g] and is_plane[plane] and plane != g
                    and (not is_plane[g] or size[g] < size[plane])
                    and (same_surface[g, column[plane]] or (is_plane[g] and flat_union(g, plane)))):
                target[g] = plane
                changed = True
    return target


def _convex_unions(contours: _Contours, target: np.ndarray, is_plane: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``target`` with object groups joined where they are parts of one thing: LCCP's criterion
    (Stein et al. 2014) on the contour between them, each measure at its even odds.

    Two object segments join when most of their contour is depth continuous
    (``_CONTINUOUS_SHARE``), convex (half of its oriented pixel pairs, :func:`_group_contours`)
    and its mean UCM level is below 0.5 (above it, the boundary model calls the contour more likely
    a boundary than not): the faces of a box, a mug and its handle, a shirt and trousers. Two things side by side
    meet in a concave crease or a depth step, or across a strong contour. The part with the most
    ``points`` names the union.
    """
    n_groups = len(target)
    first, second, length, meet_share, convex_share, mean_level = _contour_pairs(contours, target, n_groups)
    objects = ~is_plane[first] & ~is_plane[second]
    joined = (objects & (length >= _MIN_CONTOUR) & (meet_share >= _CONTINUOUS_SHARE)
              & (convex_share >= _CONVEX_SHARE) & (mean_level < _EVEN_ODDS))
    if not joined.any():
        return target
    union = np.arange(n_groups)

    def root(g):
        while union[g] != g:
            union[g] = union[union[g]]
            g = union[g]
        return g

    for g, h in zip(first[joined], second[joined]):
        a, b = root(g), root(h)
        if a != b:
            union[max(a, b)] = min(a, b)
    component = np.array([root(g) for g in range(n_groups)])
    # Each component is named by its member with the most points.
    by_points = np.lexsort((-points, component))
    leader = np.empty(n_groups, dtype=np.int64)
    starts = np.flatnonzero(np.r_[True, np.diff(component[by_points]) != 0])
    leader[component[by_points[starts]]] = by_points[starts]
    return leader[component[target]]


def _refit_joined_planes(moments: RegionMoments, target: np.ndarray, is_plane: np.ndarray, normals: np.ndarray,
                         offsets: np.ndarray) -> None:
    """In place: a plane group that took in other plane groups (``target``) gets the plane fitted on
    the points of all of them (the objects it took in stay out of the fit)."""
    joined = is_plane & (target != np.arange(len(target)))
    if not joined.any():
        return
    refit = np.unique(target[joined])
    plane_of_group = np.where(is_plane & np.isin(target, refit), np.searchsorted(refit, target), -1)
    normals[refit], offsets[refit], _ = moments.sum_groups(plane_of_group, len(refit)).fit_planes()


def assemble_segmentation(frame: Frame, normals: np.ndarray, boundary: BoundaryMap, hierarchy: Hierarchy,
                          scores: NodeScores, cut: Cut, config: SceneCutConfig | None = None,
                          timings: dict | None = None) -> Segmentation:
    """Turn the selected nodes of a cut into labelled segments.

    Nodes that took the same candidate plane become one surface, refitted on all its points but
    those of absorbed small regions (:attr:`Hierarchy.scored_labels`); a surface that ends up too
    small or not flat enough for a plane (:func:`~scenecut3d.energies.large_enough_plane`,
    :func:`~scenecut3d.energies.flat_enough`, as for the candidates) is reported as an object. An
    object, or a smaller plane, that continues a plane across a weak contour joins it
    (:func:`_plane_continuations`; the plane keeps the equation fitted on its own points, or on those
    of all the planes it took in); objects
    that meet in a convex, depth-continuous connection across a contour more likely no boundary
    than one are one object (:func:`_convex_unions`). A selected node without a single valid point
    (a region the sensor saw no depth in) is no segment: each of its pixels joins the segment of
    the nearest pixel that has one, and the node is in no segment's ``nodes``.
    """
    config = config or SceneCutConfig()
    nodes = cut.nodes
    node_label = scores.node_label[nodes]
    # Group key: candidate plane index for planes, P + node for objects.
    n_candidates = len(scores.candidates)
    keys, group_of_node = np.unique(np.where(node_label >= 0, node_label, n_candidates + nodes), return_inverse=True)
    n_groups = len(keys)
    group_moments = scores.moments.take(nodes).sum_groups(group_of_node, n_groups)
    group_normals, group_offsets, group_rms = group_moments.fit_planes()
    own_pixels = np.bincount(group_of_node, weights=scores.pixels[nodes], minlength=n_groups)
    group_area = visible_area(group_moments, group_offsets, own_pixels, frame.intrinsics)
    is_plane = ((keys < n_candidates) & large_enough_plane(group_moments, own_pixels, group_area, frame, config)
                & flat_enough(group_moments, group_rms, config))
    node_group = np.full(hierarchy.n_nodes, -1, dtype=np.int64)
    node_group[nodes] = group_of_node
    group_of_leaf = node_group[cut.leaf_node]
    contours = _group_contours(frame, normals, hierarchy, group_of_leaf)
    target = _plane_continuations(frame, normals, contours, group_of_leaf, hierarchy.leaf_labels, group_moments,
                                  np.concatenate([group_normals, group_offsets[:, None]], axis=1), is_plane, config)
    target = _convex_unions(contours, target, is_plane, group_moments.count)
    _refit_joined_planes(group_moments, target, is_plane, group_normals, group_offsets)
    group_of_node = target[group_of_node]
    group_pixels = np.bincount(target, weights=own_pixels, minlength=n_groups)  # after the joins
    order = np.lexsort((-group_pixels, ~is_plane))
    order = order[(target[order] == order) & (group_moments.count[order] > 0)]
    n_segments = len(order)
    segment_of_group = np.zeros(n_groups, dtype=np.int32)
    segment_of_group[order] = np.arange(1, n_segments + 1, dtype=np.int32)

    segment_of_node = np.zeros(hierarchy.n_nodes, dtype=np.int32)
    segment_of_node[nodes] = segment_of_group[group_of_node]
    labels = segment_of_node[cut.leaf_node][hierarchy.leaf_labels]
    # Pixels of nodes without a point take the segment of their nearest labelled pixel; a frame
    # without any point (a Frame built directly) has no segment, and every pixel stays 0.
    unassigned = labels == 0
    if unassigned.any() and n_segments:
        labels = labels[tuple(ndi.distance_transform_edt(unassigned, return_distances=False, return_indices=True))]
    plane_groups = order[is_plane[order]]
    planes = np.full((n_segments, 4), np.nan)
    planes[segment_of_group[plane_groups] - 1] = np.column_stack([group_normals[plane_groups], group_offsets[plane_groups]])
    if n_segments:
        labels = _fringes_off_planes(frame, labels, hierarchy.scored_labels, planes, config)

    # Per segment, in one native pass: pixel and colour sums, pixel box, its valid points (grouped by
    # segment, raster order within), their float64 sums and extent, and for planes Σ residual² and Σ z³.
    table = _native.segment_table(np.ascontiguousarray(labels, dtype=np.int32), n_segments, frame.xyz, frame.valid,
                                  frame.color, planes)
    pixel_count, point_start, indices = table["pixel_count"], table["point_start"], table["indices"]
    mean_color = np.rint(table["color_sum"] / np.maximum(pixel_count, 1)[:, None]).astype(np.uint8)
    n_points = np.diff(point_start)  # every segment has a valid point
    centroids = table["sum_x"] / n_points[:, None]
    bounds = np.stack([table["low"], table["high"]], axis=1).astype(np.float64)
    rms = np.sqrt(table["plane_sq"] / n_points)
    # Σ z³ / (fx fy |d|): the points' footprints on the plane (energies.visible_area without the pixels lacking depth)
    area = table["sum_z3"] / (frame.intrinsics.fx * frame.intrinsics.fy * np.abs(planes[:, 3]))

    node_order = np.argsort(group_of_node, kind="stable")
    node_splits = np.searchsorted(group_of_node[node_order], np.arange(n_groups + 1))
    segments = []
    for g in order:
        sid = int(segment_of_group[g])
        s = sid - 1
        # A plane is fitted without the small regions absorbed into the segment; its area and RMS cover all its points.
        plane = planes[s] if is_plane[g] else None
        segments.append(Segment(sid, "plane" if is_plane[g] else "object", int(pixel_count[sid]),
                                indices[point_start[s]:point_start[sid]], mean_color[sid], plane,
                                float(area[s]) if is_plane[g] else None,
                                nodes[node_order[node_splits[g]:node_splits[g + 1]]], centroids[s], bounds[s],
                                table["box"][s], float(rms[s]) if is_plane[g] else None))
    return Segmentation(labels, segments, frame, normals, boundary, hierarchy, scores, cut, dict(timings or {}), config)
