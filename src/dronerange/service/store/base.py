"""The log's rows and the one interface every backend implements (:class:`LogStore`).

A backend is the durable log of one base (SQLite, one process) or of a city's bases
(PostgreSQL, one process per base). The service needs from it exactly this:
settings recorded once and checked on every start (``ensure_meta``), delivery ids that
no two writers share (``allocate_delivery_id``), deliveries and reports committed before
they are acknowledged, each report with a sequence number ``seq`` in commit order,
reads by id, the reports after a given ``seq`` in that order (``reports_after``) and the
bases that serve the log (``bases``).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from datetime import datetime
from typing import Any, Protocol

from dronerange.errors import ConflictError

STORE_FORMAT = "dronerange-service/1"
DEFAULT_BASE = "default"

Config = tuple[float, float, float]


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


@dataclass(frozen=True)
class Report:
    """One committed report as a base applies it: ``seq``, the flight and what it measured."""

    seq: int
    delivery_id: int
    config: Config
    outbound: list[Measurement]
    back: list[Measurement]
    success: bool
    delivered: bool


@dataclass(frozen=True)
class BaseRow:
    """One base serving the log: its name, node, last sign of life and last applied ``seq``."""

    name: str
    node: int
    started_at: datetime
    last_seen: datetime
    applied_seq: int


class DuplicateReportError(ConflictError):
    """Another process committed a report for the same delivery first (a shared log)."""

    def __init__(self, delivery_id: int) -> None:
        super().__init__(f"delivery {delivery_id} already has a different telemetry report; "
                         "a report is final")
        self.delivery_id = delivery_id


REPORT_QUERY = (
    "SELECT t.seq, t.delivery_id, d.payload_kg, d.wind_speed, d.wind_direction_deg,"
    " t.success, t.delivered, m.leg, m.idx, m.edge, m.energy_j"
    " FROM telemetry t JOIN deliveries d ON d.id = t.delivery_id"
    " LEFT JOIN measurements m ON m.delivery_id = t.delivery_id WHERE t.seq > {param}"
    " ORDER BY t.seq, m.leg = 'return', m.idx")
"""The reports after a ``seq``, one row per measurement; :func:`reports_of` groups them."""


def reports_of(rows: Iterable[Any]) -> Iterator[Report]:
    """:class:`Report` objects from the rows of :data:`REPORT_QUERY`, in their order."""
    for _, group in itertools.groupby(rows, key=lambda r: int(r[0])):
        legs: dict[str, list[Measurement]] = {"outbound": [], "return": []}
        head: tuple[Any, ...] = ()
        for r in group:
            head = tuple(r)
            if r[7] is not None:
                legs[str(r[7])].append(Measurement(str(r[7]), int(r[8]), int(r[9]),
                                                   float(r[10])))
        yield Report(int(head[0]), int(head[1]),
                     (float(head[2]), float(head[3]), float(head[4])),
                     legs["outbound"], legs["return"], bool(head[5]), bool(head[6]))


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

    def replay(self) -> Iterator[tuple[int, Config, list[Measurement], list[Measurement]]]:
        """Every report in commit order: ``(delivery_id, config, outbound, return)``."""
        ...

    def reports_after(self, seq: int) -> Iterator[Report]:
        """The committed reports with a sequence number above ``seq``, in order."""
        ...

    def register_base(self, name: str, node: int) -> None:
        """Claim base ``name`` at ``node`` for this process (refused if another serves it)."""
        ...

    def heartbeat(self, applied_seq: int) -> None:
        """Record that the base is alive and has applied every report to ``applied_seq``."""
        ...

    def head(self) -> int:
        """The sequence number of the last committed report (0 for none)."""
        ...

    def bases(self) -> list[BaseRow]:
        """The bases that serve this log, by name."""
        ...

    def close(self) -> None:
        """Release every connection (a second call does nothing)."""
        ...
