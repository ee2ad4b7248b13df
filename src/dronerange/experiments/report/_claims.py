"""Every claim of the paper, tested per map family and pooled, with a stated correction.

A claim is a statement about a paired difference (the same map x seed under two
strategies, or two alphas) or a level. Each is tested per family (``random``, ``grid``,
``city``) and pooled over the families with equal weights (:mod:`..stats`), with the
cluster-robust interval (maps are the clusters). A test has a p-value in the claimed
direction: one-sided for "above"/"below", two one-sided tests (TOST) for "about"/"close",
the largest of its steps' p-values for a trend (every step must move the claimed way: an
intersection-union test needs no correction of its own). A verdict **holds** when the
p-value is below :data:`LEVEL` (0.025: the two-sided 95% interval lies on the claimed
side), before and after Holm's correction over every test of the table.

Learning speed (the paper's headline) is the number of requests a run needs before its
recall or edge coverage first reaches 0.8, 0.9 and 0.95, interpolated linearly between
evaluations (the early, dense ones where the plan has them), paired Frontier - ShortestPath.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from dronerange.experiments.aggregate import with_rates
from dronerange.experiments.figure import FAMILY_ORDER, label, map_family_of
from dronerange.experiments.stats import Effect, by_family, first_crossing, format_effect, holm
from dronerange.experiments.table import PAPER_TABLE, alpha_label

LEVEL = 0.025  # one-sided: the two-sided 95% interval on the claimed side
SIMILAR = 0.02  # "about the same": the difference within +-0.02
CLOSE = 0.05  # "close to Optimal": within +-0.05
FULL = 0.9995  # "reaches 100%": at least 0.9995 (1.000 at three digits)
LITTLE = 0.05  # "rises only a little": by more than 0 and at most 0.05
THRESHOLDS = (0.8, 0.9, 0.95)
SPEED_METRICS = ("recall", "edge_coverage")
POOLED = "pooled"
CORRECTION = "Holm"


@dataclass(frozen=True)
class Verdict:
    """One claim in one family: the tested effect(s), the p-value and the evidence text."""

    effect: Effect
    p: float
    text: str
    note: str = ""

    @property
    def testable(self) -> bool:
        """Whether the family has an interval (two maps or more)."""
        return bool(np.isfinite(self.p))

    @property
    def holds(self) -> bool:
        """The claim holds here before any correction."""
        return self.testable and self.p < LEVEL


@dataclass
class Claim:
    """A claim of the paper with its verdict per family and pooled."""

    key: str
    claim: str
    section: str  # "figure", "speed" or "table"
    verdicts: dict[str, Verdict]
    adjusted: dict[str, float] = field(default_factory=dict)  # after the correction

    def holds(self, family: str = POOLED, *, corrected: bool = False) -> bool:
        """The verdict in ``family``, before or after the correction."""
        v = self.verdicts.get(family)
        if v is None or not v.testable:
            return False
        p = self.adjusted.get(family, v.p) if corrected else v.p
        return bool(p < LEVEL)


def families_of(points: pd.DataFrame) -> list[str]:
    """The families of ``points``' maps, in the paper's order (random, grid, city)."""
    found = dict.fromkeys(map_family_of(str(m)) for m in points["map"].unique())
    return sorted(found, key=lambda f: (FAMILY_ORDER.index(f) if f in FAMILY_ORDER
                                        else len(FAMILY_ORDER), f))


def _select(frame: pd.DataFrame, cond: Mapping[str, object]) -> pd.DataFrame:
    mask = np.ones(len(frame), dtype=bool)
    for col, value in cond.items():
        if isinstance(value, float):
            mask &= np.isclose(frame[col].to_numpy(dtype=float), value)
        else:
            mask &= (frame[col] == value).to_numpy()
    return frame[mask]


def paired(frame: pd.DataFrame, metric: str, a: Mapping[str, object],
           b: Mapping[str, object]) -> dict[str, Effect]:
    """``metric(a) - metric(b)`` over the runs (map x seed) both have, per family and pooled."""
    left = _select(frame, a).set_index(["map", "seed"])[metric]
    right = _select(frame, b).set_index(["map", "seed"])[metric]
    diff = (left - right).dropna()
    maps = diff.index.get_level_values("map").astype(str).to_numpy()
    return by_family(diff.to_numpy(dtype=float), maps, [map_family_of(m) for m in maps])


def levels(frame: pd.DataFrame, metric: str, cond: Mapping[str, object]) -> dict[str, Effect]:
    """``metric`` under ``cond`` per family and pooled (cluster-robust, equal weights)."""
    rows = _select(frame, cond)
    maps = rows["map"].astype(str).to_numpy()
    return by_family(rows[metric].to_numpy(dtype=float), maps,
                     [map_family_of(m) for m in maps])


def _runs(e: Effect) -> str:
    return f"{e.runs} runs, {e.maps} maps"


def _verdicts(effects: Mapping[str, Effect], test: Callable[[Effect], float],
              fmt: Callable[[Effect], str] | None = None) -> dict[str, Verdict]:
    fmt = fmt or (lambda e: format_effect(e.mean, e.half_width()))
    return {f: Verdict(e, test(e), fmt(e)) for f, e in effects.items()}


def figure_claims(final: pd.DataFrame, belief: str) -> list[Claim]:
    """Frontier, Optimal and Random against ShortestPath at the end of the figure's runs."""
    claims: list[Claim] = []
    have = set(final["strategy"])
    sp, fr = ({"strategy": s, "belief": belief} for s in ("shortest-path", "frontier"))
    if {"frontier", "shortest-path"} <= have:
        for metric in ("precision", "edge_coverage"):
            name = metric.replace("_", " ")
            claims.append(Claim(f"frontier-{metric}", f"Frontier's {name} is above "
                                "ShortestPath's", "figure",
                                _verdicts(paired(final, metric, fr, sp),
                                          lambda e: e.p_above(0.0))))
        claims.append(Claim("frontier-recall", "Frontier's recall is about ShortestPath's "
                            f"(within ±{SIMILAR})", "figure",
                            _verdicts(paired(final, "recall", fr, sp),
                                      lambda e: e.p_within(SIMILAR))))
    if "optimal" in have:
        opt = {"strategy": "optimal", "belief": belief}
        if "frontier" in have:
            claims.append(Claim("frontier-optimal", "Frontier's edge coverage is close to "
                                f"Optimal's (within ±{CLOSE})", "figure",
                                _verdicts(paired(final, "edge_coverage", opt, fr),
                                          lambda e: e.p_within(CLOSE))))
        full = levels(final, "edge_coverage", opt)
        shares = _share_at_one(final, opt)
        claims.append(Claim("optimal-full", f"Optimal reaches 100% edge coverage (mean at "
                            f"least {FULL})", "figure",
                            {f: Verdict(e, e.p_above(FULL),
                                        format_effect(e.mean, e.half_width(), signed=False),
                                        f"{shares.get(f, 0.0):.0%} of runs at 1.000")
                             for f, e in full.items()}))
    if {"random", "shortest-path", "frontier"} <= have:
        rnd = {"strategy": "random", "belief": belief}
        vs_sp, vs_fr = paired(final, "recall", rnd, sp), paired(final, "recall", rnd, fr)
        claims.append(Claim("random-recall", "Random's recall is low (below ShortestPath's "
                            "and Frontier's)", "figure",
                            {f: Verdict(e, max(e.p_below(0.0), vs_fr[f].p_below(0.0)),
                                        f"{format_effect(e.mean, e.half_width())} vs SP, "
                                        f"{format_effect(vs_fr[f].mean, vs_fr[f].half_width())}"
                                        " vs Frontier")
                             for f, e in vs_sp.items() if f in vs_fr}))
    return claims


def _share_at_one(frame: pd.DataFrame, cond: Mapping[str, object]) -> dict[str, float]:
    rows = _select(frame, cond)
    fam = [map_family_of(str(m)) for m in rows["map"]]
    full = rows["edge_coverage"].to_numpy(dtype=float) >= 1.0
    out = {f: float(full[np.array(fam) == f].mean()) for f in dict.fromkeys(fam)}
    out[POOLED] = float(np.mean(list(out.values()))) if out else float("nan")
    return out


def first_reach(curve: pd.DataFrame, metric: str, threshold: float) -> float:
    """Requests until ``metric`` first reaches ``threshold``, linear between evaluations.

    ``curve`` is one run's points (``requests_done``, ``metric``). Reached at the first
    evaluation: that evaluation's request count. Never reached: NaN.

    >>> c = pd.DataFrame({"requests_done": [10, 20, 30], "recall": [0.5, 0.7, 0.9]})
    >>> first_reach(c, "recall", 0.8), first_reach(c, "recall", 0.4), first_reach(c, "recall", 1)
    (25.0, 10.0, nan)
    """
    c = curve.sort_values("requests_done")
    return first_crossing(c["requests_done"].to_numpy(dtype=float), c[metric].to_numpy(dtype=float),
                          threshold)


def reach_times(points: pd.DataFrame, metric: str, threshold: float) -> pd.DataFrame:
    """Per run (map, seed, strategy, belief): requests until ``metric`` reaches ``threshold``."""
    records = []
    for (m, s, st, b), run in points.groupby(["map", "seed", "strategy", "belief"]):
        records.append({"map": m, "seed": s, "strategy": st, "belief": b,
                        "requests": first_reach(run, metric, threshold)})
    return pd.DataFrame.from_records(records,
                                     columns=["map", "seed", "strategy", "belief", "requests"])


def speed_claims(curves: pd.DataFrame, belief: str) -> list[Claim]:
    """Learning speed: Frontier - ShortestPath requests to reach each threshold (alpha 0)."""
    if not {"frontier", "shortest-path"} <= set(curves["strategy"]):
        return []
    runs = curves[np.isclose(curves["alpha"].astype(float), 0.0)
                  & curves["strategy"].isin(["frontier", "shortest-path"])
                  & (curves["belief"] == belief)]
    claims = []
    for metric in SPEED_METRICS:
        for threshold in THRESHOLDS:
            times = reach_times(runs, metric, threshold)
            effects = paired(times, "requests", {"strategy": "frontier"},
                             {"strategy": "shortest-path"})
            missed = _never_reached(times)
            name = metric.replace("_", " ")
            claims.append(Claim(
                f"speed-{metric}-{threshold}", f"Frontier reaches {name} {threshold} in "
                "fewer requests than ShortestPath", "speed",
                {f: Verdict(e, e.p_below(0.0), _requests_text(e), missed.get(f, ""))
                 for f, e in effects.items()}))
    return claims


def _never_reached(times: pd.DataFrame) -> dict[str, str]:
    """Per family (and pooled): how many runs of each strategy never reached the threshold."""
    missing = times[times["requests"].isna()]
    out: dict[str, str] = {}
    fams = [map_family_of(str(m)) for m in times["map"]]
    missing_fams = np.array([map_family_of(str(m)) for m in missing["map"]], dtype=object)
    for family in [*dict.fromkeys(fams), POOLED]:
        rows = missing if family == POOLED else missing[missing_fams == family]
        fr = int((rows["strategy"] == "frontier").sum())
        sp = int((rows["strategy"] == "shortest-path").sum())
        if fr or sp:
            out[family] = f"never reached by Frontier in {fr} runs, by ShortestPath in {sp}"
    return out


def _requests_text(e: Effect) -> str:
    if not np.isfinite(e.mean):
        return "—"
    h = e.half_width()
    return f"{e.mean:+.1f}" + ("" if not np.isfinite(h) else f" ± {h:.1f}") + " requests"


TRENDS = (("acceptance_rate", +1, "acceptance rises"), ("success_rate", -1, "success falls"),
          ("precision", +1, "precision rises"), ("recall", -1, "recall falls slightly"))


def step_effects(table: pd.DataFrame, strategy: str, belief: str, metric: str
                 ) -> list[tuple[float, float, dict[str, Effect]]]:
    """Each consecutive alpha step's paired change ``(lo, hi, effects)``, smallest alpha first."""
    rows = table[(table["strategy"] == strategy) & (table["belief"] == belief)]
    alphas = sorted(float(a) for a in rows["alpha"].unique())
    return [(lo, hi, paired(rows, metric, {"alpha": hi}, {"alpha": lo}))
            for lo, hi in itertools.pairwise(alphas)]


def table_claims(table: pd.DataFrame, belief: str) -> list[Claim]:
    """The alpha trends step by step, and Frontier against ShortestPath at alpha 0.

    ``table`` holds one row per run and alpha at the table's request count, with rates.
    """
    claims: list[Claim] = []
    for strategy in ("shortest-path", "frontier"):
        if strategy not in set(table["strategy"]):
            continue
        for metric, sign, words in TRENDS:
            steps = step_effects(table, strategy, belief, metric)
            if not steps:
                continue
            fams = list(steps[0][2])
            verdicts = {}
            for f in fams:
                effects = [s[2][f] for s in steps if f in s[2]]
                ps = [e.p_above(0.0) if sign > 0 else e.p_below(0.0) for e in effects]
                agree = sum(p < LEVEL for p in ps)
                verdicts[f] = Verdict(effects[-1], max(ps), f"{agree} of {len(ps)} steps",
                                      "; ".join(format_effect(e.mean, e.half_width())
                                                for e in effects))
            claims.append(Claim(f"alpha-{metric}-{strategy}", f"{label(strategy)}: {words} "
                                "with alpha, every step", "table", verdicts))
        rows = table[(table["strategy"] == strategy) & (table["belief"] == belief)]
        alphas = sorted(float(a) for a in rows["alpha"].unique())
        if len(alphas) >= 2:
            change = paired(rows, "delivery_rate", {"alpha": alphas[-1]}, {"alpha": alphas[0]})
            claims.append(Claim(
                f"alpha-delivery-{strategy}", f"{label(strategy)}: delivery rises with alpha, "
                f"only a little ({alpha_label(alphas[0])} -> {alpha_label(alphas[-1])}: by "
                f"more than 0, at most {LITTLE})", "table",
                _verdicts(change, lambda e: max(e.p_above(0.0), e.p_below(LITTLE)))))
    if {"shortest-path", "frontier"} <= set(table["strategy"]):
        at0 = table[np.isclose(table["alpha"].astype(float), 0.0)]
        fr, sp = ({"strategy": s, "belief": belief} for s in ("frontier", "shortest-path"))
        p_sp, p_fr = PAPER_TABLE["shortest-path"][0.0], PAPER_TABLE["frontier"][0.0]
        for key, metric, index, above, words in (
                ("frontier-accepts-more", "acceptance_rate", 0, True, "accepts more"),
                ("frontier-success-lower", "success_rate", 1, False, "succeeds less often"),
                ("frontier-delivers-more", "delivery_rate", 2, True, "delivers more")):
            at_zero = paired(at0, metric, fr, sp)
            claims.append(Claim(key, f"Frontier {words} than ShortestPath at alpha 0 (paper: "
                                f"{p_fr[index]:.3f} vs {p_sp[index]:.3f})", "table",
                                _verdicts(at_zero, (lambda e: e.p_above(0.0)) if above
                                          else (lambda e: e.p_below(0.0)))))
    return claims


def correct(claims: Sequence[Claim]) -> None:
    """Holm's correction over every testable verdict of ``claims`` (sets ``adjusted``)."""
    where = [(c, f) for c in claims for f, v in c.verdicts.items() if v.testable]
    adjusted = holm([c.verdicts[f].p for c, f in where])
    for (c, f), p in zip(where, adjusted, strict=True):
        c.adjusted[f] = float(p)


def all_claims(points: pd.DataFrame, belief: str, *, figure_requests: int,
               table_requests: int, speed: bool = True) -> list[Claim]:
    """Every claim on the report's points (one row per run and evaluation), corrected.

    ``points`` has every evaluation of every run: the figure's claims read the alpha 0
    runs after ``figure_requests``, the table's every alpha after ``table_requests``, and
    learning speed every evaluation of the alpha 0 runs (``speed``).
    """
    done = points["requests_done"]
    final = points[(done == figure_requests) & np.isclose(points["alpha"].astype(float), 0)]
    table = with_rates(points[done == table_requests])
    claims = figure_claims(final, belief)
    if speed:
        claims += speed_claims(points[done <= figure_requests], belief)
    claims += table_claims(table, belief)
    correct(claims)
    return claims


def paper_trends() -> list[tuple[str, str, bool, str]]:
    """The same trend tests on the paper's own Table I (point values: no intervals).

    Returns ``(claim, values, holds, steps)``: a trend holds on the paper's numbers when
    every step moves the claimed way.
    """
    out = []
    names = ("acceptance_rate", "success_rate", "delivery_rate", "recall", "precision")
    for strategy in ("shortest-path", "frontier"):
        rows = PAPER_TABLE[strategy]
        alphas = sorted(rows)
        for metric, sign, words in TRENDS:
            i = names.index(metric)
            series = [rows[a][i] for a in alphas]
            steps = np.diff(series)
            against = [f"{alpha_label(alphas[j])} -> {alpha_label(alphas[j + 1])} "
                       f"{steps[j]:+.3f}" for j in range(len(steps)) if steps[j] * sign <= 0]
            out.append((f"{label(strategy)}: {words} with alpha, every step",
                        ", ".join(f"{v:.3f}" for v in series), not against,
                        "every step the claimed way" if not against
                        else "against: " + "; ".join(against)))
        d = [rows[a][2] for a in alphas]
        change = d[-1] - d[0]
        out.append((f"{label(strategy)}: delivery rises with alpha, only a little",
                    ", ".join(f"{v:.3f}" for v in d), bool(0 < change <= LITTLE),
                    f"change {change:+.3f}"))
    return out


def _cell(claim: Claim, family: str) -> str:
    v = claim.verdicts.get(family)
    if v is None:
        return "—"
    if not v.testable:
        return "untestable"
    before, after = claim.holds(family), claim.holds(family, corrected=True)
    if before and after:
        return "holds"
    if before:
        return f"holds; **no** after {CORRECTION}"
    return "**no**"


def claims_md(claims: Sequence[Claim], families: Sequence[str]) -> str:
    """The verdict table (before and after the correction) and the effect table."""
    if not claims:
        return ""
    cols = [*families, POOLED]
    names = [f"{f} maps" for f in families] + ["pooled (families weighted equally)"]
    tested = [(c, f) for c in claims for f in cols if f in c.verdicts
              and c.verdicts[f].testable]
    before = sum(c.holds(f) for c, f in tested)
    after = sum(c.holds(f, corrected=True) for c, f in tested)
    out = [f"Verdicts per map family: of {len(tested)} tests, {before} hold before "
           f"{CORRECTION}'s correction over all {len(tested)} and {after} after it. A verdict "
           f"holds when its p-value in the claimed direction is below {LEVEL} (the 95% "
           "cluster-robust interval lies on the claimed side; *about* and *close* are "
           "two one-sided tests; a trend needs every step).", "",
           "| claim | " + " | ".join(names) + " |", "|---|" + "---|" * len(cols)]
    out += [f"| {c.claim} | " + " | ".join(_cell(c, f) for f in cols) + " |" for c in claims]
    out += ["", "The effects behind them (paired difference, mean ± 95% cluster-robust "
            "half-width; for a trend the share of steps that move the claimed way):", "",
            "| claim | " + " | ".join(names) + " |", "|---|" + "---|" * len(cols)]
    for c in claims:
        cells = []
        for f in cols:
            v = c.verdicts.get(f)
            cells.append("—" if v is None else v.text + (f" ({_runs(v.effect)})"
                                                          if f == POOLED else ""))
        out.append(f"| {c.claim} | " + " | ".join(cells) + " |")
    notes = [(c, [f"{f} {c.verdicts[f].note}" for f in cols
                  if f in c.verdicts and c.verdicts[f].note])
             for c in claims if c.section != "table"]
    if any(parts for _, parts in notes):
        out += ["", "Runs behind the effects (a pair counts only when both strategies reach "
                "the threshold):", ""]
        out += [f"* {c.claim}: " + "; ".join(parts) + "." for c, parts in notes if parts]
    steps = [c for c in claims if c.key.startswith("alpha-") and "delivery" not in c.key]
    if steps:
        out += ["", "The trends step by step (each alpha step's paired change, mean ± 95% "
                "cluster-robust half-width):", "", "| claim | family | steps |",
                "|---|---|---|"]
        for c in steps:
            out += [f"| {c.claim} | {f} | {c.verdicts[f].note} |" for f in cols
                    if f in c.verdicts]
    return "\n".join(out) + "\n"


def paper_trends_md() -> str:
    """The trend tests applied to the paper's own Table I, as a Markdown table."""
    rows = paper_trends()
    out = ["The same trend tests on the paper's own Table I (its printed means; it gives no "
           "intervals, so a step holds when it moves the claimed way at all):", "",
           "| claim | paper's values (0% ... 50%) | on the paper's numbers | steps |",
           "|---|---|---|---|"]
    out += [f"| {claim} | {values} | {'holds' if ok else '**no**'} | {steps} |"
            for claim, values, ok, steps in rows]
    failed = [claim for claim, _, ok, _ in rows if not ok]
    if failed:
        out += ["", f"On its own numbers the paper fails {len(failed)} of {len(rows)} of "
                "these tests: " + "; ".join(failed) + "."]
    return "\n".join(out) + "\n"


__all__ = ["CLOSE", "CORRECTION", "FULL", "LEVEL", "LITTLE", "POOLED", "SIMILAR",
           "THRESHOLDS", "Claim", "Verdict", "all_claims", "claims_md", "correct", "families_of",
           "figure_claims", "first_reach", "levels", "paired", "paper_trends", "paper_trends_md",
           "reach_times",
           "speed_claims", "step_effects", "table_claims"]
