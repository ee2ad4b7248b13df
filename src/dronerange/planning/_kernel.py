"""The one Dijkstra of the package: several shortest-path trees of one graph at once.

Private to :mod:`dronerange.planning`; everything else reaches it through
:class:`~dronerange.planning.trees.TreeKernel`. :func:`solve_trees` runs scipy's
csgraph Dijkstra on CSR matrices built once per graph (:class:`CsrBuffers`: the
graph, its reverse, and block-diagonal copies), whose ``data`` arrays are
overwritten with each call's weights.

Thread safety: because the ``data`` arrays are shared buffers, one
:class:`CsrBuffers` (and so one ``TreeKernel``) must not be used by two threads at
the same time. Give each thread its own kernel (the service keeps one per thread).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from dronerange.graph import FloatArray, Graph, IntArray

if TYPE_CHECKING:
    from scipy.sparse import csr_matrix

# solve_trees() puts trees into one scipy call while blocks x nodes stays below this:
# it saves scipy's fixed cost per call (~25 us) on small graphs, and stops paying once
# the per-source O(blocks x nodes) initialisation outweighs it (measured: 2.4x faster
# for 4 trees at 200 nodes, even at 2,000, slower at 5,000).
BATCH_NODES = 8192
MAX_BLOCKS = 8  # trees per block-diagonal call at most


@dataclass(frozen=True, eq=False)
class Solution:
    """One solved tree: distances and predecessors (int64 and scipy's int32), read-only."""

    dist: FloatArray
    pred: IntArray
    pred32: np.ndarray


class CsrBuffers:
    """The CSR matrices of one graph in both directions, reused for every call."""

    def __init__(self, graph: Graph) -> None:
        from scipy.sparse import csr_matrix
        n = graph.n_nodes
        self.n_nodes, self.n_edges = n, graph.n_edges
        self.forward = graph.csr()
        order = np.lexsort((graph.tail, graph.head))
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.add.at(indptr, graph.head + 1, 1)
        self.reverse_order = order
        self.reverse = csr_matrix(
            (graph.length_m[order].copy(), graph.tail[order].copy(), np.cumsum(indptr)),
            shape=(n, n),
        )
        self._batches: dict[tuple[bool, ...], csr_matrix] = {}

    def load(self, weights: FloatArray, forward: bool) -> csr_matrix:
        """The matrix of one direction carrying ``weights`` (indexed by edge id)."""
        if forward:
            self.forward.data[:] = weights
            return self.forward
        np.take(np.asarray(weights, dtype=np.float64), self.reverse_order,
                out=self.reverse.data, mode="clip")
        return self.reverse

    def batch(self, jobs: Sequence[tuple[FloatArray, bool]]) -> csr_matrix:
        """Block-diagonal matrix, block i the graph (outbound) or its reverse, loaded."""
        from scipy.sparse import csr_matrix
        pattern = tuple(outbound for _, outbound in jobs)
        n, e = self.n_nodes, self.n_edges
        matrix = self._batches.get(pattern)
        if matrix is None:
            blocks = [self.forward if outbound else self.reverse for outbound in pattern]
            indices = np.concatenate([b.indices + i * n for i, b in enumerate(blocks)])
            indptr = np.concatenate([np.zeros(1, dtype=np.int64)]
                                    + [b.indptr[1:] + i * e for i, b in enumerate(blocks)])
            size = len(pattern) * n
            matrix = csr_matrix((np.zeros(len(pattern) * e), indices.astype(np.int32),
                                 indptr.astype(np.int32)), shape=(size, size))
            self._batches[pattern] = matrix
        for i, (weights, outbound) in enumerate(jobs):
            block = matrix.data[i * e:(i + 1) * e]
            if outbound:
                block[:] = weights
            else:
                np.take(np.asarray(weights, dtype=np.float64), self.reverse_order, out=block,
                        mode="clip")
        return matrix



def dijkstra(*args: Any, **kwargs: Any) -> Any:
    """Scipy's Dijkstra, imported on its first call (the kernel's one way to it).

    A module-level name, so a test can count the kernel's scipy calls by replacing it;
    importing it here at first use keeps scipy off the import path of ``--help``.
    """
    from scipy.sparse.csgraph import dijkstra as solve

    return solve(*args, **kwargs)

def solve_trees(buffers: CsrBuffers, jobs: Sequence[tuple[FloatArray, bool]], source: int,
                limit: float = np.inf) -> list[Solution]:
    """The tree from ``source`` of each ``(weights, outbound)``, in as few scipy calls as pay.

    Trees go together on a block-diagonal graph (one copy per tree) while that pays;
    the results are bit for bit those of one call per tree. With a finite ``limit``
    Dijkstra stops there (scipy's ``limit``): nodes farther away get distance ``inf``
    and no predecessor, and every node within it gets the distance and predecessor of
    the unbounded run (the settling order up to ``limit`` is the same).
    """
    per_call = min(MAX_BLOCKS, max(1, BATCH_NODES // buffers.n_nodes))
    out: list[Solution] = []
    for start in range(0, len(jobs), per_call):
        chunk = jobs[start:start + per_call]
        if len(chunk) == 1:
            weights, outbound = chunk[0]
            dist, pred32 = dijkstra(buffers.load(weights, outbound), directed=True,
                                    indices=source, return_predecessors=True, limit=limit)
            pred = pred32.astype(np.int64)
            for array in (dist, pred, pred32):
                array.setflags(write=False)
            out.append(Solution(dist, pred, pred32))
        else:
            out += _solve_batch(buffers, chunk, source, limit)
    return out


def _solve_batch(buffers: CsrBuffers, chunk: Sequence[tuple[FloatArray, bool]], source: int,
                 limit: float) -> list[Solution]:
    n = buffers.n_nodes
    k = len(chunk)
    blocks = np.arange(k)
    dist, pred = dijkstra(buffers.batch(chunk), directed=True, indices=blocks * n + source,
                          return_predecessors=True, limit=limit)
    # Row i's own block, shifted back to node ids 0..n-1.
    dists = dist.reshape(k, k, n)[blocks, blocks]
    pred = pred.reshape(k, k, n)[blocks, blocks]
    # -9999 (no predecessor) minus an offset clips back to -9999.
    preds32 = np.maximum(pred - (blocks * n).astype(np.int32)[:, None], np.int32(-9999))
    preds = preds32.astype(np.int64)
    for array in (dists, preds32, preds):
        array.setflags(write=False)
    return [Solution(dists[i], preds[i], preds32[i]) for i in range(k)]


def distances_from(buffers: CsrBuffers, weights: FloatArray, outbound: bool, source: int
                   ) -> tuple[FloatArray, IntArray]:
    """Distances and predecessors from any ``source`` (one uncached scipy call)."""
    dist, pred = dijkstra(buffers.load(weights, outbound), directed=True, indices=source,
                          return_predecessors=True)
    return dist, pred.astype(np.int64)


def reachable_from(buffers: CsrBuffers, mask: np.ndarray, sources: IntArray, forward: bool
                   ) -> np.ndarray:
    """Nodes reachable from any of ``sources`` over edges in ``mask`` (multi-source)."""
    if not len(sources):
        return np.zeros(buffers.n_nodes, dtype=bool)
    weights = np.where(mask, 1.0, np.inf)
    dist = dijkstra(buffers.load(weights, forward), directed=True, indices=sources,
                    min_only=True)
    return np.isfinite(dist)
