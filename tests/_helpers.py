"""Shared test helpers: tiny hand-checkable worlds, a stub belief, slow reference algorithms.

Import them as ``from _helpers import make_graph, ...`` (pytest puts ``tests/`` on the path);
fixtures stay in ``conftest.py``. The reference implementations (a heapq Dijkstra, Phi from
``math.erf``) are deliberately independent of the library's scipy kernel, so tests compare
two ways of computing the same thing.
"""

from __future__ import annotations

import heapq
import math
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest

from dronerange.belief import Belief, bucket_of
from dronerange.configuration import Configuration, random_configurations
from dronerange.graph import FloatArray, Graph
from dronerange.maps import World
from dronerange.planning import TreeKernel
from dronerange.strategies import PlanningContext, StrategyParams

# The "T-square": six nodes, base 0 at the centre of the bounding box.
#
#            2 ---- 3          y = 200
#            |      |
#     4 ---- 0 ---- 1          y = 100
#      \     |
#       `--- 5                 y = 0     (4 - 5 is a 141 m diagonal)
#     x=0  x=100  x=200
T_SQUARE_XY = ((100.0, 100.0), (200.0, 100.0), (100.0, 200.0), (200.0, 200.0),
               (0.0, 100.0), (100.0, 0.0))
T_SQUARE_LINKS = ((0, 1), (0, 2), (1, 3), (2, 3), (0, 4), (0, 5), (4, 5))


def make_graph(xy: Sequence[tuple[float, float]], links: Sequence[tuple[int, int]], *,
               both_ways: bool = True) -> Graph:
    """A graph through ``Graph.from_edges`` (with the 10-node minimum lowered)."""
    pts = np.asarray(xy, dtype=np.float64)
    pairs = np.asarray(links, dtype=np.int64)
    if both_ways:
        pairs = np.concatenate([pairs, pairs[:, ::-1]])
    return Graph.from_edges(pts[:, 0], pts[:, 1], pairs[:, 0], pairs[:, 1], min_nodes=2,
                            source="test graph")


def make_world(graph: Graph, budget_j: float, *, shelter: FloatArray | None = None,
               spec: str = "test:tiny", seed: int = 0) -> World:
    """A World with a chosen budget and shelter (none by default: calm air is exact)."""
    return World(spec=spec, seed=seed, graph=graph,
                 shelter=np.zeros(graph.n_edges) if shelter is None else shelter,
                 budget_j=budget_j, kernel=TreeKernel(graph))


def edge(graph: Graph, u: int, v: int) -> int:
    return int(graph.edge_ids([u], [v])[0])


class StubBelief(Belief):
    """A belief whose moments are fixed by the test, one (mu, var) pair per bucket."""

    name = "stub"

    def __init__(self, graph: Graph, fixed: dict[int, tuple[FloatArray, FloatArray]]) -> None:
        super().__init__(graph, np.random.default_rng(0))
        self.fixed = {b: (np.asarray(m, dtype=float), np.asarray(v, dtype=float))
                      for b, (m, v) in fixed.items()}

    def moments(self, bucket: int) -> tuple[FloatArray, FloatArray]:
        return self.fixed[bucket]

    def model(self, bucket: int) -> tuple[FloatArray, FloatArray]:  # pragma: no cover
        raise AssertionError("the stub belief has no model")


def stub_context(world: World, config: Configuration,
                 loaded: tuple[FloatArray, FloatArray], empty: tuple[FloatArray, FloatArray],
                 params: StrategyParams | None = None) -> PlanningContext:
    """A PlanningContext over a StubBelief with the given loaded and empty moments."""
    belief = StubBelief(world.graph, {bucket_of(config): loaded,
                                      bucket_of(config.empty()): empty})
    return PlanningContext(world.graph, world.kernel, belief, world.budget_j,
                           params or StrategyParams())


def ref_dijkstra(n: int, tails: Sequence[int], heads: Sequence[int],
                 weights: Sequence[float], source: int, *, reverse: bool = False
                 ) -> list[float]:
    """Plain heapq Dijkstra: distances from ``source`` (to ``source`` when ``reverse``)."""
    adj: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    for t, h, w in zip(tails, heads, weights, strict=True):
        if reverse:
            adj[int(h)].append((int(t), float(w)))
        else:
            adj[int(t)].append((int(h), float(w)))
    dist = [math.inf] * n
    dist[source] = 0.0
    heap = [(0.0, source)]
    while heap:
        d, u = heapq.heappop(heap)
        if d > dist[u]:
            continue
        for v, w in adj[u]:
            if d + w < dist[v]:
                dist[v] = d + w
                heapq.heappush(heap, (d + w, v))
    return dist


def ref_phi(z: float) -> float:
    return 0.5 * (1.0 + math.erf(z / math.sqrt(2.0)))


def ref_probability(mean: float, var: float, budget_j: float, alpha: float = 0.0) -> float:
    """DESIGN §6, written out independently of planning.success_probability."""
    limit = (1.0 + alpha) * budget_j
    if var == 0.0:
        return 1.0 if mean <= limit else 0.0
    return ref_phi((limit - mean) / math.sqrt(var))


def ref_truly_reachable(world: World, config: Configuration) -> set[int]:
    """Destinations whose cheapest loaded outbound + cheapest empty return <= B."""
    g = world.graph
    loaded = world.true_energy(config)
    empty = world.true_energy(config.empty())
    out = ref_dijkstra(g.n_nodes, g.tail, g.head, loaded, g.base)
    back = ref_dijkstra(g.n_nodes, g.tail, g.head, empty, g.base, reverse=True)
    return {v for v in range(g.n_nodes) if v != g.base and out[v] + back[v] <= world.budget_j}


def t_square_moments() -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """Hand-chosen beliefs on the T-square, shared by the planning and strategy tests.

    Loaded: 100 J per edge (0->2: 120, 4<->5: 150), var 400 except 0->1 (known).
    Empty: 50 J per edge (3->1: 60), var 0 except 3->2 (100).
    """
    g = make_graph(T_SQUARE_XY, T_SQUARE_LINKS)
    lm, lv = np.full(g.n_edges, 100.0), np.full(g.n_edges, 400.0)
    lm[edge(g, 0, 2)] = 120.0
    lm[edge(g, 4, 5)] = lm[edge(g, 5, 4)] = 150.0
    lv[edge(g, 0, 1)] = 0.0
    em, ev = np.full(g.n_edges, 50.0), np.zeros(g.n_edges)
    em[edge(g, 3, 1)] = 60.0
    ev[edge(g, 3, 2)] = 100.0
    return (lm, lv), (em, ev)


def rebuild_from_log(db: object, spec: str, belief_name: str, seed: int) -> Belief:
    """An independent replay of a service log with plain SQL.

    Reports in commit order, legs in index order; the prior comes from the
    service's documented stream for ``seed``.
    """
    import sqlite3

    from dronerange.belief import make_belief
    from dronerange.maps import load_world
    from dronerange.service.state import prior_rng

    belief = make_belief(belief_name, load_world(spec).graph, prior_rng(seed))
    conn = sqlite3.connect(str(db))
    for delivery_id, p, s, d in conn.execute(
            "SELECT t.delivery_id, payload_kg, wind_speed, wind_direction_deg FROM telemetry t"
            " JOIN deliveries ON deliveries.id = t.delivery_id ORDER BY t.seq"):
        config = Configuration(p, s, d)
        for leg, leg_config in (("outbound", config), ("return", config.empty())):
            rows = conn.execute("SELECT edge, energy_j FROM measurements WHERE delivery_id = ?"
                                " AND leg = ? ORDER BY idx", (delivery_id, leg)).fetchall()
            belief.update(leg_config, [r[0] for r in rows], [r[1] for r in rows])
    conn.close()
    return belief


def cli(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, *args: str
        ) -> tuple[int, str, str]:
    """Run ``dronerange ARGS`` in-process (the console entry point); (exit code, out, err)."""
    from dronerange.cli import main

    monkeypatch.setattr(sys, "argv", ["dronerange", *args])
    code = 0
    try:
        main()
    except SystemExit as exc:
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


def t_square_context(budget: float, **params: float) -> PlanningContext:
    """A planning context on the T-square graph (payload 1 kg, calm) with its hand-set moments."""
    loaded, empty = t_square_moments()
    world = make_world(make_graph(T_SQUARE_XY, T_SQUARE_LINKS), budget)
    return stub_context(world, Configuration(1.0, 0.0, 0.0), loaded, empty,
                        StrategyParams(**params))


def as_report(body: dict[str, Any]) -> Any:
    """A ``telemetry_for`` body as the service's ``TelemetryReport``."""
    from dronerange.service.state import TelemetryReport
    from dronerange.service.store import Measurement

    return TelemetryReport(tuple(Measurement(**m) for m in body["measurements"]),
                           body["delivered"], body["energy_used_j"])


def timeless(answers: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Delivery answers without their wall-clock ``deadline`` (decisions are deterministic,
    the time they were made is not)."""
    return [{key: v for key, v in a.items() if key != "deadline"} for a in answers]


def drive(state: Any, rng: np.random.Generator, count: int) -> list[dict[str, Any]]:
    """``count`` requests to a ``ServiceState`` with random destinations and configurations;
    the accepted are flown (true energies) and reported, their answers carrying ``ack``."""
    from dronerange.service.client import telemetry_for

    answers = []
    for _ in range(count):
        dest = int(rng.choice(state.graph.destinations))
        (config,) = random_configurations(rng, 1)
        answer = state.request_delivery(dest, config)
        if answer["accepted"]:
            answer = {**answer, "ack": state.report(answer["id"],
                                                    as_report(telemetry_for(state.world,
                                                                            answer)))}
        answers.append(answer)
    return answers


def one_way_world(spec: str = "random:n=200", seed: int = 17) -> World:
    """``spec``'s map with a quarter of its edges dropped (drawn from ``seed``): one-way
    streets, so the reverse graph differs from the graph (generated maps are symmetric)."""
    from dronerange.maps import load_world, map_streams, world_from_graph

    g = load_world(spec).graph
    keep = np.random.default_rng(seed).random(g.n_edges) >= 0.25
    graph = Graph.from_edges(g.x, g.y, g.tail[keep], g.head[keep], source="one-way map")
    _, buildings, panel = map_streams(seed)
    return world_from_graph("test:one-way", seed, graph, buildings, panel)


def on_engine(world: World, engine: str, bounded: bool | None = None) -> World:
    """``world`` with a fresh tree kernel of ``engine`` (``bounded``: the kernel's default)."""
    import dataclasses

    return dataclasses.replace(world, kernel=TreeKernel(world.graph, engine=engine,
                                                        bounded=bounded))
