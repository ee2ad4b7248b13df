"""The sweep engine across executors: 1 and 2 workers, Dask, and resuming after a kill."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from dronerange.experiments.sweep import (
    TIMING_COLUMNS,
    Executor,
    Job,
    ResultStore,
    SweepError,
    job_grid,
    run_sweep,
)

MAPS = ["grid:n=5,seed=3", "random:n=30,k=4,seed=2"]


def small_jobs() -> list[Job]:
    return job_grid(maps=MAPS, seeds=[1, 2], strategies=["frontier", "shortest-path"],
                    alphas=[0.0], requests=40, eval_every=20, panel_size=2)


def comparable(points: pd.DataFrame) -> pd.DataFrame:
    """Everything but the timing columns, in a fixed order."""
    return (points.drop(columns=list(TIMING_COLUMNS)).sort_values(["job", "requests_done"])
            .reset_index(drop=True))


def test_one_and_two_workers_give_identical_rows(tmp_path: Path) -> None:
    jobs = small_jobs()
    one = run_sweep(jobs, tmp_path / "one", executor=Executor(workers=1), keep_rows=True,
                    progress=False)
    two = run_sweep(jobs, tmp_path / "two", executor=Executor(workers=2), keep_rows=True,
                    progress=False)
    assert one.ran == two.ran == len(jobs)
    pd.testing.assert_frame_equal(comparable(one.points), comparable(two.points))
    assert len(one.points) == len(jobs) * 2
    for job in jobs:  # every result row, not only the evaluated points
        a = pd.read_parquet(tmp_path / "one" / "rows" / f"{job.key}.parquet")
        b = pd.read_parquet(tmp_path / "two" / "rows" / f"{job.key}.parquet")
        pd.testing.assert_frame_equal(a, b)
        assert len(a) == job.settings.requests


def test_dask_on_a_real_local_cluster(tmp_path: Path) -> None:
    from dask.distributed import LocalCluster

    jobs = small_jobs()[:4]
    reference = run_sweep(jobs, tmp_path / "ref", executor=Executor(workers=1), progress=False)
    with LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                      dashboard_address=None) as cluster:
        remote = run_sweep(jobs, tmp_path / "dask",
                           executor=Executor(scheduler=cluster.scheduler_address),
                           progress=False)
    assert remote.ran == len(jobs) and remote.executor.startswith("dask tcp://")
    pd.testing.assert_frame_equal(comparable(reference.points), comparable(remote.points))
    hosts = ResultStore(tmp_path / "dask").history()[-1]
    assert hosts["executor"].startswith("dask") and hosts["ran"] == len(jobs)


def test_dask_local_option_starts_its_own_cluster_and_reports_failures(tmp_path: Path
                                                                      ) -> None:
    good = small_jobs()[0]
    bad = Job.of("random:n=3,k=2,seed=1", seed=1, requests=10, eval_every=5)
    with pytest.raises(SweepError, match=r"1 of 2 jobs failed.*MapDataError"):
        run_sweep([good, bad], tmp_path, executor=Executor(dask_local=1), progress=False)
    assert ResultStore(tmp_path).done(good) and not ResultStore(tmp_path).done(bad)
    log = ResultStore(tmp_path).history()[-1]
    assert log["executor"] == "dask local (1 workers)" and log["ran"] == 1
    assert log["failed"] == 1


def test_resume_after_killing_the_sweep(tmp_path: Path) -> None:
    """Kill a sweep process once some job files exist; restarting finishes the rest only."""
    out = tmp_path / "killed"
    args = ["reproduce", "sweep", "--maps", ";".join(MAPS), "--seeds", "3",
            "--strategies", "frontier,shortest-path", "--alphas", "0,0.3", "--requests",
            "90", "--eval-every", "30", "--panel-size", "2", "--workers", "1",
            "--no-progress"]
    cmd = [sys.executable, "-m", "dronerange.cli", *args, "--out", str(out)]
    total = len(MAPS) * 3 * 2 * 2
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True, env=env)
    jobs_dir = out / "jobs"
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if jobs_dir.is_dir() and len(list(jobs_dir.glob("*.parquet"))) >= 3:
                break
            time.sleep(0.01)  # polling the file system, not waiting for a guess
        assert proc.poll() is None, "the sweep ended before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
        proc.stdout.close() if proc.stdout else None
        proc.stderr.close() if proc.stderr else None
    finished = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns)
                for p in jobs_dir.glob("*.parquet")}
    assert 3 <= len(finished) < total
    for name in finished:  # every finished file is whole
        assert len(pd.read_parquet(jobs_dir / name)) == 3  # evaluated at 30, 60, 90

    again = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env)
    assert again.returncode == 0, again.stderr
    log = [json.loads(line) for line in (out / "sweeps.jsonl").read_text().splitlines()]
    assert log[-1]["ran"] == total - len(finished)  # no finished job ran twice
    assert log[-1]["skipped"] == len(finished)
    for name, stamp in finished.items():  # and none was rewritten
        path = jobs_dir / name
        assert (path.stat().st_ino, path.stat().st_mtime_ns) == stamp
    assert not list(jobs_dir.glob(".*.tmp"))

    resumed = pd.read_parquet(out / "points.parquet")
    assert resumed.groupby(["job", "requests_done"]).size().max() == 1  # no duplicate rows
    assert resumed["job"].nunique() == total
    reference = run_sweep(job_grid(maps=MAPS, seeds=[1, 2, 3],
                                   strategies=["frontier", "shortest-path"], alphas=[0.0, 0.3],
                                   requests=90, eval_every=30, panel_size=2),
                          tmp_path / "uninterrupted", executor=Executor(workers=1),
                          progress=False)
    pd.testing.assert_frame_equal(comparable(resumed), comparable(reference.points))
