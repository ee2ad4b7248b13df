"""The report's data: one tidy points file from which every table, figure and verdict follows.

Schema (``points.parquet``, one row per map, seed, strategy, belief, alpha and requests):

============== ======= ===============================================================
column         type    meaning
============== ======= ===============================================================
family         str     the map's family: ``random``, ``grid``, ``city`` (the spec's kind)
map            str     the normalised map spec (a cluster of the statistics)
seed           int     the run seed (a run = map x seed)
strategy       str     ``shortest-path``, ``frontier``, ``optimal``, ``random``, ...
belief         str     ``paper``, ``residual``, ...
alpha          float   the virtual budget increase (0.1 = +10%)
requests       int     the evaluation was made after this many requests of the run
recall         float   the panel means of DESIGN §6 at that point
precision      float
edge_coverage  float
accepted       int     requests accepted up to that point (cumulative)
delivered      int     requests delivered (accepted and truly within budget), cumulative
============== ======= ===============================================================

A run's first ``m`` requests are an ``m``-request run, so the figure's long runs, the table's
shorter ones and the early (dense) evaluations are one curve per run; where two jobs
evaluate the same point they agree, and the file keeps it once. The rates after ``m``
requests are ``accepted / m``, ``delivered / accepted`` and ``delivered / m``.

The Parquet key-value metadata (``dronerange``, JSON) holds what is not a per-run value:
the plan (profile, maps, seeds, request counts, cadence, alphas, strategies), the sweep
history (wall time), the compute totals, the belief diagnostic's numbers and the city table,
so ``reproduce report --points FILE`` rebuilds the whole report from this one file.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from dronerange.errors import ParameterError
from dronerange.experiments.figure import map_family_of
from dronerange.experiments.profiles import Plan

POINTS_COLUMNS = ("family", "map", "seed", "strategy", "belief", "alpha", "requests",
                  "recall", "precision", "edge_coverage", "accepted", "delivered")
KEYS = ("map", "seed", "strategy", "belief", "alpha", "requests")
SCHEMA_VERSION = 1
_TYPES = {"seed": "int64", "alpha": "float64", "requests": "int64", "recall": "float64",
          "precision": "float64", "edge_coverage": "float64", "accepted": "int64",
          "delivered": "int64"}


def report_points(*frames: pd.DataFrame) -> pd.DataFrame:
    """The report's points from sweep points (``requests_done`` et al.), duplicates once.

    Each frame is what :meth:`ResultStore.read` returns (the figure's, the table's and
    the early jobs' points); the result has :data:`POINTS_COLUMNS`, sorted by the keys.
    """
    parts = [f.rename(columns={"requests": "run_requests"}).rename(
        columns={"requests_done": "requests"}) for f in frames if len(f)]
    if not parts:
        return pd.DataFrame({c: pd.Series(dtype=_TYPES.get(c, "object"))
                             for c in POINTS_COLUMNS})
    points = pd.concat(parts, ignore_index=True)
    points["alpha"] = points["alpha"].astype(float).round(12)
    points = points.drop_duplicates(list(KEYS), keep="first")
    points["family"] = [map_family_of(str(m)) for m in points["map"]]
    points = points[list(POINTS_COLUMNS)].astype(_TYPES)
    return points.sort_values(list(KEYS)).reset_index(drop=True)


def as_sweep_points(points: pd.DataFrame) -> pd.DataFrame:
    """The report's points with the sweep's names (``requests_done``) for the checks."""
    return points.rename(columns={"requests": "requests_done"})


def plan_metadata(plan: Plan) -> dict[str, Any]:
    """The plan as JSON-able values (tuples as lists; :meth:`Plan.as_dict`)."""
    return plan.as_dict()


def plan_from_metadata(meta: Mapping[str, Any]) -> Plan:
    """The :class:`Plan` a points file was made by (lists back to tuples)."""
    names = {f.name for f in dataclasses.fields(Plan)}
    values: dict[str, Any] = {key: (tuple(v) if isinstance(v, list) else v)
                              for key, v in meta.items() if key in names}
    return Plan(**values)


_SUMMED = ("jobs", "requests", "core_s", "cpu_s")


def merge_points(parts: Sequence[tuple[pd.DataFrame, Mapping[str, Any]]],
                 names: Sequence[str] | None = None) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Points files of one plan run for different beliefs, as one file's rows and metadata.

    A sweep of a second belief (the ``residual`` belief at the paper's size) runs on its own,
    in its own folder; merged with the first, the report compares the beliefs as if one
    sweep had run both. The plans must agree except for their beliefs, and no row may be in
    two parts (``names`` name the parts in the errors). The parts are taken in the order
    their sweeps finished, whatever the order given, so the result does not depend on it.
    The merged history keeps each sweep with the beliefs it ran (``beliefs``), the compute
    totals are summed, the diagnostics united and the sweeps' commands listed.
    """
    if not parts:
        raise ParameterError("parts: no points files to merge")
    labels = list(names) if names is not None else [f"part {i + 1}" for i in range(len(parts))]
    order = sorted(range(len(parts)), key=lambda i: _finished(parts[i][1]))
    parts, labels = [parts[i] for i in order], [labels[i] for i in order]
    plans = [plan_from_metadata(meta["plan"]) for _, meta in parts]
    ignored = {"beliefs", "table_beliefs"}
    first = {k: v for k, v in plan_metadata(plans[0]).items() if k not in ignored}
    for label, plan in zip(labels[1:], plans[1:], strict=True):
        other = {k: v for k, v in plan_metadata(plan).items() if k not in ignored}
        differ = sorted(k for k in first.keys() | other.keys() if first.get(k) != other.get(k))
        if differ:
            shown = "; ".join(f"{k}: {_short(first.get(k))} in {labels[0]}, "
                              f"{_short(other.get(k))} in {label}" for k in differ[:3])
            raise ParameterError(f"parts come from different plans ({shown}); only their "
                                 "beliefs may differ")
    frame = pd.concat([f.assign(_part=i) for i, (f, _) in enumerate(parts)],
                      ignore_index=True)
    clash = frame[frame[list(KEYS)].duplicated(keep=False)]
    if len(clash):
        row = clash.iloc[0]
        both = sorted(set(clash[(clash[list(KEYS)] == row[list(KEYS)]).all(axis=1)]["_part"]))
        raise ParameterError(
            f"parts: {labels[both[0]]} and {labels[both[1]]} both hold rows of belief "
            f"{row['belief']} (e.g. {row['map']}, seed {row['seed']}, {row['strategy']}, "
            f"alpha {row['alpha']:g}, after {row['requests']} requests); merge files of "
            "different beliefs (a file merged before already holds them: give it alone)")
    frame = frame.drop(columns="_part").sort_values(list(KEYS)).reset_index(drop=True)
    beliefs = _union(p.beliefs for p in plans)
    table = _union(p.beliefs if p.table_beliefs is None else p.table_beliefs for p in plans)
    plan = dataclasses.replace(plans[0], beliefs=beliefs, table_beliefs=table)
    history = [{"beliefs": ", ".join(p.beliefs), **entry}
               for p, (_, meta) in zip(plans, parts, strict=True)
               for entry in meta.get("history") or []]
    computes = [meta.get("compute") or {} for _, meta in parts]
    compute = ({k: sum(c.get(k, 0) for c in computes) for k in _SUMMED}
               if all(computes) else {})
    meta = {**{k: v for k, v in parts[0][1].items() if k not in ("folder", "command")},
            "plan": plan_metadata(plan), "history": history, "compute": compute,
            "commands": [c for _, m in parts for c in sweep_commands(m)],
            "folders": [d for _, m in parts for d in result_folders(m)],
            "diagnostics": {k: v for _, m in parts
                            for k, v in (m.get("diagnostics") or {}).items()}}
    return frame.astype(_TYPES), meta


def sweep_commands(meta: Mapping[str, Any]) -> list[str]:
    """The commands of the sweeps behind a points file (several once merged)."""
    if meta.get("commands"):
        return [str(c) for c in meta["commands"]]
    return [str(meta["command"])] if meta.get("command") else []


def result_folders(meta: Mapping[str, Any]) -> list[str]:
    """The results folders of the sweeps behind a points file (several once merged)."""
    return [str(d) for d in meta.get("folders") or [meta.get("folder", "")]]


def _finished(meta: Mapping[str, Any]) -> str:
    """When a part's first sweep finished (ISO text sorts as time; none: first)."""
    return min((str(e.get("finished_utc", "")) for e in meta.get("history") or []),
               default="")


def _short(value: Any) -> str:
    text = ", ".join(map(str, value)) if isinstance(value, list) else str(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _union(groups: Iterable[Sequence[str]]) -> tuple[str, ...]:
    return tuple(dict.fromkeys(b for group in groups for b in group))


def write_points(points: pd.DataFrame, path: str | Path, meta: Mapping[str, Any]) -> Path:
    """``points`` as Parquet with ``meta`` (plan, history, compute, diagnostics) attached."""
    from dronerange.experiments.provenance import write_parquet

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")  # the old file stays whole until then
    write_parquet(points, partial, metadata={"schema": SCHEMA_VERSION, **meta})
    return partial.replace(path)


def read_points(path: str | Path) -> tuple[pd.DataFrame, dict[str, Any]]:
    """A points file and its metadata; a file that is not one raises ParameterError."""
    from dronerange.experiments.provenance import read_metadata

    path = Path(path)
    if not path.is_file():
        what = "a folder, not a file" if path.is_dir() else "no such file"
        raise ParameterError(f"path {path}: {what} (a points.parquet written by "
                             "`dronerange reproduce report`)")
    try:
        frame = pd.read_parquet(path)
        meta = read_metadata(path)
    except (OSError, ValueError) as exc:
        raise ParameterError(f"path {path}: not a readable Parquet file ({exc})") from None
    missing = [c for c in POINTS_COLUMNS if c not in frame.columns]
    if missing or "plan" not in meta:
        what = (f"lacks the columns {', '.join(missing)}" if missing
                else "has no plan in its metadata")
        raise ParameterError(f"path {path} {what}; write it with `dronerange reproduce "
                             "report` (docs/experiments.md, the points schema)")
    frame = frame[list(POINTS_COLUMNS)]
    if frame[list(KEYS)].duplicated().any():
        raise ParameterError(f"path {path} has two rows for one (map, seed, strategy, "
                             "belief, alpha, requests)")
    bad = ~np.isfinite(frame[["alpha", "requests"]].to_numpy(dtype=float)).all(axis=1)
    if bad.any():
        raise ParameterError(f"path {path}: {int(bad.sum())} rows without alpha or "
                             "requests")
    return frame.astype(_TYPES), meta


__all__ = ["KEYS", "POINTS_COLUMNS", "SCHEMA_VERSION", "as_sweep_points", "merge_points",
           "plan_from_metadata", "plan_metadata", "read_points", "report_points",
           "result_folders", "sweep_commands", "write_points"]
