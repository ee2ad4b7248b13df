"""ShortestPath: fly the belief's mean-shortest trip iff it passes the acceptance test."""

from __future__ import annotations

import numpy as np

from dronerange.strategies.base import (
    Decision,
    PlanningContext,
    Request,
    Strategy,
    beyond_reach,
)
from dronerange.strategies.planner import trip_planner


class ShortestPath(Strategy):
    """Fly the mean-shortest trip iff its success probability reaches phi.

    Examples
    --------
    >>> from dronerange.conformance import check_strategy
    >>> check_strategy(ShortestPath(), requests=10).requests
    10
    """

    name = "shortest-path"
    plans_on_mean_trees = True

    def decide(self, request: Request, ctx: PlanningContext, rng: np.random.Generator
               ) -> Decision:
        """Test the mean-shortest outbound and return walks as one trip."""
        d = request.destination
        trip = trip_planner(ctx, request.config, self.tree_limit(ctx)).trip(d)
        if trip is None:
            return beyond_reach(d)
        out, back, mean, var = trip
        return self.test_trip(request, ctx, out, back, sums=(mean, var))

    def tree_limit(self, ctx: PlanningContext, *, budget_j: float | None = None) -> float:
        """Bounded trees: a destination beyond ``(1 + alpha) B`` cannot pass (phi >= 0.5)."""
        return self.bounded_limit(ctx, budget_j=budget_j)
