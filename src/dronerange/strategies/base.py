"""The strategy interface: requests, trips, decisions, the planning context, the acceptance test.

A strategy looks at a request and the current belief and returns a :class:`Decision`: accept
with a :class:`Trip`, or reject with a reason. It must not change the belief (the simulator
updates it after the flight) and must draw every random number from the ``rng`` it is handed.
:func:`dronerange.conformance.check_strategy` checks that contract for any strategy.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np

from dronerange import constants as k
from dronerange.belief import Belief
from dronerange.belief.protocol import joint_moments
from dronerange.configuration import Configuration
from dronerange.errors import ParameterError
from dronerange.graph import FloatArray, Graph
from dronerange.planning import Tree, TreeKernel, decision_limit, trip_jobs, trip_probability

TRIP_KINDS = ("direct", "frontier")


@dataclass(frozen=True)
class StrategyParams:
    """The acceptance parameters shared by all strategies (DESIGN §6).

    Attributes
    ----------
    phi
        The success probability a trip must reach to be accepted, in ``[0, 1]``.
    alpha
        The budget slack of the acceptance test: ``P`` is computed at ``(1 + alpha) B``.
    beta
        Frontier's exploration rate: the chance it tries a frontier trip first.
    """

    phi: float = k.PHI
    alpha: float = k.ALPHA
    beta: float = k.BETA

    def __post_init__(self) -> None:
        for name in ("phi", "alpha", "beta"):
            if not math.isfinite(getattr(self, name)):
                raise ParameterError(f"{name} must be a finite number")
        if not 0.0 <= self.phi <= 1.0:
            raise ParameterError(f"phi must be in [0, 1], got {self.phi}")
        if self.alpha < 0.0:
            raise ParameterError(f"alpha must be >= 0, got {self.alpha}")
        if not 0.0 <= self.beta <= 1.0:
            raise ParameterError(f"beta must be in [0, 1], got {self.beta}")


@dataclass(frozen=True)
class Request:
    """One delivery request: where to, and under which configuration.

    Attributes
    ----------
    destination
        The destination node (never the base).
    config
        Payload and wind of the outbound leg; the return leg flies ``config.empty()``.
    """

    destination: int
    config: Configuration


@dataclass(frozen=True)
class Trip:
    """A walk base -> destination (loaded) then destination -> base (empty).

    Attributes
    ----------
    kind
        ``"direct"`` (the mean-shortest trip) or ``"frontier"`` (a frontier expansion).
    outbound_nodes, return_nodes
        The node sequences of the two legs.
    outbound_edges, return_edges
        Their edge ids (one fewer than nodes).
    """

    kind: str
    outbound_nodes: tuple[int, ...]
    return_nodes: tuple[int, ...]
    outbound_edges: tuple[int, ...]
    return_edges: tuple[int, ...]

    @classmethod
    def from_edges(cls, graph: Graph, out_edges: list[int], back_edges: list[int],
                   destination: int, *, kind: str = "direct") -> Trip:
        """The trip flying ``out_edges`` from the base and ``back_edges`` from ``destination``."""
        return cls(kind, nodes_of(graph, out_edges, graph.base),
                   nodes_of(graph, back_edges, destination), tuple(out_edges),
                   tuple(back_edges))


@dataclass(frozen=True)
class Decision:
    """What a strategy decided, with the numbers behind it.

    Build one with :meth:`accept` or :meth:`reject`.

    Examples
    --------
    >>> d = Decision.reject("P(trip) = 0.2 < phi = 0.95", predicted_energy_j=5000.0,
    ...                     decision_probability=0.2, success_probability=0.2)
    >>> d.accepted, d.trip_kind, d.reason
    (False, None, 'P(trip) = 0.2 < phi = 0.95')

    Attributes
    ----------
    accepted
        Whether the trip is flown.
    trip
        The trip when accepted, else ``None``.
    predicted_energy_j
        The belief's mean energy of the trip considered, in joules.
    decision_probability
        The probability the acceptance test used (with ``alpha``).
    success_probability
        The whole trip's success probability at the true budget (``alpha = 0``).
    reason
        Why a request was rejected (empty when accepted).
    """

    accepted: bool
    trip: Trip | None
    predicted_energy_j: float
    decision_probability: float
    success_probability: float
    reason: str = ""

    @classmethod
    def accept(cls, trip: Trip, *, predicted_energy_j: float, decision_probability: float,
               success_probability: float) -> Decision:
        """Accept ``trip``."""
        return cls(True, trip, predicted_energy_j, decision_probability, success_probability)

    @classmethod
    def reject(cls, reason: str, *, predicted_energy_j: float, decision_probability: float,
               success_probability: float) -> Decision:
        """Reject, saying why (``reason`` must not be empty)."""
        return cls(False, None, predicted_energy_j, decision_probability, success_probability,
                   reason=reason)

    @property
    def trip_kind(self) -> str | None:
        """The accepted trip's kind, or ``None`` when rejected."""
        return None if self.trip is None else self.trip.kind


@dataclass(frozen=True)
class InFlightTrip:
    """A trip another drone of the fleet is flying at decision time (docs/fleet.md).

    What a strategy may see of it: who flies it, under which configuration, its
    edges and its times (seconds of simulated time). Never its energies.
    """

    drone: int
    base: int
    config: Configuration
    outbound_edges: tuple[int, ...]
    return_edges: tuple[int, ...]
    depart_s: float
    land_s: float

    @property
    def edges(self) -> tuple[int, ...]:
        """Every edge of the trip, outbound then return."""
        return self.outbound_edges + self.return_edges


@dataclass
class PlanningContext:
    """What a strategy may look at: the graph, the belief, the budget, the parameters.

    ``truth`` (true edge energies for a configuration) is handed only to
    strategies that declare ``needs_truth`` (Optimal). ``in_flight`` lists the
    trips other drones are flying at decision time (empty for one drone).
    """

    graph: Graph
    kernel: TreeKernel
    belief: Belief
    budget_j: float
    params: StrategyParams
    truth: Callable[[Configuration], FloatArray] | None = field(default=None, repr=False)
    in_flight: tuple[InFlightTrip, ...] = ()

    def mean_trees(self, config: Configuration, *, limit: float = float("inf")
                   ) -> tuple[Tree, Tree]:
        """Mean-shortest outbound (loaded) and return (empty) trees under the belief.

        Cached by the belief's tree key, so an evaluation's prefetch serves them.

        With a finite ``limit`` (:meth:`Strategy.tree_limit`) the trees stop there: check
        ``tree.reaches(node)`` before ``tree.edges_to(node)``.
        """
        out, back = self.kernel.trees(trip_jobs(self.belief, config, variance=False,
                                                limit=limit))
        return out, back

    def moments(self, config: Configuration, outbound: list[int], back: list[int]
                ) -> tuple[float, float]:
        """Belief mean and variance of a trip's energy.

        A belief that declares covariances (``joint_moments``, the ``gp`` belief) gives the
        variance of the sum, ``1^T Sigma 1``; the others sum independent variances.
        """
        belief = self.belief
        if joint_moments(belief):
            mean, var = belief.trip_mean_variance(config, outbound, back)
            return float(mean), float(var)
        lm, lv, em, ev = self.belief.trip_moments(config)
        out = np.asarray(outbound, dtype=np.intp)
        ret = np.asarray(back, dtype=np.intp)
        return (float(lm[out].sum() + em[ret].sum()), float(lv[out].sum() + ev[ret].sum()))

    def probability(self, mean: float, var: float, *, alpha: float | None = None) -> float:
        """``P(energy <= (1 + alpha) B)`` for a trip of this mean and variance.

        ``alpha`` defaults to ``params.alpha``; ``alpha = 0`` is the true budget.
        """
        a = self.params.alpha if alpha is None else alpha
        return trip_probability(float(mean), float(var), self.budget_j, a)


def nodes_of(graph: Graph, edges: list[int], start: int) -> tuple[int, ...]:
    """The node sequence of a walk given as edge ids."""
    return (start, *graph.head[list(edges)].tolist()) if len(edges) else (start,)


def accepts(p: float, phi: float) -> bool:
    """The acceptance rule every strategy shares: ``P >= phi`` (a tie accepts).

    Examples
    --------
    >>> accepts(1.0, 1.0), accepts(0.94, 0.95)
    (True, False)
    """
    return p >= phi


def beyond_reach(destination: int, *, via: tuple[int, int] | None = None) -> Decision:
    """The rejection of a trip through a node beyond a bounded tree's limit (DESIGN §6).

    Its mean exceeds ``(1 + alpha) B``, so ``P < 0.5 <= phi``: rejected exactly as the
    unbounded test would, but its prediction is recorded as ``inf`` and its
    probabilities as 0 (docs/core.md, row columns).
    """
    where = f"via {via[0]} and {via[1]}" if via else f"to {destination}"
    return Decision.reject(f"the trip {where} lies beyond the budget's reach "
                           "(mean distance above (1 + alpha) B)",
                           predicted_energy_j=float("inf"), decision_probability=0.0,
                           success_probability=0.0)


class Strategy(ABC):
    """Decide one request. Subclasses set ``name`` and implement :meth:`decide`.

    Parameters
    ----------
    phi, alpha, beta
        Override the run's :class:`StrategyParams` (``ctx.params``) for this strategy;
        ``None`` (the default) keeps the run's value.

    Attributes
    ----------
    name
        The registry id (``--strategy NAME``).
    version
        Bump when the strategy's decisions change; sweeps key stored results on it.
    needs_truth
        The strategy is handed the true energies (``ctx.truth``): only Optimal.
    plans_on_mean_trees
        It plans on ``ctx.mean_trees(config)``, so the simulator may solve the next
        request's trees together with the evaluation's (one scipy call).
    """

    name: ClassVar[str]
    version: ClassVar[str] = "1"
    needs_truth: ClassVar[bool] = False
    plans_on_mean_trees: ClassVar[bool] = False
    # Declared defaults, so a subclass that skips __init__ still reads them (no probing).
    overrides: Mapping[str, float] = MappingProxyType({})
    _params_cache: tuple[StrategyParams, StrategyParams] | None = None

    def __init__(self, *, phi: float | None = None, alpha: float | None = None,
                 beta: float | None = None) -> None:
        overrides = {key: float(value) for key, value in
                     (("phi", phi), ("alpha", alpha), ("beta", beta)) if value is not None}
        StrategyParams(**overrides)  # validates them
        self.overrides = overrides
        self._params_cache: tuple[StrategyParams, StrategyParams] | None = None

    # Options stored under another attribute than their name (safe-gp keeps beta as
    # ``confidence``: the base's beta is Frontier's expansion probability).
    _option_attrs: ClassVar[Mapping[str, str]] = MappingProxyType({})

    def get_params(self) -> dict[str, Any]:
        """The strategy's keyword options and their values, as scikit-learn's estimators.

        Every keyword of the constructors (through ``**params`` to the base's ``phi``,
        ``alpha`` and ``beta``); an option left unset is its default (``None``: the run's
        value). ``make_strategy(name, **strategy.get_params())`` builds the same strategy.

        >>> from dronerange.strategies import make_strategy
        >>> make_strategy("random", low=0.2).get_params()
        {'low': 0.2, 'high': 1.0, 'phi': None, 'alpha': None, 'beta': None}
        """
        from dronerange.registry import option_defaults

        found: dict[str, Any] = {}
        for name, default in (option_defaults(type(self)) or {}).items():
            if name in self._option_attrs:
                found[name] = getattr(self, self._option_attrs[name])
            elif name in ("phi", "alpha", "beta"):
                found[name] = self.overrides.get(name, default)
            else:
                found[name] = vars(self).get(name, default)
        return found

    def params(self, ctx: PlanningContext) -> StrategyParams:
        """The parameters this strategy decides with: the run's, with its overrides."""
        if not self.overrides:
            return ctx.params
        cached = self._params_cache
        if cached is None or cached[0] is not ctx.params:
            cached = (ctx.params, replace(ctx.params, **self.overrides))
            self._params_cache = cached
        return cached[1]

    @abstractmethod
    def decide(self, request: Request, ctx: PlanningContext, rng: np.random.Generator
               ) -> Decision:
        """Accept with a trip, or reject with a reason; never change ``ctx.belief``."""

    def tree_limit(self, ctx: PlanningContext, *, budget_j: float | None = None) -> float:
        """How far this strategy's mean trees must reach (``inf``: everywhere, the default).

        Strategies that check ``tree.reaches`` before ``edges_to`` return
        :func:`~dronerange.planning.decision_limit` of their parameters (``budget_j``
        defaults to ``ctx.budget_j``).
        """
        return float("inf")

    def bounded_limit(self, ctx: PlanningContext, *, budget_j: float | None = None) -> float:
        """``decision_limit`` at this strategy's ``phi`` and ``alpha``: exact for ``P >= phi``."""
        p = self.params(ctx)
        return decision_limit(ctx.budget_j if budget_j is None else budget_j, p.phi, p.alpha)

    def test_trip(self, request: Request, ctx: PlanningContext, out_edges: list[int],
                  back_edges: list[int], *, kind: str = "direct",
                  sums: tuple[float, float] | None = None) -> Decision:
        """The common acceptance test: accept a trip iff ``P >= phi`` (with alpha).

        ``P`` is computed at ``(1 + alpha) B``; the decision's ``success_probability`` is
        the same trip's at the true budget ``B``. ``sums``: the trip's mean and variance
        when already known (``ctx.moments`` of the same edges, as a planner gives them).
        """
        params = self.params(ctx)
        mean, var = (ctx.moments(request.config, out_edges, back_edges) if sums is None
                     else sums)
        p = ctx.probability(mean, var, alpha=params.alpha)
        whole = ctx.probability(mean, var, alpha=0.0)
        if accepts(p, params.phi):
            trip = Trip.from_edges(ctx.graph, out_edges, back_edges, request.destination,
                                   kind=kind)
            return Decision.accept(trip, predicted_energy_j=mean, decision_probability=p,
                                   success_probability=whole)
        return Decision.reject(f"P(trip) = {p:.4f} < phi = {params.phi}",
                               predicted_energy_j=mean, decision_probability=p,
                               success_probability=whole)
