"""Several bases, one belief: how a base follows the reports the other bases commit.

Every base of a PostgreSQL log applies every committed report, its own and the
others', in commit order (``telemetry.seq``, :mod:`~dronerange.service.store.postgres`),
so bases that have applied the same reports hold equal beliefs (equal ``/belief``
digests, which name the ``seq`` they have applied). A base applies the reports it
has not yet seen

* before each decision, so a decision uses every report committed before it;
* after committing a report of its own (the ones before it first);
* when the log notifies it (``LISTEN dronerange_log``: each commit sends its
  ``seq``), and every :data:`POLL_S` seconds without a notification, so a lost
  notification or a dropped listening connection delays a base by one poll at most.

:class:`Follower` is that listening thread. It also writes the base's heartbeat
(``bases.last_seen`` and ``applied_seq``) every :data:`HEARTBEAT_S` seconds, which
``GET /bases`` shows.
"""

from __future__ import annotations

import contextlib
import logging
import os
import threading
import time
from datetime import UTC, datetime
from typing import Annotated, Any, Protocol

from fastapi import APIRouter, Security
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from starlette.requests import Request

from dronerange.errors import ServiceError
from dronerange.service.answers import Bases, typed
from dronerange.service.store import LogStore

POLL_S = 0.5
HEARTBEAT_S = 1.0
ALIVE_S = 5.0  # a base whose heartbeat is older than this is shown as not alive
LOG = logging.getLogger("dronerange.service")
router = APIRouter()
Auth = Annotated[HTTPAuthorizationCredentials | None,
                 Security(HTTPBearer(auto_error=False, description="the service token"))]


class Base(Protocol):
    """What following the log needs of a base (the service's state)."""

    store: LogStore
    base_name: str
    applied_seq: int

    def catch_up(self) -> int:
        """Apply every report committed so far; return the last ``seq`` applied."""
        ...


class Follower(threading.Thread):
    """The thread that applies other bases' reports as they are committed."""

    def __init__(self, state: Base, *, poll_s: float | None = None,
                 heartbeat_s: float | None = None) -> None:
        super().__init__(name=f"follower-{state.base_name}", daemon=True)
        self.state = state
        self.poll_s = POLL_S if poll_s is None else poll_s  # read at start: tests patch it
        self.heartbeat_s = HEARTBEAT_S if heartbeat_s is None else heartbeat_s
        self._halt = threading.Event()
        self._conn: Any = None
        self.wake_channel = f"dronerange_wake_{os.getpid()}_{id(self)}"  # stop() notifies it
        self.notified = 0  # notifications received (a test reads it)

    def stop(self) -> None:
        """Ask the thread to end (waking it from its wait) and wait for it."""
        self._halt.set()
        store: Any = self.state.store
        with contextlib.suppress(ServiceError):  # the server is away: ends after one poll
            store.notify(self.wake_channel)
        if self.is_alive():
            self.join(timeout=5 * self.poll_s + 5)

    def _listen(self) -> Any:
        store: Any = self.state.store
        from dronerange.service.store.postgres import CHANNEL

        conn = store.connect("listener")
        conn.execute(f"LISTEN {CHANNEL}")
        conn.execute(f"LISTEN {self.wake_channel}")
        return conn

    def _wait(self) -> None:
        """Until a notification, a poll's timeout, or a stop."""
        if self._conn is None:
            try:
                self._conn = self._listen()
            except ServiceError as exc:  # the server is away: poll until it is back
                LOG.warning("base %s cannot listen for reports (%s); polling",
                            self.state.base_name, exc)
                self._halt.wait(self.poll_s)
                return
        try:
            for _ in self._conn.notifies(timeout=self.poll_s, stop_after=1):
                self.notified += 1
        except Exception as exc:  # a broken connection: reconnect, keep polling
            LOG.warning("base %s lost its listening connection (%s); reconnecting",
                        self.state.base_name, exc)
            self._conn.close()
            self._conn = None
            self._halt.wait(self.poll_s)

    def run(self) -> None:
        """Wait, apply what was committed, beat; until stopped."""
        beat = 0.0
        try:
            while not self._halt.is_set():
                self._wait()
                if self._halt.is_set():
                    break
                try:
                    applied = self.state.catch_up()
                    if time.monotonic() - beat >= self.heartbeat_s:
                        self.state.store.heartbeat(applied)
                        beat = time.monotonic()
                except ServiceError as exc:  # the log is away for now; try again next poll
                    LOG.warning("base %s cannot read the log (%s)", self.state.base_name, exc)
        finally:
            if self._conn is not None:
                self._conn.close()


def bases_doc(state: Base) -> dict[str, Any]:
    """``GET /bases``: every base of the log, its node, when it was last seen, how far it is.

    ``applied_seq`` is the last report the base had applied at its last heartbeat (this
    base's own is live); ``log_seq`` is the last report committed.
    """
    now = datetime.now(UTC)
    rows = []
    for b in state.store.bases():
        me = b.name == state.base_name
        age = 0.0 if me else max(0.0, (now - b.last_seen).total_seconds())
        rows.append({"name": b.name, "node": b.node, "this": me,
                     "started_at": b.started_at.isoformat(timespec="milliseconds"),
                     "last_seen": (now if me else b.last_seen).isoformat(
                         timespec="milliseconds"),
                     "last_seen_s": age, "alive": me or age <= ALIVE_S,
                     "applied_seq": state.applied_seq if me else b.applied_seq})
    return {"base": state.base_name, "log_seq": state.store.last_seq(), "bases": rows}


@router.get("/bases", **typed(Bases))
def bases(request: Request, _auth: Auth = None) -> dict[str, Any]:
    """The bases sharing this log: names, nodes, last-seen times, reports applied."""
    state: Base = request.app.state.service
    return bases_doc(state)
