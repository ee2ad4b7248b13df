"""Sweep throughput with 1 and 2 workers; wall time of the quick and paper profiles.

1. Throughput: a fixed grid (2 random graphs + 2 grids x 3 seeds x ShortestPath and
   Frontier, 1,000 requests, evaluated every 100 requests on a panel of 8) run
   with a local pool of 1 and of 2 workers, into fresh folders.
2. The ``quick`` profile (the report's jobs: figure with both beliefs, table with
   the paper belief): estimated from measured samples, and measured end to end
   with ``--measure-quick`` (about 10 minutes).
3. The ``paper`` profile: estimated from measured samples (every map family of
   the set, every strategy and belief), with and without reusing the figure's
   alpha = 0 runs for the table.

Timings depend on what else runs on the machine: the CPU column (process time)
is the steadier one.

    .venv/bin/python benchmarks/bench_sweep.py                  # ~1-2 minutes
    .venv/bin/python benchmarks/bench_sweep.py --measure-quick  # + the quick profile
    .venv/bin/python benchmarks/bench_sweep.py --smoke          # seconds (checks it runs)
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from dronerange.experiments.profiles import make_plan
from dronerange.experiments.sweep import (
    Executor,
    Job,
    estimate,
    format_seconds,
    job_grid,
    machine,
    run_sweep,
)


def throughput(jobs: list[Job], workers: int, folder: Path) -> dict[str, float]:
    started = time.perf_counter()
    result = run_sweep(jobs, folder, executor=Executor(workers=workers), progress=False)
    wall = time.perf_counter() - started
    per_job = result.points.drop_duplicates("job")
    requests = int(per_job["requests"].sum())
    return {"workers": workers, "jobs": len(jobs), "requests": requests, "wall_s": wall,
            "jobs_per_s": len(jobs) / wall, "requests_per_s": requests / wall,
            "cpu_ms_per_request": 1e3 * float(per_job["cpu_time_s"].sum()) / requests}


def report_jobs(profile: str, beliefs: str) -> tuple[list[Job], list[Job], str]:
    """The report command's jobs for a profile: (with table reuse, without, description)."""
    plan = make_plan(profile, beliefs=beliefs, table_beliefs="paper")
    with_reuse = plan.figure_jobs() + plan.table_jobs(reuse_figure=True)
    without = plan.figure_jobs() + plan.table_jobs(reuse_figure=False)
    return with_reuse, without, plan.describe()


def unique_requests(jobs: list[Job]) -> int:
    return sum(j.settings.requests for j in {j.key: j for j in jobs}.values())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--measure-quick", action="store_true",
                        help="also run the quick profile end to end (about 10 minutes)")
    parser.add_argument("--smoke", action="store_true", help="tiny sizes: check it runs")
    args = parser.parse_args()

    print(f"machine: {machine()}")
    if args.smoke:
        maps = ["grid:n=6,seed=1", "random:n=40,seed=1"]
        seeds, requests, sample = [1, 2], 100, 50
    else:
        maps = ["random:seed=1", "random:seed=2", "grid:n=15,seed=1", "grid:n=15,seed=2"]
        seeds, requests, sample = [1, 2, 3], 1000, 400
    jobs = job_grid(maps=maps, seeds=seeds, strategies=["shortest-path", "frontier"],
                    requests=requests, eval_every=100 if not args.smoke else 50,
                    panel_size=8)
    print(f"\n1. sweep throughput: {len(jobs)} jobs of {requests} requests "
          f"({len(maps)} maps x {len(seeds)} seeds x 2 strategies), eval every "
          f"{jobs[0].eval_every} on a panel of {jobs[0].panel_size}")
    print(f"{'workers':>8} {'wall s':>8} {'jobs/s':>8} {'req/s':>8} {'CPU ms/req':>11} "
          f"{'speed-up':>9}")
    base = None
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            r = throughput(jobs, workers, Path(tmp) / f"w{workers}")
            base = base or r["wall_s"]
            print(f"{workers:>8} {r['wall_s']:>8.1f} {r['jobs_per_s']:>8.2f} "
                  f"{r['requests_per_s']:>8.0f} {r['cpu_ms_per_request']:>11.3f} "
                  f"{base / r['wall_s']:>9.2f}")

    print("\n2./3. profile wall times on 2 workers (estimates from measured samples of "
          f"{sample} requests per map family x strategy x belief)")
    print(f"{'profile':>8} {'table reuse':>12} {'requests':>12} {'est. 1 core':>12} "
          f"{'est. 2 workers':>15}  settings")
    # quick: what `reproduce report` runs (figure with both beliefs, table with `paper`);
    # paper: the paper's experiments (figure + table, `paper` belief), ~25 M requests
    # without reuse as in the issue.
    for profile, beliefs in (("quick", "paper,residual"), ("paper", "paper")):
        with_reuse, without, text = report_jobs(profile, beliefs)
        est = estimate(with_reuse, workers=2, sample_requests=sample)
        per_request = est.core_seconds / max(est.total_requests, 1)
        for label, chosen in (("yes", with_reuse), ("no", without)):
            n = unique_requests(chosen)
            core = per_request * n
            print(f"{profile:>8} {label:>12} {n:>12,} {format_seconds(core):>12} "
                  f"{format_seconds(core / 2):>15}  {text if label == 'yes' else ''}")
        if profile == "paper":
            print("\n   paper-profile sample (ms per request, evaluation included):")
            print(est.sample.to_string(index=False))

    if args.measure_quick:
        with_reuse, _, text = report_jobs("quick", "paper,residual")
        with tempfile.TemporaryDirectory() as tmp:
            started = time.perf_counter()
            result = run_sweep(with_reuse, Path(tmp), executor=Executor(workers=2),
                               progress=True, description="quick")
            wall = time.perf_counter() - started
        per_job = result.points.drop_duplicates("job")
        cpu = float(per_job["cpu_time_s"].sum())
        print(f"\nquick profile measured: {len(per_job)} jobs, "
              f"{int(per_job['requests'].sum()):,} requests, wall {format_seconds(wall)} on 2 "
              f"workers, CPU {format_seconds(cpu)}\n  ({text})")


if __name__ == "__main__":
    main()
