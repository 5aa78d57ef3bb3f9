"""Hierarchy stage: oriented watershed and Ultrametric Contour Map over a boundary map.

The hierarchy is Arbeláez et al.'s OWT-UCM, computed by higra's ``mean_pb_hierarchy``: a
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
    factor : int
        The boundary map was reduced by this integer factor before the watershed.
    """

    tree: hg.Tree
    altitudes: np.ndarray
    leaf_labels: np.ndarray
    factor: int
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
                    shape: tuple[int, int] | None = None) -> Hierarchy:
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
    orientation = boundary.orientation
    graph = _grid_graph(small_shape)
    edge_weights = hg.weight_graph(graph, strength, hg.WeightFunction.mean)
    tree = None
    if small_shape[0] * small_shape[1] > 1:
        edge_orientations = hg.weight_graph(graph, orientation, hg.WeightFunction.source)
        tree, altitudes = hg.mean_pb_hierarchy(graph, edge_weights, small_shape, edge_orientations)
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
    leaf_labels = np.ascontiguousarray(upsample(reduced, k, shape), dtype=np.int32)
    return Hierarchy(tree, altitudes, leaf_labels, k, reduced, leaf_graph)
