"""The base-station service: HTTP API, durable measurement log, live coverage map.

``store`` is the SQLite (WAL) log, the source of truth; ``state`` rebuilds the
belief from it and makes every decision; ``app`` is the FastAPI application;
``client`` is the ``fly`` client that plays the physical world; ``commands``
adds ``dronerange serve`` and ``dronerange fly``. See docs/service.md.
"""

from __future__ import annotations

from dronerange.errors import DroneRangeError


class ServiceError(DroneRangeError):
    """Bad service input or state; subclasses map to HTTP status codes."""

    status_code = 422


class NotFoundError(ServiceError):
    """A delivery (or other resource) the client names does not exist."""

    status_code = 404


class ConflictError(ServiceError):
    """The request conflicts with what the log already holds."""

    status_code = 409
