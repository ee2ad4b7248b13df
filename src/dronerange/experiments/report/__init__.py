"""``REPORT.md``: the figure, the table, the settings, the wall time, and an honest comparison.

Every number in the report is computed from the job files of a results folder; the
verdicts ("holds" / "does not hold") come from paired comparisons over runs (the same
map x seed meets the same requests under every strategy), with 95% Student-t intervals
on the per-run differences.

The package, by task: ``_checks`` (the paper's claims, tested), ``_diagnostic`` (the
belief diagnostic, a short simulation), ``_prose`` (the Markdown template and its
pieces); :func:`write_report` reads the results, runs the checks and the diagnostic,
draws the figures and fills the template.

By default everything goes under the results folder (``OUT/REPORT.md``, figures in
``OUT/figures/``); the repository's ``REPORT.md`` is written only when asked for
(``--report-path REPORT.md``, its figures then in ``docs/report/``).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from dronerange.experiments.aggregate import with_rates
from dronerange.experiments.figure import (
    FIGURE_FORMATS,
    draw_family_figure,
    draw_figure,
    figure_curves,
    figure_note,
    map_family_of,
    with_early,
)
from dronerange.experiments.figure import write_figure as _write_figure
from dronerange.experiments.profiles import Plan
from dronerange.experiments.report._checks import (
    MONOTONE_SLACK,
    REASONS,
    RESIDUAL_LARGE,
    RESIDUAL_SMALL,
    SIMILAR,
    Check,
    figure_checks,
    residual_changes,
    table_checks,
)
from dronerange.experiments.report._cities import city_extracts_md
from dronerange.experiments.report._diagnostic import _diagnostic_md, belief_diagnostic
from dronerange.experiments.report._prose import TEMPLATE, ReportFacts, render
from dronerange.experiments.sweep import ResultStore
from dronerange.experiments.table import table_values, write_table

__all__ = [
    "MONOTONE_SLACK", "REASONS", "RESIDUAL_LARGE", "RESIDUAL_SMALL", "SIMILAR", "TEMPLATE",
    "Check", "ReportFacts", "belief_diagnostic", "default_assets", "default_sections",
    "figure_checks", "included_sections",
    "render", "residual_changes", "table_checks", "write_report",
]


def default_assets(report_path: Path, folder: Path) -> Path:
    """Where the report's figures go.

    ``OUT/figures`` for a report inside the results folder, else ``docs/report`` beside
    the report (the repository's layout).
    """
    report_dir = report_path.parent.resolve()
    inside = report_dir == folder.resolve() or folder.resolve() in report_dir.parents
    return report_path.parent / ("figures" if inside else Path("docs") / "report")


def diagnostics_for(plan: Plan) -> dict[str, dict[str, float]]:
    """The belief diagnostic of each belief of ``plan`` (a short simulation each)."""
    return {b: belief_diagnostic(plan.maps[0], plan.seeds[0], plan.table_requests, b, plan.phi)
            for b in plan.beliefs}


def write_report(plan: Plan, folder: str | Path, *, report_path: str | Path | None = None,
                 assets: str | Path | None = None,
                 formats: Sequence[str] = ("png",), command: str = "",
                 sections: Sequence[str | Path] = ()) -> list[Path]:
    """Read the finished figure and table jobs of ``plan`` in ``folder``; write the report.

    Parameters
    ----------
    plan
        The experiment whose jobs are finished in ``folder``.
    folder
        The results folder (``--out``).
    report_path
        The Markdown file; default ``folder/REPORT.md``.
    assets
        The figures' folder; default :func:`default_assets`.
    formats
        Figure formats (``png``, ``svg``, ``pdf``); the report embeds the first.
    command
        The command line to quote in the report's header.
    sections
        Markdown files written by other commands (``reproduce sensitivity``,
        ``reproduce theorem``), included before *Files* when they exist; their relative
        links are rewritten to stay right from the report's folder.

    Returns
    -------
    list of Path
        Every file written, the report last.
    """
    folder = Path(folder)
    formats = check_formats(formats)
    report = Path(report_path) if report_path is not None else folder / "REPORT.md"
    assets_dir = Path(assets) if assets is not None else default_assets(report, folder)
    assets_dir.mkdir(parents=True, exist_ok=True)
    store = ResultStore(folder)
    written: list[Path] = []

    fig_points = store.read(plan.figure_jobs())
    table_points = store.read(plan.table_jobs(reuse_figure=True))
    note = figure_note(plan)
    written += _write_figure(fig_points, folder, note=note, formats=formats,
                             metadata=plan.metadata(command="report")).values()
    curves = figure_curves(fig_points)
    figures: list[tuple[str, str]] = []
    rel = _relative(assets_dir, report.parent)
    for name, subset, alt in _figure_sets(plan, curves, note):
        paths = [draw_figure(subset[0], assets_dir / f"{name}.{fmt}", note=subset[1])
                 for fmt in formats]
        written += paths
        figures.append((alt, f"{rel}/{paths[0].name}"))
    family = _family_figure(plan, store, fig_points, assets_dir, formats, note)
    if family:
        written += family
        figures.append(("recall, precision and edge coverage per map family",
                        f"{rel}/{family[0].name}"))
    values = table_values(table_points, plan.table_requests)
    written += write_table(values, folder, requests=plan.table_requests, note=plan.describe(),
                           points=table_points,
                           metadata=plan.metadata(command="report")).values()

    final = fig_points[fig_points["requests_done"] == plan.figure_requests]
    at_table = with_rates(table_points[table_points["requests_done"] == plan.table_requests])
    diagnostics = diagnostics_for(plan)
    first = diagnostics[plan.beliefs[0]]
    context = {"known_err": f"{first['known_rel_sd']:.0%}",
               "unknown_err_paper": "?", "unknown_err_residual": "?",
               **{f"unknown_err_{b}": f"{d['unknown_rel_sd']:.0%}"
                  for b, d in diagnostics.items()}}
    mid = plan.table_requests if plan.table_requests < plan.figure_requests else None
    earlier = fig_points[fig_points["requests_done"] == mid] if mid else None
    fig_checks = {b: figure_checks(final, b, plan.figure_requests, earlier, mid)
                  for b in plan.beliefs}
    tab_checks = {b: table_checks(values, at_table, b)
                  for b in (plan.table_beliefs or plan.beliefs)}
    fig_at_table = with_rates(fig_points[fig_points["requests_done"] == plan.table_requests])
    facts = ReportFacts(
        plan=plan, folder=str(folder), curves=curves, values=values, fig_checks=fig_checks,
        tab_checks=tab_checks, context=context,
        diagnostic_md=_diagnostic_md(plan, diagnostics),
        residual=residual_changes(final, fig_at_table, plan.table_requests),
        figures=figures, compute=_compute(fig_points, table_points),
        history=store.history(), command=command,
        extra_md=included_sections(sections, report.parent),
        cities_md=city_extracts_md(plan.maps))
    report.parent.mkdir(parents=True, exist_ok=True)
    report.write_text(render(facts))
    written.append(report)
    return written


def default_sections(profile: str) -> list[Path]:
    """The sections the report includes by default: sensitivity, theorem, explorers, fleet.

    Each from the results folder when that command ran there (``out/experiments/...``),
    else the committed one under ``docs/``; the first that exists of each.
    """
    candidates = [
        (Path("out/experiments") / f"sensitivity-{profile}" / "sensitivity.md",
         Path("docs/sensitivity.md")),
        (Path("out/experiments/theorem.md"), Path("docs/theorem.md")),
        (Path("out/experiments/explorers/explorers.md"), Path("docs/report/explorers.md")),
        (Path("out/experiments/fleet-small/fleet.md"), Path("docs/report/fleet.md")),
    ]
    return [next((p for p in pair if p.is_file()), pair[-1]) for pair in candidates]


def included_sections(paths: Sequence[str | Path], report_dir: Path) -> str:
    """The existing Markdown ``paths`` joined, their relative links made relative to the report.

    A missing file is left out (the command that writes it has not run).
    """
    import re

    parts = []
    for path in map(Path, paths):
        if not path.is_file():
            continue

        def relink(match: re.Match[str], base: Path = path.parent) -> str:
            target = match.group(2)
            if re.match(r"^([a-z]+:|/|#)", target):
                return match.group(0)
            return f"]({_relative(base / target, report_dir)})"

        text = re.sub(r"\]\((([^)\s]+))\)", relink, path.read_text().strip())
        parts.append(text + "\n")
    return "\n".join(parts) + ("\n" if parts else "")


def check_formats(formats: Sequence[str]) -> tuple[str, ...]:
    """Figure formats, lower case and without dots; an unknown one raises ParameterError."""
    from dronerange.errors import ParameterError

    clean = tuple(dict.fromkeys(f.strip().lower().lstrip(".") for f in formats if f.strip()))
    bad = [f for f in clean if f not in FIGURE_FORMATS]
    if bad or not clean:
        raise ParameterError(f"figure formats must be among {', '.join(FIGURE_FORMATS)}; "
                             f"got {', '.join(bad) or 'none'}")
    return clean


def _figure_sets(plan: Plan, curves: pd.DataFrame, note: str
                 ) -> list[tuple[str, tuple[pd.DataFrame, str], str]]:
    """The report's figures: every belief as small multiples, then one per belief."""
    sets = [("figure", (curves, note), "figure")]
    if len(plan.beliefs) > 1:
        sets += [(f"figure_{b}", (curves[curves["belief"] == b], note + f"; {b} belief"),
                  f"{b} belief") for b in plan.beliefs]
    return sets


def _family_figure(plan: Plan, store: ResultStore, fig_points: pd.DataFrame, assets: Path,
                   formats: Sequence[str], note: str) -> list[Path]:
    """The readers' figure: one row per map family, early evaluations when the plan has them.

    Nothing when the plan has one family and no early runs.
    """
    families = {map_family_of(m) for m in plan.maps}
    if len(families) < 2 and not plan.early_every:
        return []
    points = fig_points
    if plan.early_every:
        points = with_early(fig_points, store.read(plan.early_jobs()), plan.early_until)
        note += f"; every {plan.early_every} requests up to {plan.early_until}"
    return [draw_family_figure(points, assets / f"curves.{fmt}", note=note,
                               xscale="log" if plan.early_every else "linear")
            for fmt in formats]


def _compute(fig_points: pd.DataFrame, table_points: pd.DataFrame) -> dict[str, float]:
    per_job = pd.concat([fig_points, table_points]).drop_duplicates("job")
    cpu_s = (float(per_job["cpu_time_s"].sum(min_count=len(per_job)))
             if "cpu_time_s" in per_job else float("nan"))
    return {"jobs": len(per_job), "requests": int(per_job["requests"].sum()),
            "core_s": float(per_job["run_time_s"].sum()), "cpu_s": cpu_s}


def _relative(path: Path, start: Path) -> str:
    return os.path.relpath(path.resolve(), start.resolve())
