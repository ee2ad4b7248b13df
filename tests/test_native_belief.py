"""The native bucket fill (``dronerange_native.bucket_rows``) against the numpy reference.

On the native engine the ``paper`` and ``residual`` beliefs fill their bucket vectors in one
compiled call; here every bucket of learned beliefs (before the regression, after it, with
measured edges) equals the numpy fill bit for bit, a subclass that changes the model keeps
numpy, and the boundary refuses bad input with ``ValueError`` (hypothesis fuzz: never a crash).
The native update of one leg (``dronerange_native.learn_leg``: sums, counts, the flown mask,
the nearest-flown distances) equals numpy's after every leg of random flights.
"""

from __future__ import annotations

import contextlib
import copy

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dronerange import constants as k
from dronerange.belief import bucket_of, make_belief
from dronerange.belief.paper import PaperBelief
from dronerange.configuration import Configuration, random_configurations
from dronerange.maps import load_world
from dronerange.sim import SimulationSettings, simulate

native = pytest.importorskip("dronerange_native")


def both_fills(belief):
    """Every bucket's (mean, variance) by numpy and by the native fill, on copies."""
    out = []
    for flag in (False, True):
        b = copy.deepcopy(belief)
        b.native_fill = flag
        b.version += 1  # every bucket is filled afresh
        out.append([b.moments(bucket) for bucket in range(k.N_BUCKETS)])
    return out


@pytest.mark.parametrize("spec", ["random:n=150,seed=2", "grid:n=7,seed=2",
                                  "grid:n=6,seed=3,physics=liu,noise=0.1"])
@pytest.mark.parametrize("belief", ["paper", "residual", "paper:sigma_scale=0.5"])
@pytest.mark.parametrize("requests", [0, 2, 60])
def test_every_bucket_equals_the_numpy_fill(spec, belief, requests):
    world = load_world(spec, engine="python")
    if requests:
        b = simulate(world, SimulationSettings(strategy="frontier", belief=belief,
                                               requests=requests, seed=4,
                                               eval_every=requests)).belief
    else:
        b = make_belief(belief, world.graph, np.random.default_rng(1))
    assert b.regression_active is (requests == 60)
    numpy_rows, native_rows = both_fills(b)
    for (m0, v0), (m1, v1) in zip(numpy_rows, native_rows, strict=True):
        assert m0.tobytes() == m1.tobytes() and v0.tobytes() == v1.tobytes()
        assert not m1.flags.writeable and not v1.flags.writeable


def test_the_native_fill_runs_and_a_changed_model_keeps_numpy(monkeypatch):
    world = load_world("random:n=100,seed=3", engine="python")
    b = simulate(world, SimulationSettings(requests=40, seed=1, eval_every=40)).belief
    calls = []
    real = native.bucket_rows
    monkeypatch.setattr(native, "bucket_rows", lambda *a: calls.append(1) or real(*a))
    b.native_fill = True
    b.version += 1
    b.moments(37)
    assert calls == [1]

    class Doubled(PaperBelief):
        name = "doubled-test"

        def model(self, bucket):
            mean, sigma = super().model(bucket)
            return 2 * mean, sigma

    d = Doubled(world.graph, np.random.default_rng(0))
    d.update(Configuration(0.5, 2.0, 10.0), list(range(60)), np.full(60, 500.0))
    d.native_fill = True
    d.moments(37)
    assert calls == [1]


# --- the boundary ------------------------------------------------------------------------

E = np.ones(3)
NO_TOTAL, NO_COUNT = np.zeros(3), np.zeros(3, dtype=np.int64)


def rows(priors=(E,), terms=(None,), totals=(NO_TOTAL,), counts=(NO_COUNT,), scale=E, var=E,
         floor=E):
    return native.bucket_rows(list(priors), list(terms), list(totals), list(counts), scale,
                              var, floor)


def test_a_fold_and_a_blend_by_hand():
    mu, var = rows(priors=(E, E), terms=((E, -E, 2.0, 0.5), (0.5 * E, 0.5 * E, 4 * E)),
                   totals=(np.array([0.0, 0.75, 0.0]), NO_TOTAL),
                   counts=(np.array([0, 3, 0]), NO_COUNT), scale=3 * E, var=2 * E,
                   floor=0.5 * E)
    # Fold: 1 * 3 + 1 * 2 - 0.5 = 4.5, edge 1 known at 0.75 / 3 = 0.25, floored to 0.5.
    # Blend: 0.5 * (1 * 3) + 0.5 * 4 = 3.5.
    assert mu.tolist() == [[4.5, 0.5, 4.5], [3.5, 3.5, 3.5]]
    assert var.tolist() == [[2.0, 0.0, 2.0], [2.0, 2.0, 2.0]]


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"priors": (E[:2],)}, "2 entries"),
    ({"priors": (np.array([1.0, np.nan, 1.0]),)}, "NaN"),
    ({"terms": ((E, E, np.nan, 1.0),)}, "NaN"),
    ({"totals": (np.array([0.0, np.nan, 0.0]),)}, "NaN"),
    ({"totals": (np.ones(2),)}, "2 entries"),
    ({"counts": (np.array([0, 1]),)}, "2 entries"),
    ({"counts": (np.array([0, -1, 0]),)}, "negative"),
    ({"var": -E}, "negative"),
    ({"terms": ()}, "as many"),
])
def test_bad_bucket_input_raises_value_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        rows(**kwargs)


arrays = st.one_of(
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4).map(np.array),
    st.lists(st.integers(-2, 4), max_size=4).map(lambda v: np.array(v, dtype=np.int64)),
    st.just(np.zeros((2, 2))),
)


@settings(max_examples=300, deadline=None)
@given(p=arrays, a=arrays, b=arrays, e=arrays, m=arrays, x=st.floats(allow_nan=True),
       kind=st.sampled_from(["prior", "fold", "blend"]))
def test_fuzzed_bucket_boundary_raises_or_answers(p, a, b, e, m, x, kind):
    terms = {"prior": None, "fold": (a, b, x, 1.0), "blend": (a, b, p)}[kind]
    with contextlib.suppress(ValueError, TypeError, OverflowError):
        mu, var = native.bucket_rows([p], [terms], [m], [e], a, b, p)
        assert mu.shape == var.shape == (1, len(a))


LEARN_WORLD = load_world("random:n=150,seed=5", engine="python")
legs = st.lists(st.tuples(st.integers(0, 2**31), st.lists(
    st.integers(0, LEARN_WORLD.graph.n_edges - 1), min_size=1, max_size=14)),
    min_size=1, max_size=12)


@settings(max_examples=25, deadline=None)
@given(flights=legs, belief=st.sampled_from(["paper", "residual"]))
def test_learning_a_leg_natively_equals_numpy(flights, belief):
    """Legs with repeated and already flown edges: every learned array the same bits."""
    pair = [make_belief(belief, LEARN_WORLD.graph, np.random.default_rng(3)) for _ in range(2)]
    pair[1].native_fill = True
    calls = []
    real = native.learn_leg
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(native, "learn_leg", lambda *a: calls.append(1) or real(*a))
        for seed, edges in flights:
            config = random_configurations(np.random.default_rng(seed), 1)[0]
            energy = LEARN_WORLD.true_energy(config)[edges] * 1.1
            for b in pair:
                b.update(config, edges, energy)
            ref, got = pair
            for name in ("flown", "nearest_flown_m", "known_sum", "known_count", "xtx", "xty"):
                assert getattr(ref, name).tobytes() == getattr(got, name).tobytes(), name
            assert ref._flown_version == got._flown_version
            m0, v0 = ref.moments(bucket_of(config))
            m1, v1 = got.moments(bucket_of(config))
            assert m0.tobytes() == m1.tobytes() and v0.tobytes() == v1.tobytes()
    assert len(calls) == len(flights)


def learn_arrays(e=3):
    """Fresh (total, count, flown, nearest, mid_x, mid_y) of an ``e``-edge map."""
    return (np.zeros(e), np.zeros(e, dtype=np.int64), np.zeros(e, dtype=bool),
            np.full(e, np.inf), np.arange(e, dtype=np.float64), np.zeros(e))


@pytest.mark.parametrize(("edges", "energy", "message"), [
    (np.array([3]), np.ones(1), "edge ids"),
    (np.array([-1]), np.ones(1), "edge ids"),
    (np.array([0]), np.array([np.nan]), "finite and non-negative"),
    (np.array([0]), np.array([-1.0]), "finite and non-negative"),
    (np.array([0]), np.array([np.inf]), "finite and non-negative"),
    (np.array([0, 1]), np.ones(1), "same length"),
])
def test_a_bad_leg_raises_value_error_and_changes_nothing(edges, energy, message):
    arrays = learn_arrays()
    before = [a.copy() for a in arrays]
    with pytest.raises(ValueError, match=message):
        native.learn_leg(*arrays, edges.astype(np.int64), energy)
    assert all(a.tobytes() == b.tobytes() for a, b in zip(arrays, before, strict=True))


def test_learn_leg_checks_array_lengths_and_dtypes():
    total, count, flown, nearest, mid_x, mid_y = learn_arrays()
    with pytest.raises(ValueError, match="2 entries"):
        native.learn_leg(total, count, flown[:2], nearest, mid_x, mid_y, np.array([0]),
                         np.ones(1))
    with pytest.raises(ValueError, match="contiguous"):
        native.learn_leg(np.zeros(6)[::2], count, flown, nearest, mid_x, mid_y,
                         np.array([0]), np.ones(1))
    with pytest.raises(TypeError):
        native.learn_leg(total, count.astype(np.int32), flown, nearest, mid_x, mid_y,
                         np.array([0]), np.ones(1))
