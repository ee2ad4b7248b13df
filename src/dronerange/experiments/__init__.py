"""Experiments: the sweep engine, the paper's figure and table, and the report.

* :mod:`~dronerange.experiments.sweep` — a grid of jobs, run on a process pool or
  a Dask cluster, streamed to one Parquet file per finished job (resumable);
* :mod:`~dronerange.experiments.aggregate` — Student-t 95% intervals over runs;
* :mod:`~dronerange.experiments.profiles` — map sets and the smoke/quick/paper profiles;
* :mod:`~dronerange.experiments.figure`, :mod:`~dronerange.experiments.table`,
  :mod:`~dronerange.experiments.report` — the outputs;
* :mod:`~dronerange.experiments.batch` — :func:`batch_run`, a grid to one DataFrame in memory;
* :mod:`~dronerange.experiments.provenance` — row files that say how they were made;
* :mod:`~dronerange.experiments.commands` — ``dronerange reproduce ...``.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from dronerange.experiments.aggregate import mean_ci, summarise
    from dronerange.experiments.batch import batch_run
    from dronerange.experiments.sweep import (
        Job,
        ResultStore,
        SweepResult,
        job_grid,
        run_job,
        run_sweep,
    )

# PEP 562: each name is imported on first use, so importing a sibling module (or the
# command line's --help) does not pay for this package's heavy modules.
_LAZY: dict[str, tuple[str, str]] = {
    "Job": ("dronerange.experiments.sweep", "Job"),
    "ResultStore": ("dronerange.experiments.sweep", "ResultStore"),
    "SweepResult": ("dronerange.experiments.sweep", "SweepResult"),
    "batch_run": ("dronerange.experiments.batch", "batch_run"),
    "job_grid": ("dronerange.experiments.sweep", "job_grid"),
    "mean_ci": ("dronerange.experiments.aggregate", "mean_ci"),
    "run_job": ("dronerange.experiments.sweep", "run_job"),
    "run_sweep": ("dronerange.experiments.sweep", "run_sweep"),
    "summarise": ("dronerange.experiments.aggregate", "summarise"),
}


def __getattr__(name: str) -> Any:
    """Import a public name's module on first use (PEP 562)."""
    if name not in _LAZY:
        raise AttributeError(f"module 'dronerange.experiments' has no attribute {name!r}")
    module, attr = _LAZY[name]
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value


__all__ = ["Job", "ResultStore", "SweepResult", "batch_run", "job_grid", "mean_ci", "run_job",
           "run_sweep", "summarise"]
