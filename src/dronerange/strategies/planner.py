"""Trips on the belief's mean trees for the built-in strategies: the reference and the native.

A :class:`TripPlanner` holds one request's mean trees (loaded outbound, empty return) and
answers what Frontier and ShortestPath ask of them: the mean-shortest trip to a node and
Frontier's expansion through two neighbours, each with the edges in flight order and the
belief's mean and variance of the trip. The reference answers with :class:`Tree` objects,
``Tree.edges_to`` and :meth:`PlanningContext.moments`; on the native engine
(:func:`trip_planner`: unbounded trees, per-edge moments) one compiled ``Plan`` solves both
trees and walks and sums the paths in numpy's order (``native/src/plan.rs``), so trips and
sums are the same bits. Probabilities and decisions stay with the strategies.
:func:`native_trees` is the same compiled pair of whole trees for Optimal (true energies)
and Random (drawn weights).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from dronerange.belief.protocol import joint_moments
from dronerange.configuration import Configuration
from dronerange.graph import FloatArray

if TYPE_CHECKING:
    from dronerange.strategies.base import PlanningContext

# A trip: outbound edges, return edges (flight order), the belief's mean and variance.
TripSums = tuple[list[int], list[int], float, float]


class TripPlanner:
    """The reference: the kernel's mean trees, their paths and the context's moments."""

    def __init__(self, ctx: PlanningContext, config: Configuration, limit: float) -> None:
        self.ctx, self.config = ctx, config
        self.out, self.back = ctx.mean_trees(config, limit=limit)

    def trip(self, destination: int) -> TripSums | None:
        """The mean-shortest trip to ``destination``; None where a tree does not reach it."""
        if not (self.out.reaches(destination) and self.back.reaches(destination)):
            return None
        out, back = self.out.edges_to(destination), self.back.edges_to(destination)
        return out, back, *self.ctx.moments(self.config, out, back)

    def expansion(self, destination: int, via_in: int, via_out: int
                  ) -> tuple[float, float, TripSums] | None:
        """``rho1 + rho2``'s mean and variance, then the whole expansion's trip.

        The expansion flies ``via_in -> destination -> via_out``; None where the trees do
        not reach ``via_in`` or ``via_out``.
        """
        if not (self.out.reaches(via_in) and self.back.reaches(via_out)):
            return None
        ctx = self.ctx
        rho1, rho2 = self.out.edges_to(via_in), self.back.edges_to(via_out)
        mean, var = ctx.moments(self.config, rho1, rho2)
        out = [*rho1, ctx.kernel.edge_id(via_in, destination)]
        back = [ctx.kernel.edge_id(destination, via_out), *rho2]
        return mean, var, (out, back, *ctx.moments(self.config, out, back))


class NativeTripPlanner(TripPlanner):
    """The same answers from one compiled ``dronerange_native.Plan``."""

    def __init__(self, ctx: PlanningContext, config: Configuration, limit: float) -> None:
        native = ctx.kernel.native
        assert native is not None
        self.ctx, self.config = ctx, config
        self.moments = ctx.belief.trip_moments(config)
        # Unbounded kernels only (trip_planner): they solve whole trees whatever the limit.
        self.plan = native.plan(self.moments[0], self.moments[2], float("inf"))
        belief = ctx.belief
        native.remember((belief.tree_key(config), belief.tree_key(config.empty())), self.plan)

    def trip(self, destination: int) -> TripSums | None:
        """As :meth:`TripPlanner.trip`."""
        return self.plan.trip(self.moments, destination)  # type: ignore[no-any-return]

    def expansion(self, destination: int, via_in: int, via_out: int
                  ) -> tuple[float, float, TripSums] | None:
        """As :meth:`TripPlanner.expansion`."""
        return self.plan.expansion(  # type: ignore[no-any-return]
            self.moments, destination, via_in, via_out)


def trip_planner(ctx: PlanningContext, config: Configuration, limit: float) -> TripPlanner:
    """The native planner where it gives the reference's answers cheaper, else the reference.

    Native: the kernel is native and unbounded (big maps keep the cached bounded trees)
    and the belief's trip variance is a sum of per-edge variances (not ``joint_moments``).
    """
    kernel = ctx.kernel
    if kernel.native is None or kernel.bounded or joint_moments(ctx.belief):
        return TripPlanner(ctx, config, limit)
    return NativeTripPlanner(ctx, config, limit)


def native_trees(ctx: PlanningContext, loaded: FloatArray, empty: FloatArray) -> Any:
    """Both whole trees of ``loaded`` and ``empty`` as one compiled ``Plan``, or None.

    ``loaded`` weighs the outbound tree, ``empty`` the return one; the plan answers
    ``paths(d)`` and ``distance(d)``; None on the Python engine. They are what
    ``ctx.kernel.trees`` gives for two unkeyed jobs without a limit (whole trees on every
    map), for strategies whose trees are not the belief's (Optimal, Random).
    """
    native = ctx.kernel.native
    return None if native is None else native.plan(loaded, empty, float("inf"))
