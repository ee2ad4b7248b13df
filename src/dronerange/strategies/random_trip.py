"""RandomTrip: the baseline that plans on random weights."""

from __future__ import annotations

import numpy as np

from dronerange.errors import ParameterError
from dronerange.strategies.base import Decision, PlanningContext, Request, Strategy
from dronerange.strategies.planner import native_trees


class RandomTrip(Strategy):
    """The shortest trip under fresh random weights; the same acceptance test.

    Parameters
    ----------
    low, high
        The range of the uniform edge weights drawn for each request.
    phi, alpha, beta
        As for :class:`~dronerange.strategies.base.Strategy`.
    """

    name = "random"

    def __init__(self, *, low: float = 1e-3, high: float = 1.0, phi: float | None = None,
                 alpha: float | None = None, beta: float | None = None) -> None:
        super().__init__(phi=phi, alpha=alpha, beta=beta)
        if not 0.0 < low < high:
            raise ParameterError(f"random weights need 0 < low < high, got {low}, {high}")
        self.low, self.high = float(low), float(high)

    def decide(self, request: Request, ctx: PlanningContext, rng: np.random.Generator
               ) -> Decision:
        """Draw outbound and return weights, then test the two shortest walks as one trip."""
        e = ctx.graph.n_edges
        d = request.destination
        if ctx.kernel.native is not None:  # both draws first, then both trees in one Plan
            out_w = rng.uniform(self.low, self.high, e)
            plan = native_trees(ctx, out_w, rng.uniform(self.low, self.high, e))
            return self.test_trip(request, ctx, *plan.paths(d))
        out_tree = ctx.kernel.tree(rng.uniform(self.low, self.high, e), outbound=True)
        back_tree = ctx.kernel.tree(rng.uniform(self.low, self.high, e), outbound=False)
        return self.test_trip(request, ctx, out_tree.edges_to(d), back_tree.edges_to(d))
