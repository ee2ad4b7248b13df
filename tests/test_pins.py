"""Tests that bite (issue 22.8): each pins a one-line slip a mutation run found unpinned.

Every test names the slip it catches; the expected values are worked out by hand on tiny
graphs or follow from an identity with the per-request loop.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from _helpers import edge, make_graph, make_world, stub_context
from dronerange.belief import bucket_of
from dronerange.configuration import Configuration
from dronerange.engines import native_available
from dronerange.maps import load_world
from dronerange.planning import TreeJob, TreeKernel
from dronerange.sim import FleetSettings, SimulationSettings, simulate, simulate_fleet
from dronerange.strategies import Request, ShortestPath, StrategyParams

CALM = Configuration(0.0, 0.0, 0.0)


def one_way_triangle() -> tuple[object, int, tuple[int, int, int]]:
    """Base 1 -> 2 -> 0 -> 1, one way: outbound 1->2, return 2->0->1 (edges by hand)."""
    graph = make_graph([(-100.0, 0.0), (0.0, 0.0), (100.0, 0.0)],
                       [(1, 2), (2, 0), (0, 1)], both_ways=False)
    assert graph.base == 1
    return graph, 2, (edge(graph, 1, 2), edge(graph, 2, 0), edge(graph, 0, 1))


@pytest.mark.parametrize("engine", ["python", *(["native"] if native_available() else [])])
def test_a_bounded_kernel_keeps_alpha_in_the_decision_limit(engine: str) -> None:
    """Slip: the trees stop at B instead of (1 + alpha) B. The known trip costs 1,050 J
    (outbound alone 1,030 J) against B = 1,000 J: within (1 + 0.1) B, so it passes."""
    graph, dest, (out, back1, back2) = one_way_triangle()
    world = dataclasses.replace(make_world(graph, 1000.0),
                                kernel=TreeKernel(graph, bounded=True, engine=engine))
    mu = np.zeros(graph.n_edges)
    mu[[out, back1, back2]] = (1030.0, 10.0, 10.0)
    known = (mu, np.zeros(graph.n_edges))  # every edge measured: variance 0
    ctx = stub_context(world, CALM, known, known, StrategyParams(phi=0.95, alpha=0.1))
    strategy = ShortestPath()
    assert strategy.tree_limit(ctx, budget_j=1000.0) == pytest.approx(1100.0)
    decision = strategy.decide(Request(dest, CALM), ctx, np.random.default_rng(0))
    assert decision.accepted and decision.predicted_energy_j == pytest.approx(1050.0)
    assert decision.decision_probability == 1.0 and decision.success_probability == 0.0


@pytest.mark.parametrize("engine", ["python", *(["native"] if native_available() else [])])
def test_one_call_keeps_each_trees_own_bound_under_one_key(engine: str) -> None:
    """Slip: a cached tree keeps the first job's bound. Jobs at 300 J and 900 J under one
    key in one call: the 900 J ask is exact up to 900 J (a line of 100 m, 1 J/m edges)."""
    xy = [(100.0 * i, 0.0) for i in range(21)]
    graph = make_graph(xy, [(i, i + 1) for i in range(20)])
    kernel = TreeKernel(graph, bounded=True, engine=engine)
    weights = np.full(graph.n_edges, 100.0)
    weights.setflags(write=False)
    short, long = kernel.trees([TreeJob(weights, None, True, "key", 300.0),
                                TreeJob(weights, None, True, "key", 900.0)])
    base = graph.base
    for tree, limit in ((short, 300.0), (long, 900.0)):
        for node in range(graph.n_nodes):
            hops = abs(node - base)
            if 100.0 * hops <= limit:
                assert tree.reaches(node) and tree.dist[node] == pytest.approx(100.0 * hops)
    again = kernel.trees([TreeJob(weights, None, True, "key", 900.0)])[0]
    assert sum(again.reaches(v) for v in range(graph.n_nodes)) == sum(
        long.reaches(v) for v in range(graph.n_nodes)) == 19  # the base and 9 each side


def test_no_wait_allowed_still_serves_a_request_that_finds_a_free_drone() -> None:
    """Slip: ``wait > max_wait_s`` written ``>=``. With max_wait_s = 0, requests that
    arrive to a free drone wait 0 s and are served; only those that would wait drop."""
    world = load_world("grid:n=6,seed=3")
    settings = SimulationSettings(requests=60, seed=5)
    roomy = simulate_fleet(world, settings, FleetSettings(drones=20, rate_per_h=30.0,
                                                          max_wait_s=0.0)).rows
    assert not roomy["dropped"].any() and (roomy["wait_s"] == 0.0).all()
    busy = simulate_fleet(world, settings, FleetSettings(drones=1, rate_per_h=400.0,
                                                         max_wait_s=0.0)).rows
    served = busy[~busy["dropped"]]
    assert busy["dropped"].any() and len(served) > 1 and (served["wait_s"] == 0.0).all()


def test_no_turnaround_back_to_back_is_the_loop_to_the_last_belief() -> None:
    """Slip: a trip landing exactly at t stays in flight at t. With turnaround 0 the next
    request is decided at the landing time, so it must see the landed measurements."""
    world = load_world("grid:n=6,seed=3")
    settings = SimulationSettings(requests=80, seed=6)
    loop = simulate(world, settings)
    fleet = simulate_fleet(world, settings, FleetSettings(drones=1, turnaround_s=0.0))
    pd.testing.assert_frame_equal(fleet.rows[list(loop.rows.columns)], loop.rows)
    np.testing.assert_array_equal(fleet.belief.known_sum, loop.belief.known_sum)
    np.testing.assert_array_equal(fleet.belief.known_count, loop.belief.known_count)
    accepted = fleet.rows[fleet.rows["accepted"]]
    nxt = fleet.rows["time_s"].shift(-1)[accepted.index[:-1]]
    assert (nxt.to_numpy() == accepted["land_s"].to_numpy()[:-1]).any()  # ties happen


def test_the_bucket_of_the_empty_return_is_the_empty_configuration() -> None:
    """Guard for the first pin's stub: loaded and empty legs share the calm bucket."""
    assert bucket_of(CALM) == bucket_of(CALM.empty())
