"""Optimal: the upper bound that knows the true energies."""

from __future__ import annotations

import numpy as np

from dronerange.errors import ParameterError
from dronerange.planning import within_budget
from dronerange.strategies.base import Decision, PlanningContext, Request, Strategy, Trip
from dronerange.strategies.planner import native_trees


class Optimal(Strategy):
    """Knows the true energies: accepts iff truly reachable, flies the optimal trip.

    It is the only strategy handed ``ctx.truth`` (``needs_truth``); ``phi``, ``alpha`` and
    ``beta`` play no part.
    """

    name = "optimal"
    needs_truth = True

    def decide(self, request: Request, ctx: PlanningContext, rng: np.random.Generator
               ) -> Decision:
        """Accept the truly cheapest trip iff it costs at most the budget."""
        if ctx.truth is None:
            raise ParameterError("the optimal strategy needs the true energies (truth)")
        loaded = ctx.truth(request.config)
        empty = ctx.truth(request.config.empty())
        d = request.destination
        plan = native_trees(ctx, loaded, empty)  # the native engine's pair of trees
        if plan is None:
            out_tree, back_tree = ctx.kernel.trees([(loaded, None, True), (empty, None, False)])
            energy = float(out_tree.dist[d] + back_tree.dist[d])
        else:
            energy = float(plan.distance(d))
        if within_budget(energy, ctx.budget_j):  # the one "<= B" rule (a tie succeeds)
            out, back = ((out_tree.edges_to(d), back_tree.edges_to(d)) if plan is None
                         else plan.paths(d))
            trip = Trip.from_edges(ctx.graph, out, back, d)
            return Decision.accept(trip, predicted_energy_j=energy, decision_probability=1.0,
                                   success_probability=1.0)
        return Decision.reject(f"not truly reachable: {energy:.0f} J > budget "
                               f"{ctx.budget_j:.0f} J", predicted_energy_j=energy,
                               decision_probability=0.0, success_probability=0.0)
