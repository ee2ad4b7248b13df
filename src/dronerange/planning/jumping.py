"""Pointer jumping on shortest-path trees: path sums and ancestor marks, O(n log depth).

Free functions on parent arrays (``parent[v]`` the tree parent of ``v``, negative at the
root and at unreached nodes), so any tree from any kernel can use them. Several trees are
laid side by side (tree ``i`` at offset ``i n``) and share one loop.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dronerange.graph import FloatArray, Graph, IntArray


def parent_edges(graph: Graph, parent: np.ndarray, outbound: bool) -> IntArray:
    """The tree edge at each node: ``parent[v] -> v`` outbound, ``v -> parent[v]`` returning.

    -1 at the root and at unreached nodes. Read-only. One gather over all edges (there
    are no parallel edges); bounded trees on big maps get theirs from their region
    (:mod:`dronerange.planning._region`) instead.
    """
    edge = np.full(graph.n_nodes, -1, dtype=np.int64)
    ends, starts = (graph.head, graph.tail) if outbound else (graph.tail, graph.head)
    hit = np.flatnonzero(parent[ends] == starts)
    edge[ends[hit]] = hit
    edge.setflags(write=False)
    return edge


def stacked_parents(parents: Sequence[np.ndarray], n: int) -> IntArray:
    """The trees' parents side by side (tree i at ``i n``) and one sentinel at the end.

    The root and unreached nodes point at the sentinel, which points at itself.
    """
    end = len(parents) * n
    anc = np.full(end + 1, end, dtype=np.intp)
    for i, parent in enumerate(parents):
        np.add(parent, i * n, out=anc[i * n:(i + 1) * n], where=parent >= 0)
    return anc


def path_sums(parents: Sequence[np.ndarray], edges: Sequence[IntArray],
              values: Sequence[FloatArray], n: int) -> list[FloatArray]:
    """Each edge vector ``values[i]`` summed along every path of tree ``i`` to its root.

    ``edges[i]`` is :func:`parent_edges` of the tree. Each round doubles the stretch
    ``acc[v]`` covers (``v`` up to ``anc[v]``); nodes past the root point at a sentinel
    whose ``acc`` is 0, so a round is four whole-array operations and there are
    ``log2(depth)`` rounds.
    """
    if not parents:
        return []
    end = len(parents) * n
    acc = np.zeros(end + 1)
    for i, (edge, value) in enumerate(zip(edges, values, strict=True)):
        np.copyto(acc[i * n:(i + 1) * n], value[edge], where=edge >= 0)
    anc = stacked_parents(parents, n)
    while np.minimum.reduce(anc) < end:
        acc += acc[anc]
        anc = anc[anc]
    return [acc[i * n:(i + 1) * n] for i in range(len(parents))]


def mark_ancestors(parents: Sequence[np.ndarray], targets: IntArray, n: int
                   ) -> list[np.ndarray]:
    """For each tree: ``targets`` and all their tree ancestors, as a node mask."""
    end = len(parents) * n
    mark = np.zeros(end + 1, dtype=bool)
    for i in range(len(parents)):
        mark[targets + i * n] = True
    anc = stacked_parents(parents, n)
    # Round j marks every 2^j-th ancestor of a marked node: all ancestors at the end.
    while np.minimum.reduce(anc) < end:
        mark[anc[mark]] = True
        anc = anc[anc]
    return [mark[i * n:(i + 1) * n] for i in range(len(parents))]
