"""``dronerange reproduce figure|table|report|sweep``: the paper's experiments in one command."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from dronerange import cli_options as opt
from dronerange import constants as k
from dronerange.errors import as_typed
from dronerange.experiments.profiles import PROFILES
from dronerange.physics.options import spec_with_physics

if TYPE_CHECKING:
    from dronerange.experiments.sweep import Executor, Job, SweepResult


def profile_defaults(field: str) -> str:
    """What each experiment profile sets ``field`` to, for a ``--help`` text.

    >>> profile_defaults("panel_size")  # doctest: +SKIP
    'smoke 4, quick 8, paper 8'
    """

    def show(value: object) -> str:
        if isinstance(value, tuple):
            return f"{value[0]}..{value[-1]}" if len(value) > 1 else str(value[0])
        return str(value)

    return ", ".join(f"{name} {show(getattr(p, field))}" for name, p in PROFILES.items())


reproduce = typer.Typer(help="Reproduce the paper's figure and table; run sweeps (Dask too).",
                        no_args_is_help=True)

ProfileOpt = Annotated[str, typer.Option(
    help="smoke (seconds), quick (< 15 min on 2 cores) or paper (the paper's size).")]
MapsOpt = Annotated[str | None, typer.Option(
    "--maps", help="Map set: paper, synthetic, smoke, or specs separated by ';' (default: "
                   "the profile's; " + profile_defaults("maps") + ").")]
PerKindOpt = Annotated[int | None, typer.Option(
    help="Use only the first N maps of each kind (random, grid, city...).")]
SeedsOpt = Annotated[str | None, typer.Option(
    help="Run seeds: a count (5 = 1..5), a range (3-7) or a list (1,4,9) (default: the "
         "profile's; " + profile_defaults("seeds") + ").")]
EvalOpt = Annotated[int | None, typer.Option(
    help="Evaluate on the panel every N requests (and after the last; default: the "
         "profile's; " + profile_defaults("eval_every") + ").")]
PanelOpt = Annotated[int | None, typer.Option(
    help="Configurations in the evaluation panel (default: the profile's; "
         + profile_defaults("panel_size") + ").")]
PhiOpt = Annotated[float | None, typer.Option(
    help=f"Success-probability threshold (default {k.PHI}).")]
BetaOpt = Annotated[float | None, typer.Option(
    help=f"Frontier-expansion probability (default {k.BETA}).")]
BeliefOpt = Annotated[str | None, typer.Option(
    "--belief", help="Beliefs, comma-separated (paper,residual for both). "
                     + opt.BELIEF_HELP.removeprefix("Belief (energy model). "))]
StrategiesOpt = Annotated[str | None, typer.Option(
    "--strategy", "--strategies",
    help="Strategies, comma-separated (default: shortest-path,frontier; the figure adds "
         "optimal). " + opt.STRATEGY_HELP.removeprefix("Strategy. "))]
OutOpt = Annotated[Path | None, typer.Option(
    help="Results folder (job files, figure, table); default out/experiments/PROFILE.")]
WorkersOpt = Annotated[int | None, typer.Option(
    help="Local worker processes (default: every core).")]
SchedulerOpt = Annotated[str | None, typer.Option(
    help="Run on an existing Dask cluster: tcp://HOST:PORT.")]
DaskLocalOpt = Annotated[int | None, typer.Option(
    help="Start a local Dask cluster with N worker processes.")]
EstimateOpt = Annotated[bool, typer.Option(
    "--estimate", help="Print the expected wall time (from a measured sample) and stop.")]
ProgressOpt = Annotated[bool, typer.Option("--progress/--no-progress",
                                           help="Show a progress bar with an ETA.")]
FormatOpt = Annotated[str, typer.Option(
    "--figure-format", help="Figure formats, comma-separated: png, svg, pdf.")]


def register(app: typer.Typer) -> None:
    """Add ``dronerange reproduce`` and its subcommands to the CLI."""
    from dronerange.experiments.study_commands import add_commands

    add_commands(reproduce)  # fleet, explorers, sensitivity, theorem
    app.add_typer(reproduce, name="reproduce")


# The plan's parameters (experiments/profiles.py) as the reproduce commands spell them.
PLAN_OPTIONS = {"maps": "--maps", "seeds": "--seeds", "early": "--early", "alphas": "--alpha",
                "maps_per_kind": "--maps-per-kind", "eval_every": "--eval-every",
                "panel_size": "--panel-size", "figure_requests": "--requests/--figure-requests",
                "table_requests": "--requests/--table-requests", "beliefs": "--belief",
                "table_beliefs": "--table-belief", "figure_strategies": "--strategy",
                "table_strategies": "--strategy"}


def _executor(workers: int | None, scheduler: str | None, dask_local: int | None
              ) -> Executor:
    from dronerange.experiments.sweep import Executor

    with as_typed("workers", "scheduler", "dask_local"):
        return Executor(workers=workers, scheduler=scheduler, dask_local=dask_local)


def _out(out: Path | None, profile: str) -> Path:
    """The results folder, checked before any job runs (cli_paths: one line if unusable)."""
    from dronerange.cli_paths import check_output_dir

    folder = out if out is not None else Path("out") / "experiments" / profile
    return check_output_dir(folder, "--out")


def _check_physics(specs: list[str]) -> None:
    """Resolve every spec's ``physics=``/``drone=`` once, before a job runs.

    A bad name is one line here instead of every job of the sweep failing with it.
    """
    from dronerange.maps import parse_spec
    from dronerange.physics.drones import resolve_drone
    from dronerange.physics.models import resolve_energy_model

    for spec in specs:
        _, params = parse_spec(spec)
        resolve_energy_model(params.get("physics", "paper"),
                             resolve_drone(params.get("drone") or None))


def _run(jobs: list[Job], out: Path, executor: Executor, *, profile: str,
         estimate_only: bool, progress: bool, description: str) -> SweepResult:
    """Estimate when asked (always for the paper profile), then run the sweep."""
    from dronerange.experiments.sweep import ResultStore, estimate, run_sweep
    store = ResultStore(out)
    if estimate_only or profile == "paper":
        todo = [j for j in jobs if not store.done(j)]
        typer.echo(f"estimating the wall time of {len(todo)} jobs from a measured sample...",
                   err=True)
        est = estimate(todo, workers=executor.n_workers, progress=progress)
        typer.echo(f"expected: {est.describe()}", err=True)
        if estimate_only:
            typer.echo(est.sample.to_string(index=False))
            raise typer.Exit(0)
    return run_sweep(jobs, out, executor=executor, progress=progress, description=description)


@reproduce.command()
def figure(
    profile: ProfileOpt = "quick", maps: MapsOpt = None, maps_per_kind: PerKindOpt = None,
    seeds: SeedsOpt = None,
    requests: Annotated[int | None, typer.Option(
        help="Requests per run (default: the profile's; "
             + profile_defaults("figure_requests") + ").")] = None,
    eval_every: EvalOpt = None, panel_size: PanelOpt = None, phi: PhiOpt = None,
    beta: BetaOpt = None, belief: BeliefOpt = None, strategies: StrategiesOpt = None,
    out: OutOpt = None, workers: WorkersOpt = None, scheduler: SchedulerOpt = None,
    dask_local: DaskLocalOpt = None, estimate_only: EstimateOpt = False,
    progress: ProgressOpt = True, figure_format: FormatOpt = "png",
    data_dir: opt.DataDirOption = None, engine: opt.EngineOption = None,
    budget_j: opt.BudgetOption = None,
) -> None:
    """Experiment 1: recall, precision, edge coverage vs requests (figure.png + tidy data)."""
    opt.apply_data_dir(data_dir)
    opt.apply_engine(engine, workers=True)  # the jobs' worker processes inherit it
    from dronerange.experiments.figure import figure_note, write_figure
    from dronerange.experiments.profiles import make_plan
    from dronerange.experiments.report import check_formats

    formats = check_formats(figure_format.split(","))

    with as_typed(**PLAN_OPTIONS):
        plan = make_plan(profile, maps=maps, maps_per_kind=maps_per_kind, seeds=seeds,
                         figure_requests=requests, eval_every=eval_every, panel_size=panel_size,
                         phi=phi, beta=beta, figure_strategies=strategies, beliefs=belief,
                         budget_j=budget_j)
    folder = _out(out, profile)
    jobs, executor = plan.figure_jobs(), _executor(workers, scheduler, dask_local)
    typer.echo(plan.describe(), err=True)  # after the checks: an error is the only line
    result = _run(jobs, folder, executor,
                  profile=profile, estimate_only=estimate_only, progress=progress,
                  description="figure")
    paths = write_figure(result.points, folder, note=figure_note(plan), formats=formats,
                         metadata=plan.metadata(command="figure"))
    typer.echo(f"{result.ran} jobs run, {result.skipped} reused, {result.wall_s:.1f} s")
    for path in paths.values():
        typer.echo(f"wrote {path}")


@reproduce.command()
def table(
    profile: ProfileOpt = "quick", maps: MapsOpt = None, maps_per_kind: PerKindOpt = None,
    seeds: SeedsOpt = None,
    requests: Annotated[int | None, typer.Option(
        help="Requests per run (default: the profile's; "
             + profile_defaults("table_requests") + ").")] = None,
    alphas: Annotated[str | None, typer.Option(
        "--alpha", "--alphas",
        help="Alphas as fractions, comma-separated (default 0,0.1,...,0.5).")] = None,
    eval_every: EvalOpt = None, panel_size: PanelOpt = None, phi: PhiOpt = None,
    beta: BetaOpt = None, belief: BeliefOpt = None, strategies: StrategiesOpt = None,
    out: OutOpt = None, workers: WorkersOpt = None, scheduler: SchedulerOpt = None,
    dask_local: DaskLocalOpt = None, estimate_only: EstimateOpt = False,
    progress: ProgressOpt = True, data_dir: opt.DataDirOption = None,
    engine: opt.EngineOption = None,
    budget_j: opt.BudgetOption = None,
) -> None:
    """Experiment 2 (Table I): rates, recall, precision per alpha, beside the paper's."""
    opt.apply_data_dir(data_dir)
    opt.apply_engine(engine, workers=True)  # the jobs' worker processes inherit it
    from dronerange.experiments.profiles import make_plan
    from dronerange.experiments.sweep import ResultStore
    from dronerange.experiments.table import print_table, table_values, write_table

    with as_typed(**PLAN_OPTIONS):
        plan = make_plan(profile, maps=maps, maps_per_kind=maps_per_kind, seeds=seeds,
                         table_requests=requests, eval_every=eval_every, panel_size=panel_size,
                         phi=phi, beta=beta, alphas=alphas, table_strategies=strategies,
                         beliefs=belief, budget_j=budget_j)
    folder = _out(out, profile)
    reusable = plan.table_jobs(reuse_figure=True)  # checks the settings before any file
    executor = _executor(workers, scheduler, dask_local)
    store = ResultStore(folder)
    # Reuse the figure's alpha = 0 runs when they are already on disk.
    reuse = plan.can_reuse_figure and all(
        store.done(j) for j in reusable if j.settings.alpha == 0.0)
    jobs = reusable if reuse else plan.table_jobs(reuse_figure=False)
    typer.echo(plan.describe() + ("; alpha 0 read from the figure's runs" if reuse else ""),
               err=True)
    result = _run(jobs, folder, executor, profile=profile,
                  estimate_only=estimate_only, progress=progress, description="table")
    values = table_values(result.points, plan.table_requests)
    print_table(values)
    paths = write_table(values, folder, requests=plan.table_requests,
                        note=plan.describe(), points=result.points,
                        metadata=plan.metadata(command="table"))
    typer.echo(f"{result.ran} jobs run, {result.skipped} reused, {result.wall_s:.1f} s")
    for path in paths.values():
        typer.echo(f"wrote {path}")


@reproduce.command()
def report(
    profile: ProfileOpt = "quick", maps: MapsOpt = None, maps_per_kind: PerKindOpt = None,
    seeds: SeedsOpt = None, eval_every: EvalOpt = None, panel_size: PanelOpt = None,
    figure_requests: Annotated[int | None, typer.Option(
        help="Requests per figure run (default: the profile's; "
             + profile_defaults("figure_requests") + ").")] = None,
    table_requests: Annotated[int | None, typer.Option(
        help="Requests per table run (default: the profile's; "
             + profile_defaults("table_requests") + ").")] = None,
    alphas: Annotated[str | None, typer.Option(
        "--alpha", "--alphas",
        help="Alphas for the table, comma-separated (default 0,0.1,...,0.5).")] = None,
    phi: PhiOpt = None, beta: BetaOpt = None,
    belief: Annotated[str, typer.Option(
        "--belief", help="Beliefs to compare (the figure and the table).")
                      ] = "paper,residual",
    table_belief: Annotated[str, typer.Option(
        help="Beliefs for the alpha > 0 rows of the table (alpha 0 comes from the figure).")
                            ] = "paper",
    out: OutOpt = None,
    report_path: Annotated[Path | None, typer.Option(
        "--report-path", "--report",
        help="The Markdown report; default OUT/REPORT.md. The repository's REPORT.md is "
             "written only when asked for: --report-path REPORT.md.")] = None,
    assets: Annotated[Path | None, typer.Option(
        help="Folder for the report's figures; default OUT/figures for a report under OUT, "
             "else docs/report beside the report.")] = None,
    workers: WorkersOpt = None, scheduler: SchedulerOpt = None,
    dask_local: DaskLocalOpt = None, estimate_only: EstimateOpt = False,
    progress: ProgressOpt = True, figure_format: FormatOpt = "png",
    data_dir: opt.DataDirOption = None, engine: opt.EngineOption = None,
    budget_j: opt.BudgetOption = None,
    early: Annotated[str, typer.Option(
        help="EVERY:UNTIL: the per-map-family figure also evaluates every EVERY requests "
             "for the first UNTIL (extra short runs), e.g. 10:500; 0:0 for none.")] = "0:0",
    include: Annotated[list[Path] | None, typer.Option(
        "--include", help="Markdown sections to include (repeatable); default: the "
                          "sensitivity, theorem, explorer and fleet sections where they "
                          "exist, each from out/experiments/ when that study ran there, "
                          "else the committed one (docs/sensitivity.md, docs/theorem.md, "
                          "docs/report/explorers.md, docs/report/fleet.md).")] = None,
    points: Annotated[list[Path] | None, typer.Option(
        "--points", help="Make the report from this points file alone (a points.parquet "
                         "that an earlier report wrote beside its figures): no simulation, "
                         "the plan read from the file; the sweep options are ignored. "
                         "Repeat it to merge runs of one plan for different beliefs; the "
                         "merged file is written to ASSETS/points.parquet (replacing it, "
                         "even when it is one of the inputs).")
                      ] = None,
) -> None:
    """Run the figure and the table (one sweep), then write OUT/REPORT.md with the comparison."""
    opt.apply_data_dir(data_dir)
    opt.apply_engine(engine, workers=True)  # the jobs' worker processes inherit it
    import shlex
    import sys

    from dronerange.experiments.profiles import make_plan
    from dronerange.experiments.report import check_formats, default_sections, write_report

    formats = check_formats(figure_format.split(","))
    command = "dronerange " + shlex.join(["reproduce", "report", *sys.argv[3:]]) \
        if sys.argv[1:3] == ["reproduce", "report"] else ""
    if points:
        _report_from_points(points, out=out, report_path=report_path, assets=assets,
                            formats=formats, include=include, command=command)
        return
    sections = include if include else default_sections(profile)

    with as_typed(**PLAN_OPTIONS):
        plan = make_plan(profile, maps=maps, maps_per_kind=maps_per_kind, seeds=seeds,
                         figure_requests=figure_requests, table_requests=table_requests,
                         alphas=alphas, phi=phi, beta=beta, eval_every=eval_every,
                         panel_size=panel_size, beliefs=belief, table_beliefs=table_belief,
                         early=None if early in ("0:0", "") else early, budget_j=budget_j)
    folder = _out(out, profile)
    from dronerange.cli_paths import check_output, check_output_dir

    if assets is not None:
        check_output_dir(assets, "--assets")
    if report_path is not None:
        check_output(report_path, "--report-path", suffixes=(".md",))
    figure_jobs = plan.figure_jobs() + plan.early_jobs()
    table_jobs = plan.table_jobs(reuse_figure=True)
    executor = _executor(workers, scheduler, dask_local)
    typer.echo(plan.describe(), err=True)
    result = _run(figure_jobs + table_jobs, folder, executor,
                  profile=profile, estimate_only=estimate_only, progress=progress,
                  description="report")
    written = write_report(plan, folder, report_path=report_path, assets=assets,
                           formats=formats, command=command, sections=sections)
    typer.echo(f"{result.ran} jobs run, {result.skipped} reused, {result.wall_s:.1f} s")
    for path in written:
        typer.echo(f"wrote {path}")


def _report_from_points(points: list[Path], *, out: Path | None, report_path: Path | None,
                        assets: Path | None, formats: tuple[str, ...],
                        include: list[Path] | None, command: str) -> None:
    """``reproduce report --points FILE [--points FILE]``: the report from points files."""
    import time

    from dronerange.cli_paths import check_output, check_output_dir
    from dronerange.experiments.report import (
        default_assets,
        default_sections,
        read_points,
        report_from_points,
    )
    from dronerange.experiments.report._points import (
        merge_points,
        plan_from_metadata,
        write_points,
    )

    started = time.perf_counter()
    with as_typed(path="--points", parts="--points"):
        parts = [read_points(path) for path in points]
        frame, meta = (parts[0] if len(parts) == 1
                       else merge_points(parts, names=[str(p) for p in points]))
    plan = plan_from_metadata(meta["plan"])
    folder = _out(out, plan.profile)
    report = report_path if report_path is not None else folder / "REPORT.md"
    check_output(report, "--report-path", suffixes=(".md",))
    if assets is not None:
        check_output_dir(assets, "--assets")
    assets_dir = assets if assets is not None else default_assets(report, folder)
    points_file = points[0]
    if len(parts) > 1:  # one file holds the merged report's data from now on
        points_file = write_points(frame, assets_dir / "points.parquet", meta)
        replaced = [p for p in points if p.resolve() == points_file.resolve()]
        typer.echo(f"merged {len(parts)} points files into {points_file}"
                   + (" (it was one of them: from now on give it alone)" if replaced else ""))
    written = report_from_points(
        frame, meta, report_path=report, formats=formats, assets=assets_dir,
        sections=include if include else default_sections(plan.profile),
        command=command or None, points_file=points_file)
    typer.echo(f"report from {', '.join(map(str, points))} ({len(frame):,} points) in "
               f"{time.perf_counter() - started:.1f} s")
    for path in written:
        typer.echo(f"wrote {path}")


@reproduce.command()
def sweep(
    maps: Annotated[str, typer.Option("--maps", help="Map set or specs separated by ';'.")],
    out: Annotated[Path, typer.Option(help="Results folder (resumable).")],
    physics: opt.PhysicsOption = None,
    drone: opt.DroneOption = None,
    seeds: Annotated[str, typer.Option(help="Count, range (3-7) or list (1,4,9).")] = "5",
    strategies: Annotated[str, typer.Option(
        "--strategy", "--strategies",
        help="Strategies, comma-separated. " + opt.STRATEGY_HELP.removeprefix("Strategy. "))
                          ] = "shortest-path,frontier",
    belief: BeliefOpt = None,
    alphas: Annotated[str, typer.Option(
        "--alpha", "--alphas", help="Alpha, or alphas comma-separated (one run each).")
                      ] = "0",
    betas: Annotated[str, typer.Option(
        "--beta", "--betas", help="Beta, or betas comma-separated.")] = str(k.BETA),
    phis: Annotated[str, typer.Option(
        "--phi", "--phis", help="Phi, or phis comma-separated.")] = str(k.PHI),
    requests: Annotated[int, typer.Option(help="Requests per run.")] = 1000,
    eval_every: Annotated[int, typer.Option(help="Panel evaluation every N requests.")
                          ] = 100,
    panel_size: opt.PanelSizeOption = opt.DEFAULT_PANEL_SIZE,
    data_dir: opt.DataDirOption = None, engine: opt.EngineOption = None,
    budget_j: opt.BudgetOption = None,
    keep_rows: Annotated[bool, typer.Option(help="Also save every result row per job.")
                         ] = False,
    workers: WorkersOpt = None, scheduler: SchedulerOpt = None,
    dask_local: DaskLocalOpt = None, estimate_only: EstimateOpt = False,
    progress: ProgressOpt = True,
) -> None:
    """Your own study: a grid of maps x seeds x strategies x beliefs x alphas x betas x phis.

    Writes OUT/points.parquet (every evaluated point of every run) and OUT/summary.csv
    (the state after the last request: mean and 95% CI over runs per setting).
    """
    from dronerange.cli_paths import check_output_dir
    from dronerange.experiments.aggregate import METRIC_COLUMNS, RATE_COLUMNS, summarise, with_rates
    from dronerange.experiments.profiles import map_set, parse_floats, parse_seeds, parse_specs
    from dronerange.experiments.sweep import estimate, job_grid, run_sweep
    from dronerange.maps import spec_with_budget

    check_output_dir(out, "--out")
    opt.apply_data_dir(data_dir)
    opt.apply_engine(engine, workers=True)  # the jobs' worker processes inherit it
    with as_typed("maps", "seeds"):
        specs, note = map_set(maps)
        seed_list = parse_seeds(seeds)
    specs = [spec_with_budget(spec_with_physics(spec, physics, drone), budget_j)
             for spec in specs]
    _check_physics(specs)
    jobs = job_grid(maps=specs, seeds=seed_list,
                    strategies=parse_specs(strategies, "--strategy"),
                    beliefs=parse_specs(belief or "paper", "--belief"),
                    alphas=parse_floats(alphas, "--alpha"),
                    betas=parse_floats(betas, "--beta"), phis=parse_floats(phis, "--phi"),
                    requests=requests, eval_every=eval_every, panel_size=panel_size)
    executor = _executor(workers, scheduler, dask_local)
    typer.echo(f"{len(jobs)} jobs on {len(specs)} maps ({note}), {executor.kind}", err=True)
    if estimate_only:
        est = estimate(jobs, workers=executor.n_workers, progress=progress)
        typer.echo(f"expected: {est.describe()}")
        return
    result = run_sweep(jobs, out, executor=executor, keep_rows=keep_rows, progress=progress)
    points = result.points
    from dronerange.experiments.provenance import package_version, write_parquet

    write_parquet(points, out / "points.parquet",
                  metadata={"dronerange_version": package_version(), "jobs": len(jobs),
                            "maps": specs, "executor": executor.kind})
    last = with_rates(points[points["requests_done"] == points["requests"]])
    by = ["strategy", "belief", "alpha", "beta", "phi", "requests"]
    summary = summarise(last, by=by, values=[*RATE_COLUMNS, *METRIC_COLUMNS],
                        interval="bootstrap")
    summary.to_csv(out / "summary.csv", index=False, float_format="%.6g")
    typer.echo(summary[[*by, "runs", "acceptance_rate", "delivery_rate", "recall",
                        "precision", "edge_coverage"]].to_string(index=False))
    typer.echo(f"{result.ran} jobs run, {result.skipped} reused, {result.wall_s:.1f} s; "
               f"wrote {out / 'points.parquet'} and {out / 'summary.csv'}")


@reproduce.command()
def curves(
    profile: ProfileOpt = "quick", maps: MapsOpt = None, maps_per_kind: PerKindOpt = None,
    seeds: SeedsOpt = None,
    requests: Annotated[int | None, typer.Option(
        help="Requests per run (default: the profile's; "
             + profile_defaults("figure_requests") + ").")] = None,
    early: Annotated[str | None, typer.Option(
        help="EVERY:UNTIL: also evaluate every EVERY requests for the first UNTIL "
             "(extra runs of UNTIL requests; a run's first m requests are an m-request "
             "run). Default 10:500, capped at the figure's requests. '0:0' for none.")
    ] = None,
    eval_every: EvalOpt = None, panel_size: PanelOpt = None, phi: PhiOpt = None,
    beta: BetaOpt = None, belief: BeliefOpt = None, strategies: StrategiesOpt = None,
    out: OutOpt = None, workers: WorkersOpt = None, scheduler: SchedulerOpt = None,
    dask_local: DaskLocalOpt = None, estimate_only: EstimateOpt = False,
    progress: ProgressOpt = True, figure_format: FormatOpt = "png",
    log_x: Annotated[bool, typer.Option("--log-x/--linear-x",
                                        help="Requests on a log axis (shows the start).")
                     ] = True,
    data_dir: opt.DataDirOption = None, engine: opt.EngineOption = None,
    budget_j: opt.BudgetOption = None,
) -> None:
    """The figure readers expect: recall, precision, coverage; one row per map family.

    Shares the figure's runs (and job files) and adds short early runs, so the learning
    curve's start is drawn at a fine cadence. Writes OUT/curves.{png,svg,pdf} and
    OUT/curves_points.parquet.
    """
    opt.apply_data_dir(data_dir)
    opt.apply_engine(engine, workers=True)  # the jobs' worker processes inherit it
    from dronerange.experiments.figure import draw_family_figure, figure_note, with_early
    from dronerange.experiments.profiles import make_plan
    from dronerange.experiments.report import check_formats

    formats = check_formats(figure_format.split(","))
    with as_typed(**PLAN_OPTIONS):
        plan = make_plan(profile, maps=maps, maps_per_kind=maps_per_kind, seeds=seeds,
                         figure_requests=requests, eval_every=eval_every, panel_size=panel_size,
                         phi=phi, beta=beta, figure_strategies=strategies, beliefs=belief,
                         early="default" if early is None else early, budget_j=budget_j)
    folder = _out(out, profile)
    main_jobs, early_jobs = plan.figure_jobs(), plan.early_jobs()
    executor = _executor(workers, scheduler, dask_local)
    typer.echo(plan.describe(), err=True)
    result = _run(main_jobs + early_jobs, folder, executor,
                  profile=profile, estimate_only=estimate_only, progress=progress,
                  description="curves")
    early_keys = {j.key for j in early_jobs}
    points = result.points
    if early_jobs:
        is_early = points["job"].isin(early_keys)
        points = with_early(points[~is_early], points[is_early], plan.early_until)
    note = figure_note(plan) + (f"; every {plan.early_every} requests up to "
                                f"{plan.early_until}" if early_jobs else "")
    written = [draw_family_figure(points, folder / f"curves.{fmt}", note=note,
                                  xscale="log" if log_x else "linear") for fmt in formats]
    from dronerange.experiments.provenance import write_points

    write_points(points, folder / "curves_points.parquet", note=note,
                 metadata=plan.metadata(command="curves"))
    written.append(folder / "curves_points.parquet")
    typer.echo(f"{result.ran} jobs run, {result.skipped} reused, {result.wall_s:.1f} s")
    for path in written:
        typer.echo(f"wrote {path}")
