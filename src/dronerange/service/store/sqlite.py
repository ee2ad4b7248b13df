"""The ``sqlite`` log backend: SQLite in WAL mode, ``synchronous=FULL``, one process.

The log is the source of truth. The service writes through one connection, under
its writer lock, each answer in its own transaction that is committed before
the answer is sent; readers use their own read-only connections, which WAL lets
run beside the writer. ``telemetry.seq`` records the order in which reports were
applied to the belief, so a replay applies them in exactly that order and
rebuilds a bit-identical belief.

Schema (format ``dronerange-service/1``)::

    meta(key, value)                       settings the log was written with
    deliveries(id, created_at, destination, payload_kg, wind_speed,
               wind_direction_deg, accepted, outbound_edges, return_edges, answer)
    telemetry(seq, delivery_id, received_at, body_sha256, delivered,
              energy_used_j, success, answer)
    measurements(delivery_id, leg, idx, edge, energy_j)

``outbound_edges``/``return_edges`` and ``answer`` are JSON text; energies are
IEEE doubles (SQLite ``REAL``), so they round-trip exactly.
"""

from __future__ import annotations

import itertools
import json
import os
import sqlite3
import threading
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from dronerange.errors import ServiceError, StorageError
from dronerange.service.locking import lock_log
from dronerange.service.store.base import (
    REPORT_QUERY,
    STORE_FORMAT,
    BaseRow,
    Counts,
    DeliveryRow,
    Measurement,
    Report,
    TelemetryRow,
    reports_of,
)

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS deliveries (
    id INTEGER PRIMARY KEY,
    created_at TEXT NOT NULL,
    destination INTEGER NOT NULL,
    payload_kg REAL NOT NULL,
    wind_speed REAL NOT NULL,
    wind_direction_deg REAL NOT NULL,
    accepted INTEGER NOT NULL,
    outbound_edges TEXT NOT NULL,
    return_edges TEXT NOT NULL,
    answer TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS telemetry (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    delivery_id INTEGER NOT NULL UNIQUE REFERENCES deliveries(id),
    received_at TEXT NOT NULL,
    body_sha256 TEXT NOT NULL,
    delivered INTEGER NOT NULL,
    energy_used_j REAL NOT NULL,
    success INTEGER NOT NULL,
    answer TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS measurements (
    delivery_id INTEGER NOT NULL REFERENCES telemetry(delivery_id),
    leg TEXT NOT NULL CHECK (leg IN ('outbound', 'return')),
    idx INTEGER NOT NULL,
    edge INTEGER NOT NULL,
    energy_j REAL NOT NULL,
    PRIMARY KEY (delivery_id, leg, idx)
);
"""


def parse_db_url(url: str) -> Path:
    """``sqlite:///relative/path``, ``sqlite:////absolute/path`` or a plain path.

    >>> parse_db_url("sqlite:///state/x.sqlite3")
    PosixPath('state/x.sqlite3')
    >>> parse_db_url("sqlite:////tmp/x.sqlite3")
    PosixPath('/tmp/x.sqlite3')
    """
    if "://" not in url:
        return Path(url)
    scheme, _, rest = url.partition("://")
    if scheme != "sqlite" or not rest.startswith("/") or rest == "/":
        raise ServiceError(f"--db must look like sqlite:///PATH (relative) or "
                           f"sqlite:////PATH (absolute), or postgresql://USER@HOST:PORT/DB "
                           f"for several bases, got {url!r}")
    return Path(rest[1:])


def storage_error(exc: sqlite3.Error) -> StorageError:
    """A failed write as a 503 whose message names the cause (disk full, read-only, ...)."""
    code = getattr(exc, "sqlite_errorcode", None)
    primary = None if code is None else code & 0xFF
    causes = {sqlite3.SQLITE_FULL: "the disk holding the log is full; free some space",
              sqlite3.SQLITE_READONLY: "the log has become read-only",
              sqlite3.SQLITE_IOERR: "the disk reported an I/O error",
              sqlite3.SQLITE_BUSY: "the log is locked by another process",
              sqlite3.SQLITE_LOCKED: "the log is locked"}
    cause = causes.get(primary, f"the log cannot be written ({exc})")  # type: ignore[arg-type]
    return StorageError(f"{cause}; nothing was recorded, retry later")


class Store:
    """The SQLite log. Writes must be serialised by the caller (the service's lock).

    One process serves it (:func:`~dronerange.service.locking.lock_log`), so it is
    never ``shared``: nothing but this process's own writes ever changes it.
    """

    shared = False

    def __init__(self, path: Path) -> None:
        self.path = path
        self.location = str(path)
        self._base: BaseRow | None = None
        self._last_id: int | None = None
        try:
            path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)  # new: owner only
        except OSError as exc:
            raise ServiceError(f"cannot create the log folder {path.parent} "
                               f"({exc.strerror}); choose another --db") from None
        self._lock_fd = lock_log(path)  # creates the file (mode 0600) and locks its inode
        try:
            self._writer = sqlite3.connect(path, isolation_level=None,
                                           check_same_thread=False)
            self._writer.execute("PRAGMA journal_mode=WAL")
            self._writer.execute("PRAGMA synchronous=FULL")
            self._writer.execute("PRAGMA foreign_keys=ON")
            self._writer.executescript(SCHEMA)
            self.check_pragmas()
        except sqlite3.DatabaseError as exc:
            os.close(self._lock_fd)
            if isinstance(exc, sqlite3.OperationalError) and "readonly" in str(exc):
                raise ServiceError(f"the log {path} is read-only ({exc}); make it and its "
                                   "folder writable or choose another --db") from None
            raise ServiceError(f"{path}: not a usable SQLite database ({exc})") from None
        except ServiceError:
            os.close(self._lock_fd)
            raise
        self._local = threading.local()
        self._readers: list[sqlite3.Connection] = []
        self._readers_lock = threading.Lock()

    def check_pragmas(self) -> None:
        """The writer's durability settings: WAL, ``synchronous=FULL``, foreign keys."""
        mode = str(self._writer.execute("PRAGMA journal_mode").fetchone()[0]).lower()
        sync = int(self._writer.execute("PRAGMA synchronous").fetchone()[0])
        keys = int(self._writer.execute("PRAGMA foreign_keys").fetchone()[0])
        if (mode, sync, keys) != ("wal", 2, 1):
            raise ServiceError(f"{self.path}: the log needs journal_mode=wal, synchronous=FULL "
                               f"(2) and foreign_keys=1 but has {mode}, {sync}, {keys} (a "
                               "file system without shared memory?); choose another --db")

    # --- connections ------------------------------------------------------------

    def _reader(self) -> sqlite3.Connection:
        conn: sqlite3.Connection | None = getattr(self._local, "conn", None)
        if conn is None:
            conn = sqlite3.connect(f"{self.path.resolve().as_uri()}?mode=ro", uri=True,
                                   check_same_thread=False)
            self._local.conn = conn
            with self._readers_lock:
                self._readers.append(conn)
        return conn

    def close(self) -> None:
        """Close the writer and every reader connection, and release the log's lock.

        A second call does nothing (the app's lifespan and its owner may both close).
        """
        if self._lock_fd < 0:
            return
        with self._readers_lock:
            for conn in self._readers:
                conn.close()
            self._readers.clear()
        self._writer.close()
        os.close(self._lock_fd)  # releases the lock
        self._lock_fd = -1

    # --- meta ---------------------------------------------------------------------

    def ensure_meta(self, meta: dict[str, str]) -> None:
        """Record the settings of a new log, or check they equal an existing log's."""
        rows = dict(self._writer.execute("SELECT key, value FROM meta").fetchall())
        wanted = {"format": STORE_FORMAT, **meta}
        if not rows:
            self._writer.execute("BEGIN IMMEDIATE")
            self._writer.executemany("INSERT INTO meta (key, value) VALUES (?, ?)",
                                     sorted(wanted.items()))
            self._writer.execute("COMMIT")
            return
        diff = [f"{key}: log has {rows.get(key)!r}, asked for {value!r}"
                for key, value in wanted.items() if rows.get(key) != value]
        if diff:
            raise ServiceError(
                f"{self.path} was written with other settings ({'; '.join(diff)}); "
                "start with the same settings or choose another --db")

    # --- writes (caller holds the writer lock) -------------------------------------------

    def insert_delivery(self, row: DeliveryRow, created_at: str) -> None:
        """Write one delivery in its own transaction (durable when this returns)."""
        conn = self._writer
        try:
            conn.execute("BEGIN IMMEDIATE")
            conn.execute(
                "INSERT INTO deliveries (id, created_at, destination, payload_kg, wind_speed,"
                " wind_direction_deg, accepted, outbound_edges, return_edges, answer)"
                " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (row.id, created_at, row.destination, row.payload_kg, row.wind_speed,
                 row.wind_direction_deg, int(row.accepted), json.dumps(row.outbound_edges),
                 json.dumps(row.return_edges), json.dumps(row.answer)))
            conn.execute("COMMIT")
            self._last_id = row.id
        except sqlite3.Error as exc:
            self._rollback()
            raise storage_error(exc) from exc
        except BaseException:
            self._rollback()
            raise

    def insert_telemetry(self, delivery_id: int, *, received_at: str, body_sha256: str,
                         delivered: bool, energy_used_j: float, success: bool,
                         answer: dict[str, Any], measurements: list[Measurement]) -> int:
        """Commit one report and its measurements in one transaction; return its seq."""
        conn = self._writer
        try:
            conn.execute("BEGIN IMMEDIATE")
            cur = conn.execute(
                "INSERT INTO telemetry (delivery_id, received_at, body_sha256, delivered,"
                " energy_used_j, success, answer) VALUES (?, ?, ?, ?, ?, ?, ?)",
                (delivery_id, received_at, body_sha256, int(delivered), energy_used_j,
                 int(success), json.dumps(answer)))
            seq = int(cur.lastrowid or 0)
            conn.executemany(
                "INSERT INTO measurements (delivery_id, leg, idx, edge, energy_j)"
                " VALUES (?, ?, ?, ?, ?)",
                [(delivery_id, m.leg, m.index, m.edge, m.energy_j) for m in measurements])
            conn.execute("COMMIT")
        except sqlite3.Error as exc:
            self._rollback()
            raise storage_error(exc) from exc
        except BaseException:
            self._rollback()
            raise
        return seq

    def _rollback(self) -> None:
        # SQLite has already rolled back after SQLITE_FULL and some I/O errors; a second
        # ROLLBACK would fail and hide the cause.
        if self._writer.in_transaction:
            self._writer.execute("ROLLBACK")

    # --- reads -----------------------------------------------------------------------

    @staticmethod
    def _delivery(row: tuple[Any, ...]) -> DeliveryRow:
        return DeliveryRow(int(row[0]), int(row[1]), float(row[2]), float(row[3]),
                           float(row[4]), bool(row[5]), tuple(json.loads(row[6])),
                           tuple(json.loads(row[7])), json.loads(row[8]))

    _DELIVERY_COLUMNS = ("id, destination, payload_kg, wind_speed, wind_direction_deg, "
                         "accepted, outbound_edges, return_edges, answer")

    def delivery(self, delivery_id: int, *, writer: bool = False) -> DeliveryRow | None:
        """The delivery ``delivery_id``, or ``None``; ``writer`` reads on the writer connection."""
        conn = self._writer if writer else self._reader()
        row = conn.execute(f"SELECT {self._DELIVERY_COLUMNS} FROM deliveries WHERE id = ?",
                           (delivery_id,)).fetchone()
        return None if row is None else self._delivery(row)

    def telemetry(self, delivery_id: int, *, writer: bool = False) -> TelemetryRow | None:
        """The report of delivery ``delivery_id``, or ``None`` if none arrived."""
        conn = self._writer if writer else self._reader()
        row = conn.execute(
            "SELECT seq, delivery_id, body_sha256, delivered, energy_used_j, success, answer"
            " FROM telemetry WHERE delivery_id = ?", (delivery_id,)).fetchone()
        if row is None:
            return None
        return TelemetryRow(int(row[0]), int(row[1]), str(row[2]), bool(row[3]),
                            float(row[4]), bool(row[5]), json.loads(row[6]))

    def recent(self, limit: int) -> list[tuple[DeliveryRow, TelemetryRow | None]]:
        """The ``limit`` most recent deliveries, newest first, with their telemetry."""
        conn = self._reader()
        rows = conn.execute(
            f"SELECT {self._DELIVERY_COLUMNS} FROM deliveries ORDER BY id DESC LIMIT ?",
            (limit,)).fetchall()
        out = []
        for row in rows:
            d = self._delivery(row)
            out.append((d, self.telemetry(d.id)))
        return out

    def in_flight(self) -> list[DeliveryRow]:
        """Accepted deliveries with no telemetry yet (trips in flight), oldest first."""
        rows = self._writer.execute(
            f"SELECT {self._DELIVERY_COLUMNS} FROM deliveries d WHERE accepted = 1 AND NOT "
            "EXISTS (SELECT 1 FROM telemetry t WHERE t.delivery_id = d.id) ORDER BY id"
        ).fetchall()
        return [self._delivery(row) for row in rows]

    def counts(self) -> Counts:
        """The log's :class:`Counts`, read on the writer connection."""
        conn = self._writer
        deliveries, accepted, last = conn.execute(
            "SELECT COUNT(*), COALESCE(SUM(accepted), 0), COALESCE(MAX(id), 0)"
            " FROM deliveries").fetchone()
        reported, successes, delivered = conn.execute(
            "SELECT COUNT(*), COALESCE(SUM(success), 0), COALESCE(SUM(delivered), 0)"
            " FROM telemetry").fetchone()
        (measurements,) = conn.execute("SELECT COUNT(*) FROM measurements").fetchone()
        return Counts(int(deliveries), int(accepted), int(reported), int(successes),
                      int(delivered), int(measurements), int(last))

    def replay(self) -> Iterator[tuple[int, tuple[float, float, float], list[Measurement],
                                       list[Measurement]]]:
        """Every report in the order it was applied, streamed by one query.

        Yields ``(delivery_id, (payload_kg, wind_speed, wind_direction_deg), outbound,
        return)``, each leg in index order.
        """
        cur = self._writer.execute(
            "SELECT t.delivery_id, d.payload_kg, d.wind_speed, d.wind_direction_deg,"
            " m.leg, m.idx, m.edge, m.energy_j FROM telemetry t"
            " JOIN deliveries d ON d.id = t.delivery_id"
            " JOIN measurements m ON m.delivery_id = t.delivery_id"
            " ORDER BY t.seq, m.leg = 'return', m.idx")
        for delivery_id, rows in itertools.groupby(cur, key=lambda r: int(r[0])):
            legs: dict[str, list[Measurement]] = {"outbound": [], "return": []}
            config: tuple[float, float, float] = (0.0, 0.0, 0.0)
            for r in rows:
                config = (float(r[1]), float(r[2]), float(r[3]))
                legs[str(r[4])].append(Measurement(str(r[4]), int(r[5]), int(r[6]),
                                                   float(r[7])))
            yield delivery_id, config, legs["outbound"], legs["return"]


    # --- the LogStore interface beyond the tables (one base, one process) ---------------

    def allocate_delivery_id(self) -> int:
        """One more than the log's largest id (this process is its only writer).

        Nothing is consumed: after a failed commit the next delivery gets the same id,
        hence the same decision stream.
        """
        if self._last_id is None:
            self._last_id = self.counts().last_delivery_id
        return self._last_id + 1

    def reports_after(self, seq: int) -> Iterator[Report]:
        """The reports with ``telemetry.seq > seq``, in order, streamed by one query."""
        return reports_of(self._writer.execute(REPORT_QUERY.format(param="?"), (seq,)))

    def head(self) -> int:
        """The last report's ``seq`` (0 for an empty log)."""
        (seq,) = self._writer.execute("SELECT COALESCE(MAX(seq), 0) FROM telemetry").fetchone()
        return int(seq)

    def register_base(self, name: str, node: int) -> None:
        """Name the one base this log serves (kept in memory: the file's lock is the claim)."""
        now = datetime.now(UTC)
        self._base = BaseRow(name, node, now, now, 0)

    def heartbeat(self, applied_seq: int) -> None:
        """Record that the base is alive and has applied every report up to ``applied_seq``."""
        if self._base is not None:
            b = self._base
            self._base = BaseRow(b.name, b.node, b.started_at, datetime.now(UTC), applied_seq)

    def bases(self) -> list[BaseRow]:
        """The one base (empty before :meth:`register_base`)."""
        return [] if self._base is None else [self._base]
