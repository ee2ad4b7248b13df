"""The one flight step: decide, fly, measure, learn, evaluate (docs/core.md, "The flight step").

A :class:`RunState` is one run's mutable state: the world, the belief learned so far,
the run's random streams and its counters. Every driver (the per-request loop
:func:`~dronerange.sim.loop.simulate`, the fleet's event engine
:func:`~dronerange.sim.fleet.simulate_fleet`, ``DroneRange-v0`` and ``FleetParallelEnv``)
holds one and calls its steps; none of them flies, measures or learns on its own.

* :meth:`RunState.decide` asks a strategy about a request (the budget less take-off and
  landing, the run's strategy stream);
* :meth:`RunState.fly` flies an accepted trip: true energies, one noise factor per flight
  (the run's noise stream), the one ``<= B`` rule; it counts the acceptance and success;
* :meth:`RunState.learn` gives the belief a flight's measurements (the loaded outbound leg,
  then the empty return leg), whole or edge by edge (live telemetry);
* :meth:`RunState.evaluate` and :meth:`RunState.evaluate_panel` score the belief.

Every random stream derives from (map seed, run seed) alone: a step draws from the run's
streams in a fixed order (a decision from ``strategy``, a flight from ``noise``), so two
drivers that call the same steps in the same order give the same rows.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dronerange import constants as k
from dronerange.belief import Belief, make_belief
from dronerange.configuration import Configuration, random_configurations
from dronerange.evaluation import (
    Metrics,
    Truth,
    learned_reachable,
    metrics_at,
    panel_metrics,
    score,
    truth_at,
)
from dronerange.graph import FloatArray, IntArray
from dronerange.maps import World
from dronerange.physics.noise import flight_factor, noise_stream, prior_scale
from dronerange.planning import within_budget
from dronerange.sim.bases import union_learned, union_truth
from dronerange.strategies import Decision, PlanningContext, Request, Strategy, StrategyParams, Trip


@dataclass(frozen=True)
class RunStreams:
    """The independent random streams of one run."""

    requests: np.random.Generator
    prior: np.random.Generator
    strategy: np.random.Generator
    panel: np.random.Generator


def run_streams(map_seed: int, run_seed: int) -> RunStreams:
    """The run's independent streams, from (map seed, run seed) alone."""
    seqs = np.random.SeedSequence([map_seed, run_seed, 0x51]).spawn(4)
    return RunStreams(*(np.random.default_rng(s) for s in seqs))


def draw_requests(world: World, rng: np.random.Generator, count: int, *,
                  destinations: IntArray | None = None) -> list[Request]:
    """``count`` requests: uniform destinations (not the base), uniform configurations.

    Drawn one request (four uniforms) at a time, so the first ``m`` requests of
    a longer run are those of an ``m``-request run (the experiments rely on it).
    ``destinations`` replaces the map's (several bases: every node but a base).
    """
    u = rng.random((count, 4))
    dest = world.graph.destinations if destinations is None else destinations
    index = np.minimum((u[:, 0] * len(dest)).astype(np.int64), len(dest) - 1)
    return [Request(int(dest[i]), Configuration(float(p * world.payload_max_kg),
                                                float(s * k.WIND_SPEED_MAX), float(d * 360.0)))
            for i, p, s, d in zip(index, u[:, 1], u[:, 2], u[:, 3], strict=True)]


def evaluation_panel(world: World, rng: np.random.Generator, size: int
                     ) -> list[Configuration]:
    """The run's fixed evaluation panel: uniform configurations, payloads in the drone's box.

    Payloads are drawn in ``[0, PAYLOAD_MAX_KG]`` and scaled to the world's
    ``payload_max_kg`` (a drone profile's maximum), as the requests are; under the
    default box the scale is 1 and the panel is the one drawn before profiles existed.
    """
    panel = random_configurations(rng, size)
    scale = world.payload_max_kg / k.PAYLOAD_MAX_KG
    if scale == 1.0:
        return panel
    return [Configuration(c.payload_kg * scale, c.wind_speed, c.wind_direction_deg)
            for c in panel]


class RequestTruth:
    """True edge energies of the current request's two legs, computed once.

    The fly step, the evaluation and the Optimal strategy (as ``ctx.truth``)
    share them; the arrays are read-only, so the tree kernel may memoise their
    trees too.
    """

    def __init__(self, world: World) -> None:
        self.world = world
        self._config: Configuration | None = None
        self._pair: tuple[FloatArray, FloatArray] | None = None

    def pair(self, config: Configuration) -> tuple[FloatArray, FloatArray]:
        """(loaded, empty) energies under ``config``."""
        if self._pair is None or (config is not self._config and config != self._config):
            loaded, empty = self.world.true_energies(config)
            loaded.setflags(write=False)
            empty.setflags(write=False)
            self._config, self._pair = config, (loaded, empty)
        return self._pair

    def __call__(self, config: Configuration) -> FloatArray:
        """``world.true_energy(config)``, from the current pair when it matches."""
        if self._pair is not None and self._config is not None:
            if config == self._config:
                return self._pair[0]
            if config.payload_kg == 0.0 and config == self._config.empty():
                return self._pair[1]
        return self.world.true_energy(config)


@dataclass(frozen=True, eq=False)
class Flight:
    """One flown trip: what the drone measured and how it ended.

    ``out_j`` and ``back_j`` are the measured energies of the outbound (loaded) and
    return (empty) edges, in flight order; ``true_energy_j`` adds take-off and landing.
    """

    config: Configuration
    outbound_edges: tuple[int, ...]
    return_edges: tuple[int, ...]
    out_j: FloatArray
    back_j: FloatArray
    true_energy_j: float
    success: bool

    @property
    def n_edges(self) -> int:
        """Edges measured on the whole trip (outbound then return)."""
        return len(self.outbound_edges) + len(self.return_edges)


class RunState:
    """One run's state and its steps; see the module docstring.

    Parameters
    ----------
    world
        The map.
    belief
        The belief's registered name; the run's prior stream draws its prior.
    seed
        The run seed (with the map's seed, every stream of the run).
    strategy
        The strategy the drivers decide with (``None`` for a driver whose agent decides,
        as the Gymnasium environments).
    panel_size
        Configurations on the evaluation panel (drawn on first use from the panel stream).
    """

    def __init__(self, world: World, *, belief: str, seed: int,
                 strategy: Strategy | None = None,
                 panel_size: int = k.EVAL_PANEL_SIZE) -> None:
        self.world, self.seed, self.strategy = world, seed, strategy
        self.streams = run_streams(world.seed, seed)
        self.belief: Belief = make_belief(belief, world.graph, self.streams.prior,
                                          **prior_scale(world))
        # The native engine fills the built-in beliefs' bucket vectors too (same bits).
        self.belief.native_fill = world.kernel.engine == "native"
        self.noise_rng = noise_stream(world.seed, seed)
        self.truth = RequestTruth(world)
        self.accepted = self.successes = 0
        self._panel_size = panel_size
        self._panel: list[Configuration] | None = None
        self._panel_truth: list[Truth] = []

    # --- decide -----------------------------------------------------------------------

    def context(self, params: StrategyParams, world: World | None = None) -> PlanningContext:
        """A planning context on ``world`` (a base's view; the run's by default).

        The truth is handed over only when the strategy declares ``needs_truth``.
        """
        w = world or self.world
        needs = self.strategy is not None and self.strategy.needs_truth
        return PlanningContext(w.graph, w.kernel, self.belief, w.budget_j, params,
                               truth=self.truth if needs else None)

    def decide(self, request: Request, ctx: PlanningContext) -> Decision:
        """The strategy's decision on ``request``, from the run's strategy stream.

        The budget it plans with is the battery's less take-off and landing.
        """
        assert self.strategy is not None, "a driver without a strategy decides itself"
        ctx.budget_j = self.world.budget_for(request.config)
        return self.strategy.decide(request, ctx, self.streams.strategy)

    # --- fly and measure --------------------------------------------------------------

    def fly(self, config: Configuration, trip: Trip) -> Flight:
        """Fly ``trip`` under ``config``: true energies, the flight's noise, success (<= B)."""
        world = self.world
        loaded_j, empty_j = self.truth.pair(config)
        out_j = loaded_j[list(trip.outbound_edges)]
        back_j = empty_j[list(trip.return_edges)]
        if world.noise:  # one multiplicative factor per flight (physics/noise.py)
            factor = flight_factor(self.noise_rng, world.noise)
            out_j, back_j = out_j * factor, back_j * factor
        true_energy = float(out_j.sum() + back_j.sum()) + world.trip_fixed_j(config)
        success = bool(within_budget(true_energy, world.budget_j))  # the one <= B
        self.accepted += 1
        self.successes += int(success)
        return Flight(config, tuple(trip.outbound_edges), tuple(trip.return_edges),
                      out_j, back_j, true_energy, success)

    # --- learn ------------------------------------------------------------------------

    def learn(self, flight: Flight, start: int = 0, stop: int | None = None) -> None:
        """Measure edges ``start .. stop`` of the flight into the belief (all by default).

        Edges count outbound then return; the outbound ones are learned under the
        request's configuration, the return ones under ``config.empty()``. The whole
        flight is exactly two updates, whatever the driver.
        """
        belief, n_out = self.belief, len(flight.outbound_edges)
        stop = flight.n_edges if stop is None else stop
        if start == 0 and stop == flight.n_edges:
            belief.update(flight.config, flight.outbound_edges, flight.out_j)
            belief.update(flight.config.empty(), flight.return_edges, flight.back_j)
            return
        if start < n_out:
            hi = min(stop, n_out)
            belief.update(flight.config, flight.outbound_edges[start:hi],
                          flight.out_j[start:hi])
        if stop > n_out:
            a, b = max(start, n_out) - n_out, stop - n_out
            if b > a:
                belief.update(flight.config.empty(), flight.return_edges[a:b],
                              flight.back_j[a:b])

    # --- evaluate ---------------------------------------------------------------------

    def evaluate(self, config: Configuration, phi: float, *,
                 plan_next: Configuration | None = None,
                 plan_limit: float = float("inf")) -> Metrics:
        """Recall, precision and edge coverage at ``config`` on the belief as it is now.

        ``plan_next`` and ``plan_limit`` add the next request's mean trees to the same
        kernel call (:func:`~dronerange.evaluation.metrics_at`).
        """
        return metrics_at(self.world, self.belief, config, phi,
                          energies=self.truth.pair(config), plan_next=plan_next,
                          plan_limit=plan_limit)

    @property
    def panel(self) -> list[Configuration]:
        """The run's fixed evaluation panel (from the run's panel stream)."""
        if self._panel is None:
            self._panel = evaluation_panel(self.world, self.streams.panel, self._panel_size)
        return self._panel

    def evaluate_panel(self, phi: float, worlds: Sequence[World] | None = None) -> Metrics:
        """The metrics averaged over the panel; ``worlds`` (bases elsewhere) scores their union.

        The panel's truths are computed once per run.
        """
        belief, panel = self.belief, self.panel
        if not self._panel_truth:
            self._panel_truth.extend(
                truth_at(self.world, c) if worlds is None
                else union_truth(worlds, c, self.world.true_energies(c)) for c in panel)
        if worlds is None:  # one native call on the native engine
            scores = panel_metrics(self.world, belief, panel, self._panel_truth, phi)
        else:
            learned = ([learned_reachable(worlds[0], belief, c, phi) for c in panel]
                       if len(worlds) == 1 else
                       [union_learned(worlds, belief, c, phi) for c in panel])
            scores = [score(t, m, belief.flown)
                      for t, m in zip(self._panel_truth, learned, strict=True)]
        return Metrics(*(float(np.mean([getattr(s, f) for s in scores]))
                         for f in ("recall", "precision", "edge_coverage")))
