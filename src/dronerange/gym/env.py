"""``dronerange/DroneRange-v0``: one delivery request per step, as a Gymnasium environment.

An episode is one simulated run (the streams of :func:`dronerange.sim.run_streams` for the
map's seed and the episode's run seed): a fresh belief from the run's prior, then one request
per step. The agent chooses among ``1 + K`` actions:

* ``0``: reject the request;
* ``1``: fly the mean-shortest trip (kind ``direct``);
* ``2 .. K``: fly one of ``K - 1`` frontier expansions ``rho1'(base -> v_a) + <v_a, d, v_b> +
  rho2'(v_b -> base)`` (kind ``frontier``, as in the paper's Algorithm 1).

The candidates are drawn so that a policy choosing what Frontier would choose replays the
``frontier`` strategy exactly: the run's strategy stream gives the exploration draw ``r`` and,
when Frontier would draw them (``r < beta`` or the direct trip fails), the first expansion's
neighbours, in Frontier's order; every other expansion comes from a separate stream, so the
strategy stream sees exactly Frontier's draws. :func:`frontier_policy` is that policy.

The flown trip is measured with the true energies and the belief learns it, as in the
simulator. Reward: ``+1`` for a delivery (true energy ``<= B``), ``-failure_cost`` for a failed
one, ``0`` for a rejection. ``info`` carries the request, the candidates' exact
probabilities, the running rates and the metrics (recall, precision, edge coverage; after
every request at its own configuration, the simulator's default) and, on the last step of a
run, ``summary`` with the simulator's summary keys.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from dronerange import constants as k
from dronerange.belief import belief_class
from dronerange.errors import ParameterError
from dronerange.maps import World, load_world
from dronerange.sim.step import RunState, draw_requests
from dronerange.strategies import StrategyParams, Trip, nodes_of
from dronerange.strategies.planner import trip_planner

CLIP = 10.0  # normalised means and sds are clipped to [0, CLIP]: finite bounds
SUMMARY_KEYS = ("acceptance_rate", "success_rate", "delivery_rate", "recall", "precision",
                "edge_coverage")
_FLOAT = np.float32


@dataclass(frozen=True)
class Candidate:
    """One trip the agent may fly, with its belief moments and probabilities."""

    trip: Trip
    mean_j: float
    var_j2: float
    decision_probability: float
    success_probability: float


class DroneRangeEnv(gym.Env[dict[str, np.ndarray], np.int64]):
    """One request per step on one map; see the module docstring.

    Parameters
    ----------
    map_spec
        The map (``random:seed=1`` by default) or a built :class:`~dronerange.maps.World`;
        a spec loads on the default engine, a world keeps its own (choose one with
        ``load_world(spec, engine="python")``, :mod:`dronerange.engines`).
    belief
        The belief name (``paper`` by default).
    expansions
        ``K``: the action space is ``Discrete(1 + K)``, with ``K - 1`` frontier expansions.
    phi, alpha, beta
        The acceptance parameters; they shape the candidates (Frontier's draws) and their
        decision probabilities, not what the agent may do.
    failure_cost
        ``c``: the reward of a failed delivery is ``-c``.
    requests
        The run length; the registered environment truncates at the same count (TimeLimit).
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(self, map_spec: str | World = "random:seed=1", *, belief: str = "paper",
                 expansions: int = 4, phi: float = k.PHI, alpha: float = k.ALPHA,
                 beta: float = k.BETA, failure_cost: float = 0.0, requests: int = 1000) -> None:
        if isinstance(expansions, bool) or not isinstance(expansions, int) or expansions < 1:
            raise ParameterError(f"expansions (K) must be an integer >= 1, got {expansions!r}")
        if not np.isfinite(failure_cost) or failure_cost < 0:
            raise ParameterError(f"failure_cost must be a finite number >= 0, got {failure_cost}")
        if requests < 1:
            raise ParameterError(f"requests must be >= 1, got {requests}")
        self.world = map_spec if isinstance(map_spec, World) else load_world(map_spec)
        self.params = StrategyParams(phi=phi, alpha=alpha, beta=beta)
        belief_class(belief)  # an unknown name raises here
        self.belief_name, self.expansions = belief, expansions
        self.failure_cost, self.requests = float(failure_cost), int(requests)
        g = self.world.graph
        e, n = g.n_edges, g.n_nodes
        self.action_space = spaces.Discrete(1 + expansions)
        box = spaces.Box
        self.observation_space = spaces.Dict({  # type: ignore[assignment]
            "request": box(np.array([0, 0, -1, -1], _FLOAT), np.ones(4, _FLOAT), dtype=_FLOAT),
            "destination": box(0.0, 1.0, (n,), _FLOAT),
            "edge_mean": box(0.0, CLIP, (2, e), _FLOAT),
            "edge_sd": box(0.0, CLIP, (2, e), _FLOAT),
            "known": box(0.0, 1.0, (2, e), _FLOAT),
            "candidates": box(0.0, CLIP, (expansions, 4), _FLOAT),
            "explore_draw": box(0.0, 1.0, (1,), _FLOAT),
            "passes": box(0.0, 1.0, (expansions,), _FLOAT),
            "explores": box(0.0, 1.0, (1,), _FLOAT),
        })
        self._scale = self.world.physics.prior_k_j_per_m * g.length_m
        self._run_seed: int | None = None
        self._candidates: list[Candidate | None] = []

    # --- episode -------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start a run: ``seed`` is the run seed (as ``SimulationSettings.seed``)."""
        super().reset(seed=seed)
        run_seed = int(seed) if seed is not None else int(self.np_random.integers(2**31))
        self._run_seed = run_seed
        world = self.world
        self.run = RunState(world, belief=self.belief_name, seed=run_seed)
        self.belief = self.run.belief
        self._request_rng, self._strategy_rng = self.run.streams.requests, self.run.streams.strategy
        self._extra_rng = np.random.default_rng(
            np.random.SeedSequence([world.seed, run_seed, 0x6E7]))
        self._ctx = self.run.context(self.params)
        self._step = 0
        self._last: dict[str, float | None] = dict.fromkeys(
            ("recall", "precision", "edge_coverage"))  # None until the first evaluation
        self._next_request()
        return self._observation(), self._info()

    def step(self, action: np.int64 | int) -> tuple[dict[str, np.ndarray], float, bool, bool,
                                                    dict[str, Any]]:
        """Decide the current request with ``action``, fly, learn, evaluate, draw the next."""
        if self._run_seed is None:
            raise ParameterError("call reset() before step()")
        a = int(action)
        if not self.action_space.contains(np.int64(a)):
            raise ParameterError(f"action must be in 0..{self.expansions}, got {action!r}")
        request, reward = self._request, 0.0
        chosen = self._candidates[a - 1] if a >= 1 else None
        outcome: dict[str, Any] = {"accepted": chosen is not None, "success": None,
                                   "trip_kind": None, "true_energy_j": None}
        if chosen is not None:
            flight = self.run.fly(request.config, chosen.trip)
            reward = 1.0 if flight.success else -self.failure_cost
            self.run.learn(flight)
            outcome.update(success=flight.success, trip_kind=chosen.trip.kind,
                           true_energy_j=flight.true_energy_j)
        metrics = self.run.evaluate(request.config, self.params.phi)
        self._last = {"recall": metrics.recall, "precision": metrics.precision,
                      "edge_coverage": metrics.edge_coverage}
        self._step += 1
        summary = self.summary()
        done = self._step >= self.requests
        if not done:
            self._next_request()
        info = {**self._info(), "outcome": outcome}
        if done:
            info["summary"] = summary
        return self._observation(), reward, False, done, info

    def summary(self) -> dict[str, float | None]:
        """The simulator's summary rates and last metrics for the requests so far."""
        n, accepted, successes = max(self._step, 1), self.run.accepted, self.run.successes
        return {"acceptance_rate": accepted / n,
                "success_rate": successes / accepted if accepted else 0.0,
                "delivery_rate": successes / n, **self._last}

    def action_masks(self) -> np.ndarray:
        """Possible actions: reject and the direct trip always; each distinct expansion."""
        mask = np.zeros(1 + self.expansions, dtype=bool)
        mask[0] = mask[1] = True
        seen: set[tuple[tuple[int, ...], tuple[int, ...]]] = set()
        for i, cand in enumerate(self._candidates[1:], start=2):
            if cand is not None:
                key = (cand.trip.outbound_edges, cand.trip.return_edges)
                mask[i] = key not in seen
                seen.add(key)
        return mask

    # --- candidates ----------------------------------------------------------------

    def _next_request(self) -> None:
        """Draw the next request (one at a time, as the simulator's stream) and its trips.

        The trips and their moments come from the strategies' planner (one compiled plan on
        the native engine), as Frontier's do.
        """
        self._request = draw_requests(self.world, self._request_rng, 1)[0]
        ctx, request, g = self._ctx, self._request, self.world.graph
        ctx.budget_j = self.world.budget_for(request.config)  # less take-off and landing
        d = request.destination
        planner = trip_planner(ctx, request.config, float("inf"))  # whole trees reach all
        self._explore_draw = float(self._strategy_rng.random())
        shortest = planner.trip(d)
        assert shortest is not None, "an unbounded tree reaches every node"
        out, back, mean, var = shortest
        direct = self._candidate("direct", out, back, (mean, var), (mean, var))
        frontier_draws = (self._explore_draw < self.params.beta
                          or direct.decision_probability < self.params.phi)
        preds, succs = ctx.kernel.predecessors(d), g.successors(d)
        cands: list[Candidate | None] = [direct]
        for j in range(self.expansions - 1):
            rng = self._strategy_rng if j == 0 and frontier_draws else self._extra_rng
            v_a = int(preds[rng.integers(len(preds))])
            v_b = int(succs[rng.integers(len(succs))])
            expansion = planner.expansion(d, v_a, v_b)
            assert expansion is not None, "an unbounded tree reaches every node"
            test_mean, test_var, (out, back, mean, var) = expansion
            cands.append(self._candidate("frontier", out, back, (mean, var),
                                         (test_mean, test_var)))
        self._candidates = cands

    def _candidate(self, kind: str, out_edges: list[int], back_edges: list[int],
                   moments: tuple[float, float], tested: tuple[float, float]) -> Candidate:
        """A trip with its moments; ``tested`` are those of the part the acceptance test sees."""
        ctx, (mean, var) = self._ctx, moments
        g = self.world.graph
        trip = Trip(kind, nodes_of(g, out_edges, g.base),
                    nodes_of(g, back_edges, self._request.destination),
                    tuple(out_edges), tuple(back_edges))
        return Candidate(trip, mean, var, ctx.probability(*tested),
                         ctx.probability(mean, var, alpha=0.0))

    # --- observation ---------------------------------------------------------------

    def _observation(self) -> dict[str, np.ndarray]:
        config = self._request.config
        g = self.world.graph
        direction = np.radians(config.wind_direction_deg)
        request = np.array([config.payload_kg / k.PAYLOAD_MAX_KG,
                            config.wind_speed / k.WIND_SPEED_MAX,
                            np.sin(direction), np.cos(direction)])
        destination = np.zeros(g.n_nodes, _FLOAT)
        destination[self._request.destination] = 1.0
        lm, lv, em, ev = self.belief.trip_moments(config)
        mean = np.stack([lm, em]) / self._scale
        var = np.stack([lv, ev])
        sd = np.sqrt(var) / self._scale
        cands = np.zeros((self.expansions, 4))
        budget = self.world.budget_j
        for i, cand in enumerate(self._candidates):
            if cand is not None:
                cands[i] = (cand.mean_j / budget, np.sqrt(cand.var_j2) / budget,
                            cand.decision_probability, cand.success_probability)
        clip = np.clip
        return {
            "request": clip(request, [0, 0, -1, -1], 1).astype(_FLOAT),
            "destination": destination,
            "edge_mean": clip(mean, 0, CLIP).astype(_FLOAT),
            "edge_sd": clip(sd, 0, CLIP).astype(_FLOAT),
            "known": (var == 0).astype(_FLOAT),
            "candidates": clip(cands, 0, CLIP).astype(_FLOAT),
            "explore_draw": np.array([self._explore_draw], _FLOAT),
            # What Frontier decides on, with the env's phi and beta (tested in float64):
            "passes": np.array([c is not None and c.decision_probability >= self.params.phi
                                for c in self._candidates], _FLOAT),
            "explores": np.array([self._explore_draw < self.params.beta], _FLOAT),
        }

    def _info(self) -> dict[str, Any]:
        request = self._request
        return {
            "run_seed": self._run_seed, "request_index": self._step,
            "destination": request.destination, "payload_kg": request.config.payload_kg,
            "wind_speed": request.config.wind_speed,
            "wind_direction_deg": request.config.wind_direction_deg,
            "explore_draw": self._explore_draw,
            "decision_probability": np.array([c.decision_probability if c else 0.0
                                              for c in self._candidates]),
            "success_probability": np.array([c.success_probability if c else 0.0
                                             for c in self._candidates]),
            "action_mask": self.action_masks(), **self.summary(),
        }


def frontier_policy(info: dict[str, Any], *, phi: float = k.PHI, beta: float = k.BETA) -> int:
    """The action the ``frontier`` strategy would take, from a step's ``info``.

    Algorithm 1: fly the direct trip if ``r >= beta`` and it passes ``P >= phi``; else the
    first expansion if its ``P(rho1' + rho2') >= phi``; else reject.
    """
    p = info["decision_probability"]
    if info["explore_draw"] >= beta and p[0] >= phi:
        return 1
    if len(p) > 1 and p[1] >= phi:
        return 2
    return 0
