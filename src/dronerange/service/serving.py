"""Starting the server: the order of checks, the listening socket, uvicorn with deadlines.

:func:`serve` checks every option and path first, then binds the port (a busy
port is one line and leaves no log behind), then opens the log, reads or makes
the token, and only then hands the bound socket to uvicorn. Its HTTP protocol is
uvicorn's h11 one with a deadline: a connection that has not sent a complete
request within ``request_timeout_s`` of starting it is closed (slow-loris
clients cannot hold connections open for ever).
"""

from __future__ import annotations

import asyncio
import errno
import socket
import sys
from collections.abc import Callable
from typing import Any

from dronerange.errors import ServiceError
from dronerange.service.http import LOOPBACK, SECURITY_HEADERS
from dronerange.service.settings import (
    DEFAULT_REQUEST_TIMEOUT_S,
    ServiceSettings,
    check_db_location,
    check_listen,
    check_log_path,
    check_token_file,
    is_loopback,
    resolve_token,
)


def deadline_protocol(timeout_s: float) -> type:
    """Uvicorn's h11 protocol, closing connections whose request is not complete in time."""
    import h11
    from uvicorn.protocols.http.h11_impl import STATUS_PHRASES, H11Protocol

    class DeadlineH11Protocol(H11Protocol):  # type: ignore[misc]
        request_timeout_s = timeout_s

        def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
            super().connection_made(transport)
            self._deadline: asyncio.TimerHandle | None = None
            self._arm()

        def _arm(self) -> None:
            self._deadline = self.loop.call_later(self.request_timeout_s, self._expire)

        def _expire(self) -> None:
            self._deadline = None
            if not self.transport.is_closing():
                self.transport.close()

        def data_received(self, data: bytes) -> None:
            super().data_received(data)
            # A request is under way until the whole of it (headers and body) has come.
            pending = self.conn.their_state in (h11.IDLE, h11.SEND_BODY)
            if pending and self._deadline is None:
                self._arm()
            elif not pending and self._deadline is not None:
                self._deadline.cancel()
                self._deadline = None

        def send_400_response(self, msg: str) -> None:
            """Uvicorn's own 400 (a request h11 cannot parse), with the security headers."""
            reason = STATUS_PHRASES[400]
            headers = [(b"content-type", b"text/plain; charset=utf-8"),
                       (b"connection", b"close"), *SECURITY_HEADERS]
            for event in (h11.Response(status_code=400, headers=headers, reason=reason),
                          h11.Data(data=msg.encode("ascii")), h11.EndOfMessage()):
                self.transport.write(self.conn.send(event))
            self.transport.close()

        def connection_lost(self, exc: Exception | None) -> None:
            if self._deadline is not None:
                self._deadline.cancel()
                self._deadline = None
            super().connection_lost(exc)

    return DeadlineH11Protocol


def bind(host: str, port: int) -> socket.socket:
    """A listening socket on ``host:port``; a busy or forbidden port is a one-line error."""
    try:
        infos = socket.getaddrinfo(host.strip("[]"), port, type=socket.SOCK_STREAM,
                                   flags=socket.AI_PASSIVE)
    except socket.gaierror as exc:
        raise ServiceError(f"host {host}: not an address or a name this machine resolves "
                           f"({exc.strerror})") from None
    family, kind, proto, _, address = infos[0]
    sock = socket.socket(family, kind, proto)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(address)
        sock.listen(2048)
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise ServiceError(f"port {port} on {host} is already in use (another server?); "
                               "stop it or choose another port") from None
        raise ServiceError(f"cannot listen on {host}:{port} ({exc.strerror})") from None
    sock.set_inheritable(True)
    return sock


def exposure_warnings(host: str, settings: ServiceSettings) -> list[str]:
    """What a user must know when the server listens beyond this machine."""
    if is_loopback(host):
        return []
    notes = [f"warning: listening on {host}, reachable from other machines."]
    if not settings.private_reads:
        notes.append("warning: reads (map, coverage, deliveries) are public; add "
                     "--private-reads to require the token for them too.")
    notes.append("warning: plain HTTP: the token travels in clear text unless a TLS proxy "
                 "fronts this server (docs/service.md, 'TLS').")
    return notes


def serve(settings: ServiceSettings, *, host: str, port: int, token: str | None,
          log_level: str, allowed_hosts: list[str] | None = None,
          request_timeout_s: float = DEFAULT_REQUEST_TIMEOUT_S,
          echo: Callable[[str], Any] = print) -> None:
    """Check everything, bind, open the log, then serve until interrupted."""
    import uvicorn

    from dronerange.service.app import create_app
    from dronerange.service.state import ServiceState

    check_listen(host, port, log_level, request_timeout_s)
    hosts = list(allowed_hosts or [])
    if not hosts:
        hosts = [LOOPBACK] if is_loopback(host) else ["*"]
    if settings.db_url is None:  # an SQLite log: its file and folder, before anything else
        db_path = settings.resolved_db()
        check_db_location(db_path, settings.map_spec)
        check_log_path(db_path)
    check_token_file(token, settings.log_anchor())
    sock = bind(host, port)
    try:
        state = ServiceState(settings)  # opens (creates) and locks the log
        try:
            secret, source = resolve_token(token, state.db_path)
            app = create_app(state, token=secret, allowed_hosts=hosts)
        except BaseException:
            state.close()
            raise
    except BaseException:
        sock.close()
        raise
    if source == "generated":
        echo(f"generated token (stored in {state.db_path.parent / 'token'}, mode 0600; "
             f"shown only now): {secret}")
    else:
        echo(f"token from {source}")
    label = "set by --budget-j" if state.budget_source == "option" else "demo value"
    echo(f"serving {settings.map_spec} (fingerprint {state.world.fingerprint}) on "
         f"http://{host}:{port}/ ; base {state.base_name} at node {state.graph.base}; "
         f"log {state.store.location} ({state.replayed_reports} reports "
         f"replayed); budget {state.budget_j:.0f} J ({label})")
    for line in exposure_warnings(host, settings):
        print(line, file=sys.stderr)
    sys.stdout.flush()
    config = uvicorn.Config(app, log_level=log_level.lower(),
                            http=deadline_protocol(request_timeout_s),
                            timeout_keep_alive=5, server_header=False)
    uvicorn.Server(config).run(sockets=[sock])
