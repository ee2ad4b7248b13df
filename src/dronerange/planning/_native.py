"""The native engine's trees: :class:`NativeTrees` wraps ``dronerange_native.Kernel``.

Private to :mod:`dronerange.planning`; :class:`~dronerange.planning.trees.TreeKernel` calls
it instead of scipy when its engine is ``native``. The compiled kernel reproduces scipy
1.17's Dijkstra order (ties to the larger node id, strict improvements, the ``limit`` test)
and the reference's pointer-jumping summation, so every array here equals the reference's
bit for bit; a bounded tree is solved on the whole map directly (it touches only the nodes
within its limit, which is what the reference's regions reproduce with scipy).

Arrays cross the boundary as contiguous float64 / int32 / int64 copies where needed; the
compiled side checks lengths, NaN, negative weights and node ids and raises ``ValueError``.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import ModuleType

import numpy as np

from dronerange.graph import FloatArray, Graph, IntArray
from dronerange.planning._kernel import Solution
from dronerange.planning.cache import CachedTree


def _frozen(*arrays: np.ndarray) -> None:
    for array in arrays:
        array.setflags(write=False)


class NativeTrees:
    """Trees, variance sums and reachability of one graph in the compiled kernel."""

    def __init__(self, module: ModuleType | None, graph: Graph) -> None:
        if module is None:  # resolve_engine() refuses "native" before this happens
            raise RuntimeError("the native engine is not installed")
        self._kernel = module.Kernel(graph.n_nodes, np.ascontiguousarray(graph.tail),
                                     np.ascontiguousarray(graph.head))

    def solve(self, jobs: Sequence[tuple[FloatArray, bool]], source: int,
              limits: Sequence[float], *, alone: bool = False) -> list[CachedTree]:
        """The tree from ``source`` of each ``(weights, outbound)``, stopped at its limit."""
        native_jobs = [(np.ascontiguousarray(w, dtype=np.float64), bool(outbound))
                       for w, outbound in jobs]
        out = []
        for (dist, pred32, edge), limit in zip(
                self._kernel.solve(native_jobs, int(source), [float(x) for x in limits]),
                limits, strict=True):
            pred = pred32.astype(np.int64)
            _frozen(dist, pred32, pred, edge)
            out.append(CachedTree(Solution(dist, pred, pred32), float(limit), edge,
                                  alone=alone))
        return out

    def path_sums(self, entries: Sequence[CachedTree], values: Sequence[FloatArray]
                  ) -> list[FloatArray]:
        """``values[i]`` summed along every path of ``entries[i]``'s tree (shared rounds)."""
        if not entries:
            return []
        return list(self._kernel.path_sums(
            [e.solution.pred32 for e in entries],
            [np.ascontiguousarray(e.parent_edge, dtype=np.int64) for e in entries],
            [np.ascontiguousarray(v, dtype=np.float64) for v in values]))

    def optimal_edges(self, loaded_j: FloatArray, empty_j: FloatArray, reachable: np.ndarray,
                      out_dist: FloatArray, back_dist: FloatArray, rtol: float) -> np.ndarray:
        """Edges on some optimal walk to a reachable destination (``reach.optimal_edges``)."""
        f64 = np.float64
        return np.asarray(self._kernel.optimal_edges(
            np.ascontiguousarray(loaded_j, dtype=f64), np.ascontiguousarray(empty_j, dtype=f64),
            np.ascontiguousarray(reachable, dtype=bool), np.ascontiguousarray(out_dist, dtype=f64),
            np.ascontiguousarray(back_dist, dtype=f64), float(rtol)))

    def reachable(self, mask: np.ndarray, sources: IntArray, forward: bool) -> np.ndarray:
        """Nodes reachable from any of ``sources`` over the edges in ``mask``."""
        return np.asarray(self._kernel.reachable(
            np.ascontiguousarray(mask, dtype=bool),
            np.ascontiguousarray(sources, dtype=np.int64), bool(forward)))
