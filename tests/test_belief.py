"""Beliefs: buckets, prior, known edges, the paper's blend, the residual belief, the file."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dronerange import constants as k
from dronerange.belief import (
    BELIEF_FORMAT,
    BELIEFS,
    N_FEATURES,
    PaperBelief,
    ResidualBelief,
    bucket_centre,
    bucket_of,
    features,
    load_belief,
    make_belief,
    save_belief,
)
from dronerange.configuration import Configuration, random_configurations
from dronerange.errors import BeliefFileError, UnknownNameError
from dronerange.maps import load_world

WORLD = load_world("grid:n=4,seed=1")
G = WORLD.graph


def test_bucket_of_by_hand() -> None:
    assert bucket_of(Configuration(0.0, 0.0, 0.0)) == 0
    assert bucket_of(Configuration(1.0, 10.0, 288.0)) == 99
    # payload 0.4 -> 1/3 (index 1), speed 2.4 -> 2.5 (index 1), 350 deg -> 0 deg (circular)
    assert bucket_of(Configuration(0.4, 2.4, 350.0)) == (1 * 5 + 1) * 5 + 0
    assert bucket_of(Configuration(0.0, 0.0, 100.0)) == 1  # nearest centre 72
    assert bucket_of(Configuration(0.0, 0.0, 330.0)) == 0  # 288 is 42 away, 360 only 30
    assert bucket_of(Configuration(0.0, 0.0, 320.0)) == 4  # 288 is 32 away, 360 is 40
    c = bucket_centre(30)
    assert (c.payload_kg, c.wind_speed, c.wind_direction_deg) == pytest.approx((1 / 3, 2.5, 0))


def test_bucket_centres_round_trip() -> None:
    assert k.N_BUCKETS == 100
    assert [bucket_of(bucket_centre(b)) for b in range(k.N_BUCKETS)] == list(range(100))


def test_circular_direction_distance() -> None:
    cases = [(0, 0), (35, 0), (37, 72), (359, 0), (325, 0), (320, 288), (-10, 0)]
    for direction, expected in cases:
        assert bucket_of(Configuration(0.0, 0.0, direction)) % 5 == expected // 72


def belief_with_ratio(ratio: float | np.ndarray, cls: type = PaperBelief, **params: object
                      ) -> PaperBelief:
    full = np.broadcast_to(np.asarray(ratio, dtype=float), (k.N_BUCKETS, G.n_edges))
    return cls(G, np.random.default_rng(0), prior_ratio=full.copy(), **params)  # type: ignore


def test_prior_by_hand() -> None:
    b = belief_with_ratio(0.75)
    mu, var = b.moments(7)
    kl = k.PRIOR_K_J_PER_M * G.length_m  # k = 0.0148 * 2 kg * 450 = 13.32 J/m
    assert pytest.approx(13.32) == k.PRIOR_K_J_PER_M
    np.testing.assert_allclose(mu, 0.75 * kl)
    np.testing.assert_allclose(var, (kl / math.sqrt(12)) ** 2)
    # make_belief draws r ~ U(0.5, 1.5) per bucket and edge.
    drawn = make_belief("paper", G, np.random.default_rng(3))
    assert drawn.prior_ratio.shape == (k.N_BUCKETS, G.n_edges)
    assert drawn.prior_ratio.min() >= 0.5 and drawn.prior_ratio.max() <= 1.5


def test_known_edges_are_the_mean_of_their_measurements() -> None:
    b = belief_with_ratio(1.0)
    cfg = Configuration(0.5, 3.0, 100.0)
    bucket = bucket_of(cfg)
    b.update(cfg, [0, 1], [1000.0, 500.0])
    b.update(Configuration(0.6, 2.0, 80.0), [0], [1200.0])  # same bucket
    mu, var = b.moments(bucket)
    assert mu[0] == pytest.approx(1100.0)
    assert mu[1] == pytest.approx(500.0)
    assert var[0] == 0.0 and var[1] == 0.0
    assert np.all(var[2:] > 0)
    # Fewer than 20 measurements: other buckets keep the prior exactly.
    other_mu, other_var = b.moments(bucket_of(Configuration(0.0, 0.0, 0.0)))
    np.testing.assert_allclose(other_mu, k.PRIOR_K_J_PER_M * G.length_m)
    assert np.all(other_var > 0)
    assert b.version == 2
    assert b.flown[[0, 1]].all() and b.flown.sum() == 2


def test_weights_are_clamped_positive() -> None:
    b = belief_with_ratio(-1.0)
    mu, _ = b.moments(0)
    np.testing.assert_allclose(mu, k.MIN_WEIGHT_PER_M * G.length_m)


def test_update_rejects_bad_measurements() -> None:
    b = belief_with_ratio(1.0)
    cfg = Configuration(0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="same length"):
        b.update(cfg, [0, 1], [1.0])
    with pytest.raises(ValueError, match="edge ids"):
        b.update(cfg, [G.n_edges], [1.0])
    with pytest.raises(ValueError, match="finite and non-negative"):
        b.update(cfg, [0], [float("nan")])
    with pytest.raises(ValueError, match="finite and non-negative"):
        b.update(cfg, [0], [-1.0])
    assert b.version == 0 and b.n_measurements == 0  # nothing changed
    b.update(cfg, [], [])
    assert b.version == 0


def calm_measurements(belief: PaperBelief, count: int, rng: np.random.Generator) -> None:
    """Flights in calm air (energy exactly linear in payload), one edge at a time."""
    for _ in range(count):
        e = int(rng.integers(G.n_edges // 4))  # only some edges get measured
        cfg = Configuration(float(rng.uniform(0, 1)), 0.0, 0.0)
        belief.update(cfg, [e], WORLD.true_energy(cfg)[[e]])


def reference_ridge(measurements: list[tuple[Configuration, int, float]], ridge: float
                    ) -> tuple[np.ndarray, float]:
    x = np.vstack([features(c, G.heading_deg[[e]]) for c, e, _ in measurements])
    y = np.array([j / G.length_m[e] for _, e, j in measurements])
    coef = np.linalg.solve(x.T @ x + ridge * np.eye(N_FEATURES), x.T @ y)
    rms = float(np.sqrt(np.mean((y - x @ coef) ** 2)))
    return coef, rms


def test_paper_blend_by_hand() -> None:
    """DESIGN §5: mu = (1-w) prior + w W, sigma = (1-w) sigma_prior + w sigma_W L."""
    b = belief_with_ratio(1.2)
    rng = np.random.default_rng(11)
    log: list[tuple[Configuration, int, float]] = []
    for _ in range(25):
        e = int(rng.integers(8))
        cfg = Configuration(float(rng.uniform(0, 1)), float(rng.uniform(0, 10)),
                            float(rng.uniform(0, 360)))
        j = float(WORLD.true_energy(cfg)[e])
        b.update(cfg, [e], [j])
        log.append((cfg, e, j))
    assert b.regression_active
    coef, rms = reference_ridge(log, k.RIDGE)
    np.testing.assert_allclose(b.fit()[0], coef, rtol=1e-8, atol=1e-10)
    assert b.fit()[1] == pytest.approx(rms, rel=1e-6, abs=1e-9)

    bucket = 57
    centre = bucket_centre(bucket)
    flown = np.unique([e for _, e, _ in log])
    dist = np.array([np.min(np.hypot(G.mid_x[i] - G.mid_x[flown], G.mid_y[i] - G.mid_y[flown]))
                     for i in range(G.n_edges)])
    w = np.minimum(1.0, k.C1 * np.exp(-k.C2_PER_M * dist))
    scale = k.PRIOR_K_J_PER_M * G.length_m
    model = (features(centre, G.heading_deg) @ coef) * G.length_m
    expected_mu = (1 - w) * 1.2 * scale + w * model
    expected_sigma = (1 - w) * scale / math.sqrt(12) + w * rms * G.length_m
    known = np.zeros(G.n_edges, dtype=bool)
    for cfg, e, _ in log:
        if bucket_of(cfg) == bucket:
            known[e] = True
    mu, var = b.moments(bucket)
    expected_mu = np.maximum(expected_mu, k.MIN_WEIGHT_PER_M * G.length_m)
    np.testing.assert_allclose(mu[~known], expected_mu[~known], rtol=1e-8)
    np.testing.assert_allclose(var[~known], expected_sigma[~known] ** 2, rtol=1e-6)
    assert np.all(var[known] == 0)


def test_regression_recovers_calm_air_physics() -> None:
    b = belief_with_ratio(1.0)
    calm_measurements(b, 40, np.random.default_rng(2))
    coef, sigma_per_m = b.fit()
    # Calm air per metre: 0.0148 * 450 * (1.5 + l) = 9.99 + 6.66 l, nothing else.
    np.testing.assert_allclose(coef[:2], [9.99, 6.66], rtol=1e-3)
    assert sigma_per_m < 1e-2


def test_c1_zero_learns_only_measured_edges() -> None:
    b = belief_with_ratio(1.3, c1=0.0)
    calm_measurements(b, 40, np.random.default_rng(2))
    mu, var = b.moments(bucket_of(Configuration(0.0, 0.0, 0.0)))
    unknown = var > 0
    assert unknown.any()
    np.testing.assert_allclose(mu[unknown], 1.3 * k.PRIOR_K_J_PER_M * G.length_m[unknown])


def test_residual_belief_learns_local_shelter() -> None:
    """A sheltered neighbourhood teaches unflown neighbours: closer to truth than paper."""
    world = load_world("random:n=120,seed=5")
    g = world.graph
    rng = np.random.default_rng(0)
    beliefs = [cls(g, np.random.default_rng(1)) for cls in (PaperBelief, ResidualBelief)]
    flown = rng.choice(g.n_edges, g.n_edges // 2, replace=False)
    for cfg in random_configurations(rng, 60):
        edges = rng.choice(flown, 20, replace=False)
        for b in beliefs:
            b.update(cfg, edges, world.true_energy(cfg)[edges])
    cfg = Configuration(0.5, 10.0, 0.0)  # a bucket centre: strong wind
    truth = world.true_energy(cfg)
    unflown = ~beliefs[0].flown
    errors = [np.abs(b.moments_for(cfg)[0] - truth)[unflown].mean() for b in beliefs]
    assert errors[1] < errors[0]


@pytest.mark.parametrize("name", sorted(BELIEFS))
def test_save_and_load_round_trip(name: str, tmp_path: Path) -> None:
    b = make_belief(name, G, np.random.default_rng(4))
    for cfg in random_configurations(np.random.default_rng(5), 30):
        edges = np.arange(0, G.n_edges, 3)
        b.update(cfg, edges, WORLD.true_energy(cfg)[edges])
    path = tmp_path / "belief.npz"
    save_belief(b, path, map_fingerprint=WORLD.fingerprint, spec=WORLD.spec)
    back = load_belief(path, G, map_fingerprint=WORLD.fingerprint)
    assert type(back) is type(b)
    for bucket in range(k.N_BUCKETS):
        for mine, theirs in zip(b.moments(bucket), back.moments(bucket), strict=True):
            np.testing.assert_allclose(theirs, mine, rtol=1e-12)
    with np.load(path) as data:
        keys = set(data.files)
    documented = {"meta_format", "meta_belief", "meta_map_fingerprint", "meta_map_spec",
                  "prior_ratio", "known_sum", "known_count", "flown", "nearest_flown_m",
                  "xtx", "xty", "yty", "n_measurements", "params"}
    if name == "residual":
        documented |= {"res_y", "res_x", "res_n"}
    if name == "gp":
        documented |= {"gp_a", "gp_b", "gp_features"}
    if name == "continuous":
        documented |= {"cont_edges", "cont_configs", "cont_joules"}
    assert keys == documented
    with np.load(path) as data:
        assert str(data["meta_format"]) == BELIEF_FORMAT
        assert str(data["meta_belief"]) == name
        assert data["known_count"].shape == (k.N_BUCKETS, G.n_edges)
        assert data["params"].tolist() == [k.C1, k.C2_PER_M, k.RIDGE,
                                           k.MIN_REGRESSION_MEASUREMENTS]


def test_load_belief_rejects_bad_files(tmp_path: Path) -> None:
    b = make_belief("paper", G, np.random.default_rng(4))
    path = tmp_path / "b.npz"
    save_belief(b, path, map_fingerprint=WORLD.fingerprint, spec=WORLD.spec)
    with pytest.raises(BeliefFileError, match="not this map"):
        load_belief(path, G, map_fingerprint="0" * 16)
    other = load_world("grid:n=5,seed=1").graph
    with pytest.raises(BeliefFileError, match="edges"):
        load_belief(path, other)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(BeliefFileError, match="not a readable belief file"):
        load_belief(junk, G)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, a=np.zeros(3))
    with pytest.raises(BeliefFileError, match="not a dronerange-belief/1 file"):
        load_belief(foreign, G)
    with pytest.raises(BeliefFileError):
        load_belief(tmp_path / "missing.npz", G)
    broken = {"empty.npz": b"", "cut.npz": path.read_bytes()[:2000], "junk.npz": b"junk\n"}
    bare = tmp_path / "bare.npy"
    np.save(bare, np.zeros(3))
    for name, content in broken.items():
        (tmp_path / name).write_bytes(content)
    for bad in [tmp_path / name for name in broken] + [bare]:
        with pytest.raises(BeliefFileError, match="not a readable belief file") as info:
            load_belief(bad, G)
        assert "\n" not in str(info.value) and "pickle" not in str(info.value)


def test_unknown_belief_name() -> None:
    with pytest.raises(UnknownNameError, match=r"known beliefs: (.*, )?paper, residual"):
        make_belief("bayes", G, np.random.default_rng(0))


measurement = st.tuples(
    st.floats(0, 1), st.floats(0, 10), st.floats(0, 360),
    st.lists(st.integers(0, G.n_edges - 1), min_size=1, max_size=6),
    st.floats(50.0, 5000.0))


# Beliefs without buckets (docs/strategies.md): a measured edge keeps a small variance.
NOT_BUCKETED = ("gp", "continuous")


@settings(max_examples=30, deadline=None)
@given(name=st.sampled_from([b for b in sorted(BELIEFS) if b not in NOT_BUCKETED]),
       flights=st.lists(measurement, max_size=30))
def test_known_edges_have_zero_variance(name: str, flights: list) -> None:
    """Property: every edge measured in a bucket has variance 0 and its measured mean."""
    b = make_belief(name, G, np.random.default_rng(0))
    sums: dict[tuple[int, int], list[float]] = {}
    for payload, speed, direction, edges, joules in flights:
        cfg = Configuration(payload, speed, direction)
        energies = [joules * (1 + 0.01 * i) for i in range(len(edges))]
        b.update(cfg, edges, energies)
        for e, j in zip(edges, energies, strict=True):
            sums.setdefault((bucket_of(cfg), e), []).append(j)
    for (bucket, e), values in sums.items():
        mu, var = b.moments(bucket)
        assert var[e] == 0.0
        assert mu[e] == pytest.approx(np.mean(values))
    for bucket in {bkt for bkt, _ in sums} | {0}:
        mu, var = b.moments(bucket)
        measured = {e for bkt, e in sums if bkt == bucket}
        unmeasured = [e for e in range(G.n_edges) if e not in measured]
        assert np.all(var[unmeasured] > 0)
        assert np.all(mu > 0)


@pytest.mark.parametrize(("drop", "change", "message"), [
    ("flown", None, "incomplete belief file, missing flown"),
    ("res_x", None, "incomplete residual belief file, missing 'res_x'"),
    (None, ("known_sum", lambda a: a[:50]), r"known_sum has shape \(50, 48\), expected"),
    (None, ("prior_ratio", lambda a: a[:, :3]), "prior_ratio has shape"),
])
def test_load_belief_rejects_truncated_files(tmp_path: Path, drop: str | None,
                                             change: tuple | None, message: str) -> None:
    """A file in the right format but with arrays missing or of the wrong shape."""
    path = tmp_path / "b.npz"
    save_belief(make_belief("residual", G, np.random.default_rng(0)), path,
                map_fingerprint=WORLD.fingerprint, spec=WORLD.spec)
    with np.load(path) as data:
        state = {key: data[key] for key in data.files}
    if drop:
        del state[drop]
    if change:
        state[change[0]] = change[1](state[change[0]])
    broken = tmp_path / "broken.npz"
    np.savez(broken, **state)
    with pytest.raises(BeliefFileError, match=message):
        load_belief(broken, G)


# --- what the mutation run found (issue 15, item 7) ------------------------------------

WORLD_R = load_world("random:n=200")
RANDOM_G = WORLD_R.graph


def test_prior_ratio_draws_fill_the_whole_range() -> None:
    """r ~ U(0.5, 1.5): 100 x 1194 draws pin min, max, mean and sd (1 / sqrt(12)), so a
    narrowed range (e.g. (0.5, 1.25)) fails, not only one beyond the bounds."""
    r = make_belief("paper", RANDOM_G, np.random.default_rng(0)).prior_ratio
    assert r.size == k.N_BUCKETS * RANDOM_G.n_edges
    assert 0.5 <= r.min() < 0.5 + 1e-3
    assert 1.5 - 1e-3 < r.max() < 1.5
    assert abs(r.mean() - 1.0) < 0.005  # sd of the mean: 0.29 / sqrt(119400) = 0.0008
    assert abs(r.std() - 1 / math.sqrt(12)) < 0.003


def test_blend_weight_is_capped_at_one_when_c1_exceeds_one() -> None:
    """``w = min(1, C1 exp(-C2 d))``: with ``c1 = 2`` edges within ln 2 / C2 (69 m) of a
    flown edge have w = 1 exactly, so their unknown means are the model's alone."""
    b = make_belief("paper", RANDOM_G, np.random.default_rng(1), c1=2.0, min_measurements=1)
    config = Configuration(0.5, 4.0, 30.0)
    flown = np.arange(0, RANDOM_G.n_edges, 97)
    b.update(config, flown, WORLD_R.true_energy(config)[flown])
    w, one_minus_w = b.blend_weights()
    d = b.nearest_flown_m
    np.testing.assert_array_equal(w, np.minimum(1.0, 2.0 * np.exp(-b.c2 * d)))
    capped = (2.0 * np.exp(-b.c2 * d) >= 1.0) & (b.known_count[bucket_of(config)] == 0)
    assert capped.sum() > 50 and (d[capped] > 0).any()
    assert np.all(w[capped] == 1.0) and np.all(one_minus_w[capped] == 0.0)
    bucket = bucket_of(config)
    mu, var = b.moments(bucket)
    model_mu, model_sigma = b.model(bucket)
    floor = k.MIN_WEIGHT_PER_M * RANDOM_G.length_m
    np.testing.assert_allclose(mu[capped], np.maximum(model_mu, floor)[capped], rtol=1e-12)
    np.testing.assert_allclose(var[capped], (model_sigma**2)[capped], rtol=1e-12)
    far = w < 1.0
    assert far.any()  # and there the prior still counts
    assert not np.allclose(mu[far], np.maximum(model_mu, floor)[far], rtol=1e-6)



def test_residual_field_has_one_pseudo_observation() -> None:
    """The residual field by brute force: ``sum_j K_ij r_j / (sum_j K_ij + 1)`` over flown
    edges j (K the Gaussian kernel of the midpoint distance, 1 at the edge itself, 0
    beyond the cut-off; the ``+ 1`` is the pseudo-observation of residual 0)."""
    b = make_belief("residual", RANDOM_G, np.random.default_rng(2), min_measurements=1)
    config = Configuration(1.0, 8.0, 200.0)
    flown = np.arange(5, RANDOM_G.n_edges, 41)
    energy = WORLD_R.true_energy(config)[flown] * np.where(flown % 2 == 1, 1.7, 0.8)
    b.update(config, flown, energy)
    coef, _ = b.fit()
    x = features(config, RANDOM_G.heading_deg[flown])
    r = energy / RANDOM_G.length_m[flown] - x @ coef
    assert np.abs(r).max() > 1.0
    d = np.hypot(RANDOM_G.mid_x[:, None] - RANDOM_G.mid_x[flown],
                 RANDOM_G.mid_y[:, None] - RANDOM_G.mid_y[flown])
    kern = np.where(d <= k.RESIDUAL_CUTOFF_M,
                    np.exp(-0.5 * (d / k.RESIDUAL_BANDWIDTH_M) ** 2), 0.0)
    field = b.residual_field()  # type: ignore[attr-defined]
    np.testing.assert_allclose(field, kern @ r / (kern.sum(axis=1) + 1.0), rtol=1e-9,
                               atol=1e-12)
    alone = np.flatnonzero(kern.sum(axis=1) == 1.0)  # a flown edge with no flown neighbour
    assert len(alone)
    np.testing.assert_allclose(field[alone], (kern[alone] @ r) / 2, rtol=1e-9)


def test_update_rejects_bad_measurements_with_measurement_error() -> None:
    from dronerange.errors import MeasurementError

    b = make_belief("paper", G, np.random.default_rng(0))
    config = Configuration(0.0, 0.0, 0.0)
    for edges, energy in (([0, 1], [1.0]), ([G.n_edges], [1.0]), ([0], [math.nan]),
                          ([0], [-1.0])):
        with pytest.raises(MeasurementError):
            b.update(config, edges, energy)
    assert b.version == 0 and b.n_measurements == 0


def test_trip_moments_follow_an_overridden_moments() -> None:
    """``trip_moments`` goes through ``moments_for`` and ``moments``: a subclass that
    overrides either is never bypassed (the old type-identity fast path missed ``moments``)."""

    class Doubled(PaperBelief):
        def moments(self, bucket: int) -> tuple[np.ndarray, np.ndarray]:
            mu, var = super().moments(bucket)
            return 2 * mu, var

    b = Doubled(G, np.random.default_rng(4))
    plain = make_belief("paper", G, np.random.default_rng(4))
    config = Configuration(0.7, 3.0, 10.0)
    lm, _, em, _ = b.trip_moments(config)
    np.testing.assert_array_equal(lm, 2 * plain.moments_for(config)[0])
    np.testing.assert_array_equal(em, 2 * plain.moments_for(config.empty())[0])


@pytest.mark.parametrize("name", ["paper", "residual"])
def test_local_learning_equals_the_brute_force(name: str) -> None:
    """The k-d tree update of ``nearest_flown_m`` (big maps) against the brute force: the
    same distances within the learning radius (where ``w >= W_CUT``), ``inf`` beyond, and
    bucket moments equal to 1e-9."""
    fast = make_belief(name, RANDOM_G, np.random.default_rng(5), min_measurements=5)
    slow = make_belief(name, RANDOM_G, np.random.default_rng(5), min_measurements=5)
    fast.SPATIAL_MIN_EDGES = 0  # type: ignore[misc]  # the index on this small map
    fast.W_CUT = 1e-3  # type: ignore[misc]  # a radius (683 m) well inside the map
    radius = fast.learning_radius_m()
    assert 500 < radius < 800
    rng = np.random.default_rng(6)
    for config in random_configurations(rng, 12):
        edges = rng.choice(RANDOM_G.n_edges, 6, replace=False)
        energy = WORLD_R.true_energy(config)[edges]
        fast.update(config, edges, energy)
        slow.update(config, edges, energy)
        within = slow.nearest_flown_m <= radius
        np.testing.assert_allclose(fast.nearest_flown_m[within], slow.nearest_flown_m[within],
                                   rtol=1e-12, atol=1e-9)
        assert np.all(np.isinf(fast.nearest_flown_m[~within]))
        w_fast, _ = fast.blend_weights()
        w_slow, _ = slow.blend_weights()
        assert np.max(np.abs(w_fast - w_slow)) <= fast.W_CUT
    # The default W_CUT on the same flights: moments within 1e-9 of the brute force.
    exact = make_belief(name, RANDOM_G, np.random.default_rng(5), min_measurements=5)
    local = make_belief(name, RANDOM_G, np.random.default_rng(5), min_measurements=5)
    local.SPATIAL_MIN_EDGES = 0  # type: ignore[misc]
    local.c2 = exact.c2 = 0.1  # radius 248 m at the default W_CUT: cuts on this map
    g = RANDOM_G
    central = np.flatnonzero(np.hypot(g.mid_x - g.x[g.base], g.mid_y - g.y[g.base]) < 200)
    for config in random_configurations(np.random.default_rng(7), 10):
        edges = rng.choice(central, 6, replace=False)
        for b in (exact, local):
            b.update(config, edges, WORLD_R.true_energy(config)[edges])
    assert np.isinf(local.nearest_flown_m).any()
    for bucket in range(0, 100, 9):
        for a, b in zip(local.moments(bucket), exact.moments(bucket), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=0)


def test_lazy_prior_rows_are_the_full_draw() -> None:
    """Redrawn rows (PCG64 jumps to a row's first draw) equal the rows of the full
    ``(buckets, edges)`` draw bit for bit, and leave the generator where the draw did."""
    from dronerange.belief.stats import PriorRatios

    e = RANDOM_G.n_edges
    lazy_rng, full_rng = np.random.default_rng(9), np.random.default_rng(9)
    lazy = PriorRatios(e, lazy_rng, lazy=True)
    full = full_rng.uniform(0.5, 1.5, (k.N_BUCKETS, e))
    assert lazy.lazy and lazy_rng.bit_generator.state == full_rng.bit_generator.state
    for bucket in (0, 1, 37, 99, 37):
        np.testing.assert_array_equal(lazy.row(bucket), full[bucket])
    np.testing.assert_array_equal(lazy.rows([5, 80]), full[[5, 80]])
    np.testing.assert_array_equal(lazy.full(), full)


def test_sparse_known_stats_equal_dense_add_at() -> None:
    """Per-bucket sparse sums (repeated edges in one leg included) equal ``np.add.at`` on
    dense rows, in the same order, so their means are bitwise the same."""
    from dronerange.belief.stats import KnownStats

    rng = np.random.default_rng(10)
    stats = KnownStats(50, sparse=True)
    total, count = np.zeros((k.N_BUCKETS, 50)), np.zeros((k.N_BUCKETS, 50), dtype=np.int64)
    for _ in range(40):
        bucket = int(rng.integers(3))
        edges = rng.integers(0, 50, int(rng.integers(1, 8)))
        energy = rng.uniform(0, 1e3, len(edges))
        stats.add(bucket, edges, energy)
        np.add.at(total[bucket], edges, energy)
        np.add.at(count[bucket], edges, 1)
    dense_sum, dense_count = stats.dense()
    np.testing.assert_array_equal(dense_sum, total)
    np.testing.assert_array_equal(dense_count, count)
    for bucket in range(3):
        idx, mean = stats.means(bucket)
        np.testing.assert_array_equal(idx, np.flatnonzero(count[bucket]))
        np.testing.assert_array_equal(mean, total[bucket][idx] / count[bucket][idx])
    for sparse in (True, False):
        again = KnownStats.from_dense(total, count, sparse=sparse)
        np.testing.assert_array_equal(again.dense()[0], total)
        np.testing.assert_array_equal(again.means(1)[1], stats.means(1)[1])


@pytest.mark.parametrize("name", ["paper", "residual"])
def test_big_map_storage_gives_the_same_belief(name: str, tmp_path: Path) -> None:
    """The big-map layout (prior rows redrawn on demand) learns exactly what the dense one
    does: same moments, same file."""
    cls = BELIEFS[name]

    class Lazy(cls):  # type: ignore[misc, valid-type]
        SPATIAL_MIN_EDGES = 0
        W_CUT = 0.0  # no learning radius: the brute-force distances, to compare bitwise

    dense = make_belief(name, RANDOM_G, np.random.default_rng(11))
    lazy = Lazy(RANDOM_G, np.random.default_rng(11))
    assert lazy._prior.lazy and not dense._prior.lazy and lazy._stats.sparse
    rng = np.random.default_rng(12)
    for config in random_configurations(rng, 25):
        edges = rng.integers(0, RANDOM_G.n_edges, 5)
        for b in (dense, lazy):
            b.update(config, edges, WORLD_R.true_energy(config)[edges])
        for x, y in zip(dense.trip_moments(config), lazy.trip_moments(config), strict=True):
            np.testing.assert_array_equal(x, y)
    for key, value in dense.state().items():
        np.testing.assert_array_equal(lazy.state()[key], value)


def test_zone_fold_equals_the_whole_map_fold() -> None:
    """On big maps the paper belief adds the model's terms on the learning zone (edges with
    w > 0) only; everywhere else they add exactly zero, so the moments are bitwise those of
    the whole-array fold, through the regression's activation, new zones and known edges."""

    class Big(PaperBelief):
        SPATIAL_MIN_EDGES = 0  # the big-map layout (lazy prior, k-d tree) on a small map

    zoned = Big(RANDOM_G, np.random.default_rng(21), c2=0.3)
    zoned.ZONE_MAX_SHARE = 1.0  # always the zone path
    whole = Big(RANDOM_G, np.random.default_rng(21), c2=0.3)
    whole.ZONE_MAX_SHARE = -1.0  # never
    g = RANDOM_G
    near_base = np.argsort(np.hypot(g.mid_x - g.x[g.base], g.mid_y - g.y[g.base]))[:40]
    rng = np.random.default_rng(22)
    panel = random_configurations(rng, 6)
    shares = []
    for step, config in enumerate(random_configurations(rng, 30)):
        edges = rng.choice(near_base, 4, replace=False)
        for b in (zoned, whole):
            b.update(config, edges, WORLD_R.true_energy(config)[edges])
        for c in (config, *panel[: 1 + step % 6]):
            for x, y in zip(zoned.trip_moments(c), whole.trip_moments(c), strict=True):
                np.testing.assert_array_equal(x, y)
        if zoned.regression_active:
            shares.append(len(zoned._zone()) / g.n_edges)  # type: ignore[arg-type]
    assert shares and min(shares) > 0 and max(shares) < 0.5  # the zone path did run


def test_blend_weights_near_flown_edges_only_equal_the_whole_formula() -> None:
    """On big maps w is computed only where ``nearest_flown_m`` is finite; elsewhere the
    formula gives exactly 0, so both weights are bitwise the whole-array formula's."""

    class Big(PaperBelief):
        SPATIAL_MIN_EDGES = 0

    b = Big(RANDOM_G, np.random.default_rng(3), c2=0.3)
    g = RANDOM_G
    rng = np.random.default_rng(4)
    near_base = np.argsort(np.hypot(g.mid_x - g.x[g.base], g.mid_y - g.y[g.base]))[:30]
    for config in random_configurations(rng, 5):
        edges = rng.choice(near_base, 3, replace=False)
        b.update(config, edges, WORLD_R.true_energy(config)[edges])
        w, one_minus_w = b.blend_weights()
        whole = np.minimum(1.0, b.c1 * np.exp(-b.c2 * b.nearest_flown_m))
        np.testing.assert_array_equal(w, whole)
        np.testing.assert_array_equal(one_minus_w, 1 - whole)
        assert 0 < np.count_nonzero(w) < g.n_edges  # some edges are beyond the radius


def test_local_learning_by_query_equals_the_pairs_within_the_radius() -> None:
    """The bounding-box query of the new edges gives, bit for bit, the minimum over every
    (new edge, edge) pair within the radius (scipy's sparse distance matrix, the slower
    formulation it replaced), flight after flight, with ``inf`` beyond."""
    from scipy.spatial import cKDTree

    class Big(PaperBelief):
        SPATIAL_MIN_EDGES = 0

    b = Big(RANDOM_G, np.random.default_rng(3), c2=0.2)
    g = RANDOM_G
    radius = b.learning_radius_m()
    assert radius < 150.0
    everything = cKDTree(np.column_stack([g.mid_x, g.mid_y]))
    expected = np.full(g.n_edges, np.inf)
    rng = np.random.default_rng(9)
    for config in random_configurations(rng, 8):
        edges = rng.choice(g.n_edges, 3, replace=False)
        new = np.unique(edges[~b.flown[edges]])
        b.update(config, edges, WORLD_R.true_energy(config)[edges])
        pairs = cKDTree(np.column_stack([g.mid_x[new], g.mid_y[new]])).sparse_distance_matrix(
            everything, radius, output_type="coo_matrix")
        np.minimum.at(expected, pairs.col, pairs.data)
        expected[new] = 0.0
        np.testing.assert_array_equal(b.nearest_flown_m, expected)
    assert np.isinf(b.nearest_flown_m).any() and np.isfinite(b.nearest_flown_m).any()
