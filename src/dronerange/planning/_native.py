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

from collections.abc import Hashable, Sequence
from types import ModuleType
from typing import Any

import numpy as np

from dronerange.engines import native_module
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
        self._base = int(graph.base)
        # The last request's plan under its belief keys (a rejected request's evaluation
        # reuses its trees: the same belief version, the same configuration's means).
        self._last_plan: tuple[Hashable, Any] | None = None

    def __getstate__(self) -> dict[str, Any]:
        """Pickle the kernel (rebuilt from its graph), not the last plan."""
        return {**self.__dict__, "_last_plan": None}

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

    def plan(self, loaded_mean: FloatArray, empty_mean: FloatArray, limit: float) -> Any:
        """A request's mean trees from the base (``dronerange_native.Plan``: trips on them)."""
        module = native_module()  # cached; a module attribute would not pickle
        assert module is not None
        return module.Plan(self._kernel, _f64(loaded_mean), _f64(empty_mean),
                                 self._base, float(limit))

    def remember(self, keys: Hashable, plan: Any) -> None:
        """Keep ``plan`` as the trees of ``keys`` (a belief's two ``tree_key``s)."""
        self._last_plan = (keys, plan)

    def plan_for(self, keys: tuple[Hashable, Hashable]) -> Any:
        """The remembered plan when ``keys`` name its trees (no ``None`` key), else None."""
        last = self._last_plan
        if last is None or None in keys or last[0] != keys:
            return None
        return last[1]

    # --- the evaluation in one call each (dronerange.evaluation) --------------------------

    def metrics(self, moments: Moments4, energies: tuple[FloatArray, FloatArray],  # noqa: PLR0913
                flown: np.ndarray, budget_j: float, phi: float, near: Near,
                limits: tuple[float, float], rtol: float, *, plan: Any = None
                ) -> tuple[float, float, float]:
        """Recall, precision and edge coverage of one evaluation (``metrics_at``).

        ``limits`` bound the belief's and the true trees; ``near`` is
        :func:`~dronerange.planning.probability.near_threshold` of ``phi``; ``plan`` (from
        :meth:`plan_for`) gives the belief's trees when they were solved already.
        """
        from scipy.special import ndtr
        loaded, empty = energies
        return self._kernel.metrics(  # type: ignore[no-any-return]
            _moments(moments), _f64(loaded), _f64(empty), _bool(flown), self._base,
            float(budget_j), float(phi), near, float(limits[0]), float(limits[1]),
            float(rtol), ndtr, plan)

    def learned(self, moments: Moments4, budget_j: float, phi: float, near: Near,
                limit: float) -> np.ndarray:
        """The learned reachable set of one trip's moments (``learned_reachable``)."""
        from scipy.special import ndtr
        return np.asarray(self._kernel.learned(_moments(moments), self._base, float(budget_j),
                                               float(phi), near, float(limit), ndtr))

    def truth(self, energies: tuple[FloatArray, FloatArray], budget_j: float, limit: float,
              rtol: float) -> tuple[np.ndarray, np.ndarray]:
        """The true reachable set and the optimal-walk edges (``truth_at``)."""
        loaded, empty = energies
        return self._kernel.truth(  # type: ignore[no-any-return]
            _f64(loaded), _f64(empty), self._base, float(budget_j), float(limit), float(rtol))

    def panel_metrics(self, moments: Sequence[Moments4], budgets: Sequence[float],
                      limits: Sequence[float], truths: Sequence[tuple[np.ndarray, np.ndarray]],
                      flown: np.ndarray, phi: float, near: Near
                      ) -> list[tuple[float, float, float]]:
        """``(recall, precision, coverage)`` of each panel configuration against its truth."""
        from scipy.special import ndtr
        return self._kernel.panel_metrics(  # type: ignore[no-any-return]
            [_moments(m) for m in moments], [float(b) for b in budgets],
            [float(x) for x in limits], [_bool(r) for r, _ in truths],
            [_bool(o) for _, o in truths], _bool(flown), self._base, float(phi), near, ndtr)


Moments4 = tuple[FloatArray, FloatArray, FloatArray, FloatArray]
Near = tuple[float, float] | None


def _f64(array: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(array, dtype=np.float64)


def _bool(array: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(array, dtype=bool)


def _moments(moments: Moments4) -> Moments4:
    lm, lv, em, ev = moments
    return _f64(lm), _f64(lv), _f64(em), _f64(ev)
