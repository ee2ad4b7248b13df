"""Trip moments that use a belief's covariances when it declares them (the ``gp`` belief).

The beliefs of the paper treat edges as independent, so a trip's variance is the sum of its
edges' variances. A belief that declares ``joint_moments`` (belief/protocol.py) gives the
trip's mean and ``1^T Sigma 1`` over its edges (both legs, every covariance);
:meth:`PlanningContext.moments` reads the declaration, so strategies built on
:func:`trip_moments` are exact under either kind of belief.
"""

from __future__ import annotations

from dronerange.configuration import Configuration
from dronerange.strategies.base import Decision, PlanningContext, Request, Trip, accepts


def trip_moments(ctx: PlanningContext, config: Configuration, out_edges: list[int],
                 back_edges: list[int]) -> tuple[float, float]:
    """A trip's belief mean and variance; ``1^T Sigma 1`` when the belief has covariances."""
    return ctx.moments(config, out_edges, back_edges)


def decide_on_trip(request: Request, ctx: PlanningContext, out_edges: list[int],
                   back_edges: list[int], *, phi: float, alpha: float,
                   kind: str = "direct") -> Decision:
    """:meth:`Strategy.test_trip` with :func:`trip_moments`: accept iff ``P >= phi``."""
    mean, var = trip_moments(ctx, request.config, out_edges, back_edges)
    p = ctx.probability(mean, var, alpha=alpha)
    whole = ctx.probability(mean, var, alpha=0.0)
    if accepts(p, phi):
        trip = Trip.from_edges(ctx.graph, out_edges, back_edges, request.destination,
                               kind=kind)
        return Decision.accept(trip, predicted_energy_j=mean, decision_probability=p,
                               success_probability=whole)
    return Decision.reject(f"P(trip) = {p:.4f} < phi = {phi}", predicted_energy_j=mean,
                           decision_probability=p, success_probability=whole)
