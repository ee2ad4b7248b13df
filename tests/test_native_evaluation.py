"""The native evaluation (one compiled call per metric) against the Python reference.

``metrics_at``, ``learned_reachable``, ``truth_at`` and ``RunState.evaluate_panel`` on the
native engine compute trees, reachable sets, optimal edges and the score in Rust; here they
are compared with the Python engine bit for bit on learned beliefs of random, grid, one-way
and tie-heavy maps, for every kind of ``phi`` (the ``Phi`` shortcut, its edges, 0 and 1),
nodes whose ``z`` lies exactly on the threshold, and bounded trees. The boundary refuses bad
input with ``ValueError``; a hypothesis fuzz test checks it never crashes.
"""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _helpers import on_engine, one_way_world
from dronerange import constants as k
from dronerange.configuration import Configuration, random_configurations
from dronerange.evaluation import Metrics, learned_reachable, metrics_at, panel_metrics, truth_at
from dronerange.maps import World, load_world
from dronerange.planning import (
    decision_limit,
    near_threshold,
    probabilistic_reachable,
)
from dronerange.sim import SimulationSettings, simulate
from dronerange.sim.step import RunState

native = pytest.importorskip("dronerange_native")

PHIS = (0.0, 0.3, 0.5, 0.9, k.PHI, 1.0 - 1e-12, 1.0)


def learned_belief(world: World, belief: str, requests: int):
    """A belief after ``requests`` Frontier requests (regression active or not)."""
    run = simulate(on_engine(world, "python"), SimulationSettings(
        strategy="frontier", belief=belief, requests=requests, seed=3, eval_every=requests))
    return run.belief


WORLDS = {
    "random": lambda: load_world("random:n=150,seed=2"),
    "grid-ties": lambda: load_world("grid:n=7,seed=2"),
    "one-way": lambda: one_way_world("random:n=120", 5),
    "noise": lambda: load_world("grid:n=6,seed=3,physics=liu,noise=0.1"),
}


@pytest.mark.parametrize("name", sorted(WORLDS))
@pytest.mark.parametrize("belief", ["paper", "residual"])
@pytest.mark.parametrize("requests", [3, 40])
@pytest.mark.parametrize("bounded", [None, True])
def test_metrics_masks_and_truths_equal_the_reference(name, belief, requests, bounded):
    world = WORLDS[name]()
    b = learned_belief(world, belief, requests)
    py, nat = on_engine(world, "python", bounded), on_engine(world, "native", bounded)
    configs = random_configurations(np.random.default_rng(requests), 6)
    for config in configs:
        truth_py, truth_nat = truth_at(py, config), truth_at(nat, config)
        assert np.array_equal(truth_py.reachable, truth_nat.reachable)
        assert np.array_equal(truth_py.optimal_edges, truth_nat.optimal_edges)
        for phi in PHIS:
            assert np.array_equal(learned_reachable(py, b, config, phi),
                                  learned_reachable(nat, b, config, phi)), phi
            expected = metrics_at(py, b, config, phi)
            assert expected == metrics_at(nat, b, config, phi), phi
            # Bounded kernels evaluate through their cached trees; the one call, bounded:
            budget = py.budget_for(config)
            limits = (decision_limit(budget, phi) if bounded else np.inf,
                      max(budget, 0.0) if bounded else np.inf)
            assert expected == Metrics(*nat.kernel.native.metrics(
                b.trip_moments(config), py.true_energies(config), b.flown, budget, phi,
                near_threshold(phi), limits, k.TIE_RTOL)), phi
    truths = [truth_at(py, c) for c in configs]
    for phi in (0.5, k.PHI, 1.0):
        assert (panel_metrics(py, b, configs, truths, phi)
                == panel_metrics(nat, b, configs, truths, phi))


def test_nodes_exactly_on_the_threshold_take_phi_of_z():
    # phi = 0.5 puts t at 0: a budget equal to a node's mean trip puts its z at exactly 0,
    # inside the shortcut's margin, where Phi(0) = 0.5 >= phi decides (and 0.5 + 1 ulp fails).
    world = load_world("random:n=100,seed=4")
    b = learned_belief(world, "paper", 30)
    lm, lv, em, ev = b.trip_moments(Configuration(0.5, 4.0, 90.0))
    out, back = on_engine(world, "python").kernel.trees([(lm, lv, True), (em, ev, False)])
    node = int(np.flatnonzero((out.variance + back.variance) > 0)[7])
    budget = float(out.dist[node] + back.dist[node])
    compiled = on_engine(world, "native").kernel.native
    for phi in (0.5, float(np.nextafter(0.5, 1.0))):
        assert near_threshold(phi) is not None
        reference = probabilistic_reachable(out, back, budget, phi)
        mask = compiled.learned((lm, lv, em, ev), budget, phi, near_threshold(phi), np.inf)
        assert np.array_equal(reference, mask)
        assert bool(mask[node]) is (phi == 0.5)


def test_a_panel_evaluation_of_a_run_equals_the_reference():
    world = load_world("random:n=150,seed=6")
    rows = []
    for engine in ("python", "native"):
        run = RunState(on_engine(world, engine), belief="residual", seed=4, panel_size=5)
        for edges in ([0, 3], [5]):
            run.belief.update(Configuration(1.0, 3.0, 10.0), edges, np.full(len(edges), 900.0))
        rows.append([run.evaluate_panel(phi) for phi in (0.5, k.PHI, 1.0)])
    assert rows[0] == rows[1]


# --- the boundary ------------------------------------------------------------------------


def small():
    tail = np.array([0, 0, 1, 2], dtype=np.int64)
    head = np.array([1, 2, 2, 0], dtype=np.int64)
    return native.Kernel(3, tail, head)


def ndtr(z):
    from scipy.special import ndtr as phi_of
    return phi_of(z)


ONES, NODES = np.ones(4), np.ones(3, dtype=bool)
FLOWN = np.zeros(4, dtype=bool)


def metrics(moments=(ONES, ONES, ONES, ONES), loaded=ONES, flown=FLOWN, base=0, budget=3.0,
            phi=0.5, near=(0.0, 1e-6), limits=(np.inf, np.inf), rtol=1e-9):
    return small().metrics(moments, loaded, loaded, flown, base, budget, phi, near,
                           limits[0], limits[1], rtol, ndtr)


def test_the_metrics_of_a_triangle_by_hand():
    # Base 0, edges 0->1, 0->2, 1->2, 2->0, each 1 J with variance 1: trips to 1 cost
    # 1 + 2 = 3 (variance 3), to 2 cost 1 + 1 = 2 (variance 2). B = 2.5 reaches 2 only.
    assert metrics(budget=2.5) == (1.0, 1.0, 0.0)
    flown = np.array([False, True, False, True])  # the optimal walk to 2: 0->2, 2->0
    assert metrics(budget=2.5, flown=flown) == (1.0, 1.0, 1.0)
    # B = 3: both reachable; node 1 is known to P = Phi(0) = 0.5 >= phi: recall 1.
    assert metrics(budget=3.0)[:2] == (1.0, 1.0)
    assert metrics(budget=3.0, phi=0.6, near=near_threshold(0.6)) == (0.5, 1.0, 0.0)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"moments": (ONES[:3], ONES, ONES, ONES)}, "3 entries"),
    ({"moments": (ONES, np.array([1.0, np.nan, 1, 1]), ONES, ONES)}, "NaN"),
    ({"moments": (ONES, ONES, ONES, -ONES)}, ">= 0"),
    ({"loaded": np.array([1.0, -1.0, 1, 1])}, ">= 0"),
    ({"flown": NODES}, "flown has 3 entries"),
    ({"base": 3}, "not a node id"),
    ({"budget": np.nan}, "budget_j"),
    ({"phi": 1.5}, "phi"),
    ({"near": (np.nan, 1e-6)}, "near"),
    ({"limits": (-1.0, np.inf)}, "limit"),
    ({"rtol": np.inf}, "rtol"),
])
def test_bad_evaluation_input_raises_value_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        metrics(**kwargs)


def test_bad_truths_and_panels_raise_value_error():
    with pytest.raises(ValueError, match="not a node id"):
        small().truth(ONES, ONES, -1, 3.0, np.inf, 1e-9)
    with pytest.raises(ValueError, match="as many"):
        small().panel_metrics([(ONES,) * 4], [3.0], [], [NODES], [FLOWN], FLOWN, 0, 0.5,
                              None, ndtr)
    with pytest.raises(ValueError, match="reach 0 has 2"):
        small().panel_metrics([(ONES,) * 4], [3.0], [np.inf], [NODES[:2]], [FLOWN], FLOWN,
                              0, 0.5, None, ndtr)
    with pytest.raises(ValueError, match="ndtr returned"):
        small().learned((ONES,) * 4, 0, 3.0, 0.5, None, np.inf, lambda z: np.zeros(9))


arrays = st.one_of(
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=6).map(np.array),
    st.lists(st.booleans(), max_size=6).map(lambda v: np.array(v, dtype=bool)),
    st.lists(st.integers(-3, 6), max_size=6).map(lambda v: np.array(v, dtype=np.int64)),
    st.just(np.zeros((2, 2))),
)
numbers = st.floats(allow_nan=True, allow_infinity=True)


@settings(max_examples=300, deadline=None)
@given(a=arrays, b=arrays, c=arrays, base=st.integers(-3, 4), budget=numbers, phi=numbers,
       t=numbers, limit=numbers, near=st.booleans())
def test_fuzzed_evaluation_boundary_raises_or_answers(a, b, c, base, budget, phi, t, limit,
                                                      near):
    pair = (t, 1e-6) if near else None
    calls = [
        lambda: small().metrics((a, b, a, b), a, b, c, base, budget, phi, pair, limit, limit,
                                1e-9, ndtr),
        lambda: small().learned((a, a, b, b), base, budget, phi, pair, limit, ndtr),
        lambda: small().truth(a, b, base, budget, limit, 1e-9),
        lambda: small().panel_metrics([(a, b, a, b)], [budget], [limit], [c], [a], c, base,
                                      phi, pair, ndtr),
    ]
    for call in calls:
        with contextlib.suppress(ValueError, TypeError, OverflowError):
            result = call()
            assert result is not None
