"""The sweep engine: a grid of jobs, run anywhere, streamed to disk, resumable.

A :class:`Job` is one simulated run: a map, a run seed, the run's
:class:`~dronerange.sim.SimulationSettings` (the strategy's and the belief's options in
their spec strings, ``safe-gp:beta=2``) and, for a fleet, its
:class:`~dronerange.sim.FleetSettings`; all of it is in the job's key. Its random
streams come from (map seed, run seed) only (see :mod:`dronerange.sim`), so jobs are
independent and order-free: one worker, two workers or a Dask cluster give identical
rows. One engine runs every study: the report's sweeps, sensitivity, the fleet.

Results go to a directory::

    OUT/manifest.json          every job ever asked for in OUT (key -> parameters)
    OUT/jobs/<key>.parquet     one file per *finished* job: its evaluated points
    OUT/rows/<key>.parquet     (``keep_rows``) every result row of the job
    OUT/sweeps.jsonl           one line per invocation: wall time, workers, host

A job's file is written to a temporary name and renamed into place once
complete (the rename is atomic), so a sweep killed at any moment leaves only
whole files; started again it skips every job that has a file and never keeps a
partial row. A job's key is a hash of its parameters, so sweeps that share jobs
(the table's alpha = 0 runs and the figure's) share files.

The *points* of a job are its evaluated requests (every ``eval_every`` and the
last): recall, precision and edge coverage on the run's panel, and the
cumulative numbers of accepted and delivered requests up to that point, from
which the acceptance, success and delivery rates after any evaluated request
follow. A fleet job's points also carry the simulated time and the flights landed at
each evaluation (:data:`FLEET_POINT_COLUMNS`).

The package, by task: ``_jobs`` (:class:`Job`, its key, :func:`job_grid`, :func:`run_job`),
``_store`` (:class:`ResultStore`), ``_executors`` (:class:`Executor`), ``_progress``
(:class:`Progress`) and ``_estimate`` (:func:`estimate`); :func:`run_sweep` ties them.
"""

from __future__ import annotations

import os
import platform
import socket
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from dronerange.errors import SweepError
from dronerange.experiments.sweep._estimate import Estimate, estimate, map_family
from dronerange.experiments.sweep._executors import Executor
from dronerange.experiments.sweep._jobs import (
    DEFAULT_SETTINGS,
    FLEET_JOB_COLUMNS,
    FLEET_POINT_COLUMNS,
    JOB_COLUMNS,
    POINT_COLUMNS,
    TIMING_COLUMNS,
    Job,
    JobOutput,
    job_grid,
    points_of,
    run_job,
    run_simulation,
    simulate_job,
    unique_jobs,
)
from dronerange.experiments.sweep._progress import Progress
from dronerange.experiments.sweep._store import ResultStore
from dronerange.progress import format_seconds

if TYPE_CHECKING:
    import pandas as pd

Store = ResultStore  # the name before the split (it clashed with service.store.Store)

__all__ = [
    "DEFAULT_SETTINGS", "FLEET_JOB_COLUMNS", "FLEET_POINT_COLUMNS", "JOB_COLUMNS",
    "POINT_COLUMNS", "TIMING_COLUMNS", "Estimate", "Executor", "Job", "JobOutput", "Progress",
    "ResultStore", "Store", "SweepError", "SweepResult", "estimate", "format_seconds",
    "job_grid", "machine", "map_family", "points_of", "run_job", "run_simulation", "run_sweep",
    "simulate_job",
    "unique_jobs",
]


@dataclass
class SweepResult:
    """What :func:`run_sweep` returns: every asked job's points and what ran."""

    points: pd.DataFrame
    ran: int
    skipped: int
    wall_s: float
    executor: str
    failures: list[tuple[Job, str]] = field(default_factory=list)


def run_sweep(jobs: Sequence[Job], out: str | Path, *, executor: Executor | None = None,
              keep_rows: bool = False, progress: bool = True, description: str = "sweep",
              on_job: Callable[[Job, JobOutput], None] | None = None) -> SweepResult:
    """Run every job of ``jobs`` that has no file in ``out`` yet; return all their points.

    Finished jobs are written as they complete (atomically), so the sweep can be
    killed and started again at any time. Failed jobs are reported at the end
    (:class:`SweepError`) after every other job has run; rerunning retries them.
    """
    executor = executor or Executor()
    jobs = unique_jobs(jobs)
    store = ResultStore(out)
    store.prepare(jobs)
    pending = [job for job in jobs if not store.done(job)]
    # Longest jobs first: better load balance at the end of the sweep.
    pending.sort(key=lambda j: -j.settings.requests)
    started = time.perf_counter()
    bar = Progress(sum(j.settings.requests for j in pending), description,
                   enabled=progress and bool(pending))
    failures: list[tuple[Job, str]] = []
    ran = 0
    try:
        for job, output in executor.run(pending, keep_rows):
            if isinstance(output, BaseException):
                failures.append((job, f"{type(output).__name__}: {output}"))
            else:
                store.write(job, output)
                ran += 1
                if on_job is not None:
                    on_job(job, output)
            bar.advance(job.settings.requests)
    finally:
        bar.close()
        wall = time.perf_counter() - started
        if pending:
            store.log({"finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                       "description": description, "wall_s": round(wall, 3), "ran": ran,
                       "failed": len(failures), "skipped": len(jobs) - len(pending),
                       "requests": sum(j.settings.requests for j in pending),
                       "executor": executor.kind, "workers": executor.n_workers,
                       "host": socket.gethostname(), "machine": machine(),
                       "load_avg": round(os.getloadavg()[0], 2)})
    if failures:
        job, message = failures[0]
        raise SweepError(f"{len(failures)} of {len(pending)} jobs failed (first: "
                         f"{job.describe()}: {message}); finished jobs are "
                         f"saved in {store.root}, rerun the same command to retry the rest")
    return SweepResult(store.read(jobs), ran, len(jobs) - len(pending), wall, executor.kind,
                       failures)


def machine() -> str:
    """A one-line description of this machine (for reports)."""
    return (f"{platform.system()} {platform.machine()}, {os.cpu_count()} cores, "
            f"Python {platform.python_version()}")

