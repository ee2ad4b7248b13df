"""The native engine against the Python reference: equal bit for bit, and a checked boundary.

1. trees on random tie-heavy graphs (hypothesis): scipy itself, the Python engine and the
   native engine give the same distances, predecessors, parent edges and variance sums,
   bounded or not, batched or not, on regions (the reference's bounded path) or not;
2. whole runs: rows of the two engines equal on random, grid, one-way, tie-heavy and
   bigger maps, every built-in strategy and belief, both evaluation cadences,
   ``physics=liu,noise=0.1`` and fleets;
3. the boundary: bad shapes, dtypes, NaN, negative weights and out-of-range ids raise
   ``ValueError`` / ``TypeError`` (hypothesis fuzz), never a crash.

Skipped where the native engine is not installed (a Python-only install).
"""

from __future__ import annotations

import contextlib

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from _helpers import on_engine, one_way_world
from dronerange.graph import Graph
from dronerange.maps import World, load_world
from dronerange.planning import TreeJob, TreeKernel
from dronerange.sim import SimulationSettings, simulate

native = pytest.importorskip("dronerange_native")

TREE_FIELDS = ("dist", "parent", "parent_edge", "variance")


def random_graph(seed: int, n: int, density: float) -> Graph:
    """A ring on ``n`` nodes (strongly connected, as every map) plus each other pair an edge
    with probability ``density``."""
    rng = np.random.default_rng(seed)
    pairs = [(u, v) for u in range(n) for v in range(n)
             if u != v and (v == (u + 1) % n or rng.random() < density)]
    tail = np.array([p[0] for p in pairs], dtype=np.int64)
    head = np.array([p[1] for p in pairs], dtype=np.int64)
    x, y = rng.random(n) * 1000, rng.random(n) * 1000
    length = np.hypot(x[head] - x[tail], y[head] - y[tail])
    return Graph(x, y, tail, head, length, base=int(rng.integers(n)))


def weights_for(rng: np.random.Generator, m: int, kind: str) -> np.ndarray:
    if kind == "ties":  # small integers and zeros: every tie-break matters
        return rng.integers(0, 3, m).astype(np.float64)
    if kind == "halves":
        return rng.integers(0, 5, m) * 0.5
    return rng.random(m) * 10.0


def assert_same_trees(a: list, b: list) -> None:
    for x, y in zip(a, b, strict=True):
        for name in TREE_FIELDS:
            left, right = getattr(x, name), getattr(y, name)
            assert left.dtype == right.dtype, name
            assert left.tobytes() == right.tobytes(), name


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31), n=st.integers(2, 40), density=st.floats(0.05, 0.6),
       kind=st.sampled_from(["ties", "halves", "random"]), jobs=st.integers(1, 10),
       bounded=st.booleans())
def test_trees_equal_scipy_and_the_python_engine(seed, n, density, kind, jobs, bounded):
    graph = random_graph(seed, n, density)
    rng = np.random.default_rng(seed + 1)
    batch = []
    for _ in range(jobs):
        limit = float(rng.integers(1, 8)) if rng.random() < 0.5 else np.inf
        batch.append(TreeJob(weights_for(rng, graph.n_edges, kind),
                             rng.random(graph.n_edges) if rng.random() < 0.8 else None,
                             bool(rng.integers(2)), None, limit))
    reference = TreeKernel(graph, engine="python", bounded=bounded)
    if reference.regions is not None:
        reference.regions.MIN_NODES = 2  # start tiny, so regions must grow
    python = reference.trees(batch)
    compiled = TreeKernel(graph, engine="native", bounded=bounded).trees(batch)
    assert_same_trees(python, compiled)
    for tree, job in zip(compiled, batch, strict=True):  # and scipy's own tree, unbounded
        if job.limit == np.inf or not bounded:
            rows, cols = (graph.tail, graph.head) if job.outbound else (graph.head, graph.tail)
            order = np.lexsort((cols, rows))
            indptr = np.searchsorted(rows[order], np.arange(n + 1))
            matrix = csr_matrix((job.weights[order], cols[order], indptr), shape=(n, n))
            dist, pred = dijkstra(matrix, indices=graph.base, return_predecessors=True)
            assert tree.dist.tobytes() == dist.tobytes()
            assert np.array_equal(tree.parent, pred)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31), n=st.integers(2, 30), density=st.floats(0.05, 0.5),
       kind=st.sampled_from(["ties", "halves", "random"]), budget=st.floats(0.0, 12.0))
def test_optimal_edges_equal_the_python_engine(seed, n, density, kind, budget):
    from dronerange.planning import optimal_edges, truly_reachable

    graph = random_graph(seed, n, density)
    rng = np.random.default_rng(seed)
    loaded, empty = (weights_for(rng, graph.n_edges, kind) for _ in range(2))
    results = []
    for engine in ("python", "native"):
        kernel = TreeKernel(graph, engine=engine)
        reachable, out, back = truly_reachable(kernel, loaded, empty, budget)
        trees = tuple(kernel.trees([(loaded, None, True), (empty, None, False)]))
        for given_trees in (None, trees):  # the reference's two paths: searches, jumping
            results.append(optimal_edges(kernel, loaded, empty, reachable, out, back, 1e-9,
                                         trees=given_trees))
    assert all(np.array_equal(results[0], r) for r in results[1:])


def test_cached_trees_distances_and_reachability_agree():
    world = load_world("random:n=200,seed=4")
    g = world.graph
    python, compiled = (TreeKernel(g, engine=e) for e in ("python", "native"))
    rng = np.random.default_rng(3)
    w = rng.integers(1, 4, g.n_edges).astype(float)
    v = rng.random(g.n_edges)
    for _ in range(2):  # the second round comes from each kernel's cache
        job = TreeJob(w, v, False, ("key", 1))
        assert_same_trees(python.trees([job]), compiled.trees([job]))
    for source in (0, 17, g.base):
        for outbound in (True, False):
            a, b = (k.distances(w, outbound=outbound, source=source)
                    for k in (python, compiled))
            assert a[0].tobytes() == b[0].tobytes() and np.array_equal(a[1], b[1])
    mask = rng.random(g.n_edges) < 0.3
    for sources in (np.array([], dtype=np.int64), np.array([g.base, 5])):
        for forward in (True, False):
            assert np.array_equal(python.reach_within(mask, sources, forward=forward),
                                  compiled.reach_within(mask, sources, forward=forward))


# --- whole runs --------------------------------------------------------------------------


def assert_same_rows(world: World, settings_: SimulationSettings) -> None:
    a = simulate(on_engine(world, "python"), settings_)
    b = simulate(on_engine(world, "native"), settings_)
    pd.testing.assert_frame_equal(a.rows, b.rows, check_exact=True)
    assert a.belief.flown.tobytes() == b.belief.flown.tobytes()


@pytest.mark.parametrize("spec", ["random:n=200", "grid:n=8", "one-way",
                                  "grid:n=6,seed=3,physics=liu,noise=0.1"])
@pytest.mark.parametrize("strategy", ["frontier", "shortest-path", "optimal", "random"])
def test_rows_equal_for_every_strategy(spec, strategy):
    world = one_way_world("random:n=200", 17) if spec == "one-way" else load_world(spec)
    for eval_every in (0, 9):
        assert_same_rows(world, SimulationSettings(strategy=strategy, requests=60, seed=2,
                                                   eval_every=eval_every))


@pytest.mark.parametrize("belief", ["paper", "residual"])
def test_rows_equal_for_both_beliefs_on_tie_heavy_grids(belief):
    # A calm uniform grid is all ties: equal-length streets, many equal shortest paths.
    world = load_world("grid:n=7,seed=2")
    for strategy in ("frontier", "shortest-path"):
        assert_same_rows(world, SimulationSettings(strategy=strategy, belief=belief,
                                                   requests=80, seed=5))


def test_rows_equal_on_a_bounded_map_with_regions():
    # 5,000 nodes: the kernel bounds its trees and the reference solves them on regions.
    world = load_world("random:n=5000,size=5000,seed=2")
    assert TreeKernel(world.graph, engine="python").regions is not None
    assert_same_rows(world, SimulationSettings(strategy="frontier", requests=12, seed=1,
                                               eval_every=6, panel_size=2))


def test_fleet_rows_equal():
    from dronerange.sim.fleet import FleetSettings, simulate_fleet

    world = load_world("random:n=200,seed=3")
    fleet = FleetSettings(drones=3, rate_per_h=40.0, bases=2)
    run = SimulationSettings(strategy="frontier", requests=40, seed=1, eval_every=10)
    a = simulate_fleet(on_engine(world, "python"), run, fleet)
    b = simulate_fleet(on_engine(world, "native"), run, fleet)
    pd.testing.assert_frame_equal(a.rows, b.rows, check_exact=True)


def test_a_pickled_kernel_world_and_environment_are_rebuilt_and_equal():
    import pickle

    from dronerange.gym.env import DroneRangeEnv, frontier_policy

    kernel = small_kernel()
    copy = pickle.loads(pickle.dumps(kernel))
    assert isinstance(copy, native.Kernel) and copy.n_nodes == 3
    w = np.array([1.0, 3.0, 1.0, 2.0])
    for a, b in zip(kernel.solve([(w, True), (w, False)], 0, [np.inf, np.inf]),
                    copy.solve([(w, True), (w, False)], 0, [np.inf, np.inf]), strict=True):
        for x, y in zip(a, b, strict=True):
            assert x.tobytes() == y.tobytes()
    world = load_world("random:n=60,seed=2", engine="native")
    twin = pickle.loads(pickle.dumps(world))
    assert twin.kernel.engine == "native" and twin.kernel.native is not None
    envs = [DroneRangeEnv(world), pickle.loads(pickle.dumps(DroneRangeEnv(world)))]
    steps = []
    for env in envs:
        _, info = env.reset(seed=4)
        trace = []
        for _ in range(25):
            _, reward, _, _, info = env.step(frontier_policy(info))
            trace.append((reward, info["outcome"]))
        steps.append(trace)
    assert steps[0] == steps[1]


# --- the boundary ------------------------------------------------------------------------


def small_kernel():
    tail = np.array([0, 0, 1, 2], dtype=np.int64)
    head = np.array([1, 2, 2, 0], dtype=np.int64)
    return native.Kernel(3, tail, head)


@pytest.mark.parametrize(("weights", "message"), [
    (np.array([1.0, 2.0, 3.0]), "3 entries"),
    (np.array([1.0, np.nan, 1.0, 1.0]), "NaN"),
    (np.array([1.0, -0.5, 1.0, 1.0]), ">= 0"),
])
def test_bad_weights_raise_value_error(weights, message):
    with pytest.raises(ValueError, match=message):
        small_kernel().solve([(weights, True)], 0, [np.inf])


def test_bad_graphs_sources_and_limits_raise():
    ok = np.ones(4)
    with pytest.raises(ValueError, match="outside"):
        native.Kernel(3, np.array([0, 5]), np.array([1, 2]))
    with pytest.raises(ValueError, match="parallel"):
        native.Kernel(3, np.array([0, 0]), np.array([1, 1]))
    with pytest.raises(ValueError, match="not a node id"):
        small_kernel().solve([(ok, True)], 3, [np.inf])
    with pytest.raises(ValueError, match="limit"):
        small_kernel().solve([(ok, True)], 0, [np.nan])
    with pytest.raises(ValueError, match="limits"):
        small_kernel().solve([(ok, True)], 0, [])
    with pytest.raises(TypeError):
        small_kernel().solve([(ok.astype(np.float32), True)], 0, [np.inf])
    with pytest.raises(ValueError, match="contiguous"):
        small_kernel().solve([(np.ones(8)[::2], True)], 0, [np.inf])
    with pytest.raises(ValueError, match="out of range"):
        small_kernel().path_sums([np.array([-9999, 7, 0], dtype=np.int32)],
                                 [np.array([-1, 0, 1])], [ok])
    with pytest.raises(ValueError, match="not a node id"):
        small_kernel().reachable(np.ones(4, dtype=bool), np.array([-1]), True)
    dist, yes = np.zeros(3), np.ones(3, dtype=bool)
    with pytest.raises(ValueError, match="NaN"):
        small_kernel().optimal_edges(ok, ok, yes, np.array([0, np.nan, 1]), dist, 1e-9)
    with pytest.raises(ValueError, match="3 nodes"):
        small_kernel().optimal_edges(ok, ok, yes[:2], dist, dist, 1e-9)
    with pytest.raises(ValueError, match="rtol"):
        small_kernel().optimal_edges(ok, ok, yes, dist, dist, -1.0)


arrays = st.one_of(
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=6).map(np.array),
    st.lists(st.integers(-3, 6), max_size=6).map(lambda v: np.array(v, dtype=np.int64)),
    st.lists(st.integers(-3, 6), max_size=6).map(lambda v: np.array(v, dtype=np.int32)),
    st.just(np.zeros((2, 2))),
)


@settings(max_examples=300, deadline=None)
@given(weights=arrays, source=st.integers(-5, 5), limit=st.floats(allow_nan=True),
       parents=arrays, edges=arrays, sources=arrays, n=st.integers(-2, 5),
       tail=arrays, head=arrays)
def test_fuzzed_boundary_raises_or_answers(weights, source, limit, parents, edges, sources,
                                           n, tail, head):
    calls = [
        lambda: native.Kernel(n, tail, head),
        lambda: small_kernel().solve([(weights, True)], source, [limit]),
        lambda: small_kernel().path_sums([parents], [edges], [weights]),
        lambda: small_kernel().reachable(weights, sources, False),
        lambda: small_kernel().optimal_edges(weights, weights, sources, weights, parents,
                                             limit),
    ]
    for call in calls:
        with contextlib.suppress(ValueError, TypeError, OverflowError):
            call()
