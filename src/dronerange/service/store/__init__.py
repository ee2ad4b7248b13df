"""The durable log of deliveries and measurements: one interface, two backends.

* :mod:`~dronerange.service.store.base`: the rows and the :class:`LogStore` interface;
* :mod:`~dronerange.service.store.sqlite`: ``sqlite`` (the embedded default: one base,
  one process, one file);
* :mod:`~dronerange.service.store.postgres`: ``postgresql`` (a city: several bases, one
  process each, on one database).

``--db`` picks the backend by its URL scheme through :data:`BACKENDS` (a
:class:`~dronerange.registry.Registry`): ``postgresql://`` (or ``postgres://``) is
PostgreSQL, ``sqlite:///PATH`` or a plain path is SQLite.

>>> log_url("postgresql://ann@127.0.0.1:5432/city").backend
'postgresql'
>>> log_url("state/x.sqlite3")
LogUrl(backend='sqlite', path=PosixPath('state/x.sqlite3'), url=None)
"""

from __future__ import annotations

import sqlite3  # noqa: F401 - ``store.sqlite3`` as before the split (tests patch it)
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dronerange.errors import DuplicateReportError
from dronerange.registry import Registry
from dronerange.service.settings import PG_SCHEMES
from dronerange.service.store.base import (
    ABORTED,
    DEFAULT_BASE,
    STORE_FORMAT,
    Action,
    BaseRow,
    Counts,
    DeliveryRow,
    LoggedReport,
    LogStore,
    Measurement,
    TelemetryRow,
)
from dronerange.service.store.sqlite import Store, parse_db_url, storage_error

__all__ = ["ABORTED", "BACKENDS", "DEFAULT_BASE", "STORE_FORMAT", "Action", "BaseRow",
           "Counts", "DeliveryRow", "DuplicateReportError", "LogStore", "LogUrl",
           "LoggedReport", "Measurement", "Store", "TelemetryRow", "log_url", "open_store",
           "parse_db_url", "storage_error"]



def _sqlite(log: LogUrl, *, base: str) -> Store:
    assert log.path is not None
    return Store(log.path)


def _postgres(log: LogUrl, *, base: str) -> Any:
    from dronerange.service.store.postgres import PostgresStore

    assert log.url is not None
    return PostgresStore(log.url, base=base)


BACKENDS: Registry[LogStore] = Registry("log backend")
BACKENDS.register("sqlite", _sqlite, summary="SQLite file, WAL, one base (the default)")
BACKENDS.register("postgresql", _postgres,
                  summary="PostgreSQL database, several bases, one process each")


@dataclass(frozen=True)
class LogUrl:
    """A parsed ``--db``: the backend's name and its file path or server URL."""

    backend: str
    path: Path | None = None
    url: str | None = None

    @property
    def shared(self) -> bool:
        """Whether several processes (bases) may serve this log."""
        return self.backend != "sqlite"


def log_url(db: str) -> LogUrl:
    """``--db`` as a :class:`LogUrl`; an SQLite URL that is not well formed raises."""
    scheme = db.partition("://")[0] if "://" in db else ""
    if scheme in PG_SCHEMES:
        return LogUrl("postgresql", url=db)
    return LogUrl("sqlite", path=parse_db_url(db))


def open_store(log: LogUrl, *, base: str = DEFAULT_BASE) -> LogStore:
    """Open (creating or migrating) the log ``log`` for base ``base``."""
    return BACKENDS.make(log.backend, log=log, base=base)
