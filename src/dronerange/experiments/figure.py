"""The paper's Experiment 1 (its figure): recall, precision and edge coverage vs requests.

Each curve is the mean over the map families (weighted equally) of the runs' (map x seed)
metric on the run's fixed evaluation panel, with a 95% two-stage bootstrap band (maps,
then seeds within a map; bounded to [0, 1]; see :mod:`dronerange.experiments.stats`).
Figures for papers: one panel per metric (columns) and per belief (rows, small
multiples), the full 0–1 y-range, one legend shared by every panel, the Okabe–Ito
colour-blind-safe palette of the map pictures plus a line style per strategy (readable
in grey), and ``.png``, ``.svg`` or ``.pdf``.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dronerange.errors import ParameterError
from dronerange.experiments.aggregate import METRIC_COLUMNS, summarise

if TYPE_CHECKING:
    import pandas as pd

    from dronerange.experiments.profiles import Plan

LABELS = {"shortest-path": "ShortestPath", "frontier": "Frontier", "optimal": "Optimal",
          "random": "Random"}
# Okabe–Ito (as in dronerange.mapview): blue, orange, black, reddish purple.
COLORS = {"shortest-path": "#0072B2", "frontier": "#E69F00", "optimal": "#000000",
          "random": "#CC79A7"}
EXTRA_COLORS = ("#009E73", "#56B4E9", "#D55E00", "#F0E442")  # other strategies, in turn
LINESTYLES = {"shortest-path": "-", "frontier": "--", "optimal": "-.", "random": ":"}
TITLES = {"recall": "recall", "precision": "precision", "edge_coverage": "edge coverage",
          "acceptance_rate": "acceptance", "success_rate": "success",
          "delivery_rate": "delivery"}
FIGURE_FORMATS = ("png", "svg", "pdf")
FAMILY_ORDER = ("random", "grid", "city", "osm")
INTERVAL_NOTE = ("95% two-stage bootstrap interval (maps, then seeds within a map; 2,000 "
                 "resamples; map families weighted equally; bounded to [0, 1])")


def label(strategy: str) -> str:
    """The paper's name of a strategy (``shortest-path`` -> ``ShortestPath``)."""
    return LABELS.get(strategy, strategy)


def style(strategy: str, index: int = 0) -> dict[str, Any]:
    """Colour and line style of a strategy's curves (unknown strategies get the rest)."""
    return {"color": COLORS.get(strategy, EXTRA_COLORS[index % len(EXTRA_COLORS)]),
            "linestyle": LINESTYLES.get(strategy, (0, (3, 1, 1, 1)))}


def figure_curves(points: pd.DataFrame, by: Sequence[str] = ("belief", "strategy")
                  ) -> pd.DataFrame:
    """Mean and bounded 95% interval of each metric per (``by``, requests done), over runs."""
    return summarise(points, by=[*by, "requests_done"], values=list(METRIC_COLUMNS),
                     interval="cluster")


def figure_format(path: str | Path) -> str:
    """The format of ``path`` from its suffix; anything but png/svg/pdf raises ParameterError."""
    suffix = Path(path).suffix.lower().lstrip(".")
    if suffix not in FIGURE_FORMATS:
        raise ParameterError(f"{path}: a figure must end in .png, .svg or .pdf")
    return suffix


def draw_panels(curves: pd.DataFrame, path: str | Path, *, rows: str | None, note: str,
                metrics: Sequence[str] = METRIC_COLUMNS, row_title: str = "{}",
                ylim: tuple[float, float] = (0.0, 1.0), xscale: str = "linear") -> Path:
    """Small multiples: one column per metric, one row per value of ``rows`` (or one row).

    Every panel has the same y-range (``ylim``, the full 0–1 by default: no magnified
    differences), and one legend below the panels serves them all.
    """
    import matplotlib.pyplot as plt

    path = Path(path)
    figure_format(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = panels_figure(curves, rows=rows, note=note, metrics=metrics, row_title=row_title,
                        ylim=ylim, xscale=xscale)
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


def panels_figure(curves: pd.DataFrame, *, rows: str | None, note: str,
                  metrics: Sequence[str] = METRIC_COLUMNS, row_title: str = "{}",
                  ylim: tuple[float, float] = (0.0, 1.0), xscale: str = "linear") -> Any:
    """The matplotlib figure :func:`draw_panels` saves (for tests and notebooks)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    row_values = list(dict.fromkeys(curves[rows])) if rows else [None]
    if rows == "family":  # the paper's order: random graphs, grids, cities
        row_values.sort(key=lambda f: (FAMILY_ORDER.index(f) if f in FAMILY_ORDER
                                       else len(FAMILY_ORDER), str(f)))
    order = list(LABELS)  # the paper's strategies first, in its order; others after
    strategies = sorted(dict.fromkeys(curves["strategy"]),
                        key=lambda s: (order.index(s) if s in order else len(order), str(s)))
    fig, axes = plt.subplots(len(row_values), len(metrics), squeeze=False, sharex=True,
                             sharey=True, figsize=(3.6 * len(metrics),
                                                   2.7 * len(row_values) + 0.9),
                             constrained_layout=True)
    handles: dict[str, Any] = {}
    for r, value in enumerate(row_values):
        subset = curves if value is None else curves[curves[rows] == value]
        for c, metric in enumerate(metrics):
            ax = axes[r][c]
            for i, strategy in enumerate(strategies):
                group = subset[subset["strategy"] == strategy].sort_values("requests_done")
                if group.empty:
                    continue
                look = style(str(strategy), i)
                x = group["requests_done"].to_numpy()
                (line,) = ax.plot(x, group[metric].to_numpy(), lw=1.5, **look)
                ax.fill_between(x, group[f"{metric}_low"].to_numpy(),
                                group[f"{metric}_high"].to_numpy(), color=look["color"],
                                alpha=0.18, lw=0)
                handles.setdefault(label(str(strategy)), line)
            ax.set_ylim(*ylim)
            ax.set_xscale(xscale)
            ax.grid(alpha=0.3)
            if r == 0:
                ax.set_title(TITLES.get(metric, metric))
            if r == len(row_values) - 1:
                ax.set_xlabel("requests" + (" (log scale)" if xscale == "log" else ""))
            if c == 0:
                ax.set_ylabel((row_title.format(value) + "\n" if value is not None else "")
                              + "mean over runs")
    fig.legend(list(handles.values()), list(handles), loc="outside lower center",
               ncol=len(handles), frameon=False)
    fig.suptitle(textwrap.fill(note, 40 * len(metrics)), fontsize=8)
    return fig


def draw_figure(curves: pd.DataFrame, path: str | Path, *, note: str,
                metrics: Sequence[str] = METRIC_COLUMNS) -> Path:
    """The paper's figure: a row of metric panels per belief (small multiples)."""
    rows = "belief" if curves["belief"].nunique() > 1 else None
    if rows is None and len(curves):
        note = f"{note}; {curves['belief'].iloc[0]} belief"
    return draw_panels(curves, path, rows=rows, note=note, metrics=metrics,
                       row_title="{} belief")


def write_figure(points: pd.DataFrame, out_dir: str | Path, *, note: str,
                 name: str = "figure", formats: Sequence[str] = ("png",),
                 metadata: Mapping[str, Any] | None = None) -> dict[str, Path]:
    """The figure (one file per format), the tidy per-run points and the curves, side by side.

    The points file carries ``metadata`` (e.g. :meth:`Plan.metadata`), the note and the
    package version as Parquet key-value metadata (``provenance.read_metadata``).
    """
    from dronerange.experiments.provenance import write_points

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    curves = figure_curves(points)
    paths = {fmt: draw_figure(curves, out / f"{name}.{fmt}", note=note) for fmt in formats}
    paths["points"] = out / f"{name}_points.parquet"
    paths["curves"] = out / f"{name}_curves.csv"
    write_points(points, paths["points"], note=note, metadata=metadata)
    curves.to_csv(paths["curves"], index=False, float_format="%.6g")
    return paths


def figure_note(plan: Plan) -> str:
    """The figure's title: runs, settings, evaluation cadence, panel and interval."""
    runs = len(plan.maps) * len(plan.seeds)
    return (f"{runs} runs ({len(plan.maps)} maps x {len(plan.seeds)} seeds, profile "
            f"{plan.profile}); alpha 0, phi {plan.phi}, beta {plan.beta}; evaluated every "
            f"{plan.eval_every} requests on a panel of {plan.panel_size} configurations; "
            "mean over map families (weighted equally), 95% two-stage bootstrap band "
            "(maps, then seeds)")


# --- the figure readers expect (issue 14 item 4) ----------------------------------------------


def map_family_of(spec: str) -> str:
    """The family a map belongs to in the readers' figure: ``random``, ``grid``, ``city``..."""
    return spec.split(":", 1)[0]


def with_early(points: pd.DataFrame, early: pd.DataFrame, until: int) -> pd.DataFrame:
    """The main runs' points with the early runs' dense points for ``requests_done <= until``.

    An early job is the first ``until`` requests of the same run (a run's first m requests
    are an m-request run), evaluated more often, so its points continue the main run's
    curve exactly; the main run's own points up to ``until`` are dropped for them.
    """
    import pandas as pd
    keys = ["map", "seed", "strategy", "belief", "alpha", "beta", "phi", "panel_size"]
    early = early[early["requests_done"] <= until]
    main = points[points["requests_done"] > until]  # none when the early runs are whole
    runs = points[keys].drop_duplicates()
    early = early.merge(runs, on=keys, how="inner")
    return pd.concat([early, main], ignore_index=True).sort_values(
        [*keys, "requests_done"]).reset_index(drop=True)


def draw_family_figure(points: pd.DataFrame, path: str | Path, *, note: str,
                       belief: str | None = None, xscale: str = "linear") -> Path:
    """Recall, precision and edge coverage vs requests, one row of panels per map family.

    The full 0–1 y-range, one legend, bounded intervals; ``belief`` picks one belief
    (default: the first in ``points``).
    """
    chosen = belief or str(points["belief"].iloc[0])
    subset = points[points["belief"] == chosen].assign(
        family=[map_family_of(str(m)) for m in points.loc[points["belief"] == chosen, "map"]])
    curves = figure_curves(subset, by=("family", "strategy"))
    runs = subset.groupby("family")[["map", "seed"]].apply(
        lambda g: len(g.drop_duplicates())).to_dict()
    title = "{} maps"
    path = draw_panels(curves, path, rows="family", note=f"{note}; {chosen} belief; runs per "
                       "family: " + ", ".join(f"{f} {n}" for f, n in runs.items()),
                       row_title=title, xscale=xscale)
    return path
