"""The log's rows and the one interface every backend implements (:class:`LogStore`).

A backend is the durable log of one base (SQLite, one process) or of a city's bases
(PostgreSQL, one process per base). The service needs from it exactly this:
settings recorded once and checked on every start (``ensure_meta``), delivery ids that
no two writers share (``allocate_delivery_id``), deliveries and reports committed before
they are acknowledged, each report with a sequence number ``seq`` in commit order,
reads by id, the reports after a given ``seq`` in that order (``reports_after``), the
operators' quarantine actions, and the bases that serve the log (``bases``). A write
whose content depends on the belief (a report's verdict, a quarantine action) is made
while the caller ``hold``s the log's head: no other process commits meanwhile.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Iterator
from contextlib import AbstractContextManager
from dataclasses import dataclass
from datetime import datetime
from typing import Any, NamedTuple, Protocol

from dronerange.configuration import Configuration

STORE_FORMAT = "dronerange-service/1"
ABORTED = "aborted"  # the body digest of an aborted flight's (empty) report
DEFAULT_BASE = "default"


@dataclass(frozen=True)
class DeliveryRow:
    """One row of the ``deliveries`` table: a request and the decision on it."""

    id: int
    destination: int
    payload_kg: float
    wind_speed: float
    wind_direction_deg: float
    accepted: bool
    outbound_edges: tuple[int, ...]
    return_edges: tuple[int, ...]
    answer: dict[str, Any]


@dataclass(frozen=True)
class TelemetryRow:
    """One row of the ``telemetry`` table: a delivery's report, in commit order (``seq``)."""

    seq: int
    delivery_id: int
    body_sha256: str
    delivered: bool
    energy_used_j: float
    success: bool
    answer: dict[str, Any]


@dataclass(frozen=True)
class Measurement:
    """One measured edge of a report: its leg, position in the leg, edge id and joules."""

    leg: str
    index: int
    edge: int
    energy_j: float


class LoggedReport(NamedTuple):
    """One committed report as the log replays it: its seq, delivery, drone and legs.

    An aborted flight's report has no measurements (both legs empty).
    """

    seq: int
    delivery_id: int
    drone_id: int | None
    config: Configuration
    outbound: list[Measurement]
    back: list[Measurement]


class Action(NamedTuple):
    """An operator's decision on a drone's held reports, taken after report ``after_seq``."""

    after_seq: int
    drone_id: int | None
    action: str


@dataclass(frozen=True)
class Counts:
    """How many deliveries the log holds, how many were accepted and reported."""

    deliveries: int
    accepted: int
    reported: int
    successes: int
    delivered: int
    measurements: int
    last_delivery_id: int
    aborted: int = 0


@dataclass(frozen=True)
class BaseRow:
    """One base serving the log: its name, node, last sign of life and last applied ``seq``."""

    name: str
    node: int
    started_at: datetime
    last_seen: datetime
    applied_seq: int


REPORT_QUERY = (
    "SELECT t.seq, t.delivery_id, {drone}, d.payload_kg, d.wind_speed, d.wind_direction_deg,"
    " m.leg, m.idx, m.edge, m.energy_j"
    " FROM telemetry t JOIN deliveries d ON d.id = t.delivery_id"
    " LEFT JOIN measurements m ON m.delivery_id = t.delivery_id WHERE t.seq > {param}"
    " ORDER BY t.seq, m.leg = 'return', m.idx")
"""Every report after a ``seq`` (aborted ones too), a row per measurement; see
:func:`reports_of`. ``{drone}`` is the backend's expression for the answer's
``drone_id``, ``{param}`` its parameter marker."""


def reports_of(rows: Iterable[Any]) -> Iterator[LoggedReport]:
    """:class:`LoggedReport` objects from the rows of :data:`REPORT_QUERY`, in order."""
    for _, group in itertools.groupby(rows, key=lambda r: int(r[0])):
        legs: dict[str, list[Measurement]] = {"outbound": [], "return": []}
        head: tuple[Any, ...] = ()
        for r in group:
            head = tuple(r)
            if r[6] is not None:
                legs[str(r[6])].append(Measurement(str(r[6]), int(r[7]), int(r[8]),
                                                   float(r[9])))
        yield LoggedReport(int(head[0]), int(head[1]),
                           None if head[2] is None else int(head[2]),
                           Configuration(float(head[3]), float(head[4]), float(head[5])),
                           legs["outbound"], legs["return"])


class LogStore(Protocol):
    """What the service asks of a log backend (``sqlite`` or ``postgresql``).

    Writes are serialised by the caller within one process (the service's writer
    lock); a ``shared`` backend also orders the writes of other processes.
    """

    shared: bool
    """Whether other processes may write the same log (then reads must follow them)."""
    location: str
    """The log as messages name it (a path, or a URL without the password)."""

    def ensure_meta(self, meta: dict[str, str]) -> None:
        """Record the settings of a new log, or check they equal an existing log's."""
        ...

    def allocate_delivery_id(self) -> int:
        """A delivery id no writer of the log has used or will use."""
        ...

    def insert_delivery(self, row: DeliveryRow, created_at: str) -> None:
        """Commit one delivery (durable on the server when this returns)."""
        ...

    def insert_telemetry(self, delivery_id: int, *, received_at: str, body_sha256: str,
                         delivered: bool, energy_used_j: float, success: bool,
                         answer: dict[str, Any], measurements: list[Measurement]) -> int:
        """Commit one report and its measurements in one transaction; return its ``seq``."""
        ...

    def delivery(self, delivery_id: int, *, writer: bool = False) -> DeliveryRow | None:
        """The delivery ``delivery_id``, or ``None``."""
        ...

    def telemetry(self, delivery_id: int, *, writer: bool = False) -> TelemetryRow | None:
        """The report of delivery ``delivery_id``, or ``None`` if none arrived."""
        ...

    def recent(self, limit: int) -> list[tuple[DeliveryRow, TelemetryRow | None]]:
        """The ``limit`` most recent deliveries, newest first, with their telemetry."""
        ...

    def in_flight(self) -> list[DeliveryRow]:
        """The accepted deliveries of this base with no telemetry yet, oldest first."""
        ...

    def counts(self) -> Counts:
        """The whole log's :class:`Counts`."""
        ...

    def replay(self) -> Iterator[LoggedReport]:
        """Every report with measurements, in commit order (aborted flights left out)."""
        ...

    def reports_after(self, seq: int) -> Iterator[LoggedReport]:
        """The committed reports (aborted ones too) with ``seq`` above ``seq``, in order."""
        ...

    def actions(self) -> list[Action]:
        """Every operator action on held reports, in the order taken."""
        ...

    def actions_after(self, count: int) -> list[Action]:
        """The actions after the first ``count``, in the order taken."""
        ...

    def insert_action(self, action: Action, created_at: str) -> None:
        """Commit one operator action (inside :meth:`hold` for a shared log)."""
        ...

    def hold(self) -> AbstractContextManager[int]:
        """Keep every other writer from committing a report or an action; yield the head.

        Within it, the reports up to the head are all committed, and this process's
        next report gets ``seq = head + 1``.
        """
        ...

    def log_version(self) -> tuple[int, int]:
        """The last report's seq and the number of operator actions."""
        ...

    def read_log(self) -> tuple[tuple[int, int], list[LoggedReport], list[Action]]:
        """:meth:`log_version`, the reports with measurements and the actions, one snapshot."""
        ...

    def last_seq(self) -> int:
        """The seq of the last committed report (0 before the first)."""
        ...

    def register_base(self, name: str, node: int) -> None:
        """Claim base ``name`` at ``node`` for this process (refused if another serves it)."""
        ...

    def heartbeat(self, applied_seq: int) -> None:
        """Record that the base is alive and has applied every report to ``applied_seq``."""
        ...

    def bases(self) -> list[BaseRow]:
        """The bases that serve this log, by name."""
        ...

    def close(self) -> None:
        """Release every connection (a second call does nothing)."""
        ...
