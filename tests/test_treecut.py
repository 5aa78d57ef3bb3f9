import itertools

import higra as hg
import numpy as np
import pytest

from scenecut3d.treecut import optimal_cut


def random_tree(rng, n_leaves):
    """A random tree in higra's order: leaves first, each parent index above its children's."""
    parents = []
    active = list(range(n_leaves))
    next_id = n_leaves
    while len(active) > 1:
        k = min(len(active), int(rng.integers(2, 4)))
        chosen = rng.choice(len(active), size=k, replace=False)
        members = [active[i] for i in chosen]
        active = [a for i, a in enumerate(active) if i not in set(chosen)] + [next_id]
        parents.append((members, next_id))
        next_id += 1
    parent = np.zeros(next_id, dtype=np.int64)
    for members, p in parents:
        parent[members] = p
    parent[next_id - 1] = next_id - 1
    return hg.Tree(parent)


def all_cuts(tree, node):
    children = tree.children(node)
    if len(children) == 0:
        return [[node]]
    below = [all_cuts(tree, c) for c in children]
    return [[node]] + [list(itertools.chain(*combo)) for combo in itertools.product(*below)]


@pytest.mark.parametrize("seed", range(40))
def test_dynamic_programming_equals_brute_force(seed):
    rng = np.random.default_rng(seed)
    tree = random_tree(rng, int(rng.integers(1, 8)))
    scores = rng.normal(size=tree.num_vertices()) * rng.integers(1, 50, tree.num_vertices())
    cut = optimal_cut(tree, scores)
    cuts = all_cuts(tree, tree.root())
    energies = [scores[c].sum() for c in cuts]
    assert cut.energy == pytest.approx(max(energies))
    assert scores[cut.nodes].sum() == pytest.approx(max(energies))
    # A valid cut: every leaf has exactly one selected ancestor-or-self, and leaf_node names it.
    for leaf in range(tree.num_leaves()):
        path = tree.ancestors(leaf)  # the leaf itself, then up to the root
        chosen = [n for n in path if cut.selected[n]]
        assert len(chosen) == 1 and cut.leaf_node[leaf] == chosen[0]


def test_minus_infinity_forbids_a_node():
    tree = hg.Tree(np.array([3, 3, 4, 4, 4]))
    scores = np.array([-1.0, -1.0, -1.0, -np.inf, 0.0])
    assert list(optimal_cut(tree, scores).nodes) == [4]
    scores[4] = -np.inf
    assert list(optimal_cut(tree, scores).nodes) == [0, 1, 2]


def test_rejects_bad_scores():
    tree = hg.Tree(np.array([2, 2, 2]))
    with pytest.raises(ValueError, match="one value per tree node"):
        optimal_cut(tree, np.zeros(2))
    with pytest.raises(ValueError, match="NaN"):
        optimal_cut(tree, np.array([0.0, np.nan, 0.0]))
