"""The result store: one Parquet file per finished job, a manifest, a sweep log."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dronerange.errors import SweepError
from dronerange.experiments.sweep._jobs import JOB_COLUMNS, POINT_COLUMNS, Job, JobOutput

if TYPE_CHECKING:
    import pandas as pd


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _atomic_parquet(frame: pd.DataFrame, path: Path,
                    metadata: dict[str, Any] | None = None) -> None:
    from dronerange.experiments.provenance import write_parquet

    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    write_parquet(frame, tmp, metadata=metadata)
    with open(tmp, "rb+") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class ResultStore:
    """The on-disk results of sweeps in one directory (see the module docstring)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.jobs_dir = self.root / "jobs"
        self.rows_dir = self.root / "rows"

    def prepare(self, jobs: Sequence[Job]) -> None:
        """Create the folders, drop temporaries of dead writers, add ``jobs`` to the manifest."""
        self.jobs_dir.mkdir(parents=True, exist_ok=True)
        for folder in (self.jobs_dir, self.rows_dir):
            if not folder.is_dir():
                continue
            for tmp in folder.glob(".*.tmp"):
                try:
                    pid = int(tmp.name.rsplit(".", 2)[-2])
                except ValueError:
                    pid = -1
                if pid < 0 or not _pid_alive(pid):
                    tmp.unlink(missing_ok=True)
        manifest = self.manifest()
        known = manifest.setdefault("jobs", {})
        added = {job.key: {**job.params(), "versions": job.versions()}
                 for job in jobs if job.key not in known}
        if added or not self.manifest_path.exists():
            known.update(added)
            manifest["version"] = 1
            _atomic_write_bytes(self.manifest_path,
                                json.dumps(manifest, indent=1, sort_keys=True).encode())

    @property
    def manifest_path(self) -> Path:
        return self.root / "manifest.json"

    def manifest(self) -> dict[str, Any]:
        if not self.manifest_path.exists():
            return {}
        try:
            data: dict[str, Any] = json.loads(self.manifest_path.read_text())
        except json.JSONDecodeError as exc:
            raise SweepError(f"{self.manifest_path} is not valid JSON ({exc}); move it away "
                             "and rerun (finished job files are kept)") from None
        return data

    def path(self, job: Job) -> Path:
        return self.jobs_dir / f"{job.key}.parquet"

    def done(self, job: Job) -> bool:
        return self.path(job).exists()

    def write(self, job: Job, output: JobOutput) -> None:
        """Save a finished job's points (and rows), with the job and its versions as metadata."""
        meta = {"job": job.key, "params": job.params(), "versions": job.versions()}
        if output.rows is not None:
            self.rows_dir.mkdir(parents=True, exist_ok=True)
            _atomic_parquet(output.rows, self.rows_dir / f"{job.key}.parquet", meta)
        _atomic_parquet(output.points, self.path(job), meta)  # last: it marks the job finished

    def read(self, jobs: Sequence[Job]) -> pd.DataFrame:
        """The points of ``jobs`` (all must be finished), in the order given."""
        import pandas as pd
        missing = [job for job in jobs if not self.done(job)]
        if missing:
            raise SweepError(f"{len(missing)} of {len(jobs)} jobs have no results in "
                             f"{self.root}; run the sweep first")
        if not jobs:
            return pd.DataFrame(columns=[*JOB_COLUMNS, *POINT_COLUMNS])
        import pyarrow.parquet as pq

        tables = [pq.read_table(self.path(job)) for job in jobs]
        import pyarrow as pa

        return pa.concat_tables(tables, promote_options="default").to_pandas()

    def log(self, entry: dict[str, Any]) -> None:
        with open(self.root / "sweeps.jsonl", "a") as fh:
            fh.write(json.dumps(entry) + "\n")

    def history(self) -> list[dict[str, Any]]:
        path = self.root / "sweeps.jsonl"
        if not path.exists():
            return []
        return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]

