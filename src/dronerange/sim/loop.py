"""The per-request loop: requests, decisions, flights, learning, evaluation (one drone).

Every random stream of a run derives from (map seed, run seed) alone, so a
run's rows never depend on what ran before or beside it, and every strategy
facing the same (map seed, run seed) meets the same requests and the same prior.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from dronerange import constants as k
from dronerange.belief import Belief, belief_class
from dronerange.errors import ParameterError
from dronerange.evaluation import Metrics
from dronerange.maps import World
from dronerange.sim.step import (
    RequestTruth,
    RunState,
    RunStreams,
    draw_requests,
    evaluation_panel,
    run_streams,
)
from dronerange.strategies import Strategy, StrategyParams, make_strategy

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "ROW_COLUMNS", "RequestTruth", "RunStreams", "SimulationResult", "SimulationSettings",
    "draw_requests", "evaluation_panel", "run_streams", "simulate",
]

ROW_COLUMNS = (
    "run", "request", "destination", "payload_kg", "wind_speed", "wind_direction_deg",
    "accepted", "trip_kind", "predicted_energy_j", "decision_probability",
    "success_probability", "true_energy_j", "success", "recall", "precision", "edge_coverage",
)


@dataclass(frozen=True, kw_only=True)
class SimulationSettings:
    """Everything that defines one run besides the map (serialised with results).

    ``eval_every = 0`` evaluates after every request at its own configuration;
    ``eval_every = N`` evaluates every N requests on a fixed panel of
    ``panel_size`` configurations drawn from the run's seed. The last request is
    always evaluated.
    """

    strategy: str = "frontier"
    belief: str = "paper"
    requests: int = 1000
    seed: int = 0
    phi: float = k.PHI
    alpha: float = k.ALPHA
    beta: float = k.BETA
    eval_every: int = 0
    panel_size: int = k.EVAL_PANEL_SIZE

    def __post_init__(self) -> None:
        StrategyParams(phi=self.phi, alpha=self.alpha, beta=self.beta)
        belief_class(self.belief)
        if self.requests < 1:
            raise ParameterError(f"requests must be >= 1, got {self.requests}")
        if self.eval_every < 0:
            raise ParameterError(f"eval_every must be >= 0, got {self.eval_every}")
        if self.panel_size < 1:
            raise ParameterError(f"panel_size must be >= 1, got {self.panel_size}")

    @property
    def params(self) -> StrategyParams:
        """The run's acceptance parameters (phi, alpha, beta) as strategies see them."""
        return StrategyParams(phi=self.phi, alpha=self.alpha, beta=self.beta)


@dataclass
class SimulationResult:
    """What one run returns.

    Attributes
    ----------
    rows
        One row per request (DESIGN §2; columns :data:`ROW_COLUMNS`).
    summary
        The run's rates and final metrics, with its map, strategy, belief and seed.
    belief
        The final belief (save it with :func:`~dronerange.belief.save_belief`).
    timings_s
        Seconds spent planning, flying, updating and evaluating.
    """

    rows: pd.DataFrame
    summary: dict[str, Any]
    belief: Belief
    timings_s: dict[str, float] = field(default_factory=dict)


def simulate(world: World, settings: SimulationSettings, *,
             strategy: Strategy | None = None,
             progress: Callable[[int], None] | None = None) -> SimulationResult:
    """Run ``settings.requests`` requests on ``world``; rows follow DESIGN §2.

    Parameters
    ----------
    world
        The map (:func:`~dronerange.maps.load_world`).
    settings
        The strategy and belief ids, request count, run seed and parameters.
    strategy
        A strategy instance to use instead of ``make_strategy(settings.strategy)``.
    progress
        Called with 1 after every request (a progress bar's advance).

    Returns
    -------
    SimulationResult
        The rows, the summary, the final belief and the timings.

    Examples
    --------
    >>> from dronerange.maps import load_world
    >>> result = simulate(load_world("grid:n=4,seed=1"),
    ...                   SimulationSettings(strategy="shortest-path", requests=10))
    >>> len(result.rows), result.summary["requests"], result.summary["strategy"]
    (10, 10, 'shortest-path')
    """
    import pandas as pd
    strategy = strategy or make_strategy(settings.strategy)
    run = RunState(world, belief=settings.belief, seed=settings.seed, strategy=strategy,
                   panel_size=settings.panel_size)
    requests = draw_requests(world, run.streams.requests, settings.requests)
    plan_ahead = strategy.plans_on_mean_trees
    ctx = run.context(settings.params)
    timings = dict.fromkeys(("plan", "fly", "update", "evaluate"), 0.0)
    table: list[tuple[Any, ...]] = []
    last = Metrics(float("nan"), float("nan"), float("nan"))
    started = time.perf_counter()
    for i, req in enumerate(requests):
        t0 = time.perf_counter()
        decision = run.decide(req, ctx)
        t1 = time.perf_counter()
        true_energy = float("nan")
        success: bool | None = None
        if decision.accepted:
            assert decision.trip is not None
            flight = run.fly(req.config, decision.trip)
            true_energy, success = flight.true_energy_j, flight.success
            t2 = time.perf_counter()
            run.learn(flight)
            t3 = time.perf_counter()
        else:
            t2 = t3 = t1
        metrics: Metrics | None = None
        last_request = i == len(requests) - 1
        if settings.eval_every == 0:
            metrics = run.evaluate(req.config, settings.phi,
                                   plan_next=None if last_request or not plan_ahead
                                   else requests[i + 1].config,
                                   plan_limit=strategy.tree_limit(ctx, budget_j=world.budget_j))
        elif (i + 1) % settings.eval_every == 0 or last_request:
            metrics = run.evaluate_panel(settings.phi)
        t4 = time.perf_counter()
        timings["plan"] += t1 - t0
        timings["fly"] += t2 - t1
        timings["update"] += t3 - t2
        timings["evaluate"] += t4 - t3
        if metrics is not None:
            last = metrics
        row = (settings.seed, i, req.destination, req.config.payload_kg, req.config.wind_speed,
               req.config.wind_direction_deg, decision.accepted, decision.trip_kind,
               decision.predicted_energy_j, decision.decision_probability,
               decision.success_probability, true_energy, success,
               *((metrics.recall, metrics.precision, metrics.edge_coverage) if metrics
                 else (None, None, None)))
        table.append(row)
        if progress is not None:
            progress(1)
    run_time = time.perf_counter() - started
    columns = zip(*table, strict=True)
    cols = {name: list(column) for name, column in zip(ROW_COLUMNS, columns, strict=True)}
    rows = pd.DataFrame(cols)
    for name in ("recall", "precision", "edge_coverage"):
        rows[name] = rows[name].astype("float64")
    rows["success"] = rows["success"].astype("boolean")
    n, accepted, successes = len(requests), run.accepted, run.successes
    summary: dict[str, Any] = {
        "map": world.spec, "strategy": strategy.name, "belief": settings.belief,
        "seed": settings.seed, "requests": n, "budget_j": world.budget_j,
        "acceptance_rate": accepted / n,
        "success_rate": successes / accepted if accepted else 0.0,
        "delivery_rate": successes / n,
        "recall": last.recall, "precision": last.precision, "edge_coverage": last.edge_coverage,
        "run_time_s": run_time,
    }
    return SimulationResult(rows, summary, run.belief, timings)
