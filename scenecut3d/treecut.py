"""Tree-cut stage: the cut of the hierarchy that maximises the summed node scores (Eq. 4-6).

A cut selects a set of nodes such that every leaf has exactly one selected ancestor (itself
included). With ``best(R) = max(ψ(R), Σ_{C child of R} best(C))`` computed bottom-up, the optimum
is ``best(root)``; the top-down pass selects R when ``ψ(R) ≥ Σ best(children)`` and no ancestor
is selected. Both passes are single sweeps of higra's sequential accumulators: O(K).
"""

from __future__ import annotations

from dataclasses import dataclass

import higra as hg
import numpy as np

__all__ = ["Cut", "optimal_cut"]


@dataclass(eq=False)
class Cut:
    """An optimal tree cut.

    Attributes
    ----------
    selected : (K,) bool
        The nodes of the cut.
    leaf_node : (n_leaves,) int64
        The selected node above (or at) every leaf.
    energy : float
        Σ ψ over the selected nodes, Eq. 4.
    """

    selected: np.ndarray
    leaf_node: np.ndarray
    energy: float

    @property
    def nodes(self) -> np.ndarray:
        """Indices of the selected nodes, ascending."""
        return np.flatnonzero(self.selected)


def optimal_cut(tree: hg.Tree, node_score: np.ndarray) -> Cut:
    """Maximise ``Σ_{R in cut} ψ(R)`` over all cuts of ``tree`` by dynamic programming (Eq. 6).

    Parameters
    ----------
    tree : higra.Tree
    node_score : (K,) float
        ψ(R) of every node under its best label (finite; ``-inf`` forbids a node).

    Returns
    -------
    Cut

    References
    ----------
    T. T. Pham et al., "SceneCut", ICRA 2018, Section III-D.

    Examples
    --------
    >>> import higra as hg, numpy as np
    >>> tree = hg.Tree(np.array([3, 3, 4, 4, 4]))      # leaves 0, 1, 2; node 3 = {0, 1}; root 4
    >>> optimal_cut(tree, np.array([-1.0, -1.0, -2.0, -1.5, -9.0])).nodes
    array([2, 3])
    """
    if not isinstance(tree, hg.Tree):
        raise TypeError(f"tree must be a higra.Tree, got {type(tree).__name__}")
    node_score = np.asarray(node_score, dtype=np.float64)
    if node_score.shape != (tree.num_vertices(),):
        raise ValueError(f"node_score must have one value per tree node ({tree.num_vertices()}), got shape {node_score.shape}")
    if np.isnan(node_score).any() or np.isposinf(node_score).any():
        raise ValueError("node scores must not be NaN or +inf")
    n_leaves = tree.num_leaves()
    best = np.asarray(hg.accumulate_and_max_sequential(tree, node_score, node_score[:n_leaves], hg.Accumulators.sum))
    children_best = np.asarray(hg.accumulate_parallel(tree, best, hg.Accumulators.sum))
    takes_itself = node_score >= children_best
    takes_itself[:n_leaves] = True
    parents = tree.parents()
    at_or_above = np.asarray(hg.propagate_sequential_and_accumulate(tree, takes_itself.astype(np.uint8), hg.Accumulators.max)).astype(bool)
    above = at_or_above[parents]
    root = tree.root()
    above[root] = False
    selected = takes_itself & ~above
    # Only one node is selected on each leaf-to-root path, so the largest selected index along it is that node.
    marker = np.where(selected, np.arange(len(selected)), -1)
    leaf_node = np.asarray(hg.propagate_sequential_and_accumulate(tree, marker, hg.Accumulators.max))[:n_leaves]
    return Cut(selected, leaf_node.astype(np.int64), float(best[root]))
