"""Estimating a sweep's wall time from short measured samples."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from contextlib import nullcontext
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

from dronerange.experiments.sweep._jobs import Job, run_simulation, unique_jobs
from dronerange.maps import load_world, parse_spec
from dronerange.progress import format_seconds, progress_bar

if TYPE_CHECKING:
    import pandas as pd


def map_family(spec: str) -> str:
    """Maps that cost about the same per request: one generator kind, or one real map."""
    kind, params = parse_spec(spec)
    if kind in ("random", "grid"):
        rest = {key: v for key, v in params.items() if key != "seed"}
        return kind + ":" + ",".join(f"{key}={rest[key]}" for key in sorted(rest))
    if kind == "city":
        return f"city:{params['name']}"
    return spec


@dataclass
class Estimate:
    total_requests: int
    core_seconds: float
    wall_seconds: float
    workers: int
    sample: pd.DataFrame  # one row per measured (family, strategy, belief)

    def describe(self) -> str:
        return (f"{len(self.sample)} samples measured; {self.total_requests:,} requests "
                f"~ {format_seconds(self.core_seconds)} of one core, "
                f"~ {format_seconds(self.wall_seconds)} on {self.workers} idle workers")


def estimate(jobs: Sequence[Job], *, workers: int, sample_requests: int = 400,
             done: Callable[[Job], bool] | None = None, progress: bool = False) -> Estimate:
    """Estimate the wall time of ``jobs`` from short measured samples.

    For every (map family, strategy, belief, evaluation settings, fleet) in the jobs (a
    fleet's rate left out: a study's rates may be multiples of each map's own capacity)
    one sample job of ``sample_requests`` requests runs here, and its CPU seconds
    per request (evaluation included) scale to the requests of the jobs in that
    group; the wall time assumes ``workers`` otherwise idle cores. Jobs for which
    ``done(job)`` is true cost nothing. ``progress`` shows a bar over the samples'
    requests (on a terminal).
    """
    import pandas as pd
    jobs = [j for j in unique_jobs(jobs) if done is None or not done(j)]
    groups: dict[tuple[Any, ...], list[Job]] = {}
    for job in jobs:
        s = job.settings
        fleet = None if job.fleet is None else replace(job.fleet, rate_per_h=None)
        group = (map_family(job.map_spec), s.strategy, s.belief, s.eval_every, s.panel_size,
                 fleet)
        groups.setdefault(group, []).append(job)
    records: list[dict[str, Any]] = []
    sizes = [min(sample_requests, max(j.settings.requests for j in m)) for m in groups.values()]
    bar = progress_bar(sum(sizes), "estimating", unit="sample requests") if progress \
        else nullcontext(lambda _n: None)
    with bar as advance:
        core = _measure(groups, sample_requests, records, advance)
    total = sum(j.settings.requests for j in jobs)
    return Estimate(total, core, core / max(workers, 1), workers, pd.DataFrame(records))


def _measure(groups: dict[tuple[Any, ...], list[Job]], sample_requests: int,
             records: list[dict[str, Any]], advance: Callable[[int], None]) -> float:
    """Run one sample per group; CPU seconds of one core for every job's requests."""
    core = 0.0
    for group, members in groups.items():
        first = members[0]
        n = min(sample_requests, max(j.settings.requests for j in members))
        sample = replace(first, settings=replace(
            first.settings, requests=n, eval_every=min(first.settings.eval_every, n)))
        load_world(sample.map_spec)  # map building is a one-off per process, not per request
        t0 = time.process_time()  # CPU time: what other work on the machine does not inflate
        run_simulation(sample, load_world(sample.map_spec), progress=advance)
        per_request = (time.process_time() - t0) / n
        requests = sum(j.settings.requests for j in members)
        core += per_request * requests
        records.append({"family": group[0], "strategy": group[1], "belief": group[2],
                        "sample_requests": n, "ms_per_request": 1e3 * per_request,
                        "jobs": len(members), "requests": requests})
    return core
