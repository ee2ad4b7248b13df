"""The effects the verdicts are about: each strategy's paired difference from ShortestPath.

On 0-1 axes recall and precision sit at the top edge and differences of 0.002-0.02 are
invisible. This figure plots, per map family (rows, and the pooled families last) and per
metric (columns), ``strategy - ShortestPath`` over the same runs (map x seed) against the
requests, with the 95% cluster-robust interval (:mod:`dronerange.experiments.stats`) as a
band and a zero line, on an axis scaled to the differences.
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from dronerange.experiments.aggregate import METRIC_COLUMNS
from dronerange.experiments.figure import TITLES, figure_format, label, map_family_of, style
from dronerange.experiments.stats import by_family

BASELINE = "shortest-path"


def difference_curves(points: pd.DataFrame, *, baseline: str = BASELINE,
                      metrics: Sequence[str] = METRIC_COLUMNS) -> pd.DataFrame:
    """Per family (and ``pooled``), strategy and requests: the paired difference from ``baseline``.

    ``points`` has one row per run and evaluation (``map``, ``seed``, ``strategy``,
    ``requests_done`` and the metrics) of one belief at one alpha. Columns of the result:
    ``family``, ``strategy``, ``requests_done``, and per metric ``M`` (mean), ``M_low``,
    ``M_high`` and ``M_runs``.
    """
    records: dict[tuple[str, str, int], dict[str, Any]] = {}
    family_of = {m: map_family_of(m) for m in points["map"].astype(str).unique()}
    for metric in metrics:
        wide = points.pivot_table(index=["map", "seed", "requests_done"], columns="strategy",
                                  values=metric, aggfunc="first")
        if baseline not in wide:
            return pd.DataFrame()
        for strategy in wide.columns:
            if strategy == baseline:
                continue
            diff = (wide[strategy] - wide[baseline]).dropna()
            frame = diff.reset_index(name="d")
            frame["family"] = frame["map"].astype(str).map(family_of)
            for done_key, group in frame.groupby("requests_done"):
                done = int(str(done_key))
                effects = by_family(group["d"].to_numpy(), group["map"].to_numpy(),
                                    group["family"].to_numpy())
                for family, e in effects.items():
                    lo, hi = e.interval()
                    rec = records.setdefault((family, str(strategy), done),
                                             {"family": family, "strategy": str(strategy),
                                              "requests_done": done})
                    rec.update({metric: e.mean, f"{metric}_low": lo, f"{metric}_high": hi,
                                f"{metric}_runs": e.runs})
    return pd.DataFrame.from_records(list(records.values()))


def draw_differences(curves: pd.DataFrame, path: str | Path, *, note: str,
                     metrics: Sequence[str] = METRIC_COLUMNS, xscale: str = "linear") -> Path:
    """The difference panels: a row per family (pooled last), a column per metric."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dronerange.experiments.figure import FAMILY_ORDER

    path = Path(path)
    figure_format(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    families = sorted(dict.fromkeys(curves["family"]),
                      key=lambda f: (f == "pooled", FAMILY_ORDER.index(f)
                                     if f in FAMILY_ORDER else len(FAMILY_ORDER), f))
    strategies = sorted(dict.fromkeys(curves["strategy"]))
    fig, axes = plt.subplots(len(families), len(metrics), squeeze=False, sharex=True,
                             figsize=(3.6 * len(metrics), 2.5 * len(families) + 0.9),
                             constrained_layout=True)
    handles: dict[str, Any] = {}
    for r, family in enumerate(families):
        for c, metric in enumerate(metrics):
            ax = axes[r][c]
            ax.axhline(0.0, color="grey", lw=0.8)
            for i, strategy in enumerate(strategies):
                g = curves[(curves["family"] == family) & (curves["strategy"] == strategy)]
                g = g.sort_values("requests_done")
                if g.empty or metric not in g:
                    continue
                look = style(strategy, i)
                x = g["requests_done"].to_numpy()
                (line,) = ax.plot(x, g[metric].to_numpy(), lw=1.4, **look)
                low, high = g[f"{metric}_low"].to_numpy(), g[f"{metric}_high"].to_numpy()
                if np.isfinite(low).any():
                    ax.fill_between(x, low, high, color=look["color"], alpha=0.18, lw=0)
                handles.setdefault(f"{label(strategy)} - {label(BASELINE)}", line)
            ax.set_xscale(xscale)
            ax.grid(alpha=0.3)
            if r == 0:
                ax.set_title(f"{TITLES.get(metric, metric)}: difference")
            if r == len(families) - 1:
                ax.set_xlabel("requests" + (" (log scale)" if xscale == "log" else ""))
            if c == 0:
                ax.set_ylabel(f"{family}" + (" (equal weights)" if family == "pooled"
                                             else " maps") + "\ndifference from ShortestPath")
    fig.legend(list(handles.values()), list(handles), loc="outside lower center",
               ncol=max(len(handles), 1), frameon=False)
    fig.suptitle(textwrap.fill(note, 40 * len(metrics)), fontsize=8)
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


__all__ = ["BASELINE", "difference_curves", "draw_differences"]
