"""Safe exploration in the manner of SafeMDP (Turchetta, Berkenkamp & Krause, NeurIPS 2016).

With a belief that has covariances (the ``gp`` belief), every trip has a confidence interval
``mu +- beta sqrt(1^T Sigma 1)``. A trip is **safe** when its pessimistic energy fits:
``mu + beta sqrt(1^T Sigma 1) <= (1 + alpha) B``.

Per request to destination ``d``:

1. The mean-shortest trip; if it is safe, fly it (kind ``direct``).
2. Otherwise explore through **expanders**: for every in-neighbour ``v_a`` and out-neighbour
   ``v_b`` of ``d``, the trip ``rho1'(base -> v_a) + <v_a, d, v_b> + rho2'(v_b -> base)``
   (``rho1'``, ``rho2'`` mean-shortest, as Frontier's) is a candidate when its certified part
   ``rho1' + rho2'`` is safe and its **optimistic** bound ``mu - beta sigma`` of the whole
   trip fits, i.e. flying it could certify ``d``. Among candidates, fly the one with the
   **widest interval** (largest ``sigma`` of the whole trip: the most to learn; kind
   ``frontier``).
3. No candidate: reject.

It is deterministic (it draws nothing). With a belief without covariances the variance is the
sum of the edges' variances. ``decision_probability`` is ``Phi`` of the tested part at
``(1 + alpha) B`` under the normal belief, so it is comparable with the other strategies.
"""

from __future__ import annotations

import math
from types import MappingProxyType

import numpy as np

from dronerange.errors import ParameterError
from dronerange.graph import FloatArray
from dronerange.planning import Tree
from dronerange.strategies.base import (
    Decision,
    PlanningContext,
    Request,
    Strategy,
    Trip,
)
from dronerange.strategies.covariance import trip_moments
from dronerange.strategies.registry import register_strategy

# out_edges, back_edges, whole trip's mean and variance, certified part's mean and variance
_Expander = tuple[list[int], list[int], float, float, float, float]


@register_strategy
class SafeGP(Strategy):
    """SafeMDP-style: fly a trip iff mu + beta sqrt(1'Sigma 1) <= (1+alpha)B; expand widest.

    Parameters
    ----------
    beta
        The confidence multiplier of the interval (``> 0``; 2 by default, about
        ``phi = 0.977``). Not the Frontier exploration probability ``beta``.
    """

    name = "safe-gp"
    plans_on_mean_trees = False

    _option_attrs = MappingProxyType({"beta": "confidence"})

    def __init__(self, *, beta: float = 2.0, phi: float | None = None,
                 alpha: float | None = None) -> None:
        super().__init__(phi=phi, alpha=alpha)
        if isinstance(beta, bool) or not isinstance(beta, (int, float)) or not (
                math.isfinite(beta) and beta > 0):
            raise ParameterError(f"safe-gp beta (the confidence multiplier) must be a finite "
                                 f"number > 0, got {beta!r}")
        self.confidence = float(beta)

    @staticmethod
    def _trees(ctx: PlanningContext, request: Request) -> tuple[Tree, Tree]:
        """Mean-shortest trees; the GP belief gives means without computing every variance."""
        means = getattr(ctx.belief, "mean_energies", None)
        if means is None:
            return ctx.mean_trees(request.config)
        out, back = ctx.kernel.trees([(means(request.config), None, True),
                                      (means(request.config.empty()), None, False)])
        return out, back

    @staticmethod
    def _moments(ctx: PlanningContext, request: Request, out_edges: list[int],
                 back_edges: list[int]) -> tuple[float, float]:
        return trip_moments(ctx, request.config, out_edges, back_edges)

    def decide(self, request: Request, ctx: PlanningContext, rng: np.random.Generator
               ) -> Decision:
        """The direct trip if safe, else the widest-interval expander, else reject."""
        params = self.params(ctx)
        g, d, c = ctx.graph, request.destination, self.confidence
        limit = (1.0 + params.alpha) * ctx.budget_j
        out_tree, back_tree = self._trees(ctx, request)
        out_edges, back_edges = out_tree.edges_to(d), back_tree.edges_to(d)
        mean, var = self._moments(ctx, request, out_edges, back_edges)
        sd = math.sqrt(max(var, 0.0))
        if mean + c * sd <= limit:
            trip = Trip.from_edges(g, out_edges, back_edges, d, kind="direct")
            return Decision.accept(trip, predicted_energy_j=mean,
                                   decision_probability=ctx.probability(mean, var,
                                                                        alpha=params.alpha),
                                   success_probability=ctx.probability(mean, var, alpha=0.0))
        if hasattr(ctx.belief, "path_vectors"):
            found = self._widest_gp(ctx, request, out_tree, back_tree, limit)
        else:
            found = self._widest(ctx, request, out_tree, back_tree, limit)
        whole = ctx.probability(mean, var, alpha=0.0)
        if found is None:
            return Decision.reject(
                f"mu + beta sigma = {mean + c * sd:.0f} J > (1 + alpha) B = {limit:.0f} J and "
                f"no safe expander could certify {d}", predicted_energy_j=mean,
                decision_probability=ctx.probability(mean, var, alpha=params.alpha),
                success_probability=whole)
        out_e, back_e, full_mean, full_var, part_mean, part_var = found
        trip = Trip.from_edges(g, out_e, back_e, d, kind="frontier")
        return Decision.accept(
            trip, predicted_energy_j=full_mean,
            decision_probability=ctx.probability(part_mean, part_var, alpha=params.alpha),
            success_probability=ctx.probability(full_mean, full_var, alpha=0.0))

    def _widest(self, ctx: PlanningContext, request: Request, out_tree: Tree, back_tree: Tree,
                limit: float) -> _Expander | None:
        """The widest-interval safe expander, one candidate at a time (any belief)."""
        g, d, c = ctx.graph, request.destination, self.confidence
        best: tuple[float, _Expander] | None = None
        for v_a in ctx.kernel.predecessors(d).tolist():
            rho1 = out_tree.edges_to(v_a)
            for v_b in g.successors(d).tolist():
                rho2 = back_tree.edges_to(v_b)
                part_mean, part_var = self._moments(ctx, request, rho1, rho2)
                if part_mean + c * math.sqrt(max(part_var, 0.0)) > limit:
                    continue
                out_e = [*rho1, ctx.kernel.edge_id(v_a, d)]
                back_e = [ctx.kernel.edge_id(d, v_b), *rho2]
                full_mean, full_var = self._moments(ctx, request, out_e, back_e)
                width = math.sqrt(max(full_var, 0.0))
                if full_mean - c * width > limit:
                    continue  # even optimistically it could not certify d
                if best is None or width > best[0]:
                    best = (width, (out_e, back_e, full_mean, full_var, part_mean, part_var))
        return None if best is None else best[1]

    def _widest_gp(self, ctx: PlanningContext, request: Request, out_tree: Tree,
                   back_tree: Tree, limit: float) -> _Expander | None:
        """:meth:`_widest` for the gp belief, every candidate at once.

        The trip vectors of the legs to each ``v_a`` and from each ``v_b``, whitened
        together, give every pair's mean and variance (``|h_a + h_b|^2``) by one matrix
        product.
        """
        g, d, c, b = ctx.graph, request.destination, self.confidence, ctx.belief
        preds, succs = ctx.kernel.predecessors(d).tolist(), g.successors(d).tolist()
        rho1 = [out_tree.edges_to(v) for v in preds]
        rho2 = [back_tree.edges_to(v) for v in succs]
        e1 = [ctx.kernel.edge_id(v, d) for v in preds]
        e2 = [ctx.kernel.edge_id(d, v) for v in succs]
        cfg, empty = request.config, request.config.empty()
        a1 = b.path_vectors(cfg, rho1)  # type: ignore[attr-defined]
        a2 = b.path_vectors(empty, rho2)  # type: ignore[attr-defined]
        w1 = a1 + b.path_vectors(cfg, [[e] for e in e1])  # type: ignore[attr-defined]
        w2 = a2 + b.path_vectors(empty, [[e] for e in e2])  # type: ignore[attr-defined]
        na, nb = len(preds), len(succs)
        means, half = b.whiten(np.vstack([a1, w1, a2, w2]))  # type: ignore[attr-defined]
        m1, mw1, m2, mw2 = np.split(means, [na, 2 * na, 2 * na + nb])
        h1, hw1, h2, hw2 = np.split(half, [na, 2 * na, 2 * na + nb])

        def pair_moments(ma: FloatArray, ha: FloatArray, mb: FloatArray, hb: FloatArray
                         ) -> tuple[FloatArray, FloatArray]:
            va, vb = np.einsum("ij,ij->i", ha, ha), np.einsum("ij,ij->i", hb, hb)
            return ma[:, None] + mb[None, :], va[:, None] + vb[None, :] + 2 * ha @ hb.T

        part_mean, part_var = pair_moments(m1, h1, m2, h2)
        full_mean, full_var = pair_moments(mw1, hw1, mw2, hw2)
        width = np.sqrt(np.maximum(full_var, 0.0))
        ok = ((part_mean + c * np.sqrt(np.maximum(part_var, 0.0)) <= limit)
              & (full_mean - c * width <= limit))
        if not ok.any():
            return None
        i, j = divmod(int(np.argmax(np.where(ok, width, -np.inf))), nb)
        return ([*rho1[i], e1[i]], [e2[j], *rho2[j]], float(full_mean[i, j]),
                float(full_var[i, j]), float(part_mean[i, j]), float(part_var[i, j]))
