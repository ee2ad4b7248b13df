"""Why a claim does not hold, what the residual belief changes, and the summary's words.

The verdicts themselves are in ``_claims`` (per family, corrected). Here: the likely or
measured reason behind each failed claim, written without numbers from outside this
report (a number a reason needs is filled in from the report's own tables or its belief
diagnostic by :func:`reason_context`), the residual - paper belief differences, and the
summary of the pooled verdicts.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from dronerange.experiments.figure import label
from dronerange.experiments.report._claims import CORRECTION, POOLED, Claim, paired
from dronerange.experiments.stats import format_effect
from dronerange.experiments.table import PAPER_TABLE

# Likely reasons when a claim does not hold here (keyed by the claim's key, or its prefix).
REASONS = {
    "frontier-precision": (
        "precision is near the top for every strategy from the first evaluation on (the "
        "curves): the regression `W` turns on after 20 measured edges and is blended into "
        "every edge near a flown one, so the learned set is about right within a few hundred "
        "requests whichever edges were flown, and Frontier's extra measurements have little "
        "to improve. What precision loses is measured by the *Belief diagnostic*: a known "
        "edge has sigma 0 in its bucket, yet its mean misses other configurations of the "
        "bucket (sd of the relative error {known_err}). *Sensitivity*, when included, tests "
        "the paper's open choices one at a time on this claim."),
    "frontier-edge_coverage": (
        "Frontier's detours use one in- and one out-edge of the destination; where "
        "ShortestPath's trips already cover the optimal edges, there is little to gain."),
    "frontier-recall": (
        "Frontier rejects a request whose detour fails even when the shortest trip would "
        "pass (Algorithm 1) and spends beta of its requests exploring; this shifts its learned "
        "set, so its recall can differ from ShortestPath's."),
    "frontier-optimal": (
        "Optimal is handed the true energies and flies exactly the optimal walks; Frontier "
        "explores only next to destinations it is asked for, so some optimal edges stay "
        "unflown after a few thousand requests, as the paper itself anticipates."),
    "optimal-full": (
        "edge coverage counts every edge on *some* optimal walk to a truly reachable "
        "destination, ties included, under every configuration of the panel; Optimal flies "
        "one optimal walk a request, at the request's configuration, so the tied and the "
        "rarely needed optimal edges of destinations asked for rarely can stay unflown."),
    "random-recall": (
        "Random flies the shortest trip under fresh random weights, so its trips measure "
        "edges spread over the whole reachable region; the regression generalises from "
        "them as well as from shortest trips."),
    "speed": (
        "Frontier flies the shortest trip with probability 1 - beta and otherwise a detour "
        "that must pass its own test; early on most detours fail the test and the request "
        "is rejected, so in the first hundreds of requests Frontier measures about as many "
        "edges as ShortestPath, and the regression `W` spreads what either measures."),
    "alpha-acceptance_rate": (
        "if acceptance does not rise, the belief's sigma is so small that a budget a few "
        "tens of percent larger changes few decisions."),
    "alpha-success_rate": (
        "success falls only when the trips alpha admits are truly over budget; if it does "
        "not, the belief is pessimistic enough that the extra trips are mostly feasible."),
    "alpha-precision": (
        "with the learned sigma precision stays near the top at every alpha. The learned set "
        "is scored at alpha 0 and phi, so alpha changes only which trips were flown, not how "
        "the set is judged; *Sensitivity* shows which setting, if any, makes it rise."),
    "alpha-recall": (
        "alpha makes our strategies accept more of the mean-shortest trips, not other ones; "
        "the risky accepted trips measure edges far from the base, which then count as "
        "known and keep far destinations in the learned set, so recall does not fall."),
    "alpha-delivery": (
        "at alpha 0 our ShortestPath succeeds more often than the paper's (success "
        "{sp_success} against the paper's {paper_sp_success} in Table I), so the trips alpha "
        "admits are feasible more often and delivery gains more, or saturates from the "
        "first step on; *Sensitivity* shows which setting moves success toward the paper's."),
    "frontier-accepts-more": (
        "at alpha 0 Frontier accepts the shortest trip with probability 1 - beta when it "
        "passes, and otherwise only a detour that passes its own test; it accepts more than "
        "ShortestPath only where those detours pass often (*Sensitivity*'s small grids)."),
    "frontier-success-lower": (
        "our beliefs are cautious: a detour that passes the acceptance test at alpha 0 is "
        "feasible about as often as a shortest trip, so Frontier's success stays near "
        "ShortestPath's."),
    "frontier-delivers-more": (
        "Frontier's extra accepted detours are offset by the requests it rejects when a "
        "detour fails (Algorithm 1), so its delivery is about ShortestPath's."),
}


RESIDUAL_SMALL = (
    "So `residual` changes little here (a significant difference can be tiny: the runs are "
    "paired). Likely reasons: (1) the error that dominates is not local shelter: a belief "
    "is read at its bucket's centre, and a bucket spans ±36° of wind direction, half a "
    "wind-speed step and half a payload step, so even measured (known) edges miss (sd of "
    "the relative error {known_err}; *Belief diagnostic*), which no spatial correction "
    "removes; (2) its residual pools every configuration of an edge, while shelter scales "
    "only the wind term, so a street's residual is right on average but not per bucket — "
    "unknown edges' errors are {unknown_err_paper} (sd) under `paper` and "
    "{unknown_err_residual} under `residual`; (3) it keeps the regression's sigma, so the "
    "acceptance test and the learned set stay as cautious.")
RESIDUAL_LARGE = (
    "Where it helps, the local residual corrects `W` on sheltered streets the global "
    "regression cannot explain, before those edges are flown; where it hurts, its "
    "residual — pooled over every configuration, while shelter scales only the wind term — "
    "carries one configuration's error into another.")


def reason_context(diagnostics: Mapping[str, Mapping[str, float]],
                   values: pd.DataFrame) -> dict[str, str]:
    """The numbers the reasons quote, each as printed in the report's own tables."""
    def diag(belief: str, key: str) -> str:
        d = diagnostics.get(belief)
        return f"{d[key]:.3f}" if d and np.isfinite(d.get(key, np.nan)) else "see below"

    first = next(iter(diagnostics), "paper")
    out = {"known_err": diag(first, "known_rel_sd"),
           "unknown_err_paper": diag("paper", "unknown_rel_sd"),
           "unknown_err_residual": diag("residual", "unknown_rel_sd"),
           "paper_sp_success": f"{PAPER_TABLE['shortest-path'][0.0][1]:.3f}",
           "sp_success": "(see Table I)"}
    row = values[(values["strategy"] == "shortest-path") & (values["belief"] == "paper")
                 & np.isclose(values["alpha"].astype(float), 0.0)]
    if len(row):
        out["sp_success"] = f"{float(row['success_rate'].iloc[0]):.3f}"
    return out


def reason_for(claim: Claim) -> str:
    """The reason text of a claim (by its key, else its key's first word)."""
    key = claim.key
    for candidate in (key, key.rsplit("-", 1)[0], key.split("-", 1)[0]):
        if candidate in REASONS:
            return REASONS[candidate]
    return ""


def reasons_md(claims: Sequence[Claim], context: Mapping[str, str]) -> str:
    """Why the claims that fail (pooled, after the correction) fail: one bullet per reason."""
    by_reason: dict[str, list[str]] = {}
    for c in claims:
        if POOLED in c.verdicts and not c.holds(POOLED, corrected=True) and reason_for(c):
            by_reason.setdefault(reason_for(c).format(**context), []).append(c.claim)
    if not by_reason:
        return ""
    lines = ["Why a claim does not hold (pooled, after the correction; the likely reason, "
             "with the numbers of this report where one is quoted):", ""]
    lines += [f"* *{'; '.join(names)}*: {reason}" for reason, names in by_reason.items()]
    return "\n".join(lines) + "\n"


def summary_md(claims: Mapping[str, Sequence[Claim]]) -> str:
    """How many claims hold pooled (after the correction), and which."""
    tested = [(b, c) for b, cs in claims.items() for c in cs
              if POOLED in c.verdicts and c.verdicts[POOLED].testable]
    held = [f"{c.claim} ({b})" for b, c in tested if c.holds(POOLED, corrected=True)]
    failed = [f"{c.claim} ({b})" for b, c in tested if not c.holds(POOLED, corrected=True)]
    untestable = sum(1 for cs in claims.values() for c in cs
                     if POOLED in c.verdicts and not c.verdicts[POOLED].testable)
    out = [f"Of the paper's claims tested below, pooled over the map families (weighted "
           f"equally) and after {CORRECTION}'s correction, {len(held)} hold here and "
           f"{len(failed)} do not"
           + (f" ({untestable} cannot be tested at this size)" if untestable else "")
           + "; the per-family verdicts are in *The paper's claims, per map family*."]
    if held:
        out.append("\n**Hold:** " + "; ".join(held) + ".")
    if failed:
        out.append("\n**Do not hold:** " + "; ".join(failed) + ".")
    return "\n".join(out) + "\n"


def residual_changes(final: pd.DataFrame, table_final: pd.DataFrame | None,
                     table_requests: int) -> tuple[list[str], int, int, float]:
    """Residual minus paper belief, per strategy, paired over runs (pooled, clustered).

    Returns the lines of a Markdown table, how many of the differences are significant
    (95% interval excludes 0) out of how many, and the largest |difference|.
    """
    lines: list[str] = []
    tally = [0, 0]
    largest = [0.0]

    def diff(frame: pd.DataFrame, metric: str, strategy: str) -> str:
        e = paired(frame, metric, {"strategy": strategy, "belief": "residual"},
                   {"strategy": strategy, "belief": "paper"})[POOLED]
        h = e.half_width()
        tally[1] += 1
        if np.isfinite(e.mean):
            largest[0] = max(largest[0], abs(e.mean))
        text = format_effect(e.mean, h)
        if np.isfinite(h) and abs(e.mean) > h:
            tally[0] += 1
            return f"**{text}**"
        return text

    if not {"paper", "residual"} <= set(final["belief"]):
        return lines, 0, 0, 0.0
    lines += ["| strategy | at | metric | residual - paper |", "|---|---|---|---|"]
    for strategy in sorted(set(final["strategy"])):
        lines += [f"| {label(strategy)} | end of the figure's runs | {m.replace('_', ' ')} | "
                  f"{diff(final, m, strategy)} |"
                  for m in ("recall", "precision", "edge_coverage")]
    if table_final is not None and {"paper", "residual"} <= set(table_final["belief"]):
        at0 = table_final[np.isclose(table_final["alpha"].astype(float), 0.0)]
        for strategy in sorted(set(table_final["strategy"])):
            if strategy not in ("shortest-path", "frontier"):
                continue
            lines += [f"| {label(strategy)} | alpha 0, after {table_requests} requests | "
                      f"{m.replace('_rate', '').replace('_', ' ')} | {diff(at0, m, strategy)} |"
                      for m in ("acceptance_rate", "success_rate", "delivery_rate",
                                "precision")]
    return lines, tally[0], tally[1], largest[0]
