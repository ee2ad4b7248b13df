"""Clustered statistics (experiments/stats.py) against slow implementations and hand cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dronerange.experiments.aggregate import mean_ci
from dronerange.experiments.stats import (
    Effect,
    by_family,
    cluster_t,
    fdr_bh,
    format_effect,
    format_half,
    holm,
    pool,
    two_stage_bootstrap,
)


def slow_sandwich(y: np.ndarray, clusters: list[str]) -> float:
    """CR1 variance of the intercept by the matrix sandwich, one cluster at a time."""
    x = np.ones((len(y), 1))
    bread = np.linalg.inv(x.T @ x)
    beta = bread @ x.T @ y
    u = y - (x @ beta)
    names = sorted(set(clusters))
    meat = np.zeros((1, 1))
    for name in names:
        rows = [i for i, c in enumerate(clusters) if c == name]
        score = x[rows].T @ u[rows]
        meat += np.outer(score, score)
    g = len(names)
    return float((g / (g - 1) * bread @ meat @ bread)[0, 0])


values = st.floats(-5, 5, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 4), values), min_size=3, max_size=40))
def test_cluster_t_is_the_cr1_sandwich(pairs: list[tuple[int, float]]) -> None:
    clusters = [f"m{c}" for c, _ in pairs]
    y = np.array([v for _, v in pairs])
    e = cluster_t(y, clusters)
    assert e.mean == pytest.approx(y.mean(), abs=1e-12)
    if len(set(clusters)) < 2:
        assert math.isnan(e.se) and math.isnan(e.half_width())
        return
    assert e.se ** 2 == pytest.approx(slow_sandwich(y, clusters), rel=1e-9, abs=1e-12)
    assert e.df == len(set(clusters)) - 1 and e.maps == len(set(clusters))


@settings(max_examples=40, deadline=None)
@given(st.lists(values, min_size=2, max_size=30))
def test_one_value_a_cluster_is_the_ordinary_t_interval(ys: list[float]) -> None:
    e = cluster_t(ys, list(range(len(ys))))
    t = mean_ci(ys)
    assert e.half_width() == pytest.approx(t.half_width, rel=1e-9, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 6), st.integers(1, 5), st.data())
def test_equal_clusters_give_the_t_interval_over_cluster_means(g: int, n: int,
                                                               data: st.DataObject) -> None:
    y = np.array(data.draw(st.lists(values, min_size=g * n, max_size=g * n))).reshape(g, n)
    e = cluster_t(y.ravel(), np.repeat(np.arange(g), n))
    t = mean_ci(y.mean(axis=1))
    assert e.half_width() == pytest.approx(t.half_width, rel=1e-9, abs=1e-12)


def test_clustered_interval_covers_where_the_naive_one_does_not() -> None:
    """Maps with their own effect: 95% coverage by maps, far less treating runs as i.i.d."""
    rng = np.random.default_rng(20)
    maps, seeds, reps = 10, 20, 1000
    covered_cluster = covered_naive = 0
    clusters = np.repeat(np.arange(maps), seeds)
    for _ in range(reps):
        y = (rng.normal(0, 1, maps)[:, None] + rng.normal(0, 1, (maps, seeds))).ravel()
        lo, hi = cluster_t(y, clusters).interval()
        covered_cluster += lo <= 0 <= hi
        naive = mean_ci(y)
        covered_naive += naive.low <= 0 <= naive.high
    assert 0.93 <= covered_cluster / reps <= 0.97
    assert covered_naive / reps < 0.6


def test_pool_weights_families_equally_and_satterthwaite() -> None:
    a = cluster_t([0.0, 0.2, 0.1, 0.3], ["a", "a", "b", "b"])
    many = cluster_t([1.0, 1.2, 1.1, 1.3] * 5, ["c", "c", "d", "d"] * 5)
    p = pool([a, many])
    assert p.mean == pytest.approx((a.mean + many.mean) / 2)
    assert p.se == pytest.approx(math.sqrt(a.se ** 2 + many.se ** 2) / 2)
    # Welch-Satterthwaite by hand: a_f = se_f^2 / 4, df = (sum a)^2 / sum(a^2 / df_f)
    af = np.array([a.se ** 2, many.se ** 2]) / 4
    assert p.df == pytest.approx(af.sum() ** 2 / (af ** 2 / np.array([a.df, many.df])).sum())
    assert p.runs == 24 and p.maps == 4
    assert pool([a]) is a
    assert math.isnan(pool([]).mean)
    assert math.isnan(pool([a, Effect(1.0, float("nan"), float("nan"), 1, 1)]).se)


def test_by_family_and_the_pooled_mean_ignore_run_counts() -> None:
    fams = ["random"] * 4 + ["city"] * 40
    maps = ["r1", "r1", "r2", "r2"] + [f"c{i % 4}" for i in range(40)]
    y = [0.0] * 4 + [1.0] * 40
    out = by_family(y, maps, fams)
    assert set(out) == {"random", "city", "pooled"}
    assert out["pooled"].mean == pytest.approx(0.5)  # not 40/44


def test_p_values_match_the_interval() -> None:
    e = Effect(0.01, 0.004, 9.0, 200, 10)
    lo, _ = e.interval()
    assert lo > 0 and e.p_above(0) < 0.025  # the two-sided 95% interval excludes 0
    assert e.p_below(0) == pytest.approx(1 - e.p_above(0))
    assert e.p_within(0.02) == pytest.approx(max(e.p_above(-0.02), e.p_below(0.02)))
    assert Effect(0.0, 0.0, 3.0, 4, 4).p_above(-0.1) == 0.0
    assert math.isnan(Effect(0.1, float("nan"), float("nan"), 1, 1).p_above())


def analytic_bootstrap_variance(y: np.ndarray) -> float:
    """The exact variance of the two-stage bootstrap mean of one family (maps x seeds)."""
    g, n = y.shape
    between = y.mean(axis=1).var()  # ddof 0: the bootstrap draws from the sample
    within = y.var(axis=1).mean() / n
    return float((between + within) / g)


def test_two_stage_bootstrap_has_its_analytic_variance() -> None:
    rng = np.random.default_rng(3)
    y = rng.normal(0, 1, (8, 1))[:, :] + rng.normal(0, 0.5, (8, 6))
    maps = np.repeat(np.arange(8), 6)
    draws = []
    for i in range(4):
        gen = np.random.default_rng(i)
        from dronerange.experiments.stats import _family_draws

        draws.append(_family_draws(y.ravel(), maps.astype(str), 5000, gen))
    var = np.concatenate(draws).var()
    assert var == pytest.approx(analytic_bootstrap_variance(y), rel=0.05)
    m, lo, hi = two_stage_bootstrap(y.ravel(), maps)
    assert m == pytest.approx(y.mean()) and y.min() <= lo < m < hi <= y.max()
    assert two_stage_bootstrap(y.ravel(), maps) == (m, lo, hi)  # seeded


def test_two_stage_bootstrap_weights_families_equally() -> None:
    y = np.r_[np.full(4, 0.2), np.linspace(0.7, 0.9, 40)]
    fam = ["a"] * 4 + ["b"] * 40
    maps = ["a1", "a1", "a2", "a2"] + [f"b{i % 5}" for i in range(40)]
    m, lo, hi = two_stage_bootstrap(y, maps, fam)
    assert m == pytest.approx((0.2 + 0.8) / 2)
    assert lo <= m <= hi
    m1, lo1, _ = two_stage_bootstrap([0.5], ["a"])
    assert m1 == 0.5 and math.isnan(lo1)


def holm_procedure(p: list[float], alpha: float) -> set[int]:
    """Holm's step-down test as written: stop at the first p_(i) > alpha / (m - i + 1)."""
    order = sorted(range(len(p)), key=lambda i: p[i])
    out: set[int] = set()
    for rank, i in enumerate(order):
        if p[i] > alpha / (len(p) - rank):
            break
        out.add(i)
    return out


def bh_procedure(p: list[float], alpha: float) -> set[int]:
    """Benjamini-Hochberg as written: the largest k with p_(k) <= k alpha / m, and all below."""
    order = sorted(range(len(p)), key=lambda i: p[i])
    k = 0
    for rank, i in enumerate(order, start=1):
        if p[i] <= rank * alpha / len(p):
            k = rank
    return set(order[:k])


@settings(max_examples=80, deadline=None)
@given(st.lists(st.floats(0, 1), min_size=1, max_size=25),
       st.sampled_from([0.01, 0.05, 0.1]))
def test_corrections_reject_what_the_procedures_reject(p: list[float], alpha: float) -> None:
    adj_holm, adj_bh = holm(p), fdr_bh(p)
    assert {i for i, a in enumerate(adj_holm) if a <= alpha} == holm_procedure(p, alpha)
    assert {i for i, a in enumerate(adj_bh) if a <= alpha} == bh_procedure(p, alpha)
    assert (adj_holm >= np.asarray(p) - 1e-15).all() and (adj_bh <= adj_holm + 1e-15).all()


def test_corrections_keep_nan() -> None:
    out = holm([0.01, float("nan"), 0.02])
    assert math.isnan(out[1]) and out[0] == pytest.approx(0.02) and out[2] == pytest.approx(0.02)
    assert math.isnan(fdr_bh([float("nan")])[0])


def test_half_widths_never_print_as_zero() -> None:
    assert format_half(0.00049) == "< 0.0005"
    assert format_half(0.0005) == "0.0005"
    assert format_half(0.004) == "0.0040"
    assert format_half(0.005) == "0.005"
    assert format_effect(0.1234, 0.0123) == "+0.123 ± 0.012"
    assert format_effect(0.1234, float("nan")) == "+0.1234"
    assert format_effect(float("nan"), 0.1) == "—"
    assert "0.000 " not in format_effect(-0.002, 0.0004)


def test_summarise_cluster_is_the_two_stage_bootstrap_per_value() -> None:
    import pandas as pd

    from dronerange.experiments.aggregate import summarise

    rng = np.random.default_rng(5)
    maps = [f"random:seed={i}" for i in range(3)] + [f"grid:n=7,seed={i}" for i in range(3)]
    rows = [{"g": "a", "map": m, "seed": s, "x": rng.random(), "y": rng.random()}
            for m in maps for s in range(4)]
    frame = pd.DataFrame(rows)
    frame.loc[0, "y"] = float("nan")  # e.g. the success rate of a run that accepted nothing
    out = summarise(frame, by=["g"], values=["x", "y"], interval="cluster").iloc[0]
    fams = [m.split(":")[0] for m in frame["map"]]
    for name in ("x", "y"):
        one = frame[name].to_numpy()
        mean, _, _ = two_stage_bootstrap(one, frame["map"], fams)
        assert out[name] == pytest.approx(mean)
        assert out[f"{name}_low"] <= out[name] <= out[f"{name}_high"]
    # the equal-weight mean: the mean of the two families' means
    assert out["x"] == pytest.approx(np.mean([frame["x"][: 12].mean(), frame["x"][12:].mean()]))
    assert out["runs"] == 24
