"""Result stage: the Segmentation every output reads from.

The selected nodes of the cut become segments: nodes labelled with the same candidate plane merge
into one surface (a floor split by chairs is one segment), every other selected node is an object.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .boundary import BoundaryMap
from .config import SceneCutConfig
from .energies import NodeScores
from .frame import Frame
from .hierarchy import Hierarchy
from .treecut import Cut

__all__ = ["Segment", "Segmentation", "assemble_segmentation"]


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
        kinds are told apart at a glance. Segment borders are drawn in black.
        """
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


def segment_palette(n: int) -> np.ndarray:
    """(n, 3) uint8 distinct colours (golden-ratio hues), entry 0 black."""
    import colorsys

    hues = (np.arange(n) * 0.618033988749895) % 1.0
    colors = np.array([colorsys.hsv_to_rgb(h, 0.85, 0.95) for h in hues]) * 255
    colors[0] = 0
    return colors.astype(np.uint8)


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
