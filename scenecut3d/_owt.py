"""higra's ``mean_pb_hierarchy`` run from the native core, with the GIL released.

higra's Python bindings hold the GIL for the whole oriented watershed and merging (about a third of
a frame's time), which serialised the hierarchy stage of frames segmented at the same time
(:meth:`SceneCut.stream`). The native core compiles the same higra C++ function from the headers
higra ships, so the tree, its altitudes and its region adjacency graph are higra's own; only the
wrapping objects are built here.
"""

from __future__ import annotations

import higra as hg
import numpy as np

from . import _native

__all__ = ["mean_pb_hierarchy"]


def mean_pb_hierarchy(graph, edge_weights, shape, edge_orientations):
    """``higra.mean_pb_hierarchy(graph, edge_weights, shape, edge_orientations)``, computed with the GIL released.

    Parameters
    ----------
    graph : higra.UndirectedGraph
        The 4-adjacency graph of ``shape`` (``higra.get_4_adjacency_graph(shape)``).
    edge_weights, edge_orientations : (E,) arrays
        As for higra, which computes in float64 with orientations (without, it takes higra's
        float32 path, not compiled here: call higra).
    shape : (int, int)

    Returns
    -------
    tree : higra.Tree
        Its leaves are the watershed regions; linked, as higra's, to its region adjacency graph,
        itself linked to ``graph``.
    altitudes : (K,) float64

    Examples
    --------
    >>> import higra as hg, numpy as np
    >>> image = np.zeros((4, 5)); image[:, 2] = 1        # a vertical contour: two regions
    >>> graph = hg.get_4_adjacency_graph(image.shape)
    >>> weights = hg.weight_graph(graph, image, hg.WeightFunction.mean)
    >>> orientations = np.zeros(graph.num_edges())
    >>> tree, altitudes = mean_pb_hierarchy(graph, weights, image.shape, orientations)
    >>> tree.num_leaves(), altitudes.tolist() == hg.mean_pb_hierarchy(graph, weights, image.shape, orientations)[1].tolist()
    (2, True)
    """
    height, width = (int(v) for v in shape)
    weights = np.ascontiguousarray(edge_weights, dtype=np.float64)
    orientations = np.ascontiguousarray(edge_orientations, dtype=np.float64)
    result = _native.mean_pb_hierarchy(weights, orientations, height, width)
    tree = hg.Tree(result["parents"])
    hg.CptHierarchy.link(tree, _linked_rag(graph, result))
    return tree, result["altitudes"]


def _linked_rag(graph, result: dict):
    rag = hg.UndirectedGraph(int(result["rag_vertices"]))
    rag.add_edges(result["rag_sources"], result["rag_targets"])
    hg.CptRegionAdjacencyGraph.link(rag, graph, result["vertex_map"], result["edge_map"])
    return rag
