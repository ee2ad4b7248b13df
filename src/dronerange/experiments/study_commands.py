"""``dronerange reproduce explorers|fleet|sensitivity|theorem``: the studies' command-line face.

Each command checks its options and its output paths (one line if unusable, before any
run), then calls its study with a folder: :func:`~dronerange.experiments.explorers.write_explorers`,
:func:`~dronerange.experiments.fleet.write_fleet`,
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
from dronerange.experiments.explorers import MAPS
from dronerange.experiments.fleet import PROFILES
from dronerange.experiments.sensitivity import SETTINGS
from dronerange.experiments.theorem import CITY, GRID, RANDOM


def _command_line() -> str:
    """The command as typed, for a section's "made by" line (empty outside ``reproduce``)."""
    return "dronerange " + shlex.join(sys.argv[1:]) if sys.argv[1:2] == ["reproduce"] else ""


def explorers_command(
    maps: Annotated[str, typer.Option("--maps", help="Map specs separated by ';'.")
                    ] = ";".join(MAPS),
    seeds: Annotated[str, typer.Option(help="Run seeds, comma-separated.")] = "1,2",
    alphas: Annotated[str, typer.Option(
        "--alpha", "--alphas", help="Alphas, comma-separated.")] = "0,0.1,0.2,0.3",
    requests: Annotated[int, typer.Option(help="Requests per run.")] = 2000,
    eval_every: Annotated[int, typer.Option(help="Evaluate on the panel every N.")] = 500,
    workers: Annotated[int, typer.Option(help="Local worker processes.")] = 1,
    out: Annotated[Path, typer.Option(help="Folder for the data, figure and section.")
                   ] = Path("out/experiments/explorers"),
    data_dir: opt.DataDirOption = None,
    diagnostic: Annotated[bool, typer.Option("--diagnostic/--no-diagnostic",
                                             help="Also the belief diagnostic.")] = True,
) -> None:
    """Every exploration rule on one Pareto plot (success rate vs recall, 95% CIs)."""
    from dronerange.experiments.explorers import known_edge_error, run_explorers, write_explorers

    opt.apply_data_dir(data_dir)
    try:
        seed_list = [int(s) for s in seeds.split(",") if s.strip()]
        alpha_list = [float(a) for a in alphas.split(",") if a.strip()]
    except ValueError:
        raise ParameterError(f"--seeds and --alpha are comma-separated numbers, got "
                             f"{seeds!r} and {alphas!r}") from None
    if requests < 1 or eval_every < 1 or workers < 1 or not seed_list or not alpha_list:
        raise ParameterError("--requests, --eval-every and --workers must be >= 1, and "
                             "--seeds and --alpha non-empty")
    check_output_dir(out, "--out")  # before the runs: a file in the way is one line now
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # worker processes: one BLAS thread
    map_list = [m for m in maps.split(";") if m.strip()]
    final = run_explorers(map_list, seeds=seed_list, alphas=alpha_list, requests=requests,
                          eval_every=eval_every, workers=workers, progress=True)
    diag = known_edge_error(map_list[0], seeds=seed_list, requests=requests) if diagnostic \
        else None
    note = (f"Made by `dronerange reproduce explorers --maps '{maps}' --seeds {seeds} "
            f"--alphas {alphas} --requests {requests} --eval-every {eval_every}`: "
            f"{len(map_list)} map(s) x {len(seed_list)} seed(s) per point, panel of 16 "
            f"configurations at the last request.")
    text = write_explorers(out, final, diagnostic=diag, note=note)
    typer.echo(text)
    typer.echo(f"wrote {out / 'explorers.md'}, {out / 'explorers.png'}, "
               f"{out / 'explorers_summary.csv'}")


def fleet_command(
    profile: Annotated[str, typer.Option(help="smoke, small, quick or paper.")] = "small",
    out: Annotated[Path | None, typer.Option(
        help="Results folder (runs CSV, figure, section); default out/experiments/fleet-PROFILE.")
                   ] = None,
    workers: Annotated[int, typer.Option(help="Worker processes.")] = 1,
) -> None:
    """Fleet speed-up: N drones (and K bases) against one, to coverage and recall 0.9."""
    from dronerange.experiments.fleet import jobs, write_fleet
    from dronerange.progress import progress_bar

    if profile not in PROFILES:
        raise ParameterError(f"--profile {profile!r}: choose one of {', '.join(PROFILES)}")
    if workers < 1:
        raise ParameterError(f"--workers must be >= 1, got {workers}")
    folder = check_output_dir(out if out is not None
                              else Path("out") / "experiments" / f"fleet-{profile}", "--out")
    with progress_bar(len(jobs(PROFILES[profile])), f"fleet sweep ({profile})",
                      unit="runs") as advance:
        runs = write_fleet(folder, profile, workers=workers, on_done=advance)
    typer.echo(f"wrote {folder / 'fleet.md'}, {folder / 'fleet.png'}, "
               f"{folder / 'fleet_runs.csv'} ({len(runs)} runs; load "
               f"{', '.join(f'{x:.1f}' for x in os.getloadavg())})")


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
                               progress=progress, command=_command_line())
    typer.echo(f"wrote {target}, {figure} and {folder / 'sensitivity_final.csv'}")


def theorem_command(
    maps: Annotated[str | None, typer.Option(
        "--maps", help=f"Map specs separated by ';' (default: {GRID};{RANDOM};{CITY}; a "
                       "city needs its data file and is skipped with a reason otherwise).")
                    ] = None,
    configurations: Annotated[int, typer.Option(help="Fixed configurations to try.")] = 4,
    seeds: Annotated[str, typer.Option(help="Request seeds, comma-separated.")] = "1,2",
    requests: Annotated[int, typer.Option(
        help="Requests per run (the theorem is a limit: e.g. 20000).")] = 1000,
    every: Annotated[int | None, typer.Option(
        help="Record D^t every this many requests (default: requests / 20).")] = None,
    out: Annotated[Path, typer.Option(help="The Markdown result.")
                   ] = Path("out/experiments/theorem.md"),
    progress: Annotated[bool, typer.Option("--progress/--no-progress",
                                           help="Show a progress bar with an ETA.")] = True,
) -> None:
    """Test Theorem 1 on a grid, a random map and a city: does D^t reach D, both inclusions."""
    from dronerange.experiments.theorem import Search, write_theorem
    from dronerange.maps import parse_spec

    target = check_output(out, "--out", suffixes=(".md",))
    try:
        seed_list = tuple(int(s) for s in seeds.split(",") if s.strip())
    except ValueError:
        raise ParameterError(f"--seeds {seeds!r}: give integers separated by commas") from None
    if configurations < 1 or requests < 1 or not seed_list or (every is not None
                                                               and every < 1):
        raise ParameterError("--configurations, --requests, --every and --seeds must be "
                             "positive")
    search = Search(maps=tuple(m.strip() for m in maps.split(";") if m.strip())
                    if maps else (GRID, RANDOM, CITY), configurations=configurations,
                    seeds=seed_list, requests=requests,
                    every=every if every is not None else max(1, requests // 20))
    for spec in search.maps:  # a typo is an error; only a missing data file is skipped
        parse_spec(spec)
    outcomes = write_theorem(target, search, progress=progress, command=_command_line())
    typer.echo(f"Frontier's D^t equals D in {sum(o.fr.equal for o in outcomes)} of "
               f"{len(outcomes)} runs (ShortestPath's in {sum(o.sp.equal for o in outcomes)}); "
               f"the remark shown by {sum(o.found for o in outcomes)}; wrote {target}")


def add_commands(reproduce: typer.Typer) -> None:
    """Register the four studies on the experiments' ``reproduce`` group."""
    reproduce.command("fleet")(fleet_command)  # docs/fleet.md
    reproduce.command("explorers")(explorers_command)  # docs/strategies.md
    reproduce.command("sensitivity")(sensitivity_command)  # docs/sensitivity.md
    reproduce.command("theorem")(theorem_command)  # docs/theorem.md
