"""Pictures of one run: learning curves people read at a glance."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd


def plot_run(rows: pd.DataFrame, summary: dict[str, Any], path: str | Path) -> None:
    """Recall, precision, edge coverage and the running acceptance rate against requests."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    evaluated = rows.dropna(subset=["recall"])
    window = max(1, min(100, len(evaluated) // 10))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    ax = axes[0]
    for name in ("recall", "precision", "edge_coverage"):
        series = evaluated[name].rolling(window, min_periods=1).mean()
        ax.plot(evaluated["request"] + 1, series, label=name.replace("_", " "))
    ax.set_xlabel("requests")
    ax.set_ylabel(f"metric (rolling mean of {window} evaluations)")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    ax = axes[1]
    n = np.arange(1, len(rows) + 1)
    accepted = rows["accepted"].to_numpy(dtype=float)
    delivered = rows["success"].fillna(False).to_numpy(dtype=float)
    ax.plot(n, np.cumsum(accepted) / n, label="acceptance rate")
    ax.plot(n, np.cumsum(delivered) / n, label="delivery rate")
    ax.set_xlabel("requests")
    ax.set_ylabel("cumulative rate")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.suptitle(f"{summary['strategy']} / {summary['belief']} belief on {summary['map']} "
                 f"(seed {summary['seed']}, budget {summary['budget_j']:.0f} J)")
    fig.savefig(path, dpi=120)
    plt.close(fig)
