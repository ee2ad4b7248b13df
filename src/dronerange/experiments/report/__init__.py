"""``REPORT.md``: the figure, the table, the settings, the wall time, and an honest comparison.

Every number in the report is computed from one points file (``_points``: one row per
map, seed, strategy, belief, alpha and evaluated request count, with the plan in its
metadata); the verdicts ("holds" / "does not hold") come from paired comparisons over
runs (the same map x seed meets the same requests under every strategy), per map family
and pooled with the families weighted equally, with cluster-robust intervals (maps as
clusters) and Holm's correction (:mod:`dronerange.experiments.stats`).

The package, by task: ``_points`` (the points file), ``_claims`` (the paper's claims,
tested per family), ``_checks`` (the reasons behind failed claims, the residual belief's
differences), ``_differences`` (the paired-difference figure), ``_diagnostic`` (the
belief diagnostic, a short simulation), ``_prose`` (the Markdown template and its
pieces); :func:`write_report` reads a results folder, writes the points file and makes
the report from it with :func:`report_from_points`, which ``reproduce report --points``
calls directly.

By default everything goes under the results folder (``OUT/REPORT.md``, figures in
``OUT/figures/``); the repository's ``REPORT.md`` is written only when asked for
(``--report-path REPORT.md``, its figures then in ``docs/report/``).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from dronerange.experiments.aggregate import with_rates
from dronerange.experiments.figure import (
    FIGURE_FORMATS,
    draw_family_figure,
    draw_figure,
    figure_curves,
    figure_note,
    map_family_of,
)
from dronerange.experiments.figure import write_figure as _write_figure
from dronerange.experiments.profiles import Plan
from dronerange.experiments.report._checks import (
    REASONS,
    RESIDUAL_LARGE,
    RESIDUAL_SMALL,
    reason_context,
    residual_changes,
)
from dronerange.experiments.report._cities import city_extracts_md
from dronerange.experiments.report._claims import Claim, all_claims, families_of
from dronerange.experiments.report._diagnostic import _diagnostic_md, belief_diagnostic
from dronerange.experiments.report._differences import difference_curves, draw_differences
from dronerange.experiments.report._points import (
    POINTS_COLUMNS,
    as_sweep_points,
    plan_from_metadata,
    plan_metadata,
    read_points,
    report_points,
    result_folders,
    sweep_commands,
    write_points,
)
from dronerange.experiments.report._prose import TEMPLATE, ReportFacts, render
from dronerange.experiments.sweep import ResultStore
from dronerange.experiments.table import table_values, write_table

__all__ = [
    "POINTS_COLUMNS", "REASONS", "RESIDUAL_LARGE", "RESIDUAL_SMALL", "TEMPLATE", "Claim",
    "ReportFacts", "all_claims", "belief_diagnostic", "default_assets", "default_sections",
    "included_sections", "read_points", "render", "report_from_points", "residual_changes",
    "write_report",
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

    The report's data go first into one points file (``points.parquet`` beside the
    figures, :mod:`._points`), and the report is then made from that file alone
    (:func:`report_from_points`), as ``reproduce report --points FILE`` makes it.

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
    store = ResultStore(folder)
    fig_points = store.read(plan.figure_jobs())
    table_points = store.read(plan.table_jobs(reuse_figure=True))
    early_points = store.read(plan.early_jobs())
    written: list[Path] = []
    written += _write_figure(fig_points, folder, note=figure_note(plan), formats=formats,
                             metadata=plan.metadata(command="report")).values()
    written += write_table(table_values(table_points, plan.table_requests), folder,
                           requests=plan.table_requests, note=plan.describe(),
                           points=table_points,
                           metadata=plan.metadata(command="report")).values()
    meta = {"plan": plan_metadata(plan), "history": store.history(), "command": command,
            "folder": str(folder), "compute": _compute(fig_points, table_points, early_points),
            "diagnostics": diagnostics_for(plan), "cities_md": city_extracts_md(plan.maps)}
    points = report_points(fig_points, table_points, early_points)
    points_file = write_points(points, assets_dir / "points.parquet", meta)
    written.append(points_file)
    return written + report_from_points(points, meta, report_path=report, assets=assets_dir,
                                        formats=formats, sections=sections,
                                        points_file=points_file)


def report_from_points(points: pd.DataFrame, meta: Mapping[str, Any], *,
                       report_path: str | Path, assets: str | Path,
                       formats: Sequence[str] = ("png",), command: str | None = None,
                       sections: Sequence[str | Path] = (),
                       points_file: str | Path | None = None) -> list[Path]:
    """The report from a points file's rows and metadata (:mod:`._points`), no simulation.

    Tables, figures and verdicts are all computed from ``points``; the plan, the wall
    time, the compute totals, the belief diagnostic and the city table come from ``meta``.
    ``command`` (default: the one in ``meta``) is quoted in the header; ``points_file``,
    where the points are stored, is named under *Files*.
    """
    formats = check_formats(formats)
    report, assets_dir = Path(report_path), Path(assets)
    assets_dir.mkdir(parents=True, exist_ok=True)
    plan = plan_from_metadata(meta["plan"])
    sp = as_sweep_points(points)
    alpha0 = sp[np.isclose(sp["alpha"].astype(float), 0.0)]
    fig = alpha0[alpha0["strategy"].isin(plan.figure_strategies)
                 & alpha0["belief"].isin(plan.beliefs)]
    main = fig[(fig["requests_done"] % plan.eval_every == 0)
               | (fig["requests_done"] == plan.figure_requests)]
    note = figure_note(plan)
    curves = figure_curves(main)
    written: list[Path] = []
    figures: list[tuple[str, str]] = []
    rel = _relative(assets_dir, report.parent)
    for name, subset, alt in _figure_sets(plan, curves, note):
        paths = [draw_figure(subset[0], assets_dir / f"{name}.{fmt}", note=subset[1])
                 for fmt in formats]
        written += paths
        figures.append((alt, f"{rel}/{paths[0].name}"))
    for name, alt, draw in _family_figures(plan, fig, note):
        paths = [draw(assets_dir / f"{name}.{fmt}") for fmt in formats]
        written += paths
        figures.append((alt, f"{rel}/{paths[0].name}"))
    table_rows = sp[sp["strategy"].isin(plan.table_strategies)
                    & sp["belief"].isin(plan.table_beliefs or plan.beliefs)]
    values = table_values(table_rows, plan.table_requests)
    diagnostics = meta.get("diagnostics") or {}
    claims = {b: all_claims(sp[sp["belief"] == b], b, figure_requests=plan.figure_requests,
                            table_requests=plan.table_requests)
              for b in plan.beliefs}
    final = fig[fig["requests_done"] == plan.figure_requests]
    fig_at_table = with_rates(fig[fig["requests_done"] == plan.table_requests])
    facts = ReportFacts(
        plan=plan, folders=result_folders(meta), curves=curves, values=values,
        claims=claims, families=families_of(sp),
        context=reason_context(diagnostics, values),
        diagnostic_md=_diagnostic_md(plan, diagnostics) if diagnostics else "",
        residual=residual_changes(final, fig_at_table, plan.table_requests),
        figures=figures, compute=dict(meta.get("compute") or {}),
        history=list(meta.get("history") or []),
        command=" ; ".join(sweep_commands(meta)) if command is None else command,
        sweep_commands=sweep_commands(meta),
        extra_md=included_sections(sections, report.parent),
        cities_md=str(meta.get("cities_md", "")),
        points_file=_relative(Path(points_file), report.parent) if points_file else "")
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
        (Path("out/experiments/explorers-medium/explorers.md"),
         Path("docs/report/explorers.md")),
        (Path("out/experiments/fleet-full/fleet.md"), Path("docs/report/fleet.md")),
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


def _family_figures(plan: Plan, fig: pd.DataFrame, note: str
                    ) -> list[tuple[str, str, Callable[[Path], Path]]]:
    """The readers' figures: levels per map family, and the paired differences beside them.

    ``fig`` has every evaluation of the figure's runs (early ones included). Nothing when
    the plan has one family and no early runs.
    """
    families = {map_family_of(m) for m in plan.maps}
    if len(families) < 2 and not plan.early_every:
        return []
    xscale = "log" if plan.early_every else "linear"
    if plan.early_every:
        note += f"; every {plan.early_every} requests up to {plan.early_until}"
    belief = plan.beliefs[0]
    chosen = fig[fig["belief"] == belief]
    diffs = difference_curves(chosen)
    out: list[tuple[str, str, Callable[[Path], Path]]] = [
        ("curves", "recall, precision and edge coverage per map family",
         lambda path: draw_family_figure(chosen, path, note=note, xscale=xscale))]
    if len(diffs):
        out.append(("differences", "each strategy's paired difference from ShortestPath "
                    "per map family, with its 95% cluster-robust interval",
                    lambda path: draw_differences(
                        diffs, path, xscale=xscale,
                        note=f"{note}; {belief} belief; strategy - ShortestPath over the same "
                             "runs, 95% cluster-robust interval (maps as clusters)")))
    return out


def _compute(*frames: pd.DataFrame) -> dict[str, float]:
    """Jobs, simulated requests and time of every job behind the report (early ones too)."""
    per_job = pd.concat([f for f in frames if len(f)]).drop_duplicates("job")
    cpu_s = (float(per_job["cpu_time_s"].sum(min_count=len(per_job)))
             if "cpu_time_s" in per_job else float("nan"))
    return {"jobs": len(per_job), "requests": int(per_job["requests"].sum()),
            "core_s": float(per_job["run_time_s"].sum()), "cpu_s": cpu_s}


def _relative(path: Path, start: Path) -> str:
    return os.path.relpath(path.resolve(), start.resolve())
