"""Row files that say how they were made (issue 9 item 7).

Every row file the package writes — ``simulate --out`` (CSV or Parquet), a sweep's job files,
``points.parquet`` and ``rows/`` — carries the run's settings as **columns** (``map``,
``strategy``, ``belief``, ``seed``, ``alpha``, ``phi``, ``beta``, ``budget_j``,
``dronerange_version`` and ``engine``, the request engine that ran it), so two files
concatenated stay distinguishable, and Parquet files also carry them as key-value metadata
under the key ``dronerange`` (JSON), read back by :func:`read_metadata`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dronerange.about import package_version
from dronerange.errors import ParameterError

if TYPE_CHECKING:
    import pandas as pd

    from dronerange.maps import World
    from dronerange.sim import SimulationSettings

PROVENANCE_COLUMNS = ("map", "strategy", "belief", "seed", "alpha", "phi", "beta", "budget_j",
                      "dronerange_version", "engine")
METADATA_KEY = b"dronerange"
ROW_SUFFIXES = (".csv", ".parquet")


def run_provenance(world: World, settings: SimulationSettings) -> dict[str, Any]:
    """The provenance values of one simulated run on ``world`` with ``settings``."""
    return {"map": world.spec, "strategy": settings.strategy, "belief": settings.belief,
            "seed": int(settings.seed), "alpha": float(settings.alpha),
            "phi": float(settings.phi), "beta": float(settings.beta),
            "budget_j": float(world.budget_j), "dronerange_version": package_version(),
            "engine": world.engine}


def with_provenance(rows: pd.DataFrame, info: Mapping[str, Any]) -> pd.DataFrame:
    """``rows`` with the provenance columns in front (a column ``rows`` has already is kept)."""
    import pandas as pd
    front = {name: [info[name]] * len(rows) for name in PROVENANCE_COLUMNS
             if name in info and name not in rows.columns}
    frame = pd.DataFrame(front, index=rows.index)
    for name in ("alpha", "phi", "beta", "budget_j"):
        if name in frame:
            frame[name] = frame[name].astype("float64")
    if "seed" in frame:
        frame["seed"] = frame["seed"].astype("int64")
    return pd.concat([frame, rows], axis=1)


def write_frame(frame: pd.DataFrame, path: str | Path, *,
                metadata: Mapping[str, Any] | None = None) -> Path:
    """``frame`` as CSV or Parquet (by suffix); Parquet gets ``metadata`` as key-value metadata."""
    path = Path(path)
    if path.suffix not in ROW_SUFFIXES:
        raise ParameterError(f"{path}: a row file must end in .csv or .parquet")
    if path.suffix == ".csv":
        frame.to_csv(path, index=False)
        return path
    return write_parquet(frame, path, metadata=metadata)


def write_parquet(frame: pd.DataFrame, path: str | Path, *,
                  metadata: Mapping[str, Any] | None = None) -> Path:
    """``frame`` as Parquet (whatever the suffix), ``metadata`` as JSON under ``dronerange``."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(frame, preserve_index=False)
    if metadata is not None:
        merged = dict(table.schema.metadata or {})
        merged[METADATA_KEY] = json.dumps(dict(metadata), sort_keys=True, default=str).encode()
        table = table.replace_schema_metadata(merged)
    pq.write_table(table, path)
    return Path(path)


def write_points(points: pd.DataFrame, path: str | Path, *, note: str,
                 metadata: Mapping[str, Any] | None = None) -> Path:
    """A figure's or table's tidy points as Parquet, with ``metadata``, ``note`` and version."""
    meta = {"dronerange_version": package_version(), "note": note, "rows": len(points),
            **(metadata or {})}
    return write_parquet(points, path, metadata=meta)


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The ``dronerange`` key-value metadata of a Parquet file ({} when it has none)."""
    import pyarrow.parquet as pq

    meta = pq.read_schema(path).metadata or {}
    raw = meta.get(METADATA_KEY)
    return {} if raw is None else dict(json.loads(raw))


def write_rows(rows: pd.DataFrame, path: str | Path, *, world: World,
               settings: SimulationSettings) -> Path:
    """One run's result rows with their provenance (what ``simulate --out`` writes)."""
    info = run_provenance(world, settings)
    meta = {**info, "requests": settings.requests, "eval_every": settings.eval_every,
            "panel_size": settings.panel_size, "map_fingerprint": world.fingerprint}
    return write_frame(with_provenance(rows, info), path, metadata=meta)
