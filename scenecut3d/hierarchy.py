"""Hierarchy stage: oriented watershed and Ultrametric Contour Map over a boundary map.

The hierarchy is Arbeláez et al.'s OWT-UCM, computed by higra's ``mean_pb_hierarchy`` (its C++,
compiled into the native core to run without the GIL, :mod:`scenecut3d._owt`): a
watershed over-segmentation of the boundary map, its region adjacency graph re-weighted by the
oriented watershed transform, then regions merged greedily by the mean boundary strength along
their common contour. The leaves are the watershed regions (not pixels); each node's altitude is
the UCM level in [0, 1] at which it is formed.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import higra as hg
import numpy as np

from ._owt import mean_pb_hierarchy_of_maps
from ._validate import integer, number
from .boundary import BoundaryMap
from .config import SceneCutConfig
from .frame import upsample

__all__ = ["Hierarchy", "build_hierarchy"]


@dataclass(eq=False)
class Hierarchy:
    """A region tree over the frame.

    Attributes
    ----------
    tree : higra.Tree
        Leaves ``0 .. n_leaves-1`` are watershed regions; every parent index is larger than its children's.
    altitudes : (n_nodes,) float64 in [0, 1]
        UCM level at which each node is formed (0 for leaves).
    leaf_labels : (H, W) int32
        The leaf region of every pixel, at the frame's resolution.
    levels : (n_nodes,) float64 in [0, 1]
        UCM level at which each node's region forms: its altitude for inner nodes; for a leaf, the
        highest level of the frontiers removed inside it when small regions were absorbed (0 for a
        plain watershed region). Eq. 7's ``b_in``.
    scored_labels : (H, W) int32
        ``leaf_labels``, but −1 on the pixels of small regions absorbed into a leaf that has a region
        of its own: they take the leaf's segment but do not count in its statistics, so that a fringe
        absorbed into a wall does not change the wall's plane fit or score.
    factor : int
        The boundary map was reduced by this integer factor before the watershed.
    """

    tree: hg.Tree
    altitudes: np.ndarray
    leaf_labels: np.ndarray
    factor: int
    levels: np.ndarray
    scored_labels: np.ndarray
    _reduced_labels: np.ndarray
    _leaf_graph: object

    @property
    def n_leaves(self) -> int:
        return self.tree.num_leaves()

    @property
    def n_nodes(self) -> int:
        return self.tree.num_vertices()

    @property
    def parents(self) -> np.ndarray:
        return self.tree.parents()

    def ucm(self) -> np.ndarray:
        """The Ultrametric Contour Map as an (H, W) float32 image: per pixel, the UCM level of its strongest adjacent contour."""
        vertex_labels = self._reduced_labels
        ucm = np.zeros(vertex_labels.shape, dtype=np.float32)
        if self.n_leaves == 1:
            return upsample(ucm, self.factor, self.leaf_labels.shape)
        # The saliency on the region graph is the UCM level of each pair of adjacent leaves.
        rag_weights = hg.saliency(self.tree, self.altitudes, self._leaf_graph, handle_rag=False)
        lut = _rag_weight_lookup(self._leaf_graph, rag_weights)
        left, right = vertex_labels[:, :-1], vertex_labels[:, 1:]
        up, down = vertex_labels[:-1, :], vertex_labels[1:, :]
        horizontal = lut(left, right)
        vertical = lut(up, down)
        np.maximum(ucm[:, 1:], horizontal, out=ucm[:, 1:])
        np.maximum(ucm[1:, :], vertical, out=ucm[1:, :])
        return upsample(ucm, self.factor, self.leaf_labels.shape)

    def horizontal_cut(self, level: float) -> np.ndarray:
        """(H, W) int32 labels of the flat segmentation at UCM ``level`` (regions merged below it), 1-based.

        ``level`` is a finite number; below 0 it gives the leaves, above 1 one region.
        """
        level = number(level, "level")
        explorer = hg.HorizontalCutExplorer(self.tree, self.altitudes)
        cut = explorer.horizontal_cut_from_altitude(level)
        leaf_region = np.asarray(cut.labelisation_leaves(self.tree, self._leaf_graph, handle_rag=False)).ravel()
        _, compact = np.unique(leaf_region, return_inverse=True)
        return (compact.reshape(-1).astype(np.int32) + 1)[self.leaf_labels]


def _rag_weight_lookup(rag, rag_weights):
    sources, targets = rag.edge_list()
    n = rag.num_vertices()
    keys = np.minimum(sources, targets).astype(np.int64) * n + np.maximum(sources, targets)
    order = np.argsort(keys)
    keys, values = keys[order], np.asarray(rag_weights, dtype=np.float32)[order]

    def lookup(a, b):
        out = np.zeros(a.shape, dtype=np.float32)
        differ = a != b
        if differ.any():
            aa, bb = a[differ].astype(np.int64), b[differ].astype(np.int64)
            query = np.minimum(aa, bb) * n + np.maximum(aa, bb)
            out[differ] = values[np.searchsorted(keys, query)]
        return out

    return lookup


@functools.lru_cache(maxsize=8)
def _grid_graph(shape: tuple[int, int]):
    """higra's 4-adjacency graph of an image shape; building it costs as much as a watershed, so it is kept."""
    return hg.get_4_adjacency_graph(shape)


def build_hierarchy(boundary: BoundaryMap, config: SceneCutConfig | None = None, factor: int = 1,
                    shape: tuple[int, int] | None = None, valid: np.ndarray | None = None) -> Hierarchy:
    """Oriented watershed + UCM hierarchy of a boundary map (Arbeláez et al. 2011).

    Parameters
    ----------
    boundary : BoundaryMap
    config : SceneCutConfig, optional
        ``boundary_quantization`` sets the number of levels the map is quantised to first.
    factor : int, optional
        The boundary map is the frame reduced by this factor: leaf labels are enlarged by it.
    shape : (int, int), optional
        The frame's (H, W); defaults to the boundary map's shape times ``factor``.
    valid : (H, W) bool, optional
        The frame's pixels with a reliable depth (e.g. :func:`scenecut3d.sensor.reliable_depth`).
        With it, no region of fewer than ``config.min_segment_pixels`` such pixels (scaled to the
        frame's size) is a node of the tree: such a region is absorbed into the neighbour it merges
        with first (higra's ``filter_non_relevant_node_from_tree``; a region without a single depth
        pixel is always absorbed), and the tree's leaves are the regions so formed.

    Returns
    -------
    Hierarchy

    References
    ----------
    P. Arbeláez, M. Maire, C. Fowlkes, J. Malik, "Contour Detection and Hierarchical Image
    Segmentation", IEEE TPAMI 33(5), 2011.
    """
    config = config or SceneCutConfig()
    if not isinstance(boundary, BoundaryMap):
        raise TypeError(f"boundary must be a BoundaryMap, got {type(boundary).__name__}")
    k = integer(factor, "factor", minimum=1)
    small_shape = boundary.shape
    shape = shape or (small_shape[0] * k, small_shape[1] * k)
    if (math.ceil(shape[0] / k), math.ceil(shape[1] / k)) != small_shape:
        raise ValueError(f"a {small_shape} boundary map is not the {shape} frame reduced {k} times")
    q = config.boundary_quantization
    strength = (np.floor(boundary.strength * q) / q).astype(np.float32)
    graph = _grid_graph(small_shape)
    tree = None
    if small_shape[0] * small_shape[1] > 1:
        tree, altitudes = mean_pb_hierarchy_of_maps(graph, strength, boundary.orientation)
    if tree is not None and tree.num_leaves() > 1:
        tree, altitudes = hg.canonize_hierarchy(tree, altitudes)
        leaf_graph = hg.CptHierarchy.get_leaf_graph(tree)
        reduced = np.asarray(hg.CptRegionAdjacencyGraph.get_vertex_map(leaf_graph), dtype=np.int32).reshape(small_shape)
    else:
        # One region (a single pixel, or a map without any boundary; higra's canonize_hierarchy
        # crashes on a one-node tree): one leaf, which is also the root.
        tree, altitudes = hg.Tree(np.zeros(1, dtype=np.int64)), np.zeros(1)
        leaf_graph = hg.UndirectedGraph(1)
        reduced = np.zeros(small_shape, dtype=np.int32)
    altitudes = np.clip(np.asarray(altitudes, dtype=np.float64), 0.0, 1.0)
    levels, scored = altitudes, None
    if valid is not None:
        valid = np.asarray(valid, dtype=bool)
        if valid.shape != tuple(shape):
            raise ValueError(f"valid must be the frame's {tuple(shape)} mask, got shape {valid.shape}")
    if valid is not None and config.min_segment_pixels > 0 and tree.num_leaves() > 1:
        min_points = config.scaled("min_segment_pixels", shape[0] * shape[1])
        # Counted on the reduced grid: a leaf's valid pixels are those of the k × k cells it covers.
        leaf_points = np.bincount(reduced.ravel(), weights=_cell_counts(valid, k, small_shape).ravel(), minlength=tree.num_leaves())
        if leaf_points.min() < min_points:
            tree, altitudes, levels, leaf_graph, reduced, absorbed = _absorb_small_regions(
                tree, altitudes, leaf_graph, reduced, leaf_points, min_points)
            scored = np.where(absorbed, -1, reduced)
    leaf_labels = np.ascontiguousarray(upsample(reduced, k, shape), dtype=np.int32)
    scored_labels = leaf_labels if scored is None else np.ascontiguousarray(upsample(scored, k, shape), dtype=np.int32)
    return Hierarchy(tree, altitudes, leaf_labels, k, levels, scored_labels, reduced, leaf_graph)


def _cell_counts(mask: np.ndarray, k: int, small_shape: tuple[int, int]) -> np.ndarray:
    """The true pixels of an (H, W) mask in each k × k cell of the reduced (h, w) grid (:func:`upsample`'s cells)."""
    if k == 1:
        return mask
    counts = np.zeros(small_shape, dtype=np.min_scalar_type(k * k))
    for i in range(k):
        for j in range(k):
            part = mask[i::k, j::k]
            counts[: part.shape[0], : part.shape[1]] += part
    return counts


def _absorb_small_regions(tree, altitudes, leaf_graph, reduced, leaf_points, min_points):
    """The hierarchy without regions of fewer than ``min_points`` valid pixels, their leaves contracted.

    Every frontier between a small region and its sibling is removed (the area filtering of a
    hierarchy, higra's ``filter_non_relevant_node_from_tree``), so a small region joins the neighbour
    it merges with first; the leaves merged at level 0 then become one leaf each, so that no cut can
    take a small region apart again. Returns the tree, its altitudes, its node levels (see
    :class:`Hierarchy`), its leaf graph, the leaf of every pixel of the reduced grid and, on that
    grid, the pixels of small regions absorbed into a leaf that holds a large one.
    """
    def small_child(binary_tree, _):
        points = hg.accumulate_sequential(binary_tree, leaf_points, hg.Accumulators.sum)
        return hg.accumulate_parallel(binary_tree, points, hg.Accumulators.min) < min_points

    old_levels = np.asarray(hg.saliency(tree, altitudes, leaf_graph, handle_rag=False), dtype=np.float64)
    tree, altitudes = hg.filter_non_relevant_node_from_tree(tree, altitudes, small_child, leaf_graph)
    atom = np.asarray(hg.labelisation_horizontal_cut_from_threshold(tree, altitudes, 0.0, leaf_graph))
    large = leaf_points >= min_points
    atom_has_large = np.bincount(atom, weights=large, minlength=atom.max() + 1) > 0
    absorbed = (~large & atom_has_large[atom])[reduced]
    if atom.max() == atom.min():  # everything absorbed: one region
        return (hg.Tree(np.zeros(1, dtype=np.int64)), np.zeros(1), np.zeros(1), hg.UndirectedGraph(1),
                np.zeros_like(reduced), absorbed)
    # The contracted leaves' adjacency, on the leaf graph (a few thousand edges, not the pixel grid).
    rag = hg.make_region_adjacency_graph_from_labelisation(leaf_graph, atom)
    saliency = hg.saliency(tree, altitudes, leaf_graph, handle_rag=False)
    tree, altitudes = hg.canonize_hierarchy(*hg.bpt_canonical(rag, hg.rag_accumulate_on_edges(rag, hg.Accumulators.max, saliency)))
    altitudes = np.clip(np.asarray(altitudes, dtype=np.float64), 0.0, 1.0)
    new_leaf = np.asarray(hg.CptRegionAdjacencyGraph.get_vertex_map(rag), dtype=np.int64)
    # A leaf built around a large watershed region forms where that region does, at level 0; one
    # made of small regions only, at the highest original level of the frontiers inside it.
    sources, targets = leaf_graph.edge_list()
    inside = (new_leaf[sources] == new_leaf[targets]) & ~atom_has_large[atom[sources]]
    levels = altitudes.copy()
    levels[:tree.num_leaves()] = 0.0
    np.maximum.at(levels, new_leaf[sources[inside]], old_levels[inside])
    return (tree, altitudes, np.clip(levels, 0.0, 1.0), rag, new_leaf[reduced].astype(np.int32), absorbed)
