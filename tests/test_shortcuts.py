"""The performance shortcuts (docs/performance.md, "What was done") against plain paths.

Each shortcut is compared with a computation that does not go through it:

1. batched / cached trees (``TreeKernel.trees``, ``prefetch``, keyed cache) against scipy
   Dijkstra on a freshly built CSR matrix, one tree at a time, and variance sums
   along each tree path in plain Python;
2. edge coverage from the trees (no ties: pointer jumping) against the
   reachability-Dijkstra fallback and a brute force over all-pairs distances
   (Floyd-Warshall in numpy);
3. ``trip_probability`` and the probability masks against ``success_probability``
   on arrays (and the zero-variance rule);
4. ``Belief.trip_moments`` against ``moments_for`` and the blend formula written out;
5. the simulator (next-request tree prefetch on and off, and a plain loop over
   ``decide`` / ``update`` / metrics computed here).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.special import ndtr, ndtri

from _helpers import one_way_world, ref_probability
from dronerange import constants as k
from dronerange.belief import Belief, bucket_of, load_belief, make_belief, save_belief
from dronerange.configuration import Configuration, random_configurations
from dronerange.engines import native_available
from dronerange.graph import FloatArray, Graph, IntArray
from dronerange.maps import World, load_world
from dronerange.planning import (
    Tree,
    TreeJob,
    TreeKernel,
    _kernel,
    optimal_edges,
    probabilistic_reachable,
    probability_at_least,
    success_probability,
    trip_jobs,
    trip_probability,
    truly_reachable,
)
from dronerange.sim import SimulationSettings, draw_requests, run_streams, simulate
from dronerange.strategies import Frontier, PlanningContext, ShortestPath, Strategy, make_strategy

RANDOM = "random:n=200"
GRID = "grid:n=15"
SMALL_GRID = "grid:n=8"
ONE_WAY = "one-way"  # see one_way_world

# --- plain references ------------------------------------------------------------------


def ref_tree(graph: Graph, weights: FloatArray, outbound: bool) -> tuple[FloatArray, IntArray]:
    """scipy Dijkstra from the base on a CSR matrix built here (reversed for return trees)."""
    n = graph.n_nodes
    rows, cols = (graph.tail, graph.head) if outbound else (graph.head, graph.tail)
    matrix = csr_matrix((np.array(weights, dtype=np.float64), (rows, cols)), shape=(n, n))
    dist, pred = dijkstra(matrix, directed=True, indices=graph.base, return_predecessors=True)
    return dist, pred.astype(np.int64)


def ref_path_variance(graph: Graph, pred: IntArray, dist: FloatArray, variance: FloatArray,
                      outbound: bool) -> FloatArray:
    """Variance summed along each tree path, nodes visited in order of distance."""
    acc = np.zeros(graph.n_nodes)
    for v in np.argsort(dist, kind="stable").tolist():
        u = int(pred[v])
        if u < 0:
            continue
        e = graph.edge_ids([u], [v])[0] if outbound else graph.edge_ids([v], [u])[0]
        acc[v] = acc[u] + variance[e]
    return acc


def floyd_warshall(graph: Graph, weights: FloatArray) -> FloatArray:
    """All-pairs shortest distances, ``D[i, j]`` from i to j (plain numpy, O(n^3))."""
    n = graph.n_nodes
    d = np.full((n, n), np.inf)
    d[graph.tail, graph.head] = weights
    np.fill_diagonal(d, 0.0)
    for m in range(n):
        np.minimum(d, d[:, m:m + 1] + d[m:m + 1, :], out=d)
    return d


def brute_optimal_edges(graph: Graph, loaded: FloatArray, empty: FloatArray, budget_j: float,
                        chosen: np.ndarray | None = None
                        ) -> tuple[np.ndarray, np.ndarray, float]:
    """Reachable mask and edges on some optimal walk to a target, from all-pairs distances.

    The targets are the reachable destinations, or the ``chosen`` node mask.

    Edge ``u -> v`` is on an optimal outbound walk to ``t`` iff
    ``out[u] + w + D(v, t) == out[t]``, on an optimal return from ``t`` iff
    ``D'(t, u) + w' + back[v] == back[t]``. Also returns the smallest relative gap
    above 1e-11 (how far the instance is from a borderline tie).
    """
    b = graph.base
    dl, de = floyd_warshall(graph, loaded), floyd_warshall(graph, empty)
    out, back = dl[b], de[:, b]
    reachable = out + back <= budget_j
    reachable[b] = False
    targets = np.flatnonzero(reachable if chosen is None else chosen)
    u, v = graph.tail, graph.head
    scale_out = np.maximum(out[targets], 1.0)
    scale_back = np.maximum(back[targets], 1.0)
    gap_out = (out[u][:, None] + loaded[:, None] + dl[v][:, targets] - out[targets]) / scale_out
    gap_back = (de[targets][:, u].T + empty[:, None] + back[v][:, None] - back[targets]
                ) / scale_back
    gaps = np.concatenate([gap_out.ravel(), gap_back.ravel()])
    above = gaps[gaps > 1e-11]
    smallest = float(above.min()) if len(above) else math.inf
    edges = (gap_out.min(axis=1, initial=np.inf) <= 1e-8) | (
        gap_back.min(axis=1, initial=np.inf) <= 1e-8)
    return reachable, edges, smallest


def assert_tree_is(tree: Tree, graph: Graph, weights: FloatArray, variance: FloatArray | None,
                   outbound: bool) -> None:
    """``tree`` equals the plain tree of ``weights``: dist, parents, parent edges, variance."""
    dist, pred = ref_tree(graph, weights, outbound)
    assert tree.outbound is outbound
    np.testing.assert_array_equal(tree.dist, dist)
    np.testing.assert_array_equal(tree.parent, pred)
    has = pred >= 0
    assert np.array_equal(tree.parent_edge >= 0, has)
    pe = tree.parent_edge[has]
    nodes = np.flatnonzero(has)
    near, far = (graph.tail, graph.head) if outbound else (graph.head, graph.tail)
    np.testing.assert_array_equal(near[pe], pred[has])
    np.testing.assert_array_equal(far[pe], nodes)
    np.testing.assert_array_equal(dist[pred[has]] + weights[pe], dist[has])
    if variance is None:
        np.testing.assert_array_equal(tree.variance, np.zeros(graph.n_nodes))
    else:
        expected = ref_path_variance(graph, pred, dist, variance, outbound)
        np.testing.assert_allclose(tree.variance, expected, rtol=1e-12, atol=0)


@lru_cache(maxsize=1)
def cached_one_way_world() -> World:
    """The random map with one-way streets (``one_way_world``), built once."""
    world = one_way_world(RANDOM, 17)
    assert world.graph.n_nodes > 150
    return world


def world(spec: str) -> World:
    return cached_one_way_world() if spec == ONE_WAY else load_world(spec)


# --- 1. batched and memoised trees ------------------------------------------------------

job_st = st.tuples(st.booleans(), st.booleans(), st.sampled_from(["none", "keyed", "plain"]),
                   st.sampled_from(["random", "ties"]))


@settings(max_examples=40, deadline=None)
@given(spec=st.sampled_from([RANDOM, GRID, SMALL_GRID, ONE_WAY]), seed=st.integers(0, 2**32 - 1),
       specs=st.lists(job_st, min_size=1, max_size=11), repeat=st.booleans())
def test_batched_trees_equal_one_by_one_dijkstra(spec: str, seed: int,
                                                 specs: list[tuple[bool, bool, str, str]],
                                                 repeat: bool) -> None:
    """``trees`` / ``prefetch`` on keyed or plain jobs equal one-by-one Dijkstra.

    More than 8 jobs spill into a second block-diagonal call; "ties" weights are
    small integer multiples of the edge lengths (many equal paths on grids). A keyed
    job's variance is part of what its key names; a plain job's is summed afresh.
    """
    g = world(spec).graph
    kernel = TreeKernel(g)
    rng = np.random.default_rng(seed)
    jobs: list[TreeJob] = []
    for i, (outbound, keyed, var_kind, kind) in enumerate(specs):
        if kind == "random":
            w = rng.uniform(0.5, 1.5, g.n_edges) * g.length_m
        else:
            w = rng.integers(1, 3, g.n_edges) * g.length_m
        var: FloatArray | None = None
        if var_kind != "none":
            var = rng.uniform(0.0, 1e4, g.n_edges)
        jobs.append(TreeJob(w, var, outbound, ("job", i, var_kind) if keyed else None))
    if repeat:  # the same keyed content again, both directions: cache hits inside a call
        jobs += [job._replace(outbound=not job.outbound) for job in jobs[:3]] + jobs[:2]
    kernel.prefetch([(j.weights, j.outbound, j.key) for j in jobs[::2]])
    trees = kernel.trees(jobs)
    assert len(trees) == len(jobs)
    for tree, (w, var, outbound, _, _, _) in zip(trees, jobs, strict=True):
        assert_tree_is(tree, g, w, var, outbound)
        single = TreeKernel(g).tree(np.array(w), None if var is None else np.array(var),
                                    outbound=outbound)  # no key: no cache, no batch
        np.testing.assert_array_equal(tree.variance, single.variance)
        np.testing.assert_array_equal(tree.parent_edge, single.parent_edge)
        dist, pred = kernel.distances(w, outbound=outbound)
        np.testing.assert_array_equal(dist, single.dist)
        np.testing.assert_array_equal(pred, single.parent)
        for array in (tree.dist, tree.parent, tree.parent_edge, tree.variance):
            assert not array.flags.writeable  # shared with the cache: handed out read-only


@pytest.mark.parametrize("spec", [RANDOM, GRID, ONE_WAY])
def test_cached_trees_follow_their_keys(spec: str) -> None:
    """Keyed trees are cached by key: a new key (changed weights) gets its own tree; old
    keys still get theirs, also after eviction from the cache."""
    g = world(spec).graph
    kernel = TreeKernel(g)
    rng = np.random.default_rng(11)
    arrays = [rng.uniform(0.5, 1.5, g.n_edges) * g.length_m for _ in range(20)]
    var = rng.uniform(0, 100, g.n_edges)
    for outbound in (True, False):
        for i, w in enumerate(arrays):  # changed weights under a new key: a fresh tree each
            assert_tree_is(kernel.tree(w, var, outbound=outbound, key=i), g, w, var, outbound)
        assert len(kernel.cache) <= 2 * kernel.cache.size
        kernel.prefetch([(w, outbound, i) for i, w in enumerate(arrays[:10])])  # evicts
        for i, w in enumerate(arrays):
            assert_tree_is(kernel.tree(w, var, outbound=outbound, key=i), g, w, var, outbound)
    # The same weights without a key, with another variance: the sums follow it.
    other = var * 3.0 + 1.0
    assert_tree_is(kernel.tree(arrays[0], other, outbound=True), g, arrays[0], other, True)


def test_refrozen_array_gets_a_fresh_tree() -> None:
    """Issue 15's stale-tree case: an array frozen, thawed, changed in place and frozen
    again gets the tree of its new content (an identity-keyed memo served the old one).
    On the line 0-1-2-3 with the base at 1, weights 1, 2, 3 then 5, 10, 15 (x5)."""
    g = Graph.from_edges(np.array([0.0, 1.0, 2.0, 3.0]), np.zeros(4),
                         np.array([0, 1, 1, 2, 2, 3]), np.array([1, 0, 2, 1, 3, 2]),
                         min_nodes=2)
    kernel = TreeKernel(g)
    base = g.base
    w = np.ones(g.n_edges)
    w.setflags(write=False)
    first = kernel.tree(w, outbound=True)
    w.setflags(write=True)
    w *= 5.0
    w.setflags(write=False)
    second = kernel.tree(w, outbound=True)
    expected, _ = ref_tree(g, w, True)
    np.testing.assert_array_equal(second.dist, expected)
    assert second.dist[base] == 0.0 and set(second.dist.tolist()) == {0.0, 5.0, 10.0}
    assert set(first.dist.tolist()) == {0.0, 1.0, 2.0}
    # Under a key, the key (not the array) says when the content changed.
    kernel.tree(w, outbound=True, key="v1")
    w.setflags(write=True)
    w *= 2.0
    assert kernel.tree(w, outbound=True, key="v1").dist.max() == 10.0  # the caller's key
    np.testing.assert_array_equal(kernel.tree(w, outbound=True, key="v2").dist,
                                  ref_tree(g, w, True)[0])


def test_belief_tree_key_changes_with_every_update_and_copy() -> None:
    """A belief's tree key changes on update, differs between beliefs and copies, and
    trees through it never serve old moments for new ones."""
    import copy

    w = world(RANDOM)
    g = w.graph
    a = make_belief("paper", g, np.random.default_rng(3))
    b = make_belief("paper", g, np.random.default_rng(3))
    config = Configuration(0.5, 4.0, 90.0)
    assert a.tree_key(config) != b.tree_key(config)
    c = copy.deepcopy(a)
    assert c.tree_key(config) != a.tree_key(config)
    before = a.tree_key(config)
    a.update(config, [0, 1], [100.0, 200.0])
    assert a.tree_key(config) != before
    assert a.tree_key(config) == a.tree_key(Configuration(0.5, 4.0, 90.0))


def test_configurations_of_one_bucket_share_trees(monkeypatch: pytest.MonkeyPatch) -> None:
    """A bucket belief keys trees by bucket: two configurations of one bucket cost one pair
    of trees, equal to the plain trees of each; a belief whose ``moments_for`` depends on
    more than the bucket keeps configuration keys."""
    w = world(RANDOM)
    g = w.graph
    belief = make_belief("paper", g, np.random.default_rng(3))
    a, b = Configuration(0.5, 4.0, 90.0), Configuration(0.52, 4.1, 92.0)
    assert bucket_of(a) == bucket_of(b) and a != b
    assert belief.tree_key(a) == belief.tree_key(b)
    counter = CountCalls(_kernel.dijkstra)
    monkeypatch.setattr(_kernel, "dijkstra", counter)
    kernel = TreeKernel(g)
    first = kernel.trees(trip_jobs(belief, a))
    calls = counter.calls
    second = kernel.trees(trip_jobs(belief, b))
    assert counter.calls == calls  # served from the cache
    for tree, ref_weights, outbound in ((second[0], belief.moments_for(b)[0], True),
                                        (second[1], belief.moments_for(b.empty())[0], False)):
        assert np.array_equal(tree.dist, ref_tree(g, ref_weights, outbound)[0])
    assert np.array_equal(first[0].dist, second[0].dist)

    class PerConfiguration(type(belief)):  # type: ignore[misc]
        def moments_for(self, config: Configuration) -> tuple[FloatArray, FloatArray]:
            mu, var = super().moments_for(config)
            return mu * (1.0 + config.payload_kg), var

    other = make_belief("paper", g, np.random.default_rng(3))
    other.__class__ = PerConfiguration
    assert other.tree_key(a) != other.tree_key(b)


def test_prefetch_is_one_block_diagonal_call(monkeypatch: pytest.MonkeyPatch) -> None:
    """On a 200-node map 4 (and up to 8) keyed trees cost one scipy call, the trees
    asked for afterwards none; 9 trees take two calls; unkeyed jobs are not prefetched."""
    g = world(RANDOM).graph
    counter = CountCalls(_kernel.dijkstra)
    monkeypatch.setattr(_kernel, "dijkstra", counter)
    rng = np.random.default_rng(5)
    for count, calls in ((4, 1), (8, 1), (9, 2)):
        kernel = TreeKernel(g, engine="python")  # the reference's scipy calls
        jobs = [(rng.uniform(0.5, 1.5, g.n_edges) * g.length_m, bool(i % 2), i)
                for i in range(count)]
        counter.calls = 0
        kernel.prefetch(jobs)
        assert counter.calls == calls
        trees = kernel.trees([TreeJob(wt, None, o, key) for wt, o, key in jobs[-8:]])
        assert counter.calls == calls
        for tree, (wt, o, _) in zip(trees, jobs[-8:], strict=True):
            assert_tree_is(tree, g, wt, None, o)
        kernel.prefetch([(wt, o, None) for wt, o, _ in jobs])
        assert counter.calls == calls


def test_belief_moment_trees_follow_updates() -> None:
    """The belief's read-only moment arrays are replaced on update, and the kernel's
    memo never serves the tree of the old moments for the new ones."""
    w = world(RANDOM)
    g = w.graph
    kernel = TreeKernel(g)
    belief = make_belief("paper", g, np.random.default_rng(3))
    rng = np.random.default_rng(4)
    configs = random_configurations(rng, 6)
    for step in range(30):
        config = configs[step % len(configs)]
        lm, lv, em, ev = belief.trip_moments(config)
        out, back = kernel.trees([(lm, lv, True), (em, ev, False)])
        assert_tree_is(out, g, lm, lv, True)
        assert_tree_is(back, g, em, ev, False)
        path = out.edges_to(int(g.destinations[step]))
        belief.update(config, path, w.true_energy(config)[path])


# --- 2. edge coverage from the trees -------------------------------------------------


class CountCalls:
    """Wraps a function and counts its calls."""

    def __init__(self, func: Callable[..., np.ndarray]) -> None:
        self.func, self.calls = func, 0

    def __call__(self, *args: object, **kwargs: object) -> np.ndarray:
        self.calls += 1
        return self.func(*args, **kwargs)


def coverage_three_ways(w: World, config: Configuration, target_seed: int | None = None
                        ) -> int:
    """Tree path (read-only energies), Dijkstra path (writable) and brute force agree.

    The targets are the truly reachable destinations, or (``target_seed``) a few random
    nodes: reachable sets are nearly closed under tree ancestors, so a few scattered
    targets are what tells "targets and all their ancestors" from "targets and a few".
    Returns the number of reachability-Dijkstra calls the tree path made.
    """
    g = w.graph
    loaded, empty = w.true_energies(config)
    chosen = None
    if target_seed is not None:
        chosen = np.zeros(g.n_nodes, dtype=bool)
        chosen[np.random.default_rng(target_seed).choice(g.destinations, 4, replace=False)] = True
    reachable_bf, edges_bf, smallest_gap = brute_optimal_edges(g, loaded, empty, w.budget_j,
                                                               chosen)
    assume(smallest_gap > 1e-6)  # no near-tie between the tolerances compared
    results = {}
    for name, (lw, ew) in {"dijkstra": (np.array(loaded), np.array(empty)),
                           "trees": (np.array(loaded), np.array(empty))}.items():
        kernel = TreeKernel(g, engine="python")  # the reference's two paths
        counter = CountCalls(kernel.reach_within)
        kernel.reach_within = counter  # type: ignore[method-assign]
        mask, out, back = truly_reachable(kernel, lw, ew, w.budget_j)
        targets = mask if chosen is None else chosen
        trees = None
        if name == "trees":
            trees = tuple(kernel.trees([(lw, None, True), (ew, None, False)]))
        edges = optimal_edges(kernel, lw, ew, targets, out, back, k.TIE_RTOL,
                              trees=trees)  # type: ignore[arg-type]
        results[name] = (mask, edges, counter.calls)
    mask_d, edges_d, calls_d = results["dijkstra"]
    mask_t, edges_t, calls_t = results["trees"]
    if mask_d.any():
        assert calls_d == 2  # no trees handed in: the plain fallback
    np.testing.assert_array_equal(mask_t, mask_d)
    np.testing.assert_array_equal(mask_d, reachable_bf)
    np.testing.assert_array_equal(edges_t, edges_d)
    np.testing.assert_array_equal(edges_d, edges_bf)
    assert edges_bf.any()
    if native_available():  # the native engine's one call gives the same set
        kernel = TreeKernel(g, engine="native")
        mask, out, back = truly_reachable(kernel, loaded, empty, w.budget_j)
        np.testing.assert_array_equal(optimal_edges(
            kernel, loaded, empty, mask if chosen is None else chosen, out, back,
            k.TIE_RTOL), edges_bf)
    return calls_t


@settings(max_examples=20, deadline=None)
@given(payload=st.floats(0.0, 1.0), speed=st.floats(1.0, 10.0), direction=st.floats(0, 359.9),
       target_seed=st.one_of(st.none(), st.integers(0, 2**32 - 1)),
       spec=st.sampled_from([RANDOM, ONE_WAY]))
def test_coverage_on_tie_free_random_map(payload: float, speed: float, direction: float,
                                         target_seed: int | None, spec: str) -> None:
    """Windy air on the random maps has no ties: the pointer-jumping path is taken."""
    w = world(spec)
    assert coverage_three_ways(w, Configuration(payload, speed, direction), target_seed) == 0


@settings(max_examples=10, deadline=None)
@given(payload=st.floats(0.0, 1.0), direction=st.floats(0, 359.9),
       spec=st.sampled_from([GRID, SMALL_GRID]),
       target_seed=st.one_of(st.none(), st.integers(0, 2**32 - 1)))
def test_coverage_on_calm_grid_with_ties(payload: float, direction: float, spec: str,
                                         target_seed: int | None) -> None:
    """Calm air on a uniform grid: many equal walks, the Dijkstra fallback runs and the
    edge set is the union over all optimal walks (the brute force)."""
    w = world(spec)
    config = Configuration(payload, 0.0, direction)
    loaded, _ = w.true_energies(config)
    assert len(np.unique(loaded)) == 1  # every edge costs the same: ties everywhere
    assert coverage_three_ways(w, config, target_seed) == 2  # ties: the Dijkstra fallback


def test_coverage_tie_free_edges_are_tree_edges() -> None:
    """On the tie-free map the optimal edges of each leg are exactly tree edges into
    ancestors of reachable destinations (what the shortcut computes), by a Python walk."""
    w = world(RANDOM)
    g = w.graph
    config = Configuration(0.7, 6.0, 123.0)
    loaded, empty = w.true_energies(config)
    mask, out, back = truly_reachable(w.kernel, loaded, empty, w.budget_j)
    trees = tuple(w.kernel.trees([(loaded, None, True), (empty, None, False)]))
    edges = optimal_edges(w.kernel, loaded, empty, mask, out, back, k.TIE_RTOL,
                          trees=trees)  # type: ignore[arg-type]
    out_tree = TreeKernel(g).tree(np.array(loaded), outbound=True)
    back_tree = TreeKernel(g).tree(np.array(empty), outbound=False)
    expected = np.zeros(g.n_edges, dtype=bool)
    for t in np.flatnonzero(mask).tolist():
        expected[out_tree.edges_to(t)] = True
        expected[back_tree.edges_to(t)] = True
    np.testing.assert_array_equal(edges, expected)


# --- 3. probabilities -----------------------------------------------------------------

# trip_probability is scipy's ndtr on a scalar: the tolerance only absorbs the
# conftest reference's math.erf.
REL_TOL = 1e-13


@settings(max_examples=300, deadline=None)
@given(mean=st.floats(0.0, 5e4), var=st.one_of(st.just(0.0), st.floats(1e-6, 1e8)),
       budget=st.floats(1.0, 3e4), alpha=st.floats(0.0, 0.5), phi=st.floats(0.0, 1.0))
def test_trip_probability_equals_success_probability(mean: float, var: float, budget: float,
                                                     alpha: float, phi: float) -> None:
    """``trip_probability`` (one Python float) against ``success_probability``
    on arrays (scipy ``ndtr``) and the conftest reference; zero variance is a step."""
    fast = trip_probability(mean, var, budget, alpha)
    plain = float(success_probability(np.array([mean]), np.array([var]), budget, alpha)[0])
    assert isinstance(fast, float)
    assert fast == pytest.approx(plain, rel=REL_TOL, abs=1e-300)
    assert fast == pytest.approx(ref_probability(mean, var, budget, alpha), rel=1e-12, abs=1e-15)
    if var == 0.0:
        assert fast == plain == (1.0 if mean <= (1.0 + alpha) * budget else 0.0)
    if abs(plain - phi) > REL_TOL * plain:
        assert (fast >= phi) == (plain >= phi)
    # The float overload of success_probability is the same shortcut.
    assert float(success_probability(mean, var, budget, alpha)) == fast


def test_trip_probability_is_bitwise_scipy_ndtr() -> None:
    z = np.linspace(-8.0, 8.0, 2001)
    budget, var = 1e4, 4.0e6
    mean = budget - z * math.sqrt(var)
    plain = success_probability(mean, np.full(len(z), var), budget)
    fast = np.array([trip_probability(float(m), var, budget) for m in mean])
    np.testing.assert_array_equal(fast, plain)


phi_st = st.one_of(st.floats(0.0, 1.0, exclude_min=True, exclude_max=True),
                   st.sampled_from([5e-324, 1e-320, 1e-300, 1e-12, 0.05, 0.5, 0.95, 0.999,
                                    1 - 1e-9, 1 - 1e-11, 1 - 1e-13, 1 - 2**-53]))


@settings(max_examples=200, deadline=None)
@given(phi=phi_st, seed=st.integers(0, 2**32 - 1), budget=st.floats(100.0, 3e4))
def test_probability_mask_equals_threshold(phi: float, seed: int, budget: float) -> None:
    """``_probability_at_least`` (``Phi`` only near ``Phi^-1(phi)``) equals
    ``success_probability >= phi``, with points placed on and around the threshold,
    zero variance and unreached (infinite) means; also for ``phi`` next to 1 or
    subnormal, where one double ``phi`` is ``Phi`` of a wide band of ``z``."""
    rng = np.random.default_rng(seed)
    m = 400
    var = rng.choice([0.0, 1.0, 1e2, 1e6, 1e8], m) * rng.uniform(0.0, 1.0, m)
    var[:20] = 0.0
    t = float(ndtri(phi))
    offsets = np.concatenate([np.zeros(60), rng.choice([-1, 1], 140) * 10.0 ** rng.uniform(
        -17, -3, 140), rng.normal(0, 3, m - 200)])
    sd = np.sqrt(var)
    mean = budget - (t + offsets) * sd
    mean[:20] = budget + rng.choice([-1.0, 0.0, 1.0], 20) * rng.uniform(0, 10, 20)
    mean[20:25] = np.inf
    mean = np.where(np.isfinite(mean), np.maximum(mean, 0.0), mean)
    plain = success_probability(mean, var, budget) >= phi
    fast = probability_at_least(mean, var, budget, phi)
    np.testing.assert_array_equal(fast, plain)
    with np.errstate(divide="ignore", invalid="ignore"):
        exact = np.where(var > 0, ndtr((budget - mean) / sd) >= phi, mean <= budget)
    np.testing.assert_array_equal(fast, exact)


@settings(max_examples=25, deadline=None)
@given(phi=st.one_of(st.sampled_from([0.0, 1.0, 0.5, 0.95]), st.floats(0.0, 1.0)),
       factor=st.floats(0.3, 1.5), seed=st.integers(0, 3))
def test_probabilistic_reachable_equals_threshold(phi: float, factor: float, seed: int) -> None:
    """The learned set from belief trees equals ``success_probability >= phi`` on the
    trip moments, without the base; known (zero-variance) edges included."""
    w = world(RANDOM)
    g = w.graph
    result = simulate(w, SimulationSettings(requests=40, seed=seed))
    belief = result.belief
    config = random_configurations(np.random.default_rng(seed), 1)[0]
    lm, lv, em, ev = belief.trip_moments(config)
    out, back = w.kernel.trees([(lm, lv, True), (em, ev, False)])
    budget = w.budget_j * factor
    mask = probabilistic_reachable(out, back, budget, phi)
    expected = success_probability(out.dist + back.dist, out.variance + back.variance,
                                   budget) >= phi
    expected[g.base] = False
    np.testing.assert_array_equal(mask, expected)


# --- 4. trip moments -------------------------------------------------------------------


def ref_moments(belief: Belief, measurements: list[tuple[Configuration, IntArray, FloatArray]],
                bucket: int) -> tuple[FloatArray, FloatArray]:
    """The blend of DESIGN §5 written out from the raw measurements."""
    g = belief.graph
    length = g.length_m
    scale = k.PRIOR_K_J_PER_M * length
    prior_mu = belief.prior_ratio[bucket] * scale
    prior_sigma = k.PRIOR_SIGMA_FACTOR * scale
    n = sum(len(e) for _, e, _ in measurements)
    if n >= belief.min_measurements:
        rows, ys = [], []
        for config, edges, energy in measurements:
            rows.append(basis(config.payload_kg, config.wind_speed, config.wind_direction_deg,
                              g.heading_deg[edges]))
            ys.append(energy / length[edges])
        x, y = np.concatenate(rows), np.concatenate(ys)
        coef = np.linalg.solve(x.T @ x + belief.ridge * np.eye(x.shape[1]), x.T @ y)
        sigma_per_m = math.sqrt(float(np.sum((y - x @ coef) ** 2)) / n)
        flown = np.unique(np.concatenate([e for _, e, _ in measurements]))
        near = np.hypot(g.mid_x[:, None] - g.mid_x[flown], g.mid_y[:, None] - g.mid_y[flown])
        wgt = np.minimum(1.0, belief.c1 * np.exp(-belief.c2 * near.min(axis=1)))
        p, rest = divmod(bucket, 25)
        s, d = divmod(rest, 5)
        per_m = basis(k.BUCKET_PAYLOADS_KG[p], k.BUCKET_WIND_SPEEDS[s],
                      k.BUCKET_DIRECTIONS_DEG[d], g.heading_deg) @ coef
        if belief.name == "residual":
            per_m = per_m + belief.residual_field()  # type: ignore[attr-defined]
        mu = (1 - wgt) * prior_mu + wgt * per_m * length
        sigma = (1 - wgt) * prior_sigma + wgt * sigma_per_m * length
    else:
        mu, sigma = prior_mu, prior_sigma
    var = sigma * sigma
    sums, counts = np.zeros(g.n_edges), np.zeros(g.n_edges)
    for config, edges, energy in measurements:
        if bucket_of(config) == bucket:
            np.add.at(sums, edges, energy)
            np.add.at(counts, edges, 1)
    known = counts > 0
    mu = np.where(known, sums / np.maximum(counts, 1), mu)
    var = np.where(known, 0.0, var)
    return np.maximum(mu, k.MIN_WEIGHT_PER_M * length), var


def basis(load: float, speed: float, direction: float, heading: FloatArray) -> FloatArray:
    cos_d = np.cos(np.radians(direction + 180.0) - np.radians(heading))
    one = np.ones_like(cos_d)
    return np.column_stack([one, load * one, speed**2 * one, load * speed**2 * one,
                            speed * cos_d, load * speed * cos_d])


@pytest.mark.parametrize("name", ["paper", "residual"])
def test_trip_moments_equal_moments_for_and_formula(name: str) -> None:
    """``trip_moments`` (both buckets filled together, cached per configuration object and
    version) equals ``moments_for(config)`` + ``moments_for(config.empty())`` on a twin
    belief asked in the other order, and the blend formula; before and after the
    regression switches on, and again after each update for the same objects."""
    w = world(RANDOM)
    g = w.graph
    a = make_belief(name, g, np.random.default_rng(21))
    b = make_belief(name, g, np.random.default_rng(21))
    rng = np.random.default_rng(22)
    edge_configs = [Configuration(0.0, 0.0, 0.0), Configuration(1.0, 10.0, 359.99),
                    Configuration(1 / 6, 1.25, 36.0), Configuration(0.5, 5.0, 180.0)]
    configs = edge_configs + random_configurations(rng, 8)
    measurements: list[tuple[Configuration, IntArray, FloatArray]] = []
    for step in range(14):
        if step:
            for _ in range(2 if step < 3 else 3):
                config = random_configurations(rng, 1)[0]
                edges = rng.choice(g.n_edges, int(rng.integers(1, 6)), replace=False)
                energy = w.true_energy(config)[edges]
                measurements.append((config, edges, energy))
                a.update(config, edges, energy)
                b.update(config, edges, energy)
        for config in configs[step % 3::3]:
            fast = a.trip_moments(config)
            again = a.trip_moments(config)
            assert all(x is y for x, y in zip(fast, again, strict=True))
            plain = (*b.moments_for(config), *b.moments_for(config.empty()))
            own = (*a.moments_for(config), *a.moments_for(config.empty()))
            assert bucket_of(config.empty()) == bucket_of(config) % 25
            for f, p, o in zip(fast, plain, own, strict=True):
                np.testing.assert_array_equal(f, p)
                np.testing.assert_array_equal(f, o)
                assert not f.flags.writeable
            for leg, bucket in ((0, bucket_of(config)), (2, bucket_of(config.empty()))):
                mu, var = ref_moments(a, measurements, bucket)
                np.testing.assert_allclose(fast[leg], mu, rtol=1e-9, atol=1e-9)
                np.testing.assert_allclose(fast[leg + 1], var, rtol=1e-7, atol=1e-6)
    assert a.regression_active


@pytest.mark.parametrize("name", ["paper", "residual"])
def test_trip_moments_after_reload_equal_original(name: str, tmp_path: Path) -> None:
    """A reloaded belief (fresh caches, restored arrays) gives the same trip moments."""
    w = world(RANDOM)
    result = simulate(w, SimulationSettings(requests=60, seed=2, belief=name))
    path = tmp_path / "belief.npz"
    save_belief(result.belief, path, map_fingerprint=w.fingerprint, spec=w.spec)
    loaded = load_belief(path, w.graph, map_fingerprint=w.fingerprint)
    for config in random_configurations(np.random.default_rng(6), 5):
        for x, y in zip(result.belief.trip_moments(config), loaded.trip_moments(config),
                        strict=True):
            np.testing.assert_array_equal(y, x)


# --- 5. the simulator ------------------------------------------------------------------


class NoPrefetchFrontier(Frontier):
    plans_on_mean_trees = False


class NoPrefetchShortestPath(ShortestPath):
    plans_on_mean_trees = False


@pytest.mark.parametrize(("spec", "strategy", "plain", "belief"), [
    (RANDOM, Frontier, NoPrefetchFrontier, "paper"),
    (GRID, ShortestPath, NoPrefetchShortestPath, "residual"),
])
def test_sim_rows_equal_without_next_request_prefetch(spec: str, strategy: type[Strategy],
                                                      plain: type[Strategy], belief: str,
                                                      monkeypatch: pytest.MonkeyPatch
                                                      ) -> None:
    """``plans_on_mean_trees`` switches the next request's tree prefetch off: same rows."""
    w = world(spec).with_engine("python")  # counts the reference's scipy calls
    settings_ = SimulationSettings(requests=150, seed=8, belief=belief)
    counter = CountCalls(_kernel.dijkstra)
    monkeypatch.setattr(_kernel, "dijkstra", counter)
    with_prefetch = simulate(w, settings_, strategy=strategy()).rows
    calls_with, counter.calls = counter.calls, 0
    without = simulate(w, settings_, strategy=plain()).rows
    assert calls_with < counter.calls  # the switch does change what the kernel runs
    pd.testing.assert_frame_equal(with_prefetch, without, check_exact=True)
    assert with_prefetch["accepted"].any() and (~with_prefetch["accepted"]).any()


def plain_rows(w: World, settings_: SimulationSettings) -> pd.DataFrame:
    """The simulator's loop written out: decide, fly on ``world.true_energy``, update, and
    metrics from trees of copied (writable) arrays on a kernel of its own."""
    g = w.graph
    strategy = make_strategy(settings_.strategy)
    streams = run_streams(w.seed, settings_.seed)
    requests = draw_requests(w, streams.requests, settings_.requests)
    belief = make_belief(settings_.belief, g, streams.prior)
    ctx = PlanningContext(g, TreeKernel(g), belief, w.budget_j, settings_.params,
                          truth=w.true_energy if strategy.needs_truth else None)
    eval_kernel = TreeKernel(g)
    flown = np.zeros(g.n_edges, dtype=bool)
    rows = []
    for i, req in enumerate(requests):
        decision = strategy.decide(req, ctx, streams.strategy)
        loaded, empty = w.true_energy(req.config), w.true_energy(req.config.empty())
        true_energy, success = math.nan, None
        if decision.accepted:
            assert decision.trip is not None
            out_e = list(decision.trip.outbound_edges)
            back_e = list(decision.trip.return_edges)
            true_energy = float(loaded[out_e].sum() + empty[back_e].sum())
            success = true_energy <= w.budget_j
            belief.update(req.config, out_e, loaded[out_e])
            belief.update(req.config.empty(), back_e, empty[back_e])
            flown[out_e] = True
            flown[back_e] = True
        # Truth: plain trees, the Dijkstra fallback for ties (writable arrays).
        out_d, _ = ref_tree(g, loaded, True)
        back_d, _ = ref_tree(g, empty, False)
        truth = out_d + back_d <= w.budget_j
        truth[g.base] = False
        optimal = optimal_edges(eval_kernel, np.array(loaded), np.array(empty), truth, out_d,
                                back_d, k.TIE_RTOL)
        # Learned set: plain trees of the belief's moments, variance by a Python walk.
        lm, lv = (np.array(a) for a in belief.moments_for(req.config))
        em, ev = (np.array(a) for a in belief.moments_for(req.config.empty()))
        od, op = ref_tree(g, lm, True)
        bd, bp = ref_tree(g, em, False)
        mean = od + bd
        var = ref_path_variance(g, op, od, lv, True) + ref_path_variance(g, bp, bd, ev, False)
        learned = success_probability(mean, var, w.budget_j) >= settings_.phi
        learned[g.base] = False
        hit, n_true, n_learned = (int(np.count_nonzero(m)) for m in
                                  (learned & truth, truth, learned))
        n_opt = int(np.count_nonzero(optimal))
        rows.append((i, req.destination, decision.accepted, decision.trip_kind,
                     decision.predicted_energy_j, decision.decision_probability,
                     decision.success_probability, true_energy, success,
                     hit / n_true if n_true else 1.0, hit / n_learned if n_learned else 1.0,
                     int(np.count_nonzero(optimal & flown)) / n_opt if n_opt else 1.0))
    return pd.DataFrame(rows, columns=[
        "request", "destination", "accepted", "trip_kind", "predicted_energy_j",
        "decision_probability", "success_probability", "true_energy_j", "success", "recall",
        "precision", "edge_coverage"])


@pytest.mark.parametrize(("spec", "strategy", "belief", "requests"), [
    (RANDOM, "frontier", "paper", 100),
    (GRID, "shortest-path", "residual", 100),
    (RANDOM, "optimal", "paper", 50),
    (ONE_WAY, "frontier", "residual", 60),
])
def test_sim_rows_equal_plain_loop(spec: str, strategy: str, belief: str, requests: int) -> None:
    """Evaluation after every request: the simulator's rows (shared true energies, batched
    and memoised trees, next-request prefetch, tree-based coverage) equal the plain loop."""
    w = world(spec)
    settings_ = SimulationSettings(strategy=strategy, belief=belief, requests=requests, seed=3)
    fast = simulate(w, settings_).rows
    plain = plain_rows(w, settings_)
    for column in plain.columns:
        got, want = map(_cells, (fast[column].tolist(), plain[column].tolist()))
        bad = [i for i, (x, y) in enumerate(zip(got, want, strict=True)) if x != y]
        assert not bad, (column, bad[:5], [(got[i], want[i]) for i in bad[:3]])
    assert fast["accepted"].sum() > 5


def _cells(values: list[object]) -> list[object]:
    """Missing values (None, NaN, pd.NA) as one marker, so rows compare with ``==``."""
    return ["missing" if v is None or v is pd.NA or (isinstance(v, float) and v != v) else v
            for v in values]


# --- 6. bounded trees (issue 10) -------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(spec=st.sampled_from([RANDOM, GRID, SMALL_GRID, ONE_WAY]), seed=st.integers(0, 2**32 - 1),
       share=st.floats(0.0, 1.2), outbound=st.booleans(), on_a_node=st.booleans(),
       kind=st.sampled_from(["random", "ties"]))
def test_bounded_tree_equals_the_whole_tree_within_its_limit(
        spec: str, seed: int, share: float, outbound: bool, on_a_node: bool, kind: str) -> None:
    """Dijkstra stopped at ``limit`` gives, for every node within it, the distance, parent,
    parent edge and variance sum of the whole tree (ties included: "ties" weights are
    integer multiples of the lengths); nodes beyond are unreached. A limit exactly on a
    node's distance keeps that node."""
    g = world(spec).graph
    rng = np.random.default_rng(seed)
    if kind == "random":
        w = rng.uniform(0.5, 1.5, g.n_edges) * g.length_m
    else:
        w = rng.integers(1, 3, g.n_edges) * g.length_m
    var = rng.uniform(0.0, 1e4, g.n_edges)
    whole = TreeKernel(g, bounded=False).tree(w, var, outbound=outbound, limit=1.0)
    limit = share * float(np.max(whole.dist))
    if on_a_node:
        limit = float(whole.dist[rng.integers(g.n_nodes)])
    bounded = TreeKernel(g, bounded=True).tree(w, var, outbound=outbound, limit=limit)
    inside = whole.dist <= limit
    assert bounded.limit == limit and np.isinf(whole.limit)
    np.testing.assert_array_equal(bounded.dist[inside], whole.dist[inside])
    np.testing.assert_array_equal(bounded.parent[inside], whole.parent[inside])
    np.testing.assert_array_equal(bounded.parent_edge[inside], whole.parent_edge[inside])
    np.testing.assert_array_equal(bounded.variance[inside], whole.variance[inside])
    assert np.all(np.isinf(bounded.dist[~inside])) and np.all(bounded.parent[~inside] < 0)
    assert [bounded.reaches(v) for v in range(g.n_nodes)] == inside.tolist()
    for v in np.flatnonzero(inside)[:5].tolist():
        assert bounded.edges_to(v) == whole.edges_to(v)


def test_cached_bounded_tree_serves_only_limits_within_its_own() -> None:
    """A tree cached at limit L serves asks up to L; a farther ask is solved again."""
    g = world(RANDOM).graph
    kernel = TreeKernel(g, bounded=True)
    w = np.random.default_rng(3).uniform(0.5, 1.5, g.n_edges) * g.length_m
    near = kernel.tree(w, outbound=True, key="w", limit=300.0)
    assert kernel.tree(w, outbound=True, key="w", limit=200.0) .dist is near.dist
    far = kernel.tree(w, outbound=True, key="w", limit=900.0)
    assert far.dist is not near.dist
    assert np.isinf(near.dist).sum() > np.isinf(far.dist).sum()
    assert kernel.tree(w, outbound=True, key="w", limit=500.0).dist is far.dist


PREDICTION_COLUMNS = ["predicted_energy_j", "decision_probability", "success_probability"]


@pytest.mark.parametrize(("spec", "strategy", "belief", "phi", "alpha", "eval_every"), [
    (RANDOM, "frontier", "paper", 0.95, 0.1, 0),
    (RANDOM, "frontier", "residual", 0.6, 0.0, 7),
    (GRID, "shortest-path", "paper", 0.8, 0.05, 0),
    (ONE_WAY, "frontier", "paper", 0.5, 0.0, 0),
    (RANDOM, "frontier", "paper", 0.3, 0.0, 0),  # phi < 0.5: the trees are not bounded
])
def test_bounded_kernel_gives_today_s_rows(spec: str, strategy: str, belief: str, phi: float,
                                           alpha: float, eval_every: int) -> None:
    """A whole run on bounded trees equals the run on whole trees: decisions, trips (their
    true energies), successes and every metric. Only a rejected trip beyond the bound
    records its prediction as ``inf`` and its probabilities as 0."""
    import dataclasses

    w = world(spec)
    settings_ = SimulationSettings(strategy=strategy, belief=belief, requests=150, seed=4,
                                   phi=phi, alpha=alpha, eval_every=eval_every)
    runs = {bounded: simulate(dataclasses.replace(w, kernel=TreeKernel(w.graph, bounded=bounded)),
                              settings_).rows for bounded in (True, False)}
    fast, plain = runs[True], runs[False]
    regional = TreeKernel(w.graph, bounded=True)
    assert regional.regions is not None
    regional.regions.MIN_NODES = 16  # regions that must grow during the run
    grown = simulate(dataclasses.replace(w, kernel=regional), settings_).rows
    pd.testing.assert_frame_equal(grown, fast, check_exact=True)
    same = [c for c in plain.columns if c not in PREDICTION_COLUMNS]
    pd.testing.assert_frame_equal(fast[same], plain[same], check_exact=True)
    beyond = np.isinf(fast["predicted_energy_j"].to_numpy())
    assert not fast["accepted"][beyond].any()
    pd.testing.assert_frame_equal(fast[~beyond], plain[~beyond], check_exact=True)
    assert (fast.loc[beyond, "decision_probability"] == 0.0).all()
    assert (plain.loc[beyond, "decision_probability"] < 0.5).all()
    if phi >= 0.5 and spec != GRID:
        assert beyond.any()  # the bound did cut something
    if phi < 0.5:
        assert not beyond.any()
    assert fast["accepted"].any()


@settings(max_examples=60, deadline=None)
@given(spec=st.sampled_from([RANDOM, GRID, SMALL_GRID, ONE_WAY]), seed=st.integers(0, 2**32 - 1),
       share=st.floats(0.0, 1.2), outbound=st.booleans(), first=st.integers(1, 64),
       kind=st.sampled_from(["random", "ties", "detour"]))
def test_region_tree_equals_scipy_on_the_whole_map(spec: str, seed: int, share: float,
                                                   outbound: bool, first: int,
                                                   kind: str) -> None:
    """A bounded tree solved on a region around the base (growing from ``first`` nodes)
    is bit for bit scipy's bounded run on the whole map: distances, predecessors (ties
    included), parent edges by the whole-map gather and variance sums by whole-map
    pointer jumping. "detour" weights make straight-line-near nodes expensive, so the
    region's check on edges leaving it must make it grow."""
    from dronerange.planning._kernel import CsrBuffers, solve_trees
    from dronerange.planning._region import RegionSolver
    from dronerange.planning.jumping import parent_edges, path_sums

    g = world(spec).graph
    rng = np.random.default_rng(seed)
    if kind == "random":
        w = rng.uniform(0.5, 1.5, g.n_edges) * g.length_m
    elif kind == "ties":
        w = rng.integers(1, 3, g.n_edges) * g.length_m
    else:  # cheap far away, dear near the base: Dijkstra's ball is not a disc
        r = np.hypot(g.mid_x - g.x[g.base], g.mid_y - g.y[g.base])
        w = g.length_m * np.where(r < np.quantile(r, 0.3), 20.0, 0.5)
    var = rng.uniform(0.0, 1e4, g.n_edges)
    buffers = CsrBuffers(g)
    whole = solve_trees(buffers, [(w, outbound)], g.base)[0]
    limit = share * float(np.max(whole.dist))
    plain = solve_trees(buffers, [(w, outbound)], g.base, limit)[0]
    solver = RegionSolver(g, buffers.reverse_order)
    solver.MIN_NODES = first
    solution, edge, local = solver.solve(w, outbound, limit)
    np.testing.assert_array_equal(solution.dist, plain.dist)
    np.testing.assert_array_equal(solution.pred32, plain.pred32)
    np.testing.assert_array_equal(solution.pred, plain.pred)
    np.testing.assert_array_equal(edge, parent_edges(g, plain.pred32, outbound))
    expected = path_sums([plain.pred32], [edge], [var], g.n_nodes)[0]
    np.testing.assert_array_equal(local.path_sums(var, g.n_nodes), expected)
    for array in (solution.dist, solution.pred, solution.pred32, edge):
        assert not array.flags.writeable


def test_region_grows_only_when_an_edge_leaves_it_within_the_limit() -> None:
    """The first region holds the bounded tree of a short limit; a longer limit makes it
    grow (and it stays grown); the largest region is the whole map."""
    from dronerange.planning._kernel import CsrBuffers
    from dronerange.planning._region import RegionSolver

    g = world(RANDOM).graph
    w = np.random.default_rng(8).uniform(0.5, 1.5, g.n_edges) * g.length_m
    buffers = CsrBuffers(g)
    solver = RegionSolver(g, buffers.reverse_order)
    solver.MIN_NODES = 16
    solver.solve(w, True, 1.0)  # the base only
    assert solver.size(True) == 16 and solver.grown == 0 and solver.size(False) == 0
    solver.solve(w, True, np.inf)
    assert solver.size(True) == g.n_nodes and solver.grown > 0
    grown = solver.grown
    solver.solve(w, True, 1.0)
    assert solver.size(True) == g.n_nodes and solver.grown == grown
    solver.solve(w, True, 1.0, "truth")  # a named region keeps a size of its own
    assert solver.size(True, "truth") == 16 and solver.size(True) == g.n_nodes
