"""A fleet as a PettingZoo ``ParallelEnv``: N drones of one base learning one belief.

The agents ``drone_0 .. drone_{N-1}`` share the base, the belief and the run's streams; each
agent's observation and action spaces are those of :class:`~dronerange.gym.DroneRangeEnv`
(``Discrete(1 + K)``: reject, the mean-shortest trip, ``K - 1`` frontier expansions). The
action masks are in ``infos[agent]["action_mask"]``. Needs the ``gym`` extra (``pettingzoo``);
``import dronerange`` does not import this module.

Synchronous semantics (documented in docs/fleet.md, "PettingZoo environment"):

* **Requests.** Each step every live drone meets one request. The requests and their
  candidate trips are drawn exactly as the single-agent env draws them (the same streams of
  :func:`dronerange.sim.run_streams`), one drone after another in agent order: step ``t``'s
  request of drone ``i`` is the run's request ``t N + i``.
* **Decisions on a stale belief.** Every candidate of a step is built on the belief as it is
  at the start of the step, so no drone sees a measurement another drone makes in the same
  step (the fleet's stale-belief effect, as drones in the air at once in docs/fleet.md).
* **Flights** use the true energies and the per-flight noise factor, drawn in agent order.
* **Measurements** reach the belief at the end of the step, in agent order (each drone's
  loaded outbound leg, then its empty return leg, as the simulator): deterministic.
* **Rewards** per agent: ``+1`` for a delivery, ``-failure_cost`` for a failure, ``0`` for a
  rejection. ``infos[agent]`` has the single-agent env's keys (the drone's request, the
  candidates' probabilities, ``explore_draw``, ``action_mask``, the fleet's running rates and
  the metrics at the drone's configuration after the step's measurements) and, after a step,
  ``outcome`` (the single-agent env's, plus the flown trip's edges); on the last step
  ``summary`` (the simulator's summary keys over all requests).
* **Episodes** are truncated after ``max_steps`` steps (every agent at once; ``agents``
  becomes empty); nothing terminates early. ``reset(seed=)`` seeds every stream (the run
  seed, as ``SimulationSettings.seed``).

With one drone the environment is the single-agent env step for step: a Frontier-choosing
policy (:func:`~dronerange.gym.frontier_policy` on each agent's info) gets exactly its rewards.
The fleet's event engine (:mod:`dronerange.sim.fleet`, simulated time, queues, several bases)
is a closed run loop and is not used here.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, TypedDict, Unpack

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from dronerange.belief import Belief
from dronerange.errors import ParameterError
from dronerange.gym.env import Candidate, DroneRangeEnv
from dronerange.maps import World
from dronerange.sim.step import Flight
from dronerange.strategies import Request

Observation = dict[str, np.ndarray]


@dataclass(frozen=True)
class _Draw:
    """One drone's request of a step and its candidate trips (built at the step's start)."""

    request: Request
    candidates: tuple[Candidate | None, ...]
    explore_draw: float


class EnvOptions(TypedDict, total=False):
    """The single-agent env's options that every drone shares (keyword-only)."""

    belief: str
    expansions: int
    phi: float
    alpha: float
    beta: float
    failure_cost: float


class _Planner(DroneRangeEnv):
    """The single-agent env's draws, candidates and observation, one drone at a time."""

    @property
    def run_seed(self) -> int | None:
        """The run seed of the episode (``None`` before the first reset)."""
        return self._run_seed

    def snapshot(self) -> _Draw:
        """The current request and its candidates."""
        return _Draw(self._request, tuple(self._candidates), self._explore_draw)

    def draw(self) -> _Draw:
        """Draw the next request and its candidates on the current belief."""
        self._next_request()
        return self.snapshot()

    def show(self, draw: _Draw) -> tuple[Observation, np.ndarray]:
        """The observation and action mask of ``draw`` on the current belief.

        The mask is ``int8`` (1: possible), as ``Discrete.sample(mask=)`` takes it.
        """
        self._request, self._explore_draw = draw.request, draw.explore_draw
        self._candidates = list(draw.candidates)
        return self._observation(), self.action_masks().astype(np.int8)

    def fly(self, draw: _Draw, candidate: Candidate) -> Flight:
        """Fly ``candidate`` for ``draw``'s request (the flight step's fly)."""
        return self.run.fly(draw.request.config, candidate.trip)

    def learn(self, flight: Flight) -> None:
        """The flight step's learn: the loaded outbound leg, then the empty return."""
        self.run.learn(flight)

    def metrics(self, request: Request) -> dict[str, float]:
        """Recall, precision and edge coverage at ``request``'s configuration."""
        m = self.run.evaluate(request.config, self.params.phi)
        return {"recall": m.recall, "precision": m.precision, "edge_coverage": m.edge_coverage}


class FleetParallelEnv(ParallelEnv[str, Observation, np.int64]):
    """N drones of one base sharing one belief, one request each per step.

    Parameters
    ----------
    map_spec
        The map (``random:seed=1`` by default) or a built :class:`~dronerange.maps.World`.
    drones
        ``N``, the number of agents (``drone_0 .. drone_{N-1}``).
    max_steps
        Steps per episode (``N`` requests each); then every agent is truncated.
    **options
        :class:`EnvOptions`: ``belief``, ``expansions``, ``phi``, ``alpha``, ``beta``,
        ``failure_cost``, as :class:`~dronerange.gym.DroneRangeEnv`.
    """

    metadata: dict[str, Any] = {"render_modes": [], "name": "dronerange_fleet_v0"}  # noqa: RUF012
    render_mode: str | None = None  # nothing to render; SuperSuit's vector envs read it

    def __init__(self, map_spec: str | World = "random:seed=1", *, drones: int = 2,
                 max_steps: int = 100, **options: Unpack[EnvOptions]) -> None:
        for name, value in (("drones", drones), ("max_steps", max_steps)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ParameterError(f"{name} must be an integer >= 1, got {value!r}")
        unknown = sorted(set(options) - set(EnvOptions.__annotations__))
        if unknown:
            raise ParameterError(f"unknown options {', '.join(unknown)}; the options are "
                                 f"drones, max_steps, {', '.join(EnvOptions.__annotations__)}")
        self._planner = _Planner(map_spec, requests=drones * max_steps, **options)
        self.max_steps = max_steps
        self.possible_agents = [f"drone_{i}" for i in range(drones)]
        self.agents: list[str] = []
        planner = self._planner
        self.observation_spaces = {a: copy.deepcopy(planner.observation_space)
                                   for a in self.possible_agents}
        self.action_spaces = {a: spaces.Discrete(1 + planner.expansions)
                              for a in self.possible_agents}
        self._draws: list[_Draw] = []

    @property
    def world(self) -> World:
        """The map the fleet flies."""
        return self._planner.world

    @property
    def belief(self) -> Belief:
        """The shared belief (a fresh one from the run's prior after every reset)."""
        return self._planner.belief

    def observation_space(self, agent: str) -> spaces.Space[Any]:
        """The single-agent env's observation space (one object per agent)."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space[Any]:
        """``Discrete(1 + K)``, as the single-agent env (one object per agent)."""
        return self.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, Observation], dict[str, dict[str, Any]]]:
        """Start a run: ``seed`` is the run seed; every drone meets its first request.

        ``options`` is accepted for the API and unused.
        """
        planner = self._planner
        planner.reset(seed=seed)  # the run's streams, a fresh belief, drone 0's request
        self.agents = list(self.possible_agents)
        self._steps = 0
        self._metrics: dict[str, dict[str, float | None]] = {
            a: dict.fromkeys(("recall", "precision", "edge_coverage")) for a in self.agents}
        self._draws = [planner.snapshot()] + [planner.draw() for _ in self.agents[1:]]
        observations, infos = self._observe()
        return observations, infos

    def step(self, actions: dict[str, Any]) -> tuple[
            dict[str, Observation], dict[str, float], dict[str, bool], dict[str, bool],
            dict[str, dict[str, Any]]]:
        """Every drone flies its action's trip; then the belief learns, in agent order."""
        chosen = self._check(actions)
        planner, rewards, outcomes, flights = self._planner, {}, {}, []
        for agent, draw, candidate in zip(self.agents, self._draws, chosen, strict=True):
            outcome: dict[str, Any] = {"accepted": candidate is not None, "success": None,
                                       "trip_kind": None, "true_energy_j": None,
                                       "outbound_edges": None, "return_edges": None}
            reward = 0.0
            if candidate is not None:
                flight = planner.fly(draw, candidate)
                flights.append(flight)
                reward = 1.0 if flight.success else -planner.failure_cost
                outcome.update(success=flight.success, trip_kind=candidate.trip.kind,
                               true_energy_j=flight.true_energy_j,
                               outbound_edges=candidate.trip.outbound_edges,
                               return_edges=candidate.trip.return_edges)
            rewards[agent], outcomes[agent] = reward, outcome
        for flight in flights:  # the end of the step: every measurement, in agent order
            planner.learn(flight)
        for agent, draw in zip(self.agents, self._draws, strict=True):
            self._metrics[agent] = dict(planner.metrics(draw.request))
        self._steps += 1
        done = self._steps >= self.max_steps
        summary = {**self.summary(), **self._metrics[self.agents[-1]]}
        if not done:
            self._draws = [planner.draw() for _ in self.agents]
        observations, infos = self._observe()
        for agent in self.agents:
            infos[agent]["outcome"] = outcomes[agent]
            if done:
                infos[agent]["summary"] = summary
        flags = dict.fromkeys(self.agents, False)
        truncations = dict.fromkeys(self.agents, done)
        if done:
            self.agents = []
        return observations, rewards, flags, truncations, infos

    def summary(self) -> dict[str, float]:
        """The simulator's rates over every drone's requests so far."""
        n = max(self._steps * len(self.possible_agents), 1)
        accepted, successes = self._planner.run.accepted, self._planner.run.successes
        return {"acceptance_rate": accepted / n,
                "success_rate": successes / accepted if accepted else 0.0,
                "delivery_rate": successes / n}

    def _check(self, actions: dict[str, Any]) -> list[Candidate | None]:
        """Each live drone's chosen candidate (``None`` for a rejection); bad input raises."""
        if not self.agents:
            raise ParameterError("call reset() before step() (the episode is over)")
        if set(actions) != set(self.agents):
            raise ParameterError(f"actions must name exactly the live drones {self.agents}, "
                                 f"got {sorted(actions)}")
        chosen: list[Candidate | None] = []
        for agent, draw in zip(self.agents, self._draws, strict=True):
            a = actions[agent]
            if (isinstance(a, bool) or not isinstance(a, int | np.integer)
                    or not 0 <= a <= self._planner.expansions):
                raise ParameterError(f"{agent}'s action must be in "
                                     f"0..{self._planner.expansions}, got {a!r}")
            chosen.append(draw.candidates[int(a) - 1] if a >= 1 else None)
        return chosen

    def _observe(self) -> tuple[dict[str, Observation], dict[str, dict[str, Any]]]:
        """Every drone's observation and info for its current draw."""
        observations, infos = {}, {}
        rates = self.summary()
        for i, (agent, draw) in enumerate(zip(self.possible_agents, self._draws, strict=True)):
            observations[agent], mask = self._planner.show(draw)
            config = draw.request.config
            infos[agent] = {
                "run_seed": self._planner.run_seed, "step": self._steps,
                "request_index": self._request_index(i),
                "destination": draw.request.destination, "payload_kg": config.payload_kg,
                "wind_speed": config.wind_speed,
                "wind_direction_deg": config.wind_direction_deg,
                "explore_draw": draw.explore_draw,
                "decision_probability": np.array([c.decision_probability if c else 0.0
                                                  for c in draw.candidates]),
                "success_probability": np.array([c.success_probability if c else 0.0
                                                 for c in draw.candidates]),
                "action_mask": mask, **rates, **self._metrics[agent],
            }
        return observations, infos

    def _request_index(self, i: int) -> int:
        """The run index of drone ``i``'s current request (``t N + i``)."""
        step = self._steps - 1 if self._steps >= self.max_steps else self._steps
        return step * len(self.possible_agents) + i
