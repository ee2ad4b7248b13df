"""The paper's Experiment 1 (its figure): recall, precision and edge coverage vs requests.

Each curve is the mean over runs (map x seed) of the metric on the run's fixed
evaluation panel, with a 95% Student-t band; one line per strategy, solid for
the ``paper`` belief and dashed for ``residual``.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from dronerange.experiments.aggregate import METRIC_COLUMNS, summarise

if TYPE_CHECKING:
    from dronerange.experiments.profiles import Plan

LABELS = {"shortest-path": "ShortestPath", "frontier": "Frontier", "optimal": "Optimal",
          "random": "Random"}
COLORS = {"shortest-path": "tab:blue", "frontier": "tab:red", "optimal": "tab:green",
          "random": "tab:gray"}
LINESTYLES = {"paper": "-", "residual": "--"}
TITLES = {"recall": "recall", "precision": "precision", "edge_coverage": "edge coverage"}


def label(strategy: str) -> str:
    return LABELS.get(strategy, strategy)


def figure_curves(points: pd.DataFrame) -> pd.DataFrame:
    """Mean and 95% CI of each metric per (belief, strategy, requests done), over runs."""
    return summarise(points, by=["belief", "strategy", "requests_done"],
                     values=list(METRIC_COLUMNS))


def draw_figure(curves: pd.DataFrame, path: str | Path, *, note: str,
                metrics: tuple[str, ...] = METRIC_COLUMNS) -> Path:
    """Three panels like the paper's figure, one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    beliefs = list(dict.fromkeys(curves["belief"]))
    fig, axes = plt.subplots(1, len(metrics), figsize=(5.0 * len(metrics), 4.2),
                             constrained_layout=True, sharex=True)
    for ax, metric in zip(axes, metrics, strict=True):
        for (belief, strategy), group in curves.groupby(["belief", "strategy"], sort=False):
            group = group.sort_values("requests_done")
            name = label(str(strategy))
            if len(beliefs) > 1:
                name += f" ({belief})"
            color = COLORS.get(str(strategy))
            style = LINESTYLES.get(str(belief), ":")
            x = group["requests_done"].to_numpy()
            ax.plot(x, group[metric].to_numpy(), style, color=color, label=name, lw=1.6)
            low = group[f"{metric}_low"].to_numpy()
            high = group[f"{metric}_high"].to_numpy()
            ax.fill_between(x, low, high, color=color, alpha=0.18, lw=0)
        ax.set_title(TITLES.get(metric, metric))
        ax.set_xlabel("requests")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("mean over runs, 95% band")
    axes[-1].legend(loc="lower right", fontsize=8)
    fig.suptitle(note, fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_figure(points: pd.DataFrame, out_dir: str | Path, *, note: str,
                 name: str = "figure") -> dict[str, Path]:
    """The PNG, the tidy per-run points and the aggregated curves, side by side."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    curves = figure_curves(points)
    paths = {
        "png": draw_figure(curves, out / f"{name}.png", note=note),
        "points": out / f"{name}_points.parquet",
        "curves": out / f"{name}_curves.csv",
    }
    points.to_parquet(paths["points"], index=False)
    curves.to_csv(paths["curves"], index=False, float_format="%.6g")
    return paths


def figure_note(plan: Plan) -> str:
    runs = len(plan.maps) * len(plan.seeds)
    return (f"{runs} runs ({len(plan.maps)} maps x {len(plan.seeds)} seeds, profile "
            f"{plan.profile}); alpha 0, phi {plan.phi}, beta {plan.beta}; evaluated every "
            f"{plan.eval_every} requests on a panel of {plan.panel_size} configurations; "
            "mean and 95% Student-t band")
