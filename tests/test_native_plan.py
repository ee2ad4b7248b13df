"""The native trip planner (``dronerange_native.Plan``) against the reference planner.

Frontier and ShortestPath ask a :class:`~dronerange.strategies.planner.TripPlanner` for the
mean-shortest trip and for expansions; on the native engine one compiled ``Plan`` answers.
Here both planners give the same edges, means and variances (numpy's pairwise summation,
paths of up to 300 edges) for every destination and many expansions of learned beliefs, and
the boundary refuses bad input with ``ValueError`` (hypothesis fuzz: never a crash).
"""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dronerange.configuration import Configuration
from dronerange.graph import Graph
from dronerange.maps import World, load_world, map_streams, world_from_graph
from dronerange.planning import TreeKernel
from dronerange.sim import SimulationSettings, simulate
from dronerange.strategies import StrategyParams
from dronerange.strategies.base import PlanningContext
from dronerange.strategies.planner import NativeTripPlanner, TripPlanner, trip_planner

native = pytest.importorskip("dronerange_native")


def ring_world(n: int = 600) -> World:
    """A two-way ring: trips to the far side fly ~300 edges each way."""
    angle = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    x, y = 5000 * np.cos(angle), 5000 * np.sin(angle)
    nodes = np.arange(n)
    tail = np.concatenate([nodes, (nodes + 1) % n])
    head = np.concatenate([(nodes + 1) % n, nodes])
    graph = Graph.from_edges(x, y, tail, head, source="ring")
    _, buildings, panel = map_streams(3)
    return world_from_graph("test:ring", 3, graph, buildings, panel)


def context(world: World, engine: str, belief) -> PlanningContext:
    kernel = TreeKernel(world.graph, engine=engine)
    return PlanningContext(world.graph, kernel, belief, world.budget_j, StrategyParams())


@pytest.mark.parametrize("spec", ["random:n=150,seed=2", "grid:n=7,seed=2", "ring"])
@pytest.mark.parametrize("requests", [0, 50])
def test_trips_and_expansions_equal_the_reference(spec, requests):
    world = ring_world() if spec == "ring" else load_world(spec, engine="python")
    b = simulate(world, SimulationSettings(strategy="frontier", requests=max(requests, 1),
                                           seed=3, eval_every=max(requests, 1))).belief
    g = world.graph
    rng = np.random.default_rng(requests)
    for config in (Configuration(0.5, 3.0, 40.0), Configuration(0.0, 0.0, 0.0)):
        py = TripPlanner(context(world, "python", b), config, np.inf)
        ctx = context(world, "native", b)
        nat = trip_planner(ctx, config, np.inf)
        assert isinstance(nat, NativeTripPlanner)
        for d in g.destinations.tolist():
            assert py.trip(d) == nat.trip(d)
            preds, succs = ctx.kernel.predecessors(d), g.successors(d)
            for _ in range(2):
                v_a = int(preds[rng.integers(len(preds))])
                v_b = int(succs[rng.integers(len(succs))])
                assert py.expansion(d, v_a, v_b) == nat.expansion(d, v_a, v_b)
    if spec == "ring":  # the far side: pairwise sums of more than 128 values
        assert len(nat.trip(g.n_nodes // 2)[0]) > 128


def test_bounded_kernels_keep_the_reference():
    world = load_world("random:n=100,seed=2")
    b = simulate(world, SimulationSettings(requests=5, seed=1, eval_every=5)).belief
    ctx = context(world, "native", b)
    ctx.kernel = TreeKernel(world.graph, engine="native", bounded=True)
    assert type(trip_planner(ctx, Configuration(0.5, 2.0, 0.0), np.inf)) is TripPlanner


def test_an_evaluation_on_the_requests_plan_equals_one_solving_its_own_trees():
    from dronerange import constants as k
    from dronerange.planning import near_threshold

    world = load_world("random:n=150,seed=2", engine="native")
    b = simulate(world, SimulationSettings(requests=30, seed=3, eval_every=30)).belief
    ctx = context(world, "native", b)
    config = Configuration(0.7, 5.0, 200.0)
    planner = trip_planner(ctx, config, np.inf)
    native_trees = ctx.kernel.native
    keys = (b.tree_key(config), b.tree_key(config.empty()))
    assert native_trees.plan_for(keys) is planner.plan
    assert native_trees.plan_for((keys[0], None)) is None
    args = (b.trip_moments(config), world.true_energies(config), b.flown, world.budget_j)
    for phi in (0.5, k.PHI, 1.0):
        rest = (phi, near_threshold(phi), (np.inf, np.inf), k.TIE_RTOL)
        assert (native_trees.metrics(*args, *rest, plan=planner.plan)
                == native_trees.metrics(*args, *rest))
    other = TreeKernel(world.graph, engine="native").native
    with pytest.raises(ValueError, match="another kernel"):
        other.metrics(*args, *rest, plan=planner.plan)
    with pytest.raises(ValueError, match="belief_limit"):
        native_trees.metrics(*args, rest[0], rest[1], (1e6, np.inf), rest[3], plan=planner.plan)


def test_whole_trees_for_optimal_and_random_equal_the_kernels():
    from dronerange.strategies.planner import native_trees

    world = load_world("grid:n=7,seed=2", engine="native")
    ctx = context(world, "native", None)
    rng = np.random.default_rng(5)
    for _ in range(5):
        loaded, empty = rng.random(world.graph.n_edges), rng.integers(0, 3, world.graph.n_edges)
        plan = native_trees(ctx, loaded, empty.astype(float))
        out, back = TreeKernel(world.graph, engine="python").trees(
            [(loaded, None, True), (empty.astype(float), None, False)])
        for d in world.graph.destinations.tolist():
            assert plan.paths(d) == (out.edges_to(d), back.edges_to(d))
            assert plan.distance(d) == float(out.dist[d] + back.dist[d])
    assert native_trees(context(world, "python", None), loaded, loaded) is None


# --- the boundary ------------------------------------------------------------------------


def small():
    return native.Kernel(3, np.array([0, 0, 1, 2]), np.array([1, 2, 2, 0]))


ONES = np.ones(4)


def test_a_triangle_by_hand_and_bad_input():
    kernel = small()
    plan = native.Plan(kernel, ONES, 2 * ONES, 0, np.inf)
    # Out 0 -> 2 (edge 1, 1 J); back 2 -> 0 (edge 3, 2 J); variances 0.5 each.
    assert plan.trip((ONES, 0.5 * ONES, 2 * ONES, 0.5 * ONES), 2) == ([1], [3], 3.0, 1.0)
    # Expansion via 1 -> 2 -> 0: rho1 = [0], rho2 = [] (0 is the base), then 1 -> 2, 2 -> 0.
    assert plan.expansion((ONES,) * 4, 2, 1, 0) == (1.0, 1.0, ([0, 2], [3], 3.0, 3.0))
    moments = (ONES,) * 4
    with pytest.raises(ValueError, match="not a node id"):
        plan.trip(moments, 3)
    with pytest.raises(ValueError, match="no edge"):
        plan.expansion(moments, 1, 2, 0)
    with pytest.raises(ValueError, match="NaN"):
        plan.trip((ONES, np.array([1, np.nan, 1, 1]), ONES, ONES), 2)
    with pytest.raises(ValueError, match=">= 0"):
        native.Plan(kernel, -ONES, ONES, 0, np.inf)
    with pytest.raises(ValueError, match="limit"):
        native.Plan(kernel, ONES, ONES, 0, np.nan)
    assert native.Plan(kernel, ONES, ONES, 0, 0.5).trip(moments, 2) is None


arrays = st.one_of(
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=6).map(np.array),
    st.lists(st.integers(-3, 6), max_size=6).map(lambda v: np.array(v, dtype=np.int64)),
    st.just(np.zeros((2, 2))),
)
node = st.integers(-3, 5)


@settings(max_examples=300, deadline=None)
@given(a=arrays, b=arrays, base=node, d=node, u=node, v=node,
       limit=st.floats(allow_nan=True))
def test_fuzzed_plan_boundary_raises_or_answers(a, b, base, d, u, v, limit):
    with contextlib.suppress(ValueError, TypeError, OverflowError):
        plan = native.Plan(small(), a, b, base, limit)
        with contextlib.suppress(ValueError, TypeError, OverflowError):
            plan.trip((a, b, a, b), d)
        with contextlib.suppress(ValueError, TypeError, OverflowError):
            plan.expansion((a, b, b, a), d, u, v)
        with contextlib.suppress(ValueError, OverflowError):
            assert len(plan.paths(d)) == 2 and plan.distance(d) >= 0
