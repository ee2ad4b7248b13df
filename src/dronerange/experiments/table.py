"""The paper's Experiment 2 (its Table I): the effect of the virtual budget increase alpha.

For each strategy and alpha: acceptance, success (of accepted), delivery (=
acceptance x success), recall and precision after the last request, each the
mean over the map families (weighted equally) of the runs' values (map x seed) with a
95% two-stage bootstrap interval (maps, then seeds within a map; bounded to [0, 1];
:func:`dronerange.experiments.stats.bootstrap_columns`). The rates count the
first ``requests`` requests of a run; recall and precision are the run's panel
means after them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dronerange.errors import ParameterError
from dronerange.experiments.aggregate import RATE_COLUMNS, summarise, with_rates
from dronerange.experiments.figure import label

if TYPE_CHECKING:
    import pandas as pd

TABLE_COLUMNS = (*RATE_COLUMNS, "recall", "precision")
HEADERS = {"acceptance_rate": "Accept", "success_rate": "Success", "delivery_rate": "Delivery",
           "recall": "Recall", "precision": "Precision"}

# The paper's Table I: (acceptance, success, delivery, recall, precision) per alpha.
PAPER_TABLE: dict[str, dict[float, tuple[float, float, float, float, float]]] = {
    "shortest-path": {
        0.0: (0.534, 0.857, 0.458, 0.836, 0.946),
        0.1: (0.645, 0.752, 0.458, 0.849, 0.958),
        0.2: (0.755, 0.654, 0.494, 0.850, 0.969),
        0.3: (0.843, 0.585, 0.493, 0.845, 0.976),
        0.4: (0.909, 0.542, 0.492, 0.838, 0.981),
        0.5: (0.950, 0.518, 0.492, 0.834, 0.983),
    },
    "frontier": {
        0.0: (0.724, 0.658, 0.477, 0.846, 0.965),
        0.1: (0.965, 0.588, 0.487, 0.842, 0.974),
        0.2: (0.903, 0.543, 0.490, 0.836, 0.980),
        0.3: (0.950, 0.518, 0.492, 0.831, 0.983),
        0.4: (0.975, 0.504, 0.491, 0.829, 0.984),
        0.5: (0.989, 0.498, 0.492, 0.827, 0.985),
    },
}
# The two printed rows where delivery != acceptance x success (DESIGN §6): the cell that is
# off, and what the row's other two cells make of it.
PAPER_INCONSISTENT: dict[tuple[str, float, str], str] = {
    ("shortest-path", 0.1, "delivery_rate"): "the same delivery as the 0% row",
    ("frontier", 0.1, "acceptance_rate"): "acceptance above the 20% row's, against the trend",
}


def paper_inconsistent_md(keys: Sequence[tuple[str, float, str]]) -> list[str]:
    """A table of the paper's rows where delivery != acceptance x success, computed."""
    lines = ["| row | acceptance | success | delivery | acceptance x success | delivery / "
             "success | note |", "|---|---:|---:|---:|---:|---:|---|"]
    for strategy, alpha, _ in keys:
        acc, suc, dlv = PAPER_TABLE[strategy][alpha][:3]
        note = PAPER_INCONSISTENT[(strategy, alpha, _)]
        lines.append(f"| {label(strategy)} {alpha_label(alpha)} | {acc:.3f} | {suc:.3f} | "
                     f"{dlv:.3f} | {acc * suc:.3f} | {dlv / suc:.3f} | {note} |")
    return lines


def alpha_label(alpha: float) -> str:
    """Alpha as Table I prints it, a whole percentage (``0.1`` -> ``10%``)."""
    return f"{round(100 * alpha)}%"


def table_values(points: pd.DataFrame, requests: int) -> pd.DataFrame:
    """Mean and 95% CI per (belief, strategy, alpha) of the state after ``requests``."""
    at = points[points["requests_done"] == requests]
    if at.empty:
        raise ParameterError(f"no run was evaluated after {requests} requests; the table "
                             "needs eval-every to divide the table's request count")
    return summarise(with_rates(at), by=["belief", "strategy", "alpha"],
                     values=list(TABLE_COLUMNS), interval="cluster")


def _cell(row: pd.Series, name: str) -> str:
    from dronerange.experiments.stats import format_level

    return format_level(float(row[name]), float(row[f"{name}_low"]),
                        float(row[f"{name}_high"]))


def print_table(values: pd.DataFrame) -> None:
    """The table on the terminal (rich), one block per belief and strategy."""
    from rich.console import Console
    from rich.table import Table

    console = Console()
    if not console.is_terminal:  # piped or captured: do not wrap the cells at 80 columns
        console = Console(width=120)
    for (belief, strategy), group in values.groupby(["belief", "strategy"], sort=False):
        runs = int(group["runs"].min())
        table = Table(title=f"{label(str(strategy))} ({belief} belief, {runs} runs, "
                            "mean [95% two-stage bootstrap interval])")
        table.add_column("alpha", justify="right")
        for name in TABLE_COLUMNS:
            table.add_column(HEADERS[name], justify="right")
        for _, row in group.sort_values("alpha").iterrows():
            table.add_row(alpha_label(float(row["alpha"])),
                          *(_cell(row, name) for name in TABLE_COLUMNS))
        console.print(table)


def markdown_table(values: pd.DataFrame, *, requests: int) -> str:
    """Markdown: ours (mean [95% interval]) beside the paper's Table I; its bad rows noted."""
    lines: list[str] = []
    notes: dict[tuple[str, float, str], int] = {}
    for (belief, strategy), group in values.groupby(["belief", "strategy"], sort=False):
        strategy = str(strategy)
        paper = PAPER_TABLE.get(strategy, {}) if belief == "paper" else {}
        runs = int(group["runs"].min())
        lines.append(f"**{label(strategy)}**, `{belief}` belief, after {requests} requests, "
                     f"{runs} runs (map x seed); ours: mean over the map families "
                     "(weighted equally) [95% two-stage bootstrap interval, maps then seeds]"
                     + ("; paper: its Table I" if paper else "") + "\n")
        header = ["alpha"]
        for name in TABLE_COLUMNS:
            header += [HEADERS[name]] + ([f"paper {HEADERS[name]}"] if paper else [])
        lines.append("| " + " | ".join(header) + " |")
        lines.append("|" + "|".join("---:" for _ in header) + "|")
        for _, row in group.sort_values("alpha").iterrows():
            alpha = round(float(row["alpha"]), 6)
            cells = [alpha_label(alpha)]
            printed = paper.get(alpha)
            for i, name in enumerate(TABLE_COLUMNS):
                cells.append(_cell(row, name))
                if paper:
                    text = "" if printed is None else f"{printed[i]:.3f}"
                    key = (strategy, alpha, name)
                    if printed is not None and key in PAPER_INCONSISTENT:
                        notes.setdefault(key, len(notes) + 1)
                        text += f" [{notes[key]}]"
                    cells.append(text)
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    if notes:
        lines.append("The paper's Table I has two rows where delivery != acceptance x "
                     "success (marked [1], [2] above, in that order):\n")
        lines += paper_inconsistent_md(list(notes))
        lines.append("")
    return "\n".join(lines)


def write_table(values: pd.DataFrame, out_dir: str | Path, *, requests: int, note: str,
                points: pd.DataFrame | None = None, name: str = "table",
                metadata: Mapping[str, Any] | None = None) -> dict[str, Path]:
    """``table.md`` (ours beside the paper's), ``table.csv`` and the tidy per-run points.

    The points file carries ``metadata``, the note and the package version as Parquet
    key-value metadata (``provenance.read_metadata``).
    """
    from dronerange.experiments.provenance import write_points

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"markdown": out / f"{name}.md", "csv": out / f"{name}.csv"}
    paths["markdown"].write_text(f"# Table I, reproduced\n\n{note}\n\n"
                                 + markdown_table(values, requests=requests))
    values.to_csv(paths["csv"], index=False, float_format="%.6g")
    if points is not None:
        paths["points"] = out / f"{name}_points.parquet"
        write_points(points, paths["points"], note=note, metadata=metadata)
    return paths
