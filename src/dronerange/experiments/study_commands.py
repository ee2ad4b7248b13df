"""``dronerange reproduce explorers|fleet|sensitivity|theorem``: the studies' command-line face.

Each command checks its options and its output paths (one line if unusable, before any
run), then calls its study with a folder:
:func:`~dronerange.experiments.explorers_md.write_explorers`,
:func:`~dronerange.experiments.fleet_md.write_fleet`,
:func:`~dronerange.experiments.sensitivity.write_sensitivity` and
:func:`~dronerange.experiments.theorem.write_theorem`. The studies import no command line.
"""

from __future__ import annotations

import os
import shlex
import sys
from pathlib import Path
from typing import Annotated

import typer

from dronerange import cli_options as opt
from dronerange.cli_paths import check_output, check_output_dir
from dronerange.errors import ParameterError, as_typed
from dronerange.experiments.sensitivity import SETTINGS
from dronerange.experiments.theorem import CITIES, GRID, RANDOM

SchedulerOpt = Annotated[str | None, typer.Option(
    help="Run on an existing Dask cluster: tcp://HOST:PORT.")]
DaskLocalOpt = Annotated[int | None, typer.Option(
    help="Start a local Dask cluster with N worker processes.")]


def _command_line() -> str:
    """The command as typed, for a section's "made by" line (empty outside ``reproduce``)."""
    return "dronerange " + shlex.join(sys.argv[1:]) if sys.argv[1:2] == ["reproduce"] else ""


def explorers_command(
    profile: Annotated[str, typer.Option(
        help="smoke (tests), medium (about 30 min on 2 cores) or full (20 runs a cell and "
             "family).")] = "medium",
    maps: Annotated[str | None, typer.Option(
        "--maps", help="Map specs separated by ';' instead of the profile's.")] = None,
    out: Annotated[Path | None, typer.Option(
        help="Results folder (resumable); default out/experiments/explorers-PROFILE.")
                   ] = None,
    section: Annotated[Path | None, typer.Option(
        help="The Markdown section; default OUT/explorers.md (docs/report/explorers.md for "
             "the repository's), the figure beside it.")] = None,
    workers: Annotated[int | None, typer.Option(
        help="Local worker processes (default: every core).")] = None,
    scheduler: SchedulerOpt = None,
    dask_local: DaskLocalOpt = None,
    data_dir: opt.DataDirOption = None,
    progress: Annotated[bool, typer.Option("--progress/--no-progress",
                                           help="Show a progress bar with an ETA.")] = True,
    estimate_only: Annotated[bool, typer.Option(
        "--estimate", help="Print the expected wall time of the jobs not yet done, then stop.")
                             ] = False,
) -> None:
    """Every exploration rule, per map family: success rate against recall, paired runs."""
    from dronerange.experiments.explorers import explorer_jobs, explorer_profile, run_explorers
    from dronerange.experiments.explorers_md import write_explorers
    from dronerange.experiments.sweep import Executor, format_seconds, machine

    opt.apply_data_dir(data_dir)
    prof = explorer_profile(profile)
    with as_typed("workers", "scheduler", "dask_local"):
        executor = Executor(workers=workers, scheduler=scheduler, dask_local=dask_local)
    folder = check_output_dir(out or Path("out") / "experiments" / f"explorers-{profile}",
                              "--out")  # before the runs: a file in the way is one line now
    target = check_output(section or folder / "explorers.md", "--section", suffixes=(".md",))
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # worker processes: one BLAS thread
    if maps is not None:
        map_list = [m.strip() for m in maps.split(";") if m.strip()]
        if not map_list:
            raise ParameterError(f"--maps {maps!r}: give map specs separated by ';'")
        skipped = ""
    else:
        map_list = prof.maps()
        absent = [c for c in prof.cities if c not in map_list]
        skipped = (f"Cities of the profile without a data file here, left out: "
                   f"{', '.join(absent)}." if absent else "")
    if estimate_only:
        from dronerange.experiments.sweep import ResultStore, estimate

        store = ResultStore(folder)
        todo = [j for j in explorer_jobs(map_list, prof.seeds, prof.alphas, prof.requests)
                if not store.done(j)]
        est = estimate(todo, workers=executor.n_workers, progress=progress)
        typer.echo(f"{len(todo)} jobs to run; expected: {est.describe()}")
        return
    final, wall_s = run_explorers(prof, folder, maps=map_list, executor=executor,
                                  progress=progress)
    notes = [f"Wall time {format_seconds(wall_s)} (the study's sweeps, resumed runs summed) "
             f"on {machine()}, {executor.kind}, load average {os.getloadavg()[0]:.1f} at the "
             "end." if wall_s else "", skipped]
    write_explorers(folder, target, final, prof, command=_command_line() or
                    f"dronerange reproduce explorers --profile {profile}", maps=map_list,
                    notes=[n for n in notes if n])
    typer.echo(f"wrote {target}, {target.parent / 'explorers.png'}, "
               f"{folder / 'explorers_summary.csv'} ({len(final)} runs)")


def fleet_command(
    profile: Annotated[str, typer.Option(
        help="smoke (tests), medium (8 runs a point) or full (20 runs a point).")
                       ] = "medium",
    out: Annotated[Path | None, typer.Option(
        help="Results folder (resumable); default out/experiments/fleet-PROFILE.")] = None,
    section: Annotated[Path | None, typer.Option(
        help="The Markdown section; default OUT/fleet.md (docs/report/fleet.md for the "
             "repository's), the figure beside it.")] = None,
    workers: Annotated[int | None, typer.Option(
        help="Local worker processes (default: every core).")] = None,
    scheduler: SchedulerOpt = None,
    dask_local: DaskLocalOpt = None,
    progress: Annotated[bool, typer.Option("--progress/--no-progress",
                                           help="Show a progress bar with an ETA.")] = True,
    estimate_only: Annotated[bool, typer.Option(
        "--estimate", help="Print the expected wall time of the jobs not yet done, then stop.")
                             ] = False,
    note: Annotated[list[str] | None, typer.Option(
        help="A sentence for the section's header (repeatable), e.g. the full profile's "
             "estimated cost when a smaller one ran.")] = None,
) -> None:
    """Fleet speed-up across request rates: N drones against one, to edge coverage and recall."""
    from dronerange.experiments.fleet import PROFILES, run_study, study_jobs
    from dronerange.experiments.fleet_md import write_fleet
    from dronerange.experiments.sweep import Executor, format_seconds, machine

    if profile not in PROFILES:
        raise ParameterError(f"--profile {profile!r}: choose one of {', '.join(PROFILES)}")
    prof = PROFILES[profile]
    with as_typed("workers", "scheduler", "dask_local"):
        executor = Executor(workers=workers, scheduler=scheduler, dask_local=dask_local)
    folder = check_output_dir(out or Path("out") / "experiments" / f"fleet-{profile}",
                              "--out")  # before the runs: a file in the way is one line now
    target = check_output(section or folder / "fleet.md", "--section", suffixes=(".md",))
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # worker processes: one BLAS thread
    if estimate_only:
        from dronerange.experiments.sweep import ResultStore, estimate

        store = ResultStore(folder)
        todo = [p.job for p in study_jobs(prof) if not store.done(p.job)]
        est = estimate(todo, workers=executor.n_workers, progress=progress)
        typer.echo(f"{len(todo)} jobs to run; expected: {est.describe()}")
        return
    result = run_study(prof, folder, executor=executor, progress=progress)
    notes = [f"Wall time {format_seconds(result.wall_s)} (the study's sweeps, resumed runs "
             f"summed) on {machine()}, {executor.kind}, load average "
             f"{os.getloadavg()[0]:.1f} at the end." if result.wall_s else "", *(note or [])]
    figure = write_fleet(folder, target, result, prof, notes=[n for n in notes if n],
                         command=_command_line() or f"dronerange reproduce fleet --profile "
                                                    f"{profile}")
    typer.echo(f"wrote {target}, {figure}, {folder / 'fleet_runs.csv'} "
               f"({len(result.runs)} runs)")


def sensitivity_command(
    profile: Annotated[str, typer.Option(help="smoke, quick (a few minutes) or paper.")
                       ] = "quick",
    settings: Annotated[str | None, typer.Option(
        help="Settings, comma-separated (default: all): " + ", ".join(
            s.id for s in SETTINGS) + ".")] = None,
    out: Annotated[Path | None, typer.Option(
        help="Results folder (resumable); default out/experiments/sensitivity-PROFILE.")
                   ] = None,
    section: Annotated[Path | None, typer.Option(
        help="The Markdown section; default OUT/sensitivity.md (docs/sensitivity.md for "
             "the repository's).")] = None,
    workers: Annotated[int | None, typer.Option(
        help="Local worker processes (default: every core).")] = None,
    progress: Annotated[bool, typer.Option("--progress/--no-progress",
                                           help="Show a progress bar with an ETA.")] = True,
    estimate_only: Annotated[bool, typer.Option(
        "--estimate", help="Print the expected wall time of the jobs not yet done, then stop.")
                             ] = False,
    note: Annotated[list[str] | None, typer.Option(
        help="A sentence for the section's header (repeatable), e.g. how the run went.")
                    ] = None,
) -> None:
    """Sensitivity: each open choice of the paper as a setting, paired against the baseline."""
    from dronerange.experiments.sensitivity import (
        select_settings,
        study_jobs,
        study_profile,
        write_sensitivity,
    )

    prof = study_profile(profile)
    with as_typed(ids="--settings"):
        chosen = select_settings(settings)
    folder = check_output_dir(out or Path("out") / "experiments" / f"sensitivity-{profile}",
                              "--out")
    target = check_output(section or folder / "sensitivity.md", "--section",
                          suffixes=(".md",))
    if estimate_only:
        from dronerange.experiments.sweep import Executor, ResultStore, estimate

        store = ResultStore(folder)
        todo = [j for js in study_jobs(prof, chosen).values() for j in js if not store.done(j)]
        est = estimate(todo, workers=Executor(workers=workers).n_workers, progress=progress)
        typer.echo(f"{len(todo)} jobs to run; expected: {est.describe()}")
        return
    figure = write_sensitivity(folder, target, prof, chosen, workers=workers,
                               progress=progress, command=_command_line(), notes=note or ())
    typer.echo(f"wrote {target}, {figure} and {folder / 'sensitivity_final.csv'}")


def theorem_command(
    maps: Annotated[str | None, typer.Option(
        "--maps", help=f"Map specs separated by ';' (default: {GRID};{RANDOM};"
                       f"{';'.join(CITIES)}; a city needs its data file and is skipped with "
                       "a reason otherwise).")] = None,
    configurations: Annotated[int, typer.Option(help="Fixed configurations to try.")] = 4,
    seeds: Annotated[str, typer.Option(help="Request seeds, comma-separated.")] = "1,2",
    requests: Annotated[int, typer.Option(
        help="Requests per run (the theorem is a limit: e.g. 20000).")] = 1000,
    every: Annotated[int | None, typer.Option(
        help="Record D^t every this many requests (default: requests / 20).")] = None,
    out: Annotated[Path, typer.Option(help="The Markdown result.")
                   ] = Path("out/experiments/theorem.md"),
    folder: Annotated[Path | None, typer.Option(
        "--folder", help="The runs' folder (resumable); default out/experiments/theorem-runs.")
                      ] = None,
    workers: Annotated[int, typer.Option(help="Local worker processes.")] = 1,
    scheduler: SchedulerOpt = None,
    dask_local: DaskLocalOpt = None,
    progress: Annotated[bool, typer.Option("--progress/--no-progress",
                                           help="Show a progress bar with an ETA.")] = True,
    estimate_only: Annotated[bool, typer.Option(
        "--estimate", help="Print the expected wall time of the runs not yet done, then stop.")
                             ] = False,
) -> None:
    """Test Theorem 1 on grids, random maps and cities: does D^t reach D, both inclusions."""
    from dronerange.experiments.sweep import Executor
    from dronerange.experiments.theorem import Search, estimate_search, write_theorem
    from dronerange.maps import parse_spec

    target = check_output(out, "--out", suffixes=(".md",))
    runs = check_output_dir(folder or Path("out") / "experiments" / "theorem-runs", "--folder")
    try:
        seed_list = tuple(int(s) for s in seeds.split(",") if s.strip())
    except ValueError:
        raise ParameterError(f"--seeds {seeds!r}: give integers separated by commas") from None
    if configurations < 1 or requests < 1 or not seed_list or (every is not None
                                                               and every < 1):
        raise ParameterError("--configurations, --requests, --every and --seeds must be "
                             "positive")
    with as_typed("workers", "scheduler", "dask_local"):
        executor = Executor(workers=workers, scheduler=scheduler, dask_local=dask_local)
    search = Search(maps=tuple(m.strip() for m in maps.split(";") if m.strip())
                    if maps else (GRID, RANDOM, *CITIES), configurations=configurations,
                    seeds=seed_list, requests=requests,
                    every=every if every is not None else max(1, requests // 20))
    for spec in search.maps:  # a typo is an error; only a missing data file is skipped
        parse_spec(spec)
    if estimate_only:
        typer.echo(estimate_search(search, runs, workers=executor.n_workers))
        return
    outcomes = write_theorem(target, search, runs, executor=executor, progress=progress,
                             command=_command_line())
    typer.echo(f"Frontier's D^t equals D in {sum(o.fr.equal for o in outcomes)} of "
               f"{len(outcomes)} runs (ShortestPath's in {sum(o.sp.equal for o in outcomes)}); "
               f"the remark shown by {sum(o.found for o in outcomes)}; wrote {target}")


def add_commands(reproduce: typer.Typer) -> None:
    """Register the four studies on the experiments' ``reproduce`` group."""
    reproduce.command("fleet")(fleet_command)  # docs/fleet.md
    reproduce.command("explorers")(explorers_command)  # docs/strategies.md
    reproduce.command("sensitivity")(sensitivity_command)  # docs/sensitivity.md
    reproduce.command("theorem")(theorem_command)  # docs/theorem.md
