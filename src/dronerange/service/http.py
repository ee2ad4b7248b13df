"""The service's ASGI guard: Host allow-list, bearer token, body limit, security headers.

One middleware runs before any route and before any body is read, so a request
for a foreign Host (DNS rebinding), without the token, or with an oversized
body is refused without parsing it. Every answer, refusals included, carries
the security headers (:data:`SECURITY_HEADERS`).
"""

from __future__ import annotations

import hmac
import ipaddress
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

from starlette.exceptions import HTTPException
from starlette.responses import JSONResponse

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

PUBLIC_PATHS = ("/", "/health", "/docs", "/openapi.json", "/favicon.ico")
LOOPBACK = "loopback"  # an allow-list entry: any loopback name or address
PUBLIC_PREFIXES = ("/static/", "/docs/")
# The page and the API docs load only their own files: scripts and styles from this
# server, data from its API, nothing framed, nothing posted elsewhere.
CONTENT_SECURITY_POLICY = (
    "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
    "img-src 'self' data:; connect-src 'self'; font-src 'self'; object-src 'none'; "
    "frame-ancestors 'none'; base-uri 'none'; form-action 'self'")
SECURITY_HEADERS = (
    (b"content-security-policy", CONTENT_SECURITY_POLICY.encode()),
    (b"x-content-type-options", b"nosniff"),
    (b"x-frame-options", b"DENY"),
    (b"referrer-policy", b"no-referrer"),
    (b"cross-origin-opener-policy", b"same-origin"),
)


def error(status: int, detail: str, headers: dict[str, str] | None = None) -> JSONResponse:
    """The service's error body, ``{"detail": "what to fix"}``."""
    return JSONResponse({"detail": detail}, status_code=status, headers=headers)


def host_name(value: bytes) -> str:
    """The host part of a Host header, lower case, without the port."""
    return host_port(value.decode("latin-1"))[0]


def host_port(text: str) -> tuple[str, str | None]:
    """A Host header or allow-list entry as (name, port), lower case; IPv6 in brackets.

    >>> host_port("LocalHost:8000"), host_port("[::1]:80"), host_port("::1")
    (('localhost', '8000'), ('[::1]', '80'), ('[::1]', None))
    """
    text = text.strip().lower()
    if text.startswith("["):  # [::1]:8000
        end = text.find("]")
        if end < 0:
            return text, None
        rest = text[end + 1:]
        return text[:end + 1], rest[1:] if rest.startswith(":") and rest[1:] else None
    if text.count(":") > 1:  # a bare IPv6 address
        return f"[{text}]", None
    name, _, port = text.partition(":")
    return name, port or None


def is_loopback_name(name: str) -> bool:
    """``localhost`` or any loopback address (127.0.0.0/8, ``[::1]``)."""
    if name == "localhost":
        return True
    try:
        return ipaddress.ip_address(name.strip("[]")).is_loopback
    except ValueError:
        return False


class Guard:
    """ASGI middleware: Host allow-list, bearer token, body size limit, security headers.

    The bearer token guards writes (and private reads); the headers go on every answer.
    """

    def __init__(self, app: ASGIApp, *, token: str, private_reads: bool, max_bytes: int,
                 allowed_hosts: list[str] | None = None) -> None:
        self.app = app
        self.token = token.encode()
        self.private_reads = private_reads
        self.max_bytes = max_bytes
        hosts = [h.strip().lower() for h in (allowed_hosts or ["*"])]
        self.any_host = "*" in hosts
        self.loopback = LOOPBACK in hosts
        self.allowed_hosts = frozenset(h for h in hosts if h not in ("*", LOOPBACK))
        self._allowed = frozenset(host_port(h) for h in self.allowed_hosts)

    def _needs_token(self, method: str, path: str) -> bool:
        if method not in ("GET", "HEAD", "OPTIONS"):
            return True
        if not self.private_reads:
            return False
        return not (path in PUBLIC_PATHS or path.startswith(PUBLIC_PREFIXES))

    def _host_error(self, headers: dict[bytes, bytes]) -> JSONResponse | None:
        if self.any_host:
            return None
        raw = headers.get(b"host")
        name, port = host_port(raw.decode("latin-1")) if raw is not None else ("", None)
        if ((self.loopback and is_loopback_name(name)) or (name, None) in self._allowed
                or (port is not None and (name, port) in self._allowed)):
            return None
        allowed = ", ".join(sorted(self.allowed_hosts | ({"any loopback address"}
                                                         if self.loopback else set())))
        return error(400, f"Host header {name or '(none)'!r} is not served here (allowed: "
                          f"{allowed}); start the server with --allowed-host NAME (or "
                          "NAME:PORT) to add one")

    def _auth_error(self, headers: dict[bytes, bytes]) -> JSONResponse | None:
        challenge = {"WWW-Authenticate": "Bearer"}
        raw = headers.get(b"authorization")
        if raw is None:
            return error(401, "missing bearer token: send 'Authorization: Bearer <token>' "
                              "(the token dronerange serve printed or was given)", challenge)
        scheme, _, value = raw.partition(b" ")
        if scheme.lower() != b"bearer" or not hmac.compare_digest(value.strip(), self.token):
            return error(401, "wrong bearer token", challenge)
        return None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Check an HTTP request, then pass it on (other scopes pass straight through)."""
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def secured(message: Message) -> None:
            if message["type"] == "http.response.start":
                names = {name.lower() for name, _ in message.get("headers", [])}
                extra = [h for h in SECURITY_HEADERS if h[0] not in names]
                message["headers"] = [*message.get("headers", []), *extra]
            await send(message)

        headers = dict(scope["headers"])
        refused = self._host_error(headers)
        if refused is None and self._needs_token(scope["method"], scope["path"]):
            refused = self._auth_error(headers)
        length = headers.get(b"content-length")
        if refused is None and length is not None and (
                not length.isdigit() or int(length) > self.max_bytes):
            refused = error(413, f"request body larger than {self.max_bytes} bytes")
        if refused is not None:
            await refused(scope, receive, secured)
            return
        seen = 0

        async def limited() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.max_bytes:
                    raise HTTPException(413, f"request body larger than {self.max_bytes} bytes")
            return message

        await self.app(scope, limited, secured)
