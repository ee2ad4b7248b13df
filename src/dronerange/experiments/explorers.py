"""``dronerange reproduce explorers``: every exploration rule on one Pareto plot.

A *rule* is a strategy with the belief it is meant for (safe-gp needs the covariances of the
``gp`` belief; the others use the paper's belief; ``frontier + continuous`` shows the belief
without buckets). Every rule runs on the same maps and seeds (a run = map x seed meets the same
requests and prior under every rule) for 2,000 requests at each alpha, through
:func:`dronerange.experiments.batch.batch_run`. The figure puts the success rate (of accepted
trips) against the recall after the last request, with Student-t 95% intervals over the
runs; the section says which rules are on the Pareto front at each alpha.

:func:`known_edge_error` measures what the report's belief diagnostic measured (known edges
off by about 10% because a bucket spans ±36°, ±1.25 m/s and ±1/6 kg) for ``paper`` and
``continuous``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pandas is imported when a run starts, not when the CLI does
    import pandas as pd

RULES: tuple[tuple[str, str, str], ...] = (
    # (label, strategy, belief)
    ("shortest-path", "shortest-path", "paper"),
    ("frontier", "frontier", "paper"),
    ("random", "random", "paper"),
    ("optimal", "optimal", "paper"),
    ("thompson", "thompson", "paper"),
    ("risk-aware", "risk-aware", "paper"),
    ("safe-gp (gp)", "safe-gp", "gp"),
    ("thompson (gp)", "thompson", "gp"),
    ("frontier (continuous)", "frontier", "continuous"),
)
ALPHAS = (0.0, 0.1, 0.2, 0.3)
MAPS = ("random:n=200,seed=1", "random:n=200,seed=2")
METRICS = ("success_rate", "recall", "acceptance_rate", "delivery_rate", "precision")


def run_explorers(maps: Sequence[str] = MAPS, *, seeds: Sequence[int] = (1, 2),
                  alphas: Sequence[float] = ALPHAS, requests: int = 2000,
                  eval_every: int = 500, workers: int = 1, progress: bool = False
                  ) -> pd.DataFrame:
    """The last evaluated point of every run of every rule (one row per rule x alpha x run)."""
    import pandas as pd

    from dronerange.experiments.batch import batch_run

    frames = []
    for belief in dict.fromkeys(b for _, _, b in RULES):
        strategies = [s for _, s, b in RULES if b == belief]
        frame = batch_run({"map": list(maps), "strategy": strategies, "belief": belief,
                           "alpha": list(alphas)}, seeds=seeds, requests=requests,
                          eval_every=eval_every, workers=workers, data="final",
                          progress=progress)
        frames.append(frame)
    final = pd.concat(frames, ignore_index=True)
    labels = {(s, b): label for label, s, b in RULES}
    final["rule"] = [labels[(s, b)] for s, b in zip(final["strategy"], final["belief"],
                                                     strict=True)]
    return final


def _interval(values: pd.Series) -> tuple[float, float]:
    """Mean and the half-width of the Student-t 95% interval (the one helper: ``mean_ci``).

    One run has no interval: the half-width is NaN, as everywhere else.
    """
    from dronerange.experiments.aggregate import mean_ci

    ci = mean_ci(values)
    return ci.mean, ci.half_width


def pareto_summary(final: pd.DataFrame) -> pd.DataFrame:
    """Per rule and alpha: runs, and mean and CI half-width of every metric."""
    import pandas as pd

    rows = []
    for (rule, alpha), group in final.groupby(["rule", "alpha"], sort=False):
        row: dict[str, object] = {"rule": rule, "alpha": alpha, "runs": len(group)}
        for metric in METRICS:
            row[metric], row[f"{metric}_ci"] = _interval(group[metric])
        rows.append(row)
    return pd.DataFrame(rows)


def pareto_front(summary: pd.DataFrame, alpha: float) -> list[str]:
    """Rules not dominated in (success rate, recall) at ``alpha`` (optimal excluded)."""
    at = summary[(summary["alpha"] == alpha) & (summary["rule"] != "optimal")]
    front = []
    for _, a in at.iterrows():
        dominated = any((b["success_rate"] >= a["success_rate"]) and (b["recall"] >= a["recall"])
                        and ((b["success_rate"] > a["success_rate"]) or (b["recall"] > a["recall"]))
                        for _, b in at.iterrows())
        if not dominated:
            front.append(str(a["rule"]))
    return sorted(front, key=lambda r: -float(at[at["rule"] == r]["recall"].iloc[0]))


def plot_pareto(summary: pd.DataFrame, path: Path) -> Path:
    """Success rate against recall, one marker per rule, one colour per alpha, 95% CIs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#D55E00", "#56B4E9")
    markers = "osD^vP*Xh"
    rules = list(dict.fromkeys(summary["rule"]))
    alphas = sorted(summary["alpha"].unique())
    fig, ax = plt.subplots(figsize=(8.5, 6))
    for i, rule in enumerate(rules):
        for j, alpha in enumerate(alphas):
            row = summary[(summary["rule"] == rule) & (summary["alpha"] == alpha)]
            if row.empty:
                continue
            r = row.iloc[0]
            ax.errorbar(r["success_rate"], r["recall"], xerr=r["success_rate_ci"],
                        yerr=r["recall_ci"], marker=markers[i % len(markers)],
                        color=colours[j % len(colours)], markersize=7, capsize=2,
                        linestyle="none", label=rule if j == 0 else None)
    for j, alpha in enumerate(alphas):
        ax.plot([], [], color=colours[j % len(colours)], linewidth=6,
                label=f"alpha = {alpha:g}")
    ax.set_xlabel("success rate (of accepted trips)")
    ax.set_ylabel("recall after the last request")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower left", ncol=2)
    ax.set_title("Exploration rules: success rate vs recall (95% CIs over runs)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def known_edge_error(map_spec: str = MAPS[0], *, seeds: Sequence[int] = (1, 2),
                      requests: int = 2000, probes: int = 200) -> pd.DataFrame:
    """How far the belief is from the truth on edges it has measured, paper vs continuous.

    For each seed, run ``frontier`` with the ``continuous`` belief. Its bucket statistics
    are the paper belief's for the same measurements, so at ``probes`` random
    configurations the paper's moments (:meth:`Belief.moments` of the bucket) and the
    continuous ones (:meth:`moments_for` the configuration) are compared on the edges known
    in that configuration's bucket: the sd of the relative error ``(mu - truth) / truth`` of
    each, and the continuous belief's mean ``sigma / truth`` there (what it says its error is).
    """
    import pandas as pd

    from dronerange.belief import Belief, bucket_of
    from dronerange.configuration import random_configurations
    from dronerange.maps import load_world
    from dronerange.sim import SimulationSettings, simulate

    world = load_world(map_spec)
    rows = []
    for seed in seeds:
        result = simulate(world, SimulationSettings(strategy="frontier", belief="continuous",
                                                    requests=requests, seed=seed,
                                                    eval_every=requests))
        b = result.belief
        rel_paper, rel_cont, sd_cont = [], [], []
        for config in random_configurations(np.random.default_rng([seed, 7]), probes):
            bucket = bucket_of(config)
            known = b.known_count[bucket] > 0
            if not known.any():
                continue
            truth = world.true_energy(config)[known]
            rel_paper.append((Belief.moments(b, bucket)[0][known] - truth) / truth)
            mu, var = b.moments_for(config)
            rel_cont.append((mu[known] - truth) / truth)
            sd_cont.append(np.sqrt(var[known]) / truth)
        rows.append({"seed": seed, "known_edges": int(sum(len(r) for r in rel_paper)),
                     "paper_error_sd": float(np.std(np.concatenate(rel_paper))),
                     "continuous_error_sd": float(np.std(np.concatenate(rel_cont))),
                     "continuous_sigma_over_truth": float(np.mean(np.concatenate(sd_cont)))})
    return pd.DataFrame(rows)


def section(summary: pd.DataFrame, diagnostic: pd.DataFrame | None, *, figure: str,
            note: str) -> str:
    """The Markdown section: the figure, the table, the Pareto fronts and the diagnostic."""
    lines = ["## Exploration rules compared", "", note, "", f"![success vs recall]({figure})",
             "", "| rule | alpha | runs | success rate | recall | acceptance | delivery | "
             "precision |", "|---|---|---|---|---|---|---|---|"]
    for _, r in summary.sort_values(["alpha", "rule"]).iterrows():
        cells = " | ".join(f"{r[m]:.3f} ± {r[m + '_ci']:.3f}" for m in METRICS)
        lines.append(f"| {r['rule']} | {r['alpha']:g} | {r['runs']} | {cells} |")
    lines += ["", "Pareto front in (success rate, recall), `optimal` left out (it is handed "
              "the truth), highest recall first:", ""]
    for alpha in sorted(summary["alpha"].unique()):
        lines.append(f"* alpha = {alpha:g}: {', '.join(pareto_front(summary, alpha))}")
    if diagnostic is not None and len(diagnostic):
        lines += ["", "Belief diagnostic (edges the paper belief calls known in the bucket "
                  "of a random configuration; relative error of the mean against the truth "
                  "there):", "", "| seed | known edges | paper error sd | continuous error "
                  "sd | continuous sigma / truth |", "|---|---|---|---|---|"]
        for _, r in diagnostic.iterrows():
            lines.append(f"| {int(r['seed'])} | {int(r['known_edges'])} | "
                         f"{r['paper_error_sd']:.3f} | {r['continuous_error_sd']:.3f} | "
                         f"{r['continuous_sigma_over_truth']:.3f} |")
    return "\n".join(lines) + "\n"


def write_explorers(folder: Path, final: pd.DataFrame, *,
                    diagnostic: pd.DataFrame | None = None, note: str = "") -> str:
    """Write the study's data, figure and section into ``folder``; the section.

    ``final`` is :func:`run_explorers`' table, ``diagnostic`` :func:`known_edge_error`'s.
    Writes ``explorers_final.csv``, ``explorers_summary.csv``, ``explorers.png`` and
    ``explorers.md``.
    """
    folder.mkdir(parents=True, exist_ok=True)
    final.to_csv(folder / "explorers_final.csv", index=False)
    summary = pareto_summary(final)
    summary.to_csv(folder / "explorers_summary.csv", index=False)
    figure = plot_pareto(summary, folder / "explorers.png")
    text = section(summary, diagnostic, figure=figure.name, note=note)
    (folder / "explorers.md").write_text(text)
    return text
