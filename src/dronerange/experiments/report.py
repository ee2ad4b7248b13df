"""``REPORT.md``: the figure, the table, the settings, the wall time, and an honest comparison.

Every number in the report is computed here from the job files of a results
folder; the verdicts ("holds" / "does not hold") come from paired comparisons
over runs (the same map x seed meets the same requests under every strategy),
with 95% Student-t intervals on the per-run differences.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from dronerange.experiments.aggregate import mean_ci, with_rates
from dronerange.experiments.figure import (
    draw_figure,
    figure_curves,
    figure_note,
    label,
    write_figure,
)
from dronerange.experiments.profiles import Plan
from dronerange.experiments.sweep import Store, format_seconds, machine
from dronerange.experiments.table import alpha_label, markdown_table, table_values, write_table

SIMILAR = 0.02  # |difference| of means below which two recalls count as "similar"
MONOTONE_SLACK = 0.005  # a step against the trend smaller than this is noise


@dataclass(frozen=True)
class Check:
    """One claim of the paper tested on our runs."""

    key: str
    claim: str
    holds: bool
    evidence: str


def _paired(final: pd.DataFrame, metric: str, a: Mapping[str, object],
            b: Mapping[str, object]
            ) -> tuple[float, float, int]:
    """Mean and 95% half-width of ``metric(a) - metric(b)`` over runs present in both."""
    def select(cond: Mapping[str, object]) -> pd.Series:
        mask = np.ones(len(final), dtype=bool)
        for col, value in cond.items():
            mask &= (final[col] == value).to_numpy()
        return final[mask].set_index(["map", "seed"])[metric]

    diff = (select(a) - select(b)).dropna()
    ci = mean_ci(diff.to_numpy())
    return ci.mean, ci.half_width, ci.n


def _fmt_diff(mean: float, half: float) -> str:
    if np.isnan(half):
        return f"{mean:+.3f}"
    return f"{mean:+.3f} ± {half:.3f}"


def figure_checks(final: pd.DataFrame, belief: str, requests: int) -> list[Check]:
    """Frontier vs ShortestPath (and Optimal) at the end of the figure's runs."""
    checks: list[Check] = []
    strategies = set(final["strategy"])
    if not {"frontier", "shortest-path"} <= strategies:
        return checks
    fr = {"strategy": "frontier", "belief": belief}
    sp = {"strategy": "shortest-path", "belief": belief}
    for metric in ("precision", "edge_coverage"):
        m, h, n = _paired(final, metric, fr, sp)
        name = metric.replace("_", " ")
        holds = bool(m - (0 if np.isnan(h) else h) > 0)
        checks.append(Check(f"frontier-{metric}", f"Frontier's {name} is above ShortestPath's",
                            holds, f"Frontier - ShortestPath after {requests} requests: "
                                   f"{_fmt_diff(m, h)} over {n} paired runs"))
    m, h, n = _paired(final, "recall", fr, sp)
    checks.append(Check("frontier-recall", "Frontier's recall is about ShortestPath's",
                        bool(abs(m) <= SIMILAR),
                        f"Frontier - ShortestPath recall: {_fmt_diff(m, h)} over {n} runs "
                        f"(similar means |difference| <= {SIMILAR})"))
    if "optimal" in strategies:
        m, h, n = _paired(final, "edge_coverage", {"strategy": "optimal", "belief": belief}, fr)
        checks.append(Check("frontier-optimal", "Frontier's edge coverage is close to "
                            "Optimal's", bool(abs(m) <= 0.05),
                            f"Optimal - Frontier edge coverage: {_fmt_diff(m, h)} over {n} runs"
                            " (close means <= 0.05)"))
    return checks


def _trend(values: pd.DataFrame, strategy: str, belief: str, metric: str) -> pd.Series:
    rows = values[(values["strategy"] == strategy) & (values["belief"] == belief)]
    return rows.sort_values("alpha").set_index("alpha")[metric]


def table_checks(values: pd.DataFrame, per_run: pd.DataFrame, belief: str) -> list[Check]:
    """The alpha trends the paper reports, per strategy.

    A trend holds when the means move the claimed way at every step (up to
    ``MONOTONE_SLACK`` against it) and the paired per-run change from the
    smallest to the largest alpha is significant (its 95% interval excludes 0).
    """
    checks: list[Check] = []
    wanted = [("acceptance_rate", +1, "acceptance rises"), ("success_rate", -1, "success falls"),
              ("precision", +1, "precision rises"), ("recall", -1, "recall falls slightly")]
    for strategy in ("shortest-path", "frontier"):
        if strategy not in set(values["strategy"]):
            continue
        for metric, sign, words in wanted:
            series = _trend(values, strategy, belief, metric)
            if len(series) < 2:
                continue
            steps = np.diff(series.to_numpy()) * sign
            monotone = bool((steps >= -MONOTONE_SLACK).all())
            lo, hi = float(str(series.index[0])), float(str(series.index[-1]))
            m, h, n = _paired(per_run, metric, {"strategy": strategy, "belief": belief,
                                                "alpha": hi},
                              {"strategy": strategy, "belief": belief, "alpha": lo})
            significant = bool(m * sign - (0 if np.isnan(h) else h) > 0)
            text = ", ".join(f"{alpha_label(float(str(a)))} {v:.3f}"
                             for a, v in series.items())
            text += (f"; paired change {alpha_label(lo)} -> {alpha_label(hi)}: "
                     f"{_fmt_diff(m, h)} over {n} runs")
            checks.append(Check(f"alpha-{metric}", f"{label(strategy)}: {words} with "
                                "alpha", monotone and significant, text))
        d = _trend(values, strategy, belief, "delivery_rate")
        if len(d) >= 2:
            change = float(d.iloc[-1] - d.iloc[0])
            first = alpha_label(float(str(d.index[0])))
            last = alpha_label(float(str(d.index[-1])))
            checks.append(Check("alpha-delivery", f"{label(strategy)}: delivery rises "
                                "only a little with alpha (paper: +0.034 and +0.015)",
                                bool(0 <= change <= 0.05),
                                f"delivery {first} {d.iloc[0]:.3f} -> {last} {d.iloc[-1]:.3f} "
                                f"({change:+.3f}; a little means at most +0.05)"))
    if {"shortest-path", "frontier"} <= set(values["strategy"]):
        m, h, n = _paired(per_run[per_run["alpha"] == 0.0], "acceptance_rate",
                          {"strategy": "frontier", "belief": belief},
                          {"strategy": "shortest-path", "belief": belief})
        if n:
            checks.append(Check("frontier-accepts-more", "Frontier accepts more than "
                                "ShortestPath at alpha 0 (paper: 0.724 vs 0.534)",
                                bool(m - (0 if np.isnan(h) else h) > 0),
                                f"Frontier - ShortestPath acceptance: {_fmt_diff(m, h)} "
                                f"over {n} runs"))
    return checks


def residual_changes(final: pd.DataFrame, table_final: pd.DataFrame | None,
                     table_requests: int) -> list[str]:
    """Residual minus paper belief, per strategy, paired over runs."""
    lines: list[str] = []
    if not {"paper", "residual"} <= set(final["belief"]):
        return lines
    for strategy in sorted(set(final["strategy"])):
        parts = []
        for metric in ("recall", "precision", "edge_coverage"):
            m, h, _ = _paired(final, metric, {"strategy": strategy, "belief": "residual"},
                              {"strategy": strategy, "belief": "paper"})
            parts.append(f"{metric.replace('_', ' ')} {_fmt_diff(m, h)}")
        lines.append(f"* {label(strategy)} (end of the figure's runs): " + ", ".join(parts))
    if table_final is not None and {"paper", "residual"} <= set(table_final["belief"]):
        for strategy in sorted(set(table_final["strategy"])):
            if strategy not in ("shortest-path", "frontier"):
                continue
            parts = []
            for metric in ("acceptance_rate", "success_rate", "delivery_rate", "precision"):
                m, h, _ = _paired(table_final[table_final["alpha"] == 0.0], metric,
                                  {"strategy": strategy, "belief": "residual"},
                                  {"strategy": strategy, "belief": "paper"})
                parts.append(f"{metric.replace('_rate', '').replace('_', ' ')} "
                             f"{_fmt_diff(m, h)}")
            lines.append(f"* {label(strategy)} (alpha 0, after {table_requests} requests): "
                         + ", ".join(parts))
    return lines


# Likely reasons when a claim does not hold here (keyed by the check's key suffix).
REASONS = {
    "frontier-precision": (
        "Frontier flies detours `<v_a, dest, v_b>` around the frontier, which measure edges "
        "ShortestPath never tries; where it does not help precision here, the learned "
        "regression `W` already generalises well from ShortestPath's own flights on these "
        "maps, so the extra measurements mostly confirm what it predicts."),
    "frontier-edge_coverage": (
        "Frontier's detours use one in- and one out-edge of the destination; on our maps "
        "ShortestPath's trips already cover most optimal edges (the belief's mean-shortest "
        "walks under random priors vary widely between buckets), leaving little to gain."),
    "frontier-recall": (
        "Frontier rejects a request whose detour fails even when the shortest trip would "
        "pass (Algorithm 1), and with probability beta it explores instead of serving; this "
        "shifts its learned set, so its recall can differ from ShortestPath's."),
    "frontier-optimal": (
        "Optimal is handed the true energies and flies exactly the optimal walks; Frontier "
        "only explores next to destinations it is asked for, so some optimal edges stay "
        "unflown after a few thousand requests, as the paper itself anticipates."),
    "alpha-acceptance_rate": (
        "a larger alpha accepts trips whose predicted energy exceeds the true budget, so "
        "acceptance should rise; if it does not, the belief's sigma is too small for the "
        "virtual budget to change decisions."),
    "alpha-success_rate": (
        "the extra trips alpha admits are the risky ones; success falls unless the belief's "
        "uncertainty is large compared with alpha x B."),
    "alpha-precision": (
        "our precision is high already at alpha 0: the panel metric is evaluated at alpha 0 "
        "with phi 0.95 and our `paper` belief is cautious (sigma shrinks only near measured "
        "edges), so false positives are rare and more risky exploration cannot lift it "
        "much; meanwhile failed flights teach the belief that far destinations are costly."),
    "alpha-recall": (
        "more exploration measures more edges far from the base, which makes far "
        "destinations look reachable again; our recall is not pulled toward Random's."),
    "alpha-delivery": (
        "alpha admits trips the belief thinks are slightly over budget; here many of them "
        "succeed (or fail) in a different proportion than in the paper's Java simulator, "
        "whose energy constants and shelter model we do not know."),
    "frontier-accepts-more": (
        "at alpha 0 Frontier spends beta of its requests on detours whose own test can "
        "reject, and otherwise accepts exactly what ShortestPath would; it accepts more only "
        "once its better precision has grown its learned set."),
}


def _reason(check: Check) -> str:
    return REASONS.get(check.key, "")


def _checks_md(checks: Sequence[Check]) -> str:
    lines = ["| claim (paper) | here | evidence |", "|---|---|---|"]
    for c in checks:
        lines.append(f"| {c.claim} | {'holds' if c.holds else '**does not hold**'} | "
                     f"{c.evidence} |")
    failing = [c for c in checks if not c.holds and _reason(c)]
    if failing:
        lines.append("")
        lines.append("Likely reasons where a claim does not hold:")
        lines.append("")
        lines.extend(f"* *{c.claim}*: {_reason(c)}" for c in failing)
    return "\n".join(lines)


def write_report(plan: Plan, folder: str | Path, *, report_path: str | Path,
                 assets: str | Path) -> Path:
    """Read the finished figure and table jobs of ``plan`` in ``folder``; write the report."""
    store = Store(folder)
    report_path = Path(report_path)
    assets = Path(assets)
    assets.mkdir(parents=True, exist_ok=True)
    fig_points = store.read(plan.figure_jobs())
    table_jobs = plan.table_jobs(reuse_figure=True)
    table_points = store.read(table_jobs)
    note = figure_note(plan)
    write_figure(fig_points, folder, note=note)
    curves = figure_curves(fig_points)
    rel = _relative(assets, report_path.parent)
    figure_files = {"all": assets / "figure.png"}
    draw_figure(curves, figure_files["all"], note=note)
    for belief in plan.beliefs:
        if len(plan.beliefs) > 1:
            figure_files[belief] = assets / f"figure_{belief}.png"
            draw_figure(curves[curves["belief"] == belief], figure_files[belief],
                        note=note + f"; {belief} belief")
    values = table_values(table_points, plan.table_requests)
    write_table(values, folder, requests=plan.table_requests, note=plan.describe(),
                points=table_points)
    final = fig_points[fig_points["requests_done"] == plan.figure_requests]
    at_table = with_rates(table_points[table_points["requests_done"] == plan.table_requests])

    history = store.history()
    per_job = pd.concat([fig_points, table_points]).drop_duplicates("job")
    core_s = float(per_job["run_time_s"].sum())
    cpu_s = float(per_job["cpu_time_s"].sum()) if "cpu_time_s" in per_job else float("nan")
    n_requests = int(per_job["requests"].sum())
    runs = len(plan.maps) * len(plan.seeds)

    out: list[str] = []
    out.append("# Reproducing Au, *Extending the Range of Drone-based Delivery Services by "
               "Exploration*\n")
    out.append(f"Generated by `dronerange reproduce report --profile {plan.profile}` on "
               f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; do not edit by hand. "
               f"Profile **{plan.profile}**"
               + (" — a reduced version of the paper's experiments (fewer maps and seeds "
                  "than the paper's 600 runs a point; the paper's request counts)."
                  if plan.profile != "paper" else " — the paper's size.") + "\n")
    out.append("## Settings\n")
    out.append(f"* {plan.describe()}.")
    out.append(f"* Maps ({len(plan.maps)}): " + ", ".join(f"`{m}`" for m in plan.maps) + ".")
    out.append(f"* Run seeds: {', '.join(map(str, plan.seeds))}; a run = map x seed, "
               f"{runs} runs per point. Every strategy meets the same requests and the same "
               "prior in a run (streams from (map seed, run seed)).")
    out.append(f"* Figure: strategies {', '.join(label(s) for s in plan.figure_strategies)}; "
               f"{plan.figure_requests} requests; alpha 0. Table: "
               f"{', '.join(label(s) for s in plan.table_strategies)}; alphas "
               f"{', '.join(alpha_label(a) for a in plan.alphas)}; {plan.table_requests} "
               "requests; the alpha 0 row is read from the figure's runs after "
               f"{plan.table_requests} requests (a run's first m requests are an m-request run)."
               if plan.can_reuse_figure else "")
    out.append(f"* Metrics (DESIGN §6): recall, precision and edge coverage are means over a "
               f"fixed panel of {plan.panel_size} configurations drawn from the run's seed, "
               f"evaluated every {plan.eval_every} requests and after the last (the paper "
               "evaluates at each request's own configuration). Rates count the first "
               f"{plan.table_requests} requests. Intervals: 95% Student-t over runs.")
    out.append(f"* Compute: {len(per_job)} jobs, {n_requests:,} simulated requests; the jobs "
               f"ran {format_seconds(core_s)} in total ({format_seconds(cpu_s)} of CPU time), "
               f"{1e3 * cpu_s / max(n_requests, 1):.2f} ms of CPU per request (evaluation "
               "included).")
    for entry in history:
        if entry.get("description") in ("report", "figure", "table") and entry.get("ran"):
            out.append(f"* Sweep finished {entry['finished_utc']}: {entry['ran']} jobs in "
                       f"{format_seconds(entry['wall_s'])} wall on {entry['executor']} "
                       f"({entry.get('machine', '')}).")
    out.append(f"* Report written on: {machine()}.\n")

    out.append("## Experiment 1: learning curves (the paper's figure)\n")
    out.append(f"![figure]({rel}/figure.png)\n")
    for belief in plan.beliefs:
        if belief in figure_files:
            out.append(f"![{belief} belief]({rel}/figure_{belief}.png)\n")
    out.append(f"Values after {plan.figure_requests} requests (mean ± 95% CI over {runs} "
               "runs):\n")
    out.append("| strategy | belief | recall | precision | edge coverage |")
    out.append("|---|---|---:|---:|---:|")
    end = curves[curves["requests_done"] == plan.figure_requests]
    for _, row in end.iterrows():
        cells = [f"{row[m]:.3f} ± {row[m + '_ci']:.3f}"
                 for m in ("recall", "precision", "edge_coverage")]
        out.append(f"| {label(str(row['strategy']))} | {row['belief']} | "
                   + " | ".join(cells) + " |")
    out.append("")
    for belief in plan.beliefs:
        checks = figure_checks(final, belief, plan.figure_requests)
        if checks:
            out.append(f"Paper's claims, `{belief}` belief:\n")
            out.append(_checks_md(checks) + "\n")

    out.append("## Experiment 2: the virtual budget increase alpha (the paper's Table I)\n")
    out.append(markdown_table(values, requests=plan.table_requests))
    for belief in plan.table_beliefs or plan.beliefs:
        checks = table_checks(values, at_table, belief)
        if checks:
            out.append(f"Paper's claims, `{belief}` belief:\n")
            out.append(_checks_md(checks) + "\n")

    fig_at_table = with_rates(fig_points[fig_points["requests_done"] == plan.table_requests])
    lines = residual_changes(final, fig_at_table, plan.table_requests)
    if lines:
        out.append("## What the `residual` belief changes\n")
        out.append("`residual` adds to the regression `W` the distance-weighted mean residual "
                   "of nearby measured edges, so a sheltered street teaches its neighbours "
                   "(DESIGN §5). Differences residual - paper, paired over runs "
                   "(mean ± 95% CI):\n")
        out.extend(lines)
        out.append("")
    out.append("## Files\n")
    out.append(f"* Raw tidy results: `{Path(folder)}/figure_points.parquet`, "
               f"`{Path(folder)}/table_points.parquet` (one row per run x evaluated request; "
               f"not in git); per-job files in `{Path(folder)}/jobs/`.")
    out.append(f"* Aggregates: `{Path(folder)}/figure_curves.csv`, `{Path(folder)}/table.csv`,"
               f" `{Path(folder)}/table.md`.")
    out.append(f"* Regenerate: `dronerange reproduce report --profile {plan.profile}` "
               "(finished jobs are reused; see docs/experiments.md).\n")
    report_path.parent.mkdir(parents=True, exist_ok=True)
    report_path.write_text("\n".join(out))
    return report_path


def _relative(path: Path, start: Path) -> str:
    return os.path.relpath(path.resolve(), start.resolve())
