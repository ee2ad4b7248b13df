"""``batch_run``: one DataFrame for a grid of settings, in memory (Mesa's ``batch_run``).

The sweep engine (:mod:`dronerange.experiments.sweep`) writes every finished job to a
results folder so that long studies resume; for a quick study in a notebook that is in
the way. :func:`batch_run` takes the same grid as a mapping of parameter -> value or list
of values, runs the cross product x seeds on the same executors, and returns one tidy
DataFrame; nothing is written to disk. Rows of different settings stay apart: every row
carries its settings and the package version (see :mod:`dronerange.experiments.provenance`).

>>> from dronerange import batch_run
>>> df = batch_run({"map": "grid:n=5,seed=1", "strategy": ["frontier", "shortest-path"]},
...                seeds=[1, 2], requests=20, eval_every=10, panel_size=2)
>>> sorted(df.groupby("strategy").size().items())
[('frontier', 4), ('shortest-path', 4)]
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from dronerange import constants as k
from dronerange.errors import ParameterError, SweepError
from dronerange.experiments.aggregate import with_rates
from dronerange.experiments.sweep import Executor, Job, JobOutput, Progress, unique_jobs
from dronerange.maps import normalise_spec

if TYPE_CHECKING:
    import pandas as pd

# Parameter names (Mesa's ``parameters``) and the Job's or its settings' field each sets.
PARAMETERS = {"map": "map_spec", "strategy": "strategy", "belief": "belief", "alpha": "alpha",
              "beta": "beta", "phi": "phi", "requests": "requests",
              "eval_every": "eval_every", "panel_size": "panel_size"}
DATA = ("points", "final", "rows")


def _values(value: Any) -> list[Any]:
    if isinstance(value, str) or not isinstance(value, Iterable):
        return [value]
    return list(value)


def batch_jobs(parameters: Mapping[str, Any], *, seeds: Iterable[int], requests: int,
               eval_every: int, panel_size: int) -> list[Job]:
    """The jobs of the grid: every combination of the listed values x every seed."""
    unknown = sorted(set(parameters) - set(PARAMETERS))
    if unknown:
        raise ParameterError(f"batch_run: unknown parameter(s) {', '.join(unknown)}; known: "
                             f"{', '.join(PARAMETERS)}")
    if "map" not in parameters:
        raise ParameterError("batch_run needs a 'map' parameter (a spec or a list of specs)")
    fixed = {"requests": requests, "eval_every": eval_every, "panel_size": panel_size}
    grid = {name: _values(parameters[name]) for name in parameters}
    grid["map"] = [normalise_spec(str(m)) for m in grid["map"]]
    seeds = list(seeds)
    if not seeds or any(not v for v in grid.values()):
        raise ParameterError("batch_run needs at least one seed and one value per parameter")
    names = list(grid)
    jobs: list[Job] = []
    for combo in itertools.product(*(grid[n] for n in names)):
        fields = {**fixed, **{PARAMETERS[n]: v for n, v in zip(names, combo, strict=True)}}
        spec = fields.pop("map_spec")
        jobs.extend(Job.of(spec, int(s), **fields) for s in seeds)
    return unique_jobs(jobs)


def batch_run(parameters: Mapping[str, Any], *, seeds: Iterable[int] = (1,),
              requests: int = 1000, eval_every: int = 100,
              panel_size: int = k.EVAL_PANEL_SIZE, workers: int = 1, data: str = "points",
              progress: bool = False) -> pd.DataFrame:
    """Simulate every combination of ``parameters`` x ``seeds``; one DataFrame, no files.

    Parameters
    ----------
    parameters
        ``{"map": ..., "strategy": ..., "belief": ..., "alpha": ..., "beta": ...,
        "phi": ..., "requests": ..., "eval_every": ..., "panel_size": ...}``: each value
        a scalar or a list; ``map`` is required.
    seeds
        Run seeds (Mesa's ``iterations``): a run = map x seed meets the same requests
        under every other setting.
    requests, eval_every, panel_size
        Defaults for every run (a ``parameters`` entry of the same name overrides them).
    workers
        Local worker processes (1: in this process).
    data
        ``"points"``: one row per run x evaluated request (recall, precision, edge
        coverage on the panel, cumulative counts and the acceptance, success and delivery
        rates so far); ``"final"``: the last point of each run; ``"rows"``: every request
        of every run (DESIGN §2 columns).
    progress
        Show a progress bar.

    Returns
    -------
    pandas.DataFrame
        Every row with its run's settings (``map``, ``strategy``, ``belief``, ``seed``,
        ``alpha``, ``phi``, ``beta``, ``budget_j``, ``dronerange_version``, ...).
    """
    import pandas as pd
    if data not in DATA:
        raise ParameterError(f"batch_run: data must be one of {', '.join(DATA)}, got {data!r}")
    jobs = batch_jobs(parameters, seeds=seeds, requests=requests, eval_every=eval_every,
                      panel_size=panel_size)
    executor = Executor(workers=workers)
    outputs: dict[str, JobOutput] = {}
    failures: list[str] = []
    bar = Progress(sum(j.settings.requests for j in jobs), "batch", enabled=progress)
    try:
        for job, output in executor.run(jobs, keep_rows=data == "rows"):
            if isinstance(output, BaseException):
                failures.append(f"{job.describe()}: "
                                f"{type(output).__name__}: {output}")
            else:
                outputs[job.key] = output
            bar.advance(job.settings.requests)
    finally:
        bar.close()
    if failures:
        raise SweepError(f"{len(failures)} of {len(jobs)} runs failed (first: {failures[0]})")
    ordered = [outputs[j.key] for j in jobs]  # the grid's order, whatever finished first
    if data == "rows":
        frames: Sequence[pd.DataFrame] = [o.rows for o in ordered if o.rows is not None]
        return pd.concat(frames, ignore_index=True)
    points = with_rates(pd.concat([o.points for o in ordered], ignore_index=True))
    if data == "final":
        points = points[points["requests_done"] == points["requests"]].reset_index(drop=True)
    return points
