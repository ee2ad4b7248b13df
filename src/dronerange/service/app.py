"""The FastAPI application of the base-station service (OpenAPI at ``/openapi.json``).

Every ``POST`` needs ``Authorization: Bearer <token>``; with ``private_reads``
the data reads need it too (the page, its static files, ``/health`` and the
API docs stay public), and the OpenAPI document says exactly that. The Host
allow-list, the token check and the body size limit run in one ASGI middleware
(:mod:`dronerange.service.http`) before any body is read. No endpoint takes a
file path from a client; the only files served are the page's, from the
package's own ``static`` folder, and Swagger UI's at ``/docs``, from the
``fastapi-offline`` package: nothing is loaded from another host.
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterable, Iterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

from fastapi import FastAPI
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.requests import Request
from starlette.routing import Match

from dronerange.errors import DroneRangeError, ServiceError
from dronerange.service.coverage import coverage_geojson, node_lonlat
from dronerange.service.fleet import router as fleet_router
from dronerange.service.http import PUBLIC_PATHS, Guard
from dronerange.service.http import error as _error
from dronerange.service.openapi import truthful_openapi
from dronerange.service.operator import router as operator_router
from dronerange.service.quarantine import router as quarantine_router
from dronerange.service.replication import router as bases_router
from dronerange.service.routes import STATIC_DIR, map_document
from dronerange.service.routes import router as base_router
from dronerange.service.state import ServiceSettings, ServiceState

__all__ = ["PUBLIC_PATHS", "coverage_geojson", "create_app", "geojson", "node_lonlat"]

# The operator's map (/view, /history), GET /fleet, GET /bases, the quarantine, then the
# base's own routes (the page, /health, /map, /deliveries..., /coverage, /stats, /belief).
ROUTERS = (operator_router, fleet_router, bases_router, quarantine_router, base_router)
DOCS_HTML = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>dronerange base station - API</title>
<link rel="stylesheet" href="/docs/assets/swagger-ui.css">
<link rel="icon" href="/docs/assets/favicon.png"></head>
<body><div id="swagger-ui"></div>
<script src="/docs/assets/swagger-ui-bundle.js"></script>
<script src="/docs/init.js"></script></body></html>
"""
DOCS_INIT_JS = ('window.ui = SwaggerUIBundle({url: "/openapi.json", dom_id: "#swagger-ui", '
                'deepLinking: true});\n')


def create_app(state: ServiceState | ServiceSettings, *, token: str,
               allowed_hosts: list[str] | None = None) -> FastAPI:
    """The service application over a state (world, log, belief) or the settings of one.

    ``allowed_hosts`` are the Host header names served (``["*"]`` or ``None``: any);
    ``dronerange serve`` passes the loopback names when bound to loopback.
    """
    service = ServiceState(state) if isinstance(state, ServiceSettings) else state

    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> Any:
        try:
            yield
        finally:
            service.close()

    app = FastAPI(title="dronerange base station",
                  description="Accepts or rejects delivery requests, hands out trips, learns "
                              "from telemetry and serves the coverage it can promise. "
                              "Writes need a bearer token.",
                  version="1", lifespan=lifespan, docs_url=None, redoc_url=None,
                  # operationId = the route's function name: a generated client's method
                  generate_unique_id_function=lambda route: route.name)
    app.state.service = service
    app.state.lonlat = node_lonlat(service.graph)  # the graph is immutable: convert once
    app.state.map_bytes = json.dumps(map_document(service, app.state.lonlat)).encode()
    for router in ROUTERS:
        app.include_router(router)
    add_error_handlers(app)
    mount_files(app)
    guard(app, token=token, allowed_hosts=allowed_hosts)
    truthful_openapi(app, private_reads=service.settings.private_reads, graph=service.graph,
                     payload_max_kg=service.world.payload_max_kg)
    return app


def add_error_handlers(app: FastAPI) -> None:
    """Every error as ``{"detail": ...}`` with its status: 4xx for bad input, 503 to retry."""

    @app.exception_handler(DroneRangeError)
    async def _domain_error(_request: Request, exc: DroneRangeError) -> JSONResponse:
        status = exc.status_code if isinstance(exc, ServiceError) else 422
        retry = str(getattr(exc, "retry_after_s", 5))
        return _error(status, str(exc), {"Retry-After": retry} if status in (429, 503) else None)

    @app.exception_handler(sqlite3.Error)
    async def _log_error(_request: Request, exc: sqlite3.Error) -> JSONResponse:
        # The transaction was rolled back and nothing in memory changed: safe to retry.
        return _error(503, f"the log cannot be written ({exc}); nothing was recorded, "
                           "retry later", {"Retry-After": "5"})

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        headers = dict(exc.headers or {})
        if exc.status_code == 405:  # every method the path has, not only one route's
            headers["Allow"] = ", ".join(allowed_methods(app, request.scope))
        return _error(exc.status_code, str(exc.detail), headers or None)

    @app.exception_handler(RequestValidationError)
    async def _validation_error(_request: Request, exc: RequestValidationError
                                ) -> JSONResponse:
        errors = list(exc.errors())
        status = 400 if any(e.get("type") == "json_invalid" for e in errors) else 422
        return JSONResponse({"detail": _describe(errors),
                             "errors": jsonable_encoder(errors, exclude={"input", "url"})},
                            status_code=status)


def mount_files(app: FastAPI) -> None:
    """Swagger UI at ``/docs`` (when ``fastapi-offline`` is installed) and the page's files."""
    assets = _docs_assets()
    if assets is not None:
        @app.get("/docs", include_in_schema=False)
        def docs() -> HTMLResponse:
            return HTMLResponse(DOCS_HTML)

        @app.get("/docs/init.js", include_in_schema=False)
        def docs_init() -> Response:
            return Response(DOCS_INIT_JS, media_type="text/javascript")

        app.mount("/docs/assets", StaticFiles(directory=assets), name="docs-assets")
    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")


def guard(app: FastAPI, *, token: str, allowed_hosts: list[str] | None) -> None:
    """Wrap the whole stack in the :class:`Guard` (hosts, token, body size).

    It wraps Starlette's error middleware too, so even an unexpected 500 carries the
    security headers.
    """
    settings = app.state.service.settings
    build = app.build_middleware_stack

    def guarded() -> Any:
        return Guard(build(), token=token, private_reads=settings.private_reads,
                     max_bytes=settings.max_body_bytes, allowed_hosts=allowed_hosts)

    app.build_middleware_stack = guarded  # type: ignore[method-assign]


def _docs_assets() -> Path | None:
    """Swagger UI's files as the ``fastapi-offline`` package ships them (MIT/Apache-2.0)."""
    try:
        import fastapi_offline
    except ImportError:
        return None
    folder = Path(fastapi_offline.__file__).parent / "static"
    return folder if (folder / "swagger-ui-bundle.js").is_file() else None


def _describe(errors: list[Any]) -> str:
    parts = []
    for err in errors:
        loc = ".".join(str(p) for p in err.get("loc", ()) if p != "body")
        if err.get("type") == "json_invalid":
            ctx = err.get("ctx", {})
            return (f"malformed JSON body: {ctx.get('error', 'cannot parse')} "
                    f"(at character {loc or 0})")
        parts.append(f"{loc or 'body'}: {err.get('msg')}")
    return "; ".join(parts)


def allowed_methods(app: FastAPI, scope: Any) -> list[str]:
    """The methods of every route whose path matches the request's, sorted.

    FastAPI keeps an included router as one route that matches like its first match;
    its own routes (``effective_route_contexts``) are asked one by one.
    """
    methods: set[str] = set()
    for route in _flat_routes(app.router.routes):
        match, _ = route.matches(scope)
        if match != Match.NONE:  # PARTIAL: the path matches, another method
            methods |= set(getattr(route, "methods", None) or ())
    return sorted(methods)


def _flat_routes(routes: Iterable[Any]) -> Iterator[Any]:
    for route in routes:
        inner = getattr(route, "effective_route_contexts", None)
        yield from inner() if callable(inner) else (route,)


def geojson(state: ServiceState, doc: dict[str, Any]) -> dict[str, Any] | None:
    """Coverage as a GeoJSON FeatureCollection of node points, when there are coordinates."""
    coords = node_lonlat(state.graph)
    return None if coords is None else coverage_geojson(coords, doc)
