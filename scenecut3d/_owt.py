"""higra's ``mean_pb_hierarchy`` run from the native core, with the GIL released.

higra's Python bindings hold the GIL for the whole oriented watershed and merging (about a third of
a frame's time), which serialised the hierarchy stage of frames segmented at the same time
(:meth:`SceneCut.stream`). The native core compiles the same higra C++ functions from the headers
higra ships, so the tree, its altitudes and its region adjacency graph are higra's own; only the
wrapping objects are built here. They run on higra's 4-adjacency graph with every pixel's out-edges
(the same edges, numbered and ordered as higra's) in one array, which halves the call; the edge
weights and the region edges' mean weights and lengths are formed by higra's formulas in plain loops
instead of its generic passes.
"""

from __future__ import annotations

import higra as hg

from . import _native

__all__ = ["mean_pb_hierarchy_of_maps"]


def mean_pb_hierarchy_of_maps(graph, strength, orientation):
    """``higra.mean_pb_hierarchy`` of boundary maps on their 4-adjacency graph, with the GIL released.

    The same as ``higra.mean_pb_hierarchy(graph, higra.weight_graph(graph, strength, higra.WeightFunction.mean),
    strength.shape, higra.weight_graph(graph, orientation, higra.WeightFunction.source))``: the native
    core computes it with higra's functions and formulas on the same edges (float64, higra's path with
    orientations).

    Parameters
    ----------
    graph : higra.UndirectedGraph
        The 4-adjacency graph of ``strength.shape`` (``higra.get_4_adjacency_graph(shape)``).
    strength, orientation : (H, W) float32 arrays

    Returns
    -------
    tree : higra.Tree
        Its leaves are the watershed regions; linked, as higra's, to its region adjacency graph,
        itself linked to ``graph``.
    altitudes : (K,) float64

    Examples
    --------
    >>> import higra as hg, numpy as np
    >>> strength = np.zeros((4, 5), dtype=np.float32); strength[:, 2] = 1
    >>> orientation = np.zeros_like(strength)
    >>> graph = hg.get_4_adjacency_graph(strength.shape)
    >>> tree, altitudes = mean_pb_hierarchy_of_maps(graph, strength, orientation)
    >>> reference = hg.mean_pb_hierarchy(graph, hg.weight_graph(graph, strength, hg.WeightFunction.mean), strength.shape,
    ...                                  hg.weight_graph(graph, orientation, hg.WeightFunction.source))
    >>> tree.num_leaves(), altitudes.tolist() == reference[1].tolist()
    (2, True)
    """
    result = _native.mean_pb_hierarchy_of_maps(strength, orientation)
    tree = hg.Tree(result["parents"])
    hg.CptHierarchy.link(tree, _linked_rag(graph, result))
    return tree, result["altitudes"]


def _linked_rag(graph, result: dict):
    rag = hg.UndirectedGraph(int(result["rag_vertices"]))
    rag.add_edges(result["rag_sources"], result["rag_targets"])
    hg.CptRegionAdjacencyGraph.link(rag, graph, result["vertex_map"], result["edge_map"])
    return rag
