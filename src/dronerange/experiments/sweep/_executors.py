"""Executors: where jobs run (in-process, a local process pool, or Dask)."""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context

from dronerange.errors import ParameterError
from dronerange.experiments.sweep._jobs import Job, JobOutput, run_job

DASK_SCHEMES = ("tcp", "tls", "ucx", "ws", "wss")


def check_scheduler(address: str) -> str:
    """Check a Dask scheduler address (``tcp://HOST:PORT``; no scheme means tcp).

    >>> check_scheduler("tcp://10.0.0.5:8786")
    'tcp://10.0.0.5:8786'

    Raises
    ------
    ParameterError
        Not ``SCHEME://HOST:PORT`` with a known scheme and a port in 1..65535, checked
        before any file is written (Dask's own error comes later and reads as a crash).
    """
    scheme, sep, rest = address.partition("://")
    if not sep:
        scheme, rest = "tcp", address
    host, _, port = rest.rpartition(":")
    if scheme == "inproc" or (scheme in DASK_SCHEMES and host and port.isdigit()
                              and 0 < int(port) < 65536):
        return address
    raise ParameterError(f"scheduler {address!r}: give the Dask scheduler's address as "
                         "tcp://HOST:PORT")


@dataclass(frozen=True)
class Executor:
    """Where jobs run: a local process pool or Dask.

    ``local`` is a process pool (``workers``); Dask is the ``scheduler`` address of an
    existing cluster, or ``dask_local`` workers of a new local cluster.
    """

    workers: int | None = None
    scheduler: str | None = None
    dask_local: int | None = None

    def __post_init__(self) -> None:
        if self.scheduler is not None and self.dask_local is not None:
            raise ParameterError("scheduler and dask_local: give one, not both")
        if self.scheduler is not None:
            check_scheduler(self.scheduler)
        if self.workers is not None and self.workers < 1:
            raise ParameterError(f"workers must be >= 1, got {self.workers}")
        if self.dask_local is not None and self.dask_local < 1:
            raise ParameterError(f"dask_local must be >= 1, got {self.dask_local}")

    @property
    def kind(self) -> str:
        if self.scheduler is not None:
            return f"dask {self.scheduler}"
        if self.dask_local is not None:
            return f"dask local ({self.dask_local} workers)"
        return f"local pool ({self.n_workers} workers)"

    @property
    def n_workers(self) -> int:
        if self.dask_local is not None:
            return self.dask_local
        return self.workers or os.cpu_count() or 1

    def run(self, jobs: Sequence[Job], keep_rows: bool
            ) -> Iterator[tuple[Job, JobOutput | BaseException]]:
        """Yield each job with its output (or the exception it raised) as it finishes."""
        if not jobs:
            return
        if self.scheduler is not None or self.dask_local is not None:
            yield from self._dask(jobs, keep_rows)
        elif self.n_workers == 1:
            for job in jobs:
                try:
                    yield job, run_job(job, keep_rows)
                except Exception as exc:
                    yield job, exc
        else:
            yield from self._pool(jobs, keep_rows)

    def _pool(self, jobs: Sequence[Job], keep_rows: bool
              ) -> Iterator[tuple[Job, JobOutput | BaseException]]:
        workers = min(self.n_workers, len(jobs))
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"))
        try:
            futures = {pool.submit(run_job, job, keep_rows): job for job in jobs}
            for future in as_completed(futures):
                exc = future.exception()
                yield futures[future], (exc if exc is not None else future.result())
        finally:
            pool.shutdown(wait=True, cancel_futures=True)

    def _dask(self, jobs: Sequence[Job], keep_rows: bool
              ) -> Iterator[tuple[Job, JobOutput | BaseException]]:
        try:
            from dask.distributed import Client, LocalCluster
            from dask.distributed import as_completed as dask_completed
        except ModuleNotFoundError:
            raise ParameterError("the Dask executor needs dask[distributed]: "
                                 "pip install 'dronerange[cluster]'") from None
        cluster = None
        if self.dask_local is not None:
            cluster = LocalCluster(n_workers=self.dask_local, threads_per_worker=1,
                                   processes=True, dashboard_address=None)
            client = Client(cluster)
        else:
            try:
                client = Client(self.scheduler, timeout="10s")
            except (OSError, ValueError) as exc:
                raise ParameterError(f"cannot reach the Dask scheduler {self.scheduler} "
                                     f"({exc}); check the address (tcp://HOST:PORT)") from None
        try:
            futures = {client.submit(run_job, job, keep_rows, key=f"dronerange-{job.key}",
                                     pure=False): job for job in jobs}
            for future in dask_completed(list(futures)):
                job = futures[future]
                if future.status == "error":
                    error = future.exception()
                    yield job, (error if isinstance(error, BaseException)
                                else RuntimeError(str(error)))
                else:
                    yield job, future.result()
                future.release()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()

