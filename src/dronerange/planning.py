"""The one shortest-path-tree kernel, trip probabilities and reachable sets.

Every planner, reachable set and evaluator goes through :class:`TreeKernel`:
scipy's csgraph Dijkstra on two CSR matrices (the graph and its reverse) built
once per graph, whose ``data`` arrays are overwritten with each call's weights.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.special import ndtr

from dronerange.graph import FloatArray, Graph, IntArray


@dataclass(frozen=True, eq=False)
class Tree:
    """A shortest-path tree rooted at the base.

    ``outbound`` trees hold distances from the base; return trees (built on the
    reversed graph) hold distances to the base. ``parent_edge[v]`` is the tree
    edge at ``v`` (into ``v`` for outbound, out of ``v`` for return; -1 at the
    root), ``parent[v]`` its other end, ``variance[v]`` the summed variance
    along the tree path.
    """

    outbound: bool
    dist: FloatArray
    parent: IntArray
    parent_edge: IntArray
    variance: FloatArray

    def edges_to(self, node: int) -> list[int]:
        """Edge ids of the tree path, in flight order (base -> node or node -> base)."""
        edges: list[int] = []
        v = node
        while self.parent[v] >= 0:
            edges.append(int(self.parent_edge[v]))
            v = int(self.parent[v])
        if self.outbound:
            edges.reverse()
        return edges


class TreeKernel:
    """Shortest-path trees on one graph with per-call edge weights."""

    def __init__(self, graph: Graph) -> None:
        self.graph = graph
        n = graph.n_nodes
        self._forward = graph.csr()
        order = np.lexsort((graph.tail, graph.head))
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.add.at(indptr, graph.head + 1, 1)
        self._reverse_order = order
        self._reverse = csr_matrix(
            (graph.length_m[order].copy(), graph.tail[order].copy(), np.cumsum(indptr)),
            shape=(n, n),
        )
        self._keys = graph.tail * n + graph.head

    def _edge_of(self, tails: IntArray, heads: IntArray) -> IntArray:
        return np.searchsorted(self._keys, tails * self.graph.n_nodes + heads)

    def distances(self, weights: FloatArray, *, outbound: bool, source: int | None = None
                  ) -> tuple[FloatArray, IntArray]:
        """Distances and predecessors from ``source`` (base by default) in one direction."""
        matrix = self._forward if outbound else self._reverse
        matrix.data[:] = weights if outbound else weights[self._reverse_order]
        root = self.graph.base if source is None else source
        dist, pred = dijkstra(matrix, directed=True, indices=root, return_predecessors=True)
        return dist, pred.astype(np.int64)

    def tree(self, weights: FloatArray, variance: FloatArray | None = None, *,
             outbound: bool) -> Tree:
        """The tree of ``weights`` rooted at the base, with ``variance`` summed along it."""
        dist, pred = self.distances(weights, outbound=outbound)
        has = pred >= 0
        nodes = np.flatnonzero(has)
        parent_edge = np.full(self.graph.n_nodes, -1, dtype=np.int64)
        if outbound:
            parent_edge[nodes] = self._edge_of(pred[nodes], nodes)
        else:
            parent_edge[nodes] = self._edge_of(nodes, pred[nodes])
        acc = np.zeros(self.graph.n_nodes)
        if variance is not None and len(nodes):
            acc[nodes] = variance[parent_edge[nodes]]
            anc = pred.copy()
            # Pointer jumping: after each round acc[v] sums the path up to anc[v].
            while True:
                live = np.flatnonzero(anc >= 0)
                if not len(live):
                    break
                new_acc = acc.copy()
                new_acc[live] += acc[anc[live]]
                new_anc = anc.copy()
                new_anc[live] = anc[anc[live]]
                acc, anc = new_acc, new_anc
        return Tree(outbound=outbound, dist=dist, parent=pred, parent_edge=parent_edge,
                    variance=acc)

    def reach_within(self, mask: np.ndarray, sources: IntArray, *, forward: bool
                     ) -> np.ndarray:
        """Nodes reachable from any of ``sources`` using only edges in ``mask``.

        ``forward=False`` follows edges backwards (nodes that can reach a source).
        """
        if not len(sources):
            return np.zeros(self.graph.n_nodes, dtype=bool)
        weights = np.where(mask, 1.0, np.inf)
        matrix = self._forward if forward else self._reverse
        matrix.data[:] = weights if forward else weights[self._reverse_order]
        dist = dijkstra(matrix, directed=True, indices=sources, min_only=True)
        return np.isfinite(dist)


def success_probability(mean: FloatArray | float, variance: FloatArray | float,
                        budget_j: float, alpha: float = 0.0) -> FloatArray:
    """``Phi(((1+alpha) B - mean) / sqrt(variance))``, with the zero-variance rule."""
    mean = np.asarray(mean, dtype=np.float64)
    variance = np.asarray(variance, dtype=np.float64)
    limit = (1.0 + alpha) * budget_j
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (limit - mean) / np.sqrt(variance)
    p = np.where(variance > 0, ndtr(z), (mean <= limit).astype(np.float64))
    return np.asarray(p, dtype=np.float64)


def probabilistic_reachable(outbound: Tree, back: Tree, budget_j: float, phi: float
                            ) -> np.ndarray:
    """Mask of destinations whose mean-shortest trip has ``P >= phi`` (alpha = 0)."""
    p = success_probability(outbound.dist + back.dist, outbound.variance + back.variance,
                            budget_j)
    mask = p >= phi
    mask[outbound.dist.argmin()] = False  # the base is no destination
    return mask


def truly_reachable(kernel: TreeKernel, loaded_j: FloatArray, empty_j: FloatArray,
                    budget_j: float) -> tuple[np.ndarray, FloatArray, FloatArray]:
    """Mask of truly reachable destinations, with the outbound and return distances."""
    out_dist, _ = kernel.distances(loaded_j, outbound=True)
    back_dist, _ = kernel.distances(empty_j, outbound=False)
    mask = out_dist + back_dist <= budget_j
    mask[kernel.graph.base] = False
    return mask, out_dist, back_dist


def optimal_edges(kernel: TreeKernel, loaded_j: FloatArray, empty_j: FloatArray,
                  reachable: np.ndarray, out_dist: FloatArray, back_dist: FloatArray,
                  rtol: float) -> np.ndarray:
    """Edges on *some* optimal outbound or return walk to a reachable destination.

    Ties count: an edge is tight when it closes its distance gap to within
    ``rtol``; it is optimal when it is tight and leads (outbound) to, or comes
    (return) from, a reachable destination through tight edges.
    """
    g = kernel.graph
    targets = np.flatnonzero(reachable)
    if not len(targets):
        return np.zeros(g.n_edges, dtype=bool)
    tol_out = rtol * np.maximum(out_dist[g.head], 1.0)
    tight_out = np.abs(out_dist[g.tail] + loaded_j - out_dist[g.head]) <= tol_out
    leads = kernel.reach_within(tight_out, targets, forward=False)
    tol_back = rtol * np.maximum(back_dist[g.tail], 1.0)
    tight_back = np.abs(back_dist[g.head] + empty_j - back_dist[g.tail]) <= tol_back
    comes = kernel.reach_within(tight_back, targets, forward=True)
    return (tight_out & leads[g.head]) | (tight_back & comes[g.tail])
