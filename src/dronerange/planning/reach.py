"""Truly reachable sets and the edges on optimal walks (DESIGN §4, §6)."""

from __future__ import annotations

import numpy as np

from dronerange.graph import FloatArray, IntArray
from dronerange.planning.jumping import mark_ancestors
from dronerange.planning.trees import Tree, TreeKernel


def within_budget(energy_j: FloatArray | float, budget_j: float) -> np.ndarray:
    """``energy <= B``: the one test of a trip's success (a trip costing exactly B succeeds)."""
    return np.less_equal(energy_j, budget_j)


def truly_reachable(kernel: TreeKernel, loaded_j: FloatArray, empty_j: FloatArray,
                    budget_j: float) -> tuple[np.ndarray, FloatArray, FloatArray]:
    """Mask of truly reachable destinations, with the outbound and return distances."""
    out, back = kernel.trees([(loaded_j, None, True), (empty_j, None, False)])
    return reachable_mask(out, back, budget_j, kernel.graph.base), out.dist, back.dist


def reachable_mask(outbound: Tree, back: Tree, budget_j: float, base: int) -> np.ndarray:
    """Destinations (not ``base``) whose outbound plus return distance is within budget."""
    mask = within_budget(outbound.dist + back.dist, budget_j)
    mask[base] = False
    return mask


def optimal_edges(kernel: TreeKernel, loaded_j: FloatArray, empty_j: FloatArray,
                  reachable: np.ndarray, out_dist: FloatArray, back_dist: FloatArray,
                  rtol: float, *, trees: tuple[Tree, Tree] | None = None) -> np.ndarray:
    """Edges on *some* optimal outbound or return walk to a reachable destination.

    Ties count: an edge is tight when it closes its distance gap to within
    ``rtol``; it is optimal when it is tight and leads (outbound) to, or comes
    (return) from, a reachable destination through tight edges. ``trees`` (the
    trees behind ``out_dist`` and ``back_dist``) lets untied instances skip the two
    reachability Dijkstras (:func:`reach_tight`). On the native engine the whole set is one
    compiled call (tight edges and both searches; the same set).
    """
    if kernel.native is not None:
        return kernel.native.optimal_edges(loaded_j, empty_j, reachable, out_dist, back_dist,
                                           rtol)
    g = kernel.graph
    targets = np.flatnonzero(reachable)
    if not len(targets):
        return np.zeros(g.n_edges, dtype=bool)
    tight_out = tight_edges(out_dist[g.tail], loaded_j, out_dist[g.head], rtol)
    tight_back = tight_edges(back_dist[g.head], empty_j, back_dist[g.tail], rtol)
    out_tree, back_tree = trees if trees is not None else (None, None)
    if (out_tree is not None and back_tree is not None and untied(tight_out, out_tree)
            and untied(tight_back, back_tree)):
        leads, comes = mark_ancestors([out_tree.parent, back_tree.parent], targets, g.n_nodes)
    else:
        leads = reach_tight(kernel, tight_out, targets, out_tree, outbound=True)
        comes = reach_tight(kernel, tight_back, targets, back_tree, outbound=False)
    return (tight_out & leads[g.head]) | (tight_back & comes[g.tail])


def untied(tight: np.ndarray, tree: Tree | None) -> bool:
    """Whether the ``tight`` edges are exactly ``tree``'s edges (tree edges are always tight)."""
    return tree is not None and np.count_nonzero(tight) == np.count_nonzero(tree.parent >= 0)


def reach_tight(kernel: TreeKernel, tight: np.ndarray, targets: IntArray, tree: Tree | None,
                *, outbound: bool) -> np.ndarray:
    """Nodes that reach (outbound) or are reached from (return) ``targets`` over tight edges.

    When the tight edges are just ``tree``'s (no ties), that is the targets and their tree
    ancestors, found by pointer jumping; otherwise one multi-source Dijkstra.
    """
    if untied(tight, tree):
        assert tree is not None
        return mark_ancestors([tree.parent], targets, kernel.graph.n_nodes)[0]
    return kernel.reach_within(tight, targets, forward=not outbound)


def tight_edges(start: FloatArray, weight: FloatArray, end: FloatArray, rtol: float
                ) -> np.ndarray:
    """``|start + weight - end| <= rtol max(end, 1)``, in place on ``start`` and ``end``.

    Pass fresh gathers such as ``dist[graph.tail]``. An edge into a node a bounded tree
    did not reach (``end`` infinite) is not tight.
    """
    reached = np.isfinite(end)
    start += weight
    with np.errstate(invalid="ignore"):
        start -= end
    np.abs(start, out=start)
    np.maximum(end, 1.0, out=end)
    end *= rtol
    tight = start <= end
    tight &= reached
    return tight
