"""The fleet's event engine: N drones per base, one shared belief, simulated time.

Semantics (docs/fleet.md has the full page):

* Requests are those of the per-request loop (same stream). With ``rate_per_h``
  they arrive as a Poisson process (a new stream); without it each arrives as
  soon as a drone is free (back to back).
* Requests are served first come, first served. A request is decided as soon
  as some base has a free drone, on the belief as it is at that moment; it
  waits at most ``max_wait_s`` and is dropped (counted, never decided) after.
* With several bases the strategy decides at every base with a free drone (in
  base order, one strategy stream); the accepted trip with the highest
  success probability wins, ties to the base nearest the destination.
* An accepted trip departs at once on the free drone with the lowest id; it
  takes the flight time of :mod:`dronerange.sim.clock` and the drone is free
  again ``turnaround_s`` after landing (a battery swap).
* Measurements reach the belief when the drone lands (landings in time
  order), or with ``live_telemetry`` edge by edge: before each decision every
  edge finished by then is applied (trips in departure order).
* Row ``i``'s metrics describe the belief request ``i + 1`` meets (after the
  landings up to its decision); the last row's, after every drone has landed.
  With one drone, one base and no rate this is the per-request loop exactly.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from dronerange import constants as k
from dronerange.configuration import Configuration
from dronerange.errors import ParameterError, option_message
from dronerange.evaluation import Metrics, learned_reachable
from dronerange.maps import World
from dronerange.sim.bases import base_world, destinations, place_bases, union_learned, union_metrics
from dronerange.sim.clock import airspeed_of, edge_seconds, fleet_rng, poisson_arrivals
from dronerange.sim.loop import ROW_COLUMNS, SimulationResult, SimulationSettings
from dronerange.sim.step import Flight, RunState, draw_requests
from dronerange.strategies import (
    Decision,
    InFlightTrip,
    PlanningContext,
    Request,
    Strategy,
    make_strategy,
)

if TYPE_CHECKING:
    import pandas as pd

FLEET_COLUMNS = ("time_s", "drone", "base", "wait_s", "depart_s", "land_s", "dropped")
DEFAULT_TURNAROUND_S = k.FLEET_TURNAROUND_S
DEFAULT_MAX_WAIT_S = k.FLEET_MAX_WAIT_S


@dataclass(frozen=True)
class FleetSettings:
    """The fleet around one run: drones per base, arrivals, turnaround, bases, telemetry.

    ``rate_per_h=None`` sends requests back to back (each as soon as a drone is
    free). ``bases`` places that many bases (:func:`~dronerange.sim.bases.place_bases`);
    ``bases_at`` names them. ``airspeed_ms=None`` takes the world's drone's
    airspeed, else ``V_max``.
    """

    drones: int = 1
    rate_per_h: float | None = None
    turnaround_s: float = DEFAULT_TURNAROUND_S
    max_wait_s: float = DEFAULT_MAX_WAIT_S
    live_telemetry: bool = False
    bases: int = 1
    bases_at: tuple[int, ...] | None = None
    airspeed_ms: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.drones, (int, np.integer)) or self.drones < 1:
            raise ParameterError(f"drones must be an integer >= 1, got {self.drones}")
        if self.rate_per_h is not None and not (math.isfinite(self.rate_per_h)
                                                and self.rate_per_h > 0):
            raise ParameterError(option_message("rate_per_h", "must be a positive number",
                                                self.rate_per_h))
        if not (math.isfinite(self.turnaround_s) and self.turnaround_s >= 0):
            raise ParameterError(option_message("turnaround_s", "must be >= 0", self.turnaround_s))
        if math.isnan(self.max_wait_s) or self.max_wait_s < 0:
            raise ParameterError(option_message("max_wait_s", "must be >= 0", self.max_wait_s))
        if self.bases < 1:
            raise ParameterError(f"bases must be >= 1, got {self.bases}")


@dataclass(eq=False)
class InFlight:
    """One trip in the air, as the engine keeps it: with its flight (true energies).

    The strategies never see those (they get :class:`~dronerange.strategies.InFlightTrip`).
    """

    request: int
    base: int
    drone: int
    flight: Flight
    depart_s: float
    land_s: float
    ends_s: np.ndarray  # finish time of each edge, outbound then return
    applied: int = 0  # edges already measured into the belief (live telemetry)

    @property
    def config(self) -> Configuration:
        """The request's configuration (the outbound leg's; the return flies it empty)."""
        return self.flight.config

    @property
    def outbound_edges(self) -> tuple[int, ...]:
        """The outbound leg's edges."""
        return self.flight.outbound_edges

    @property
    def return_edges(self) -> tuple[int, ...]:
        """The return leg's edges."""
        return self.flight.return_edges

    @property
    def edges(self) -> tuple[int, ...]:
        """Every edge of the trip, outbound then return."""
        return self.outbound_edges + self.return_edges


@dataclass
class _Base:
    node: int
    world: World
    ctx: PlanningContext
    free_at: list[float] = field(default_factory=list)


class _Air:
    """The trips in flight, and when their measurements reach the belief."""

    def __init__(self, run: RunState, live: bool) -> None:
        self.run = run
        self.live = live
        self.trips: list[InFlight] = []

    def _apply(self, trip: InFlight, upto: int) -> None:
        """Measure edges ``trip.applied .. upto`` of the trip (the flight step's learn)."""
        self.run.learn(trip.flight, trip.applied, upto)
        trip.applied = upto

    def advance(self, t: float) -> None:
        """Apply every measurement that has arrived by time ``t``."""
        if self.live:
            for trip in self.trips:
                done = int(np.searchsorted(trip.ends_s, t, side="right"))
                if done > trip.applied:
                    self._apply(trip, done)
        else:
            landed = sorted((tr for tr in self.trips if tr.land_s <= t),
                            key=lambda tr: tr.land_s)
            for trip in landed:
                self._apply(trip, len(trip.ends_s))
        self.trips = [tr for tr in self.trips if tr.land_s > t]

    def drain(self) -> None:
        self.advance(math.inf)


def _choose(decisions: list[tuple[_Base, Decision]], destination: int, world: World
            ) -> tuple[_Base, Decision]:
    """The accepted decision with the highest P (ties: nearest base), else the best rejection."""
    g = world.graph

    def key(item: tuple[_Base, Decision]) -> tuple[bool, float, float, int]:
        b, d = item
        dist = math.hypot(g.x[b.node] - g.x[destination], g.y[b.node] - g.y[destination])
        return (not d.accepted, -float(d.success_probability), dist, b.node)

    return min(decisions, key=key)


def simulate_fleet(world: World, settings: SimulationSettings,
                   fleet: FleetSettings | None = None, *, strategy: Strategy | None = None,
                   progress: Callable[[int], None] | None = None) -> SimulationResult:
    """Run ``settings.requests`` requests on a fleet; rows are the loop's plus FLEET_COLUMNS.

    The semantics are this module's docstring's (and docs/fleet.md).
    """
    return _FleetRun(world, settings, fleet or FleetSettings(),
                     strategy or make_strategy(settings.strategy), progress).run()


class _FleetRun:
    """One run of the event engine: its streams, bases, drones, trips in the air, rows."""

    def __init__(self, world: World, settings: SimulationSettings, fleet: FleetSettings,
                 strategy: Strategy, progress: Callable[[int], None] | None) -> None:
        self.world, self.settings, self.fleet, self.strategy = world, settings, fleet, strategy
        self.progress = progress
        self.nodes = place_bases(world, count=fleet.bases, at=fleet.bases_at)
        self.airspeed = airspeed_of(world, fleet.airspeed_ms)
        self.run_state = RunState(world, belief=settings.belief, seed=settings.seed,
                                  strategy=strategy, panel_size=settings.panel_size)
        self.streams = self.run_state.streams
        self.single = self.nodes == (world.graph.base,)
        dest = None if self.single else destinations(world, self.nodes)
        self.requests = draw_requests(world, self.streams.requests, settings.requests,
                                      destinations=dest)
        self.belief = self.run_state.belief
        self.bases = []
        for node in self.nodes:
            w = base_world(world, node)
            self.bases.append(_Base(node, w, self.run_state.context(settings.params, w),
                                    [0.0] * fleet.drones))
        self.worlds = [b.world for b in self.bases]
        self.plan_ahead = strategy.plans_on_mean_trees and self.single
        self.arrivals = (None if fleet.rate_per_h is None else poisson_arrivals(
            fleet_rng(world.seed, settings.seed), len(self.requests), fleet.rate_per_h))
        self.air = _Air(self.run_state, fleet.live_telemetry)
        self.timings = dict.fromkeys(("plan", "fly", "update", "evaluate"), 0.0)
        self.table: list[tuple[Any, ...]] = []
        self.trips: list[tuple[float, float]] = []  # (depart, free again) per flight
        self.dropped = 0
        self.last = Metrics(float("nan"), float("nan"), float("nan"))
        self.clock = 0.0

    # --- the loop -----------------------------------------------------------------------

    def run(self) -> SimulationResult:
        started = time.perf_counter()
        pending: list[Any] | None = None  # the previous row, waiting for its metrics
        for i, req in enumerate(self.requests):
            free = min(min(b.free_at) for b in self.bases)
            arrive = max(self.clock, free) if self.arrivals is None else float(self.arrivals[i])
            t_dec = max(arrive, self.clock, free)
            drop = t_dec - arrive > self.fleet.max_wait_s
            if drop:
                t_dec = arrive + self.fleet.max_wait_s
            self._advance(t_dec)
            if pending is not None:
                self._close(pending, i - 1)
            pending = self._drop(i, req, t_dec) if drop else self._serve(i, req, t_dec, arrive)
        t0 = time.perf_counter()
        self.air.drain()
        self.timings["update"] += time.perf_counter() - t0
        if pending is not None:
            self._close(pending, len(self.requests) - 1)
        rows = _frame(self.table)
        return SimulationResult(rows, self._summary(rows, time.perf_counter() - started),
                                self.belief, self.timings)

    def _advance(self, t: float) -> None:
        t0 = time.perf_counter()
        self.air.advance(t)
        self.clock = t
        self.timings["update"] += time.perf_counter() - t0

    def _drop(self, i: int, req: Request, t: float) -> list[Any]:
        self.dropped += 1
        return [self.settings.seed, i, req.destination, req.config.payload_kg,
                req.config.wind_speed, req.config.wind_direction_deg, False, None, math.nan,
                math.nan, math.nan, math.nan, None, None, None, None, t, None, None,
                self.fleet.max_wait_s, math.nan, math.nan, True]

    def _serve(self, i: int, req: Request, t: float, arrive: float) -> list[Any]:
        """Decide at every base with a free drone, fly the chosen trip; the row."""
        t0 = time.perf_counter()
        in_flight = tuple(InFlightTrip(tr.drone, tr.base, tr.config, tr.outbound_edges,
                                       tr.return_edges, tr.depart_s, tr.land_s)
                          for tr in self.air.trips)
        decisions = []
        for b in self.bases:
            if min(b.free_at) <= t:
                b.ctx.in_flight = in_flight
                decisions.append((b, self.run_state.decide(req, b.ctx)))
        base, decision = _choose(decisions, req.destination, self.world)
        t1 = time.perf_counter()
        self.timings["plan"] += t1 - t0
        flown = self._fly(i, req, base, decision, t) if decision.accepted else None
        self.timings["fly"] += time.perf_counter() - t1
        true_energy, success, drone, depart, land = flown or (math.nan, None, None, math.nan,
                                                              math.nan)
        return [self.settings.seed, i, req.destination, req.config.payload_kg,
                req.config.wind_speed, req.config.wind_direction_deg, decision.accepted,
                decision.trip_kind, decision.predicted_energy_j,
                decision.decision_probability, decision.success_probability, true_energy,
                success, None, None, None, t, drone, base.node, t - arrive, depart, land,
                False]

    def _fly(self, i: int, req: Request, base: _Base, decision: Decision, t: float
             ) -> tuple[float, bool, int, float, float]:
        """Put an accepted trip in the air: (true energy, success, drone, depart, land)."""
        world, trip = self.world, decision.trip
        assert trip is not None
        flight = self.run_state.fly(req.config, trip)
        secs = edge_seconds(world, req.config, self.airspeed)
        ends = t + np.cumsum(secs[list(trip.outbound_edges + trip.return_edges)])
        land = float(ends[-1]) if len(ends) else t
        drone = min(range(self.fleet.drones), key=lambda d: (base.free_at[d] > t, d))
        base.free_at[drone] = land + self.fleet.turnaround_s
        self.trips.append((t, land + self.fleet.turnaround_s))
        self.air.trips.append(InFlight(i, base.node, drone, flight, t, land, ends))
        return flight.true_energy_j, flight.success, drone, t, land

    # --- metrics ----------------------------------------------------------------------

    def _close(self, row: list[Any], i: int) -> None:
        """Evaluate row ``i`` on the belief as it is now, and keep it."""
        t0 = time.perf_counter()
        metrics = self._evaluate(i)
        self.timings["evaluate"] += time.perf_counter() - t0
        if metrics is not None:
            self.last = metrics
            row[13:16] = (metrics.recall, metrics.precision, metrics.edge_coverage)
        self.table.append(tuple(row))
        if self.progress is not None:
            self.progress(1)

    def _evaluate(self, i: int) -> Metrics | None:
        req, s = self.requests[i], self.settings
        last_request = i == len(self.requests) - 1
        if s.eval_every == 0:
            if not self.single:
                return union_metrics(self.worlds, self.belief, req.config, s.phi,
                                     self.run_state.truth.pair(req.config))
            ctx = self.bases[0].ctx
            return self.run_state.evaluate(
                req.config, s.phi, plan_next=None if last_request or not self.plan_ahead
                else self.requests[i + 1].config,
                plan_limit=self.strategy.tree_limit(ctx, budget_j=self.world.budget_j))
        if (i + 1) % s.eval_every and not last_request:
            return None
        return self.run_state.evaluate_panel(s.phi, None if self.single else self.worlds)

    def _summary(self, rows: pd.DataFrame, run_time: float) -> dict[str, Any]:
        """The loop's summary keys, then the fleet's (DESIGN §2, docs/fleet.md)."""
        fleet, n, last = self.fleet, len(self.requests), self.last
        end = max([self.clock, *(float(x) for x in rows["land_s"].dropna())])
        busy = sum(min(free, end) - dep for dep, free in self.trips)
        served = rows.loc[~rows["dropped"], "wait_s"].to_numpy(dtype=float)
        accepted, successes = self.run_state.accepted, self.run_state.successes
        summary: dict[str, Any] = {
            "map": self.world.spec, "strategy": self.strategy.name,
            "belief": self.settings.belief, "seed": self.settings.seed, "requests": n,
            "budget_j": self.world.budget_j, "acceptance_rate": accepted / n,
            "success_rate": successes / accepted if accepted else 0.0,
            "delivery_rate": successes / n, "recall": last.recall,
            "precision": last.precision, "edge_coverage": last.edge_coverage,
            "run_time_s": run_time,
            "drones": fleet.drones, "bases": list(self.nodes), "rate_per_h": fleet.rate_per_h,
            "turnaround_s": fleet.turnaround_s, "max_wait_s": fleet.max_wait_s,
            "live_telemetry": fleet.live_telemetry, "airspeed_ms": self.airspeed,
            "sim_time_h": end / 3600.0,
            "deliveries_per_h": successes / (end / 3600.0) if end > 0 else 0.0,
            "wait_p50_s": float(np.percentile(served, 50)) if len(served) else math.nan,
            "wait_p95_s": float(np.percentile(served, 95)) if len(served) else math.nan,
            "dropped_rate": self.dropped / n,
            "utilisation": busy / (fleet.drones * len(self.bases) * end) if end > 0 else 0.0,
        }
        if not self.single:  # the learned sets per base and their union (panel, final belief)
            phi, belief = self.settings.phi, self.belief
            sizes = np.array([[np.count_nonzero(learned_reachable(w, belief, c, phi))
                               for w in self.worlds] for c in self.run_state.panel])
            summary["learned_by_base"] = {
                str(b.node): float(v) for b, v in zip(self.bases, sizes.mean(axis=0),
                                                      strict=True)}
            summary["learned_union"] = float(np.mean(
                [np.count_nonzero(union_learned(self.worlds, belief, c, phi))
                 for c in self.run_state.panel]))
        return summary


def _frame(table: list[tuple[Any, ...]]) -> pd.DataFrame:
    import pandas as pd
    names = (*ROW_COLUMNS, *FLEET_COLUMNS)
    cols = {name: list(column) for name, column in zip(names, zip(*table, strict=True),
                                                       strict=True)}
    rows = pd.DataFrame(cols)
    for name in ("recall", "precision", "edge_coverage"):
        rows[name] = rows[name].astype("float64")
    rows["success"] = rows["success"].astype("boolean")
    for name in ("drone", "base"):
        rows[name] = rows[name].astype("Int64")
    for name in ("time_s", "wait_s", "depart_s", "land_s"):
        rows[name] = rows[name].astype("float64")
    rows["dropped"] = rows["dropped"].astype(bool)
    return rows
