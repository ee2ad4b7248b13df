"""Frontier: Algorithm 1 of the paper, the shortest trip or a frontier expansion."""

from __future__ import annotations

import numpy as np

from dronerange.strategies.base import (
    Decision,
    PlanningContext,
    Request,
    Strategy,
    Trip,
    accepts,
    beyond_reach,
)
from dronerange.strategies.planner import trip_planner


class Frontier(Strategy):
    """Algorithm 1 of the paper: the shortest trip, or a frontier expansion.

    With probability ``1 - beta`` it flies the mean-shortest trip if that passes the test.
    Otherwise it draws an in-neighbour ``v_a`` and an out-neighbour ``v_b`` of the
    destination and accepts ``rho1'(base -> v_a) + <v_a, dest, v_b> + rho2'(v_b -> base)``
    iff ``P(rho1' + rho2') >= phi``: the two edges at the destination are not in the test,
    which is what lets it learn them.

    In a fleet (docs/fleet.md), ``avoid_in_flight`` keeps it from spending an expansion
    on what another drone is measuring right now: when one of the expansion's two edges
    at the destination (``v_a -> dest``, ``dest -> v_b``) is unknown in this request's
    bucket and lies on a trip in ``ctx.in_flight``, the expansion is not flown; the
    direct trip is, if it passed, else the request is rejected. The draws are the same
    either way. ``None`` (default) applies the rule whenever trips are in flight, so
    one drone flies Algorithm 1 exactly; ``False`` never applies it (naive concurrent
    exploration, which Dimakopoulou & Van Roy, ICML 2018, show wastes flights).
    """

    name = "frontier"
    plans_on_mean_trees = True
    avoid_in_flight: bool | None = None  # declared: a subclass skipping __init__ has the rule

    def __init__(self, *, avoid_in_flight: bool | None = None, **params: float | None) -> None:
        super().__init__(**params)
        self.avoid_in_flight = avoid_in_flight

    def tree_limit(self, ctx: PlanningContext, *, budget_j: float | None = None) -> float:
        """Bounded trees: an expansion through a node beyond ``(1 + alpha) B`` cannot pass.

        Nor can a direct trip to one (phi >= 0.5).
        """
        return self.bounded_limit(ctx, budget_j=budget_j)

    def _duplicates_flight(self, request: Request, ctx: PlanningContext, into: int,
                           out_of: int) -> bool:
        """The expansion's edge ``into`` (loaded) or ``out_of`` (empty) is unknown and in flight."""
        if self.avoid_in_flight is False or not ctx.in_flight:
            return False
        busy = {e for trip in ctx.in_flight for e in trip.edges}
        if into not in busy and out_of not in busy:
            return False
        _, lv, _, ev = ctx.belief.trip_moments(request.config)
        return bool((into in busy and lv[into] > 0) or (out_of in busy and ev[out_of] > 0))

    def decide(self, request: Request, ctx: PlanningContext, rng: np.random.Generator
               ) -> Decision:
        """Draw ``r``; the direct trip when ``r >= beta`` and it passes, else a frontier trip."""
        g, d = ctx.graph, request.destination
        params = self.params(ctx)
        planner = trip_planner(ctx, request.config, self.tree_limit(ctx))
        r = rng.random()
        shortest = planner.trip(d)
        if shortest is not None:
            out, back, mean, var = shortest
            direct = self.test_trip(request, ctx, out, back, sums=(mean, var))
        else:
            direct = beyond_reach(d)
        if r >= params.beta and direct.accepted:
            return direct
        preds, succs = ctx.kernel.predecessors(d), g.successors(d)
        v_a = int(preds[rng.integers(len(preds))])
        v_b = int(succs[rng.integers(len(succs))])
        expansion = planner.expansion(d, v_a, v_b)
        if expansion is None:  # the same draws, then:
            return beyond_reach(d, via=(v_a, v_b))
        mean, var, (out_edges, back_edges, full_mean, full_var) = expansion
        p = ctx.probability(mean, var, alpha=params.alpha)
        whole = ctx.probability(full_mean, full_var, alpha=0.0)
        if self._duplicates_flight(request, ctx, out_edges[-1], back_edges[0]):
            if direct.accepted:
                return direct
            return Decision.reject(f"frontier expansion via {v_a} and {v_b} would fly an "
                                   "unknown edge another drone is flying now",
                                   predicted_energy_j=full_mean, decision_probability=p,
                                   success_probability=whole)
        if accepts(p, params.phi):
            trip = Trip.from_edges(g, out_edges, back_edges, d, kind="frontier")
            return Decision.accept(trip, predicted_energy_j=full_mean, decision_probability=p,
                                   success_probability=whole)
        return Decision.reject(f"frontier expansion via {v_a} and {v_b}: "
                               f"P(rho1' + rho2') = {p:.4f} < phi = {params.phi}",
                               predicted_energy_j=full_mean, decision_probability=p,
                               success_probability=whole)
