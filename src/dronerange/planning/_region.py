"""Bounded trees solved on the part of the map near the base, bit for bit the whole map's.

A tree bounded at ``limit`` only ever settles nodes within ``limit`` of the base, but
scipy's Dijkstra on the whole map still pays for the whole map: loading every weight into
the CSR buffers, initialising every node, and afterwards parent edges and variance sums
over every node. On a metropolitan map with a physical battery that is most of a request.

:class:`RegionSolver` runs the same Dijkstra on the subgraph induced by the ``m`` nodes
nearest the base (street metres, in the tree's direction), and checks the result: every
edge leaving the region must start at a node whose distance plus the edge's weight exceeds
``limit``. scipy touches a node only when ``dist + w <= limit`` (the Fibonacci heap of
older scipy and the priority queue of (distance, node) pairs of scipy 1.17 alike), so on
the whole map it would never have touched an outside node either: it performs the same
heap operations in the same order, local node ids keep the global order (adjacency lists
are scanned, and ties broken, as on the whole map), and distances and predecessors are
identical, ties included. When the check fails the region grows by half and the tree is
solved again; the region only grows (it is what the budget reaches under the beliefs seen
so far).

Private to :mod:`dronerange.planning`; :class:`~dronerange.planning.trees.TreeKernel` uses
it for finite limits on maps of ``BOUNDED_MIN_NODES`` or more.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from dronerange.graph import FloatArray, Graph, IntArray
from dronerange.planning._kernel import Solution
from dronerange.planning.jumping import path_sums

if TYPE_CHECKING:
    pass


@dataclass(frozen=True, eq=False)
class LocalTree:
    """A region tree in local ids: what variance sums need without touching the whole map.

    ``nodes`` are the region's global node ids (ascending; local id = position),
    ``parent`` the local parent (-9999 at the root and unreached), ``parent_edge`` the
    global id of each local node's tree edge (-1 where none).
    """

    nodes: IntArray
    parent: np.ndarray
    parent_edge: IntArray

    def path_sums(self, values: FloatArray, n_nodes: int) -> FloatArray:
        """``values`` (per global edge) summed along every tree path, as a whole-map array."""
        local = path_sums([self.parent], [self.parent_edge], [values], len(self.nodes))[0]
        out = np.zeros(n_nodes)
        out[self.nodes] = local
        return out


class _Region:
    """The subgraph induced by ``nodes`` in one direction, as a CSR matrix to load and solve."""

    def __init__(self, graph: Graph, order: IntArray, nodes: IntArray, outbound: bool) -> None:
        from scipy.sparse import csr_matrix
        n, m = graph.n_nodes, len(nodes)
        self.nodes = nodes
        local = np.full(n, -1, dtype=np.int64)
        local[nodes] = np.arange(m)
        self.base = int(local[graph.base])
        # Rows are the direction's "from" ends: tails outbound, heads on the reversed graph.
        rows, cols = (graph.tail, graph.head) if outbound else (graph.head, graph.tail)
        ordered = np.arange(graph.n_edges) if outbound else order
        row_in, col_in = local[rows[ordered]] >= 0, local[cols[ordered]] >= 0
        self.edges = ordered[row_in & col_in]  # the CSR order of the whole map, kept
        lr, lc = local[rows[self.edges]], local[cols[self.edges]]
        indptr = np.zeros(m + 1, dtype=np.int64)
        np.cumsum(np.bincount(lr, minlength=m), out=indptr[1:])
        self.matrix = csr_matrix((np.zeros(len(self.edges)), lc.astype(np.int32),
                                  indptr.astype(np.int32)), shape=(m, m))
        self.rows, self.cols = lr.astype(np.int32), lc.astype(np.int32)
        leaving = ordered[row_in & ~col_in]
        self.leaving, self.leaving_from = leaving, local[rows[leaving]]

    def solve(self, weights: FloatArray, limit: float, n_nodes: int
              ) -> tuple[Solution, IntArray, LocalTree] | None:
        """The bounded tree and its parent edges, or None when it may leave the region."""
        from scipy.sparse.csgraph import dijkstra
        np.take(weights, self.edges, out=self.matrix.data)
        dist, pred = dijkstra(self.matrix, directed=True, indices=self.base,
                              return_predecessors=True, limit=limit)
        if len(self.leaving) and np.any(dist[self.leaving_from]
                                        + weights[self.leaving] <= limit):
            return None
        reached = np.flatnonzero(pred >= 0)
        local_edge = np.full(len(self.nodes), -1, dtype=np.int64)
        # The tree edge into v is the one edge pred[v] -> v (no parallel edges): one
        # gather over the region's edges costs less than a binary search per node.
        tight = np.flatnonzero(pred[self.cols] == self.rows)
        local_edge[self.cols[tight]] = self.edges[tight]
        full_dist = np.full(n_nodes, np.inf)
        full_dist[self.nodes] = dist
        pred32 = np.full(n_nodes, -9999, dtype=np.int32)
        pred32[self.nodes[reached]] = self.nodes[pred[reached]]
        full_edge = np.full(n_nodes, -1, dtype=np.int64)
        full_edge[self.nodes[reached]] = local_edge[reached]
        pred64 = pred32.astype(np.int64)
        for array in (full_dist, pred32, pred64, full_edge, pred, local_edge):
            array.setflags(write=False)
        return (Solution(full_dist, pred64, pred32), full_edge,
                LocalTree(self.nodes, pred, local_edge))


class RegionSolver:
    """Bounded trees of one graph on regions around its base that grow when they must."""

    MIN_NODES = 1024  # the first region (a few hundred metres on a street map)

    def __init__(self, graph: Graph, reverse_order: IntArray) -> None:
        self.graph = graph
        self._reverse_order = reverse_order
        self._by_distance: dict[bool, IntArray] = {}
        self._regions: dict[tuple[bool, str], _Region] = {}
        self.grown = 0  # regions built beyond the first (for the benchmark)

    def size(self, outbound: bool, name: str = "") -> int:
        """Nodes in the current region of that direction and name (0 before its first tree)."""
        region = self._regions.get((outbound, name))
        return 0 if region is None else len(region.nodes)

    def _nearest_first(self, outbound: bool) -> IntArray:
        """Nodes by street distance from (outbound) or to the base; unreachable ones last.

        Energy trees follow the streets, so a ball in street metres holds a bounded tree
        with less slack than a disc in straight-line metres.
        """
        from scipy.sparse.csgraph import dijkstra
        order = self._by_distance.get(outbound)
        if order is None:
            g = self.graph
            matrix = g.csr() if outbound else g.csr().T.tocsr()
            dist = dijkstra(matrix, directed=True, indices=g.base)
            order = np.argsort(dist, kind="stable")
            self._by_distance[outbound] = order
        return order

    def _region(self, outbound: bool, name: str, m: int) -> _Region:
        region = self._regions.get((outbound, name))
        if region is None or len(region.nodes) < m:
            if region is not None:
                self.grown += 1
            nodes = np.sort(self._nearest_first(outbound)[:m])
            region = _Region(self.graph, self._reverse_order, nodes, outbound)
            self._regions[(outbound, name)] = region
        return region

    def solve(self, weights: FloatArray, outbound: bool, limit: float, name: str = ""
              ) -> tuple[Solution, IntArray, LocalTree]:
        """The tree of ``weights`` bounded at ``limit`` (the whole map's bounded tree, exactly).

        ``name`` picks the region (one per direction and name, each only growing). Returns
        the solution, the parent edge of every node (-1 where none) and the tree in region
        ids.
        """
        n = self.graph.n_nodes
        weights = np.asarray(weights, dtype=np.float64)
        m = max(self.size(outbound, name), min(n, self.MIN_NODES))
        while True:
            solved = self._region(outbound, name, m).solve(weights, limit, n)
            if solved is not None:
                return solved
            m = min(n, m + max(1, m // 2))  # the whole map has no edge leaving it: ends
