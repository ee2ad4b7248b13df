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
    quarantine_actions(id, after_seq, drone_id, action, created_at)
                                           an operator's release or discard of a drone's
                                           held reports, after report ``after_seq``

``outbound_edges``/``return_edges`` and ``answer`` are JSON text; energies are
IEEE doubles (SQLite ``REAL``), so they round-trip exactly.
"""

from __future__ import annotations

import itertools
import json
import logging
import os
import sqlite3
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from dronerange.configuration import Configuration
from dronerange.errors import ServiceError, StorageError
from dronerange.service.locking import lock_log
from dronerange.service.store.base import (
    ABORTED,
    REPORT_QUERY,
    STORE_FORMAT,
    Action,
    BaseRow,
    Counts,
    DeliveryRow,
    LoggedReport,
    Measurement,
    TelemetryRow,
    reports_of,
)

LOG = logging.getLogger("dronerange.service")
OUR_TABLES = frozenset({"meta", "deliveries", "telemetry", "measurements",
                        "quarantine_actions", "sqlite_sequence"})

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
CREATE TABLE IF NOT EXISTS quarantine_actions (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    after_seq INTEGER NOT NULL,
    drone_id INTEGER,
    action TEXT NOT NULL CHECK (action IN ('release', 'discard')),
    created_at TEXT NOT NULL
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
        raise ServiceError(f"db must look like sqlite:///PATH (relative) or "
                           f"sqlite:////PATH (absolute), or postgresql://USER@HOST:PORT/DB "
                           f"for several bases, got {url!r}")
    return Path(rest[1:])


def logged_reports(conn: sqlite3.Connection) -> Iterator[LoggedReport]:
    """Every report with measurements in the order it was applied, streamed by one query.

    Each leg comes in index order; an aborted flight (no measurements) is not yielded.
    """
    cur = conn.execute(
        "SELECT t.seq, t.delivery_id, json_extract(d.answer, '$.drone_id'), d.payload_kg,"
        " d.wind_speed, d.wind_direction_deg, m.leg, m.idx, m.edge, m.energy_j"
        " FROM telemetry t JOIN deliveries d ON d.id = t.delivery_id"
        " JOIN measurements m ON m.delivery_id = t.delivery_id"
        " ORDER BY t.seq, m.leg = 'return', m.idx")
    for seq, rows in itertools.groupby(cur, key=lambda r: int(r[0])):
        legs: dict[str, list[Measurement]] = {"outbound": [], "return": []}
        first = None
        for r in rows:
            first = first or r
            legs[str(r[6])].append(Measurement(str(r[6]), int(r[7]), int(r[8]), float(r[9])))
        assert first is not None
        yield LoggedReport(seq, int(first[1]), None if first[2] is None else int(first[2]),
                           Configuration(float(first[3]), float(first[4]), float(first[5])),
                           legs["outbound"], legs["return"])


def logged_actions(conn: sqlite3.Connection) -> list[Action]:
    """Every operator action on held reports, in the order taken."""
    rows = conn.execute(
        "SELECT after_seq, drone_id, action FROM quarantine_actions ORDER BY id").fetchall()
    return [Action(int(a), None if d is None else int(d), str(act)) for a, d, act in rows]


def read_log_file(path: Path) -> tuple[dict[str, str], list[LoggedReport], list[Action]]:
    """A log's meta, reports and operator actions, read-only and without taking its lock.

    For readers beside a running service (``dronerange calibrate --db``): one read
    snapshot of a WAL log, so the three agree. A missing file or one that is not a log
    raises :class:`StorageError`.
    """
    if not path.is_file():
        raise StorageError(f"{path}: no such log")
    try:
        conn = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
        try:
            conn.execute("BEGIN")
            meta = {str(k): str(v) for k, v in conn.execute("SELECT key, value FROM meta")}
            reports = list(logged_reports(conn))
            actions = logged_actions(conn)
            conn.execute("COMMIT")
        finally:
            conn.close()
    except sqlite3.Error as exc:
        raise StorageError(f"{path}: not a dronerange service log ({exc})") from None
    return meta, reports, actions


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
        self._lost: str | None = None
        try:
            self._writer = sqlite3.connect(path.resolve().as_uri(), uri=True,
                                           isolation_level=None, check_same_thread=False)
            self._check_ours()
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

    def _check_ours(self) -> None:
        """Refuse an SQLite file of another application before changing anything in it."""
        tables = {str(r[0]) for r in self._writer.execute(
            "SELECT name FROM sqlite_master WHERE type = 'table'")}
        if not tables:
            return
        fmt = rows = None
        if "meta" in tables:
            rows = dict(self._writer.execute("SELECT key, value FROM meta").fetchall())
            fmt = rows.get("format")
        # Our own schema without its meta yet (a first start killed before writing it) is ours.
        half_made = not rows and tables <= OUR_TABLES
        if fmt != STORE_FORMAT and not half_made:
            self._writer.close()
            found = ", ".join(sorted(tables)[:5]) + (", ..." if len(tables) > 5 else "")
            raise ServiceError(f"{self.path} is an SQLite database but not a dronerange log "
                               f"(tables {found}; no meta format {STORE_FORMAT!r}); nothing "
                               "was changed; choose another --db")

    def check_file(self) -> None:
        """Raise a 503 unless the log on disk is still the file opened (fstat vs the path).

        A log deleted or replaced while the server runs would take writes into an
        unlinked inode and lose them at the next start: they are refused from then on,
        with one line in the server's log saying how to recover the file.
        """
        if self._lost is None:
            opened = os.fstat(self._lock_fd)
            try:
                named = os.stat(self.path)
                same = (named.st_dev, named.st_ino) == (opened.st_dev, opened.st_ino)
            except OSError:
                same = False
            if opened.st_nlink > 0 and same:
                return
            self._lost = (f"the log {self.path} was deleted or replaced while the server ran "
                          f"(inode {opened.st_ino}, {opened.st_nlink} links); writes are "
                          f"refused. Copy /proc/{os.getpid()}/fd/{self._lock_fd} back to "
                          f"{self.path} before stopping this server")
            LOG.error("%s", self._lost)
        raise StorageError(self._lost + "; nothing was recorded")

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

    @contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        """One write transaction on the writer, committed when the block ends.

        Durable when the block returns: committed into the file at the path (checked
        before and after), or rolled back and raised (an SQLite error as a 503).
        """
        conn = self._writer
        self.check_file()
        try:
            conn.execute("BEGIN IMMEDIATE")
            yield conn
            conn.execute("COMMIT")
            self.check_file()  # committed into the file at the path, or not acknowledged
        except sqlite3.Error as exc:
            self._rollback()
            raise storage_error(exc) from exc
        except BaseException:
            self._rollback()
            raise

    def insert_delivery(self, row: DeliveryRow, created_at: str) -> None:
        """Write one delivery in its own transaction (durable when this returns)."""
        with self._transaction() as conn:
            conn.execute(
                "INSERT INTO deliveries (id, created_at, destination, payload_kg, wind_speed,"
                " wind_direction_deg, accepted, outbound_edges, return_edges, answer)"
                " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (row.id, created_at, row.destination, row.payload_kg, row.wind_speed,
                 row.wind_direction_deg, int(row.accepted), json.dumps(row.outbound_edges),
                 json.dumps(row.return_edges), json.dumps(row.answer)))
        self._last_id = row.id

    def insert_telemetry(self, delivery_id: int, *, received_at: str, body_sha256: str,
                         delivered: bool, energy_used_j: float, success: bool,
                         answer: dict[str, Any], measurements: list[Measurement]) -> int:
        """Commit one report and its measurements in one transaction; return its seq."""
        with self._transaction() as conn:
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
        reported, successes, delivered, aborted = conn.execute(
            "SELECT COALESCE(SUM(body_sha256 != ?), 0), COALESCE(SUM(success), 0),"
            " COALESCE(SUM(delivered), 0), COALESCE(SUM(body_sha256 = ?), 0) FROM telemetry",
            (ABORTED, ABORTED)).fetchone()
        (measurements,) = conn.execute("SELECT COUNT(*) FROM measurements").fetchone()
        return Counts(int(deliveries), int(accepted), int(reported), int(successes),
                      int(delivered), int(measurements), int(last), int(aborted))

    def replay(self, conn: sqlite3.Connection | None = None) -> Iterator[LoggedReport]:
        """Every report with measurements in the order it was applied (:func:`logged_reports`).

        ``conn`` defaults to the writer's connection.
        """
        return logged_reports(conn or self._writer)

    def actions(self, conn: sqlite3.Connection | None = None) -> list[Action]:
        """Every operator action on held reports, in the order taken."""
        return logged_actions(conn or self._writer)

    def log_version(self) -> tuple[int, int]:
        """The last report's seq and the number of operator actions, read by a reader."""
        seq, actions = self._reader().execute(
            "SELECT (SELECT COALESCE(MAX(seq), 0) FROM telemetry),"
            " (SELECT COUNT(*) FROM quarantine_actions)").fetchone()
        return int(seq), int(actions)

    def read_log(self) -> tuple[tuple[int, int], list[LoggedReport], list[Action]]:
        """:meth:`log_version`, the reports and the actions, from one read snapshot.

        Read on this thread's reader connection (WAL): it never waits for the writer.
        """
        conn = self._reader()
        conn.execute("BEGIN")
        try:
            reports = list(self.replay(conn))
            actions = self.actions(conn)
            (count,) = conn.execute("SELECT COALESCE(MAX(seq), 0) FROM telemetry").fetchone()
        finally:
            conn.execute("COMMIT")
        return (int(count), len(actions)), reports, actions

    def insert_action(self, action: Action, created_at: str) -> None:
        """Commit one operator action (durable when this returns)."""
        with self._transaction() as conn:
            conn.execute("INSERT INTO quarantine_actions (after_seq, drone_id, action,"
                         " created_at) VALUES (?, ?, ?, ?)",
                         (action.after_seq, action.drone_id, action.action, created_at))

    def last_seq(self) -> int:
        """The seq of the last committed report (0 before the first)."""
        (seq,) = self._writer.execute("SELECT COALESCE(MAX(seq), 0) FROM telemetry").fetchone()
        return int(seq)


    # --- the LogStore interface beyond the tables (one base, one process) ---------------

    def allocate_delivery_id(self) -> int:
        """One more than the log's largest id (this process is its only writer).

        Nothing is consumed: after a failed commit the next delivery gets the same id,
        hence the same decision stream.
        """
        if self._last_id is None:
            self._last_id = self.counts().last_delivery_id
        return self._last_id + 1

    def reports_after(self, seq: int) -> Iterator[LoggedReport]:
        """The reports with ``telemetry.seq > seq`` (aborted ones too), streamed in order."""
        query = REPORT_QUERY.format(drone="json_extract(d.answer, '$.drone_id')", param="?")
        return reports_of(self._writer.execute(query, (seq,)))

    def actions_after(self, count: int) -> list[Action]:
        """The operator actions after the first ``count``."""
        return self.actions()[count:]

    @contextmanager
    def hold(self) -> Iterator[int]:
        """The head (no lock is needed: the caller's writer lock is the only writer)."""
        yield self.last_seq()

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
