"""The base-station service: HTTP API, durable measurement log, live coverage map.

``store`` is the SQLite (WAL) log, the source of truth; ``state`` rebuilds the
belief from it and makes every decision; ``app`` is the FastAPI application
(its routes in ``routes`` and the routers beside it);
``client`` is the ``fly`` client that plays the physical world; ``commands``
adds ``dronerange serve`` and ``dronerange fly``. See docs/service.md.
"""

from __future__ import annotations

# The exception classes live in :mod:`dronerange.errors`; these names stay importable.
from dronerange.errors import ConflictError, NotFoundError, ServiceError, StorageError

__all__ = ["ConflictError", "NotFoundError", "ServiceError", "StorageError"]
