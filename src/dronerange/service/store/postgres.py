"""The ``postgresql`` log backend: a city's bases, one process each, on one database.

``serve --db postgresql://USER@HOST:PORT/DB`` (psycopg 3; a password comes from
``$PGPASSWORD`` or ``~/.pgpass``, as for ``psql``). Every base writes the same tables;
what makes one log of their writes:

* **Acknowledged means committed on the server.** Each write is one transaction
  with ``synchronous_commit = on``, committed before the answer is sent; a server
  with ``fsync`` off is refused.
* **Commit order.** A report's transaction locks the one row of ``log_head`` and
  sets it to the report's ``seq``; the row stays locked until the commit, so ``seq``
  counts reports 1, 2, 3, ... with no gaps, in commit order. The same transaction
  sends ``NOTIFY dronerange_log`` (delivered at commit) for the other bases. A
  report's verdict (learned or held, docs/service.md "Quarantine") and an operator's
  quarantine action depend on the belief, so they are decided while the base holds
  that row (:meth:`PostgresStore.hold`), after applying every report before it.
* **Unique ids.** Delivery ids come from the sequence ``delivery_ids`` (never reused;
  a failed commit leaves a gap), and ``telemetry.delivery_id`` is unique, so a
  report sent to two bases at once is recorded once (the second is told the first's
  answer, or 409 if it differs).
* **One process per base.** A base holds a session advisory lock on its name for
  as long as it runs; the server drops it when the process dies, even on SIGKILL.
* **Versioned schema.** ``dronerange_schema`` lists the migrations applied; a start
  applies the missing ones under an advisory lock (two bases starting at once
  migrate once). A database whose schema is newer than this program's is refused,
  and so is a database that holds tables of another application.
"""

from __future__ import annotations

import json
import os
import re
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from dronerange.errors import DuplicateReportError, ServiceError, StorageError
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

CHANNEL = "dronerange_log"
LOCK_CLASS = 0x44524F  # advisory lock class id ("DRO"): migrations (0) and bases (by name)
INSTALL_HINT = "pip install 'dronerange[postgres]' (psycopg 3)"

MIGRATIONS: tuple[tuple[int, str, str], ...] = (
    (1, "the log: meta, deliveries, telemetry, measurements, quarantine actions", """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE SEQUENCE delivery_ids;
CREATE TABLE deliveries (
    id BIGINT PRIMARY KEY,
    created_at TEXT NOT NULL,
    base TEXT NOT NULL,
    destination INTEGER NOT NULL,
    payload_kg DOUBLE PRECISION NOT NULL,
    wind_speed DOUBLE PRECISION NOT NULL,
    wind_direction_deg DOUBLE PRECISION NOT NULL,
    accepted BOOLEAN NOT NULL,
    outbound_edges TEXT NOT NULL,
    return_edges TEXT NOT NULL,
    answer TEXT NOT NULL
);
CREATE TABLE telemetry (
    seq BIGINT PRIMARY KEY,
    delivery_id BIGINT NOT NULL UNIQUE REFERENCES deliveries(id),
    received_at TEXT NOT NULL,
    base TEXT NOT NULL,
    body_sha256 TEXT NOT NULL,
    delivered BOOLEAN NOT NULL,
    energy_used_j DOUBLE PRECISION NOT NULL,
    success BOOLEAN NOT NULL,
    answer TEXT NOT NULL
);
CREATE TABLE measurements (
    delivery_id BIGINT NOT NULL REFERENCES telemetry(delivery_id),
    leg TEXT NOT NULL CHECK (leg IN ('outbound', 'return')),
    idx INTEGER NOT NULL,
    edge INTEGER NOT NULL,
    energy_j DOUBLE PRECISION NOT NULL,
    PRIMARY KEY (delivery_id, leg, idx)
);
CREATE TABLE quarantine_actions (
    id BIGSERIAL PRIMARY KEY,
    after_seq BIGINT NOT NULL,
    drone_id BIGINT,
    action TEXT NOT NULL CHECK (action IN ('release', 'discard')),
    created_at TEXT NOT NULL
);
CREATE TABLE log_head (one BOOLEAN PRIMARY KEY DEFAULT TRUE CHECK (one),
                       seq BIGINT NOT NULL);
INSERT INTO log_head (seq) VALUES (0);
"""),
    (2, "several bases: who serves the log, where, and how far each has applied it", """
CREATE TABLE bases (
    name TEXT PRIMARY KEY,
    node INTEGER NOT NULL,
    started_at TIMESTAMPTZ NOT NULL,
    last_seen TIMESTAMPTZ NOT NULL,
    applied_seq BIGINT NOT NULL DEFAULT 0
);
CREATE INDEX deliveries_in_flight ON deliveries (base) WHERE accepted;
"""),
)
SCHEMA_VERSION = MIGRATIONS[-1][0]

_DELIVERY_COLUMNS = ("id, destination, payload_kg, wind_speed, wind_direction_deg, "
                     "accepted, outbound_edges, return_edges, answer")


def _psycopg() -> Any:
    try:
        import psycopg
    except ImportError:
        raise ServiceError(f"a postgresql:// log needs psycopg 3: {INSTALL_HINT}") from None
    return psycopg


def redact(url: str) -> str:
    """The URL with any password replaced by ``***`` (for messages and logs).

    >>> redact("postgresql://ann:secret@db:5432/city")
    'postgresql://ann:***@db:5432/city'
    """
    return re.sub(r"(://[^:/@]*):[^@]*@", r"\1:***@", url)


def _delivery(row: tuple[Any, ...]) -> DeliveryRow:
    return DeliveryRow(int(row[0]), int(row[1]), float(row[2]), float(row[3]), float(row[4]),
                       bool(row[5]), tuple(json.loads(row[6])), tuple(json.loads(row[7])),
                       json.loads(row[8]))


class PostgresStore:
    """The PostgreSQL log of one base among several (the caller serialises its own writes)."""

    shared = True

    def __init__(self, url: str, *, base: str) -> None:
        self.psycopg = _psycopg()
        self.url = url
        self.location = redact(url)
        self.base = base
        self._readers: list[Any] = []
        self._readers_lock = threading.Lock()
        self._local = threading.local()
        self._claim: Any = None
        self._closed = False
        self._held: int | None = None  # the head while hold() is on
        self._writer = self.connect("writer")
        try:
            self._check_durability()
            self._migrate()
        except BaseException:
            self._writer.close()
            raise

    # --- connections ----------------------------------------------------------------

    def connect(self, role: str) -> Any:
        """A new autocommit connection, named in ``pg_stat_activity`` after this base."""
        try:
            return self.psycopg.connect(
                self.url, autocommit=True, connect_timeout=10,
                application_name=f"dronerange {self.base} {role} pid {os.getpid()}")
        except self.psycopg.Error as exc:
            raise ServiceError(f"cannot connect to the log {self.location} "
                               f"({str(exc).strip().splitlines()[0]}); is the server up, "
                               "and may this user connect to that database?") from None

    def _reader(self) -> Any:
        conn = getattr(self._local, "conn", None)
        if conn is None or conn.closed or conn.broken:
            conn = self.connect("reader")
            self._local.conn = conn
            with self._readers_lock:
                self._readers.append(conn)
        return conn

    def _conn(self, writer: bool) -> Any:
        if not writer:
            return self._reader()
        if self._writer.closed or self._writer.broken:
            self._writer = self.connect("writer")
            self._writer.execute("SET synchronous_commit = on")
        return self._writer

    def close(self) -> None:
        """Close every connection; the base's advisory lock goes with its connection."""
        if self._closed:
            return
        self._closed = True
        with self._readers_lock:
            for conn in self._readers:
                conn.close()
            self._readers.clear()
        if self._claim is not None:
            self._claim.close()
        self._writer.close()

    def _failure(self, exc: Exception) -> StorageError:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        return StorageError(f"the log {self.location} cannot be written ({first}); nothing "
                            "was recorded, retry later")

    # --- schema ---------------------------------------------------------------------

    def _check_durability(self) -> None:
        conn = self._writer
        conn.execute("SET synchronous_commit = on")
        (fsync,) = conn.execute("SHOW fsync").fetchone()
        if fsync != "on":
            raise ServiceError(f"the PostgreSQL server of {self.location} runs with fsync = "
                               f"{fsync}: a commit would not survive a crash; turn fsync on")

    def _migrate(self) -> None:
        conn = self._writer
        with conn.transaction():
            conn.execute("SELECT pg_advisory_xact_lock(%s, 0)", (LOCK_CLASS,))
            marker = conn.execute("SELECT to_regclass('dronerange_schema')").fetchone()[0]
            if marker is None:
                tables = [r[0] for r in conn.execute(
                    "SELECT table_name FROM information_schema.tables WHERE table_schema ="
                    " current_schema() ORDER BY table_name LIMIT 6").fetchall()]
                if tables:
                    shown = ", ".join(tables[:5]) + (", ..." if len(tables) > 5 else "")
                    raise ServiceError(
                        f"{self.location} holds tables of another application ({shown}) "
                        "and no dronerange log; give the log its own database "
                        "(createdb dronerange) or choose another --db")
                conn.execute("CREATE TABLE dronerange_schema (version INTEGER PRIMARY KEY,"
                             " description TEXT NOT NULL,"
                             " applied_at TIMESTAMPTZ NOT NULL DEFAULT now())")
                current = 0
            else:
                current = int(conn.execute("SELECT COALESCE(MAX(version), 0)"
                                           " FROM dronerange_schema").fetchone()[0])
            if current > SCHEMA_VERSION:
                raise ServiceError(
                    f"{self.location} has log schema version {current}, newer than this "
                    f"dronerange's {SCHEMA_VERSION}; upgrade dronerange to serve it")
            for version, description, sql in MIGRATIONS:
                if version > current:
                    conn.execute(sql)
                    conn.execute("INSERT INTO dronerange_schema (version, description)"
                                 " VALUES (%s, %s)", (version, description))

    def schema_version(self) -> int:
        """The highest migration applied to this database."""
        return int(self._writer.execute("SELECT MAX(version) FROM dronerange_schema"
                                        ).fetchone()[0])

    def ensure_meta(self, meta: dict[str, str]) -> None:
        """Record the settings of a new log, or check they equal an existing log's.

        Every base of a city runs with the same map, budget, belief and strategy, so
        that the bases applying the same reports hold the same belief.
        """
        conn = self._writer
        wanted = {"format": STORE_FORMAT, **meta}
        with conn.transaction():
            conn.execute("LOCK TABLE meta IN EXCLUSIVE MODE")
            rows = dict(conn.execute("SELECT key, value FROM meta").fetchall())
            if not rows:
                with conn.cursor() as cur:
                    cur.executemany("INSERT INTO meta (key, value) VALUES (%s, %s)",
                                    sorted(wanted.items()))
                return
        diff = [f"{key}: log has {rows.get(key)!r}, asked for {value!r}"
                for key, value in wanted.items() if rows.get(key) != value]
        if diff:
            raise ServiceError(
                f"{self.location} was written with other settings ({'; '.join(diff)}); "
                "start every base with the same settings or choose another --db")

    # --- bases ------------------------------------------------------------------------

    def register_base(self, name: str, node: int) -> None:
        """Claim base ``name`` at ``node`` for this process (refused if another serves it)."""
        claim = self.connect("claim")
        try:
            held = claim.execute("SELECT pg_try_advisory_lock(%s, hashtext(%s))",
                                 (LOCK_CLASS, name)).fetchone()[0]
            if not held:
                who = claim.execute(
                    "SELECT a.application_name, a.client_addr FROM pg_locks l JOIN"
                    " pg_stat_activity a ON a.pid = l.pid WHERE l.locktype = 'advisory'"
                    " AND l.classid = %s AND l.objid = hashtext(%s)::oid AND l.granted",
                    (LOCK_CLASS, name)).fetchone()
                holder = f" ({who[0]}, from {who[1] or 'a local socket'})" if who else ""
                raise ServiceError(f"base {name!r} is already served by another process"
                                   f"{holder}; stop it or choose another --base")
            with claim.transaction():
                row = claim.execute("SELECT node FROM bases WHERE name = %s FOR UPDATE",
                                    (name,)).fetchone()
                if row is not None and int(row[0]) != node:
                    raise ServiceError(f"base {name!r} stands at node {row[0]} in this log; "
                                       f"start it with --base-node {row[0]} or choose "
                                       "another --base")
                claim.execute(
                    "INSERT INTO bases (name, node, started_at, last_seen) VALUES"
                    " (%s, %s, now(), now()) ON CONFLICT (name) DO UPDATE SET"
                    " started_at = now(), last_seen = now()", (name, node))
        except BaseException:
            claim.close()
            raise
        self._claim = claim

    def heartbeat(self, applied_seq: int) -> None:
        """Record that this base is alive and has applied every report to ``applied_seq``."""
        if self._claim is None:
            return
        try:
            self._claim.execute("UPDATE bases SET last_seen = now(), applied_seq = %s"
                                " WHERE name = %s", (applied_seq, self.base))
        except self.psycopg.Error as exc:
            raise self._failure(exc) from exc

    def notify(self, channel: str) -> None:
        """Send an empty notification on ``channel`` (wakes a listener of this process)."""
        try:
            self._conn(True).execute("SELECT pg_notify(%s, '')", (channel,))
        except self.psycopg.Error as exc:
            raise self._failure(exc) from exc

    def bases(self) -> list[BaseRow]:
        """Every base that has served this log, by name."""
        rows = self._reader().execute("SELECT name, node, started_at, last_seen, applied_seq"
                                      " FROM bases ORDER BY name").fetchall()
        return [BaseRow(str(r[0]), int(r[1]), r[2], r[3], int(r[4])) for r in rows]

    # --- writes ------------------------------------------------------------------------

    def allocate_delivery_id(self) -> int:
        """The next value of ``delivery_ids``: unique across every process of the log."""
        try:
            return int(self._conn(True).execute("SELECT nextval('delivery_ids')").fetchone()[0])
        except self.psycopg.Error as exc:
            raise self._failure(exc) from exc

    def insert_delivery(self, row: DeliveryRow, created_at: str) -> None:
        """Commit one delivery (durable on the server when this returns)."""
        try:
            conn = self._conn(True)
            with conn.transaction():
                conn.execute(
                    "INSERT INTO deliveries (id, created_at, base, destination, payload_kg,"
                    " wind_speed, wind_direction_deg, accepted, outbound_edges, return_edges,"
                    " answer) VALUES (%s, %s, %s, %s, %s, %s, %s, %s, %s, %s, %s)",
                    (row.id, created_at, self.base, row.destination, row.payload_kg,
                     row.wind_speed, row.wind_direction_deg, row.accepted,
                     json.dumps(row.outbound_edges), json.dumps(row.return_edges),
                     json.dumps(row.answer)))
        except self.psycopg.Error as exc:
            raise self._failure(exc) from exc

    def insert_telemetry(self, delivery_id: int, *, received_at: str, body_sha256: str,
                         delivered: bool, energy_used_j: float, success: bool,
                         answer: dict[str, Any], measurements: list[Measurement]) -> int:
        """Commit one report: take the next ``seq``, insert, notify; return the ``seq``.

        Raises :class:`~dronerange.errors.DuplicateReportError` when another
        process committed a report for the same delivery first.
        """
        try:
            conn = self._conn(True)
            with conn.transaction():  # a savepoint inside hold(), else its own transaction
                seq = int(conn.execute("UPDATE log_head SET seq = seq + 1 RETURNING seq"
                                       ).fetchone()[0])
                conn.execute(
                    "INSERT INTO telemetry (seq, delivery_id, received_at, base, body_sha256,"
                    " delivered, energy_used_j, success, answer) VALUES"
                    " (%s, %s, %s, %s, %s, %s, %s, %s, %s)",
                    (seq, delivery_id, received_at, self.base, body_sha256, delivered,
                     energy_used_j, success, json.dumps(answer)))
                with conn.cursor() as cur:
                    cur.executemany(
                        "INSERT INTO measurements (delivery_id, leg, idx, edge, energy_j)"
                        " VALUES (%s, %s, %s, %s, %s)",
                        [(delivery_id, m.leg, m.index, m.edge, m.energy_j)
                         for m in measurements])
                conn.execute("SELECT pg_notify(%s, %s)", (CHANNEL, str(seq)))
        except self.psycopg.errors.UniqueViolation:
            raise DuplicateReportError(delivery_id) from None
        except self.psycopg.Error as exc:
            raise self._failure(exc) from exc
        return seq

    @contextmanager
    def hold(self) -> Iterator[int]:
        """Hold ``log_head``'s row lock in one transaction; yield the head.

        No other process commits a report or an action until it ends, and every
        report up to the head is committed.
        """
        conn = self._conn(True)
        try:
            with conn.transaction():
                self._held = int(conn.execute("SELECT seq FROM log_head FOR UPDATE"
                                              ).fetchone()[0])
                try:
                    yield self._held
                finally:
                    self._held = None
        except self.psycopg.Error as exc:
            raise self._failure(exc) from exc

    def insert_action(self, action: Action, created_at: str) -> None:
        """Commit one operator action; it must be taken inside :meth:`hold` at its head."""
        if self._held is None or action.after_seq != self._held:
            raise ServiceError("a quarantine action is recorded inside hold(), after the head")
        try:
            conn = self._conn(True)
            with conn.transaction():
                conn.execute("INSERT INTO quarantine_actions (after_seq, drone_id, action,"
                             " created_at) VALUES (%s, %s, %s, %s)",
                             (action.after_seq, action.drone_id, action.action, created_at))
                conn.execute("SELECT pg_notify(%s, %s)", (CHANNEL, f"action {action.after_seq}"))
        except self.psycopg.Error as exc:
            raise self._failure(exc) from exc

    # --- reads -------------------------------------------------------------------------

    def _read(self, writer: bool, sql: str, params: tuple[Any, ...] = ()) -> list[Any]:
        try:
            return list(self._conn(writer).execute(sql, params).fetchall())
        except self.psycopg.OperationalError as exc:
            raise StorageError(f"the log {self.location} cannot be read "
                               f"({str(exc).strip().splitlines()[0]}); retry later") from None

    def delivery(self, delivery_id: int, *, writer: bool = False) -> DeliveryRow | None:
        """The delivery ``delivery_id`` (of any base), or ``None``."""
        rows = self._read(writer, f"SELECT {_DELIVERY_COLUMNS} FROM deliveries WHERE id = %s",
                          (delivery_id,))
        return _delivery(rows[0]) if rows else None

    def telemetry(self, delivery_id: int, *, writer: bool = False) -> TelemetryRow | None:
        """The report of delivery ``delivery_id``, or ``None`` if none arrived."""
        rows = self._read(writer, "SELECT seq, delivery_id, body_sha256, delivered,"
                          " energy_used_j, success, answer FROM telemetry"
                          " WHERE delivery_id = %s", (delivery_id,))
        if not rows:
            return None
        r = rows[0]
        return TelemetryRow(int(r[0]), int(r[1]), str(r[2]), bool(r[3]), float(r[4]),
                            bool(r[5]), json.loads(r[6]))

    def recent(self, limit: int) -> list[tuple[DeliveryRow, TelemetryRow | None]]:
        """The ``limit`` most recent deliveries of every base, newest first."""
        rows = self._read(False, f"SELECT {_DELIVERY_COLUMNS} FROM deliveries"
                          " ORDER BY id DESC LIMIT %s", (limit,))
        return [(d, self.telemetry(d.id)) for d in map(_delivery, rows)]

    def in_flight(self) -> list[DeliveryRow]:
        """The accepted deliveries of this base with no telemetry yet, oldest first."""
        rows = self._read(True, f"SELECT {_DELIVERY_COLUMNS} FROM deliveries d WHERE accepted"
                          " AND base = %s AND NOT EXISTS (SELECT 1 FROM telemetry t WHERE"
                          " t.delivery_id = d.id) ORDER BY id", (self.base,))
        return [_delivery(r) for r in rows]

    def counts(self) -> Counts:
        """The whole log's :class:`Counts` (every base's deliveries and reports)."""
        ((deliveries, accepted, last),) = self._read(
            False, "SELECT COUNT(*), COALESCE(SUM(accepted::int), 0), COALESCE(MAX(id), 0)"
            " FROM deliveries")
        ((reported, successes, delivered, aborted),) = self._read(
            False, "SELECT COUNT(*) FILTER (WHERE body_sha256 != %s),"
            " COALESCE(SUM(success::int), 0), COALESCE(SUM(delivered::int), 0),"
            " COUNT(*) FILTER (WHERE body_sha256 = %s) FROM telemetry", (ABORTED, ABORTED))
        ((measurements,),) = self._read(False, "SELECT COUNT(*) FROM measurements")
        return Counts(int(deliveries), int(accepted), int(reported), int(successes),
                      int(delivered), int(measurements), int(last), int(aborted))

    def last_seq(self) -> int:
        """The last committed report's ``seq`` (0 before the first)."""
        return int(self._read(False, "SELECT seq FROM log_head")[0][0])

    def _reports(self, conn: Any, seq: int) -> list[LoggedReport]:
        query = REPORT_QUERY.format(drone="(d.answer::json->>'drone_id')::bigint", param="%s")
        return list(reports_of(conn.execute(query, (seq,)).fetchall()))

    def reports_after(self, seq: int) -> Iterator[LoggedReport]:
        """The committed reports (aborted ones too) after ``seq``, in commit order."""
        try:
            return iter(self._reports(self._conn(True), seq))
        except self.psycopg.OperationalError as exc:
            raise self._failure(exc) from exc

    def replay(self) -> Iterator[LoggedReport]:
        """Every report with measurements, in commit order (aborted flights left out)."""
        return (r for r in self.reports_after(0) if r.outbound or r.back)

    def _actions(self, conn: Any, count: int = 0) -> list[Action]:
        rows = conn.execute("SELECT after_seq, drone_id, action FROM quarantine_actions"
                            " ORDER BY id OFFSET %s", (count,)).fetchall()
        return [Action(int(a), None if d is None else int(d), str(act)) for a, d, act in rows]

    def actions(self) -> list[Action]:
        """Every operator action on held reports, in the order taken."""
        return self.actions_after(0)

    def actions_after(self, count: int) -> list[Action]:
        """The actions after the first ``count``, in the order taken."""
        try:
            return self._actions(self._conn(True), count)
        except self.psycopg.OperationalError as exc:
            raise self._failure(exc) from exc

    def log_version(self) -> tuple[int, int]:
        """The last report's seq and the number of operator actions."""
        ((seq, actions),) = self._read(False, "SELECT (SELECT seq FROM log_head),"
                                       " (SELECT COUNT(*) FROM quarantine_actions)")
        return int(seq), int(actions)

    def read_log(self) -> tuple[tuple[int, int], list[LoggedReport], list[Action]]:
        """:meth:`log_version`, the reports with measurements and the actions, one snapshot."""
        conn = self._reader()
        try:
            with conn.transaction():
                conn.execute("SET TRANSACTION ISOLATION LEVEL REPEATABLE READ READ ONLY")
                reports = [r for r in self._reports(conn, 0) if r.outbound or r.back]
                actions = self._actions(conn)
                seq = int(conn.execute("SELECT seq FROM log_head").fetchone()[0])
        except self.psycopg.OperationalError as exc:
            raise self._failure(exc) from exc
        return (seq, len(actions)), reports, actions
