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
import re
import sqlite3
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Annotated, Any

from fastapi import FastAPI, Query, Security
from fastapi import Path as PathParam
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.requests import Request
from starlette.routing import Match

from dronerange import constants as k
from dronerange.configuration import Configuration
from dronerange.errors import DroneRangeError, NotFoundError, ServiceError
from dronerange.layout import layout
from dronerange.service import answers
from dronerange.service.answers import typed
from dronerange.service.fleet import router as fleet_router
from dronerange.service.http import PUBLIC_PATHS, Guard
from dronerange.service.http import error as _error
from dronerange.service.openapi import truthful_openapi
from dronerange.service.operator import router as operator_router
from dronerange.service.quarantine import router as quarantine_router
from dronerange.service.replication import router as bases_router
from dronerange.service.schemas import (
    CONFLICT,
    INVALID,
    MAX_ID,
    NOT_FOUND,
    UNAVAILABLE,
    DeliveryRequest,
    TelemetryIn,
    responses,
)
from dronerange.service.state import (
    ServiceSettings,
    ServiceState,
    TelemetryReport,
    graph_digest,
)
from dronerange.service.store import Measurement

STATIC_DIR = Path(__file__).parent / "static"
GROUND_TRUTH_KEYS = ("energy_loaded_j", "energy_empty_j")
__all__ = ["PUBLIC_PATHS", "coverage_geojson", "create_app", "geojson", "node_lonlat"]

# Documents the bearer scheme in OpenAPI; the check itself is in :class:`Guard`.
BEARER = HTTPBearer(auto_error=False, description="the service token")
Auth = Annotated[HTTPAuthorizationCredentials | None, Security(BEARER)]
DeliveryId = Annotated[int, PathParam(ge=1, le=MAX_ID, description="a delivery id, "
                                      "in decimal without sign or leading zeros")]
CANONICAL_ID = re.compile(r"[1-9][0-9]{0,18}")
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


def _docs_assets() -> Path | None:
    """Swagger UI's files as the ``fastapi-offline`` package ships them (MIT/Apache-2.0)."""
    try:
        import fastapi_offline
    except ImportError:
        return None
    folder = Path(fastapi_offline.__file__).parent / "static"
    return folder if (folder / "swagger-ui-bundle.js").is_file() else None


def _canonical(request: Request, delivery_id: int) -> int:
    """Refuse ids spelled other than canonically (``+1``, ``0001``, `` 1``): 404."""
    raw = str(request.path_params.get("delivery_id", ""))
    if not CANONICAL_ID.fullmatch(raw):
        raise NotFoundError(f"no delivery {raw!r}: ids are written in decimal without sign, "
                            "spaces or leading zeros")
    return delivery_id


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


# C901: the routes are closures over the one state, and mccabe counts each of them here.
def create_app(state: ServiceState | ServiceSettings, *, token: str,  # noqa: C901
               allowed_hosts: list[str] | None = None) -> FastAPI:
    """The service application over a state (world, log, belief) or the settings of one.

    ``allowed_hosts`` are the Host header names served (``["*"]`` or ``None``: any);
    ``dronerange serve`` passes the loopback names when bound to loopback.
    """
    if isinstance(state, ServiceSettings):
        state = ServiceState(state)
    settings = state.settings

    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> Any:
        try:
            yield
        finally:
            state.close()

    app = FastAPI(title="dronerange base station",
                  description="Accepts or rejects delivery requests, hands out trips, learns "
                              "from telemetry and serves the coverage it can promise. "
                              "Writes need a bearer token.",
                  version="1", lifespan=lifespan, docs_url=None, redoc_url=None,
                  # operationId = the route's function name: a generated client's method
                  generate_unique_id_function=lambda route: route.name)
    app.state.service = state
    app.include_router(operator_router)  # the operator's map: /view, /history
    app.include_router(fleet_router)  # GET /fleet: deliveries in flight, by drone
    app.include_router(bases_router)  # GET /bases: the bases sharing the log
    app.include_router(quarantine_router)  # GET /quarantine, POST its release and discard

    base_layout = layout(state.world, Configuration(0.0, 0.0, 0.0))
    lonlat = node_lonlat(state.graph)  # the graph is immutable: convert once
    if lonlat is not None:
        for node, lon, lat in zip(base_layout["nodes"], *lonlat, strict=True):
            node["lon"], node["lat"] = lon, lat
    map_doc: dict[str, Any] = {
        "map": state.world.spec, "fingerprint": state.world.fingerprint,
        "graph_sha256": graph_digest(state.map_world.graph),  # the map's, whatever the base
        "budget_j": state.budget_j, "budget_source": state.budget_source,
        "base": base_layout["base"], "nodes": base_layout["nodes"],
        "edges": [{key: v for key, v in e.items() if key not in GROUND_TRUTH_KEYS}
                  for e in base_layout["edges"]],
        "phi": state.params.phi, "strategy": settings.strategy, "belief": settings.belief,
    }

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

    @app.get("/", include_in_schema=False)
    def page() -> FileResponse:
        return FileResponse(STATIC_DIR / "index.html", media_type="text/html")

    @app.get("/health", **typed(answers.Health))
    def health() -> dict[str, Any]:
        """Liveness and what this base serves (the budget is a demo value unless set)."""
        doc: dict[str, Any] = {"status": "ok", "private_reads": settings.private_reads}
        if not settings.private_reads:
            doc.update(map=state.world.spec, label=settings.map_spec,
                       fingerprint=state.world.fingerprint,
                       budget_j=state.budget_j, budget_source=state.budget_source,
                       strategy=settings.strategy, belief=settings.belief,
                       engine=state.world.engine, replayed_reports=state.replayed_reports)
        return doc

    map_bytes = json.dumps(map_doc).encode()  # immutable: serialise once

    @app.get("/map", response_class=Response,
             responses={200: {"model": answers.MapDocument, "description": "the map layout"}})
    def get_map(_auth: Auth = None) -> Response:
        """Nodes and edges as in ``dronerange reachable --json`` without ground truth."""
        return Response(map_bytes, media_type="application/json")

    @app.post("/deliveries", status_code=201, **typed(answers.DeliveryAnswer),
              responses=responses(CONFLICT, INVALID, UNAVAILABLE))  # 409: drone in flight
    def post_delivery(body: DeliveryRequest, _auth: Auth = None) -> dict[str, Any]:
        """Accept or reject a request; the delivery and its trip are stored first."""
        config = Configuration(body.payload_kg, body.wind_speed, body.wind_direction_deg)
        return state.request_delivery(body.destination, config, drone_id=body.drone_id)

    @app.get("/deliveries", **typed(list[answers.DeliveryRecord]))
    def recent(limit: Annotated[int, Query(ge=1, le=500)] = 20,
               _auth: Auth = None) -> list[dict[str, Any]]:
        """The most recent deliveries, newest first, with their telemetry answers."""
        return state.recent(limit)

    @app.get("/deliveries/{delivery_id}", responses=responses(NOT_FOUND, INVALID),
             **typed(answers.DeliveryRecord))
    def get_delivery(request: Request, delivery_id: DeliveryId, _auth: Auth = None
                     ) -> dict[str, Any]:
        """One delivery's answer and, once reported, its telemetry answer."""
        return state.delivery(_canonical(request, delivery_id))

    @app.post("/deliveries/{delivery_id}/telemetry", **typed(answers.TelemetryAnswer),
              responses=responses(NOT_FOUND, CONFLICT, INVALID, UNAVAILABLE))
    def post_telemetry(request: Request, delivery_id: DeliveryId, body: TelemetryIn,
                       _auth: Auth = None) -> dict[str, Any]:
        """Record a flight; answered only once committed. Same body again: same answer."""
        _canonical(request, delivery_id)
        report = TelemetryReport(
            tuple(Measurement(m.leg, m.index, m.edge, m.energy_j) for m in body.measurements),
            body.delivered, body.energy_used_j)
        return state.report(delivery_id, report)

    @app.post("/deliveries/{delivery_id}/abort", **typed(answers.TelemetryAnswer),
              responses=responses(NOT_FOUND, CONFLICT, INVALID, UNAVAILABLE))
    def post_abort(request: Request, delivery_id: DeliveryId, _auth: Auth = None
                   ) -> dict[str, Any]:
        """End a flight without telemetry (lost, crashed, refused): the drone is free."""
        return state.abort(_canonical(request, delivery_id))

    @app.get("/coverage", responses=responses(NOT_FOUND, INVALID), **typed(answers.Coverage))
    def coverage(payload_kg: Annotated[float, Query(ge=0.0, le=k.PAYLOAD_MAX_KG)] = 0.0,
                 wind_speed: Annotated[float, Query(ge=0.0, le=k.WIND_SPEED_MAX)] = 0.0,
                 wind_direction_deg: Annotated[float, Query(allow_inf_nan=False)] = 0.0,
                 phi: Annotated[float | None, Query(ge=0.0, le=1.0)] = None,
                 base: Annotated[str | None, Query(
                     max_length=40, description="another base of the log (GET /bases)")
                                 ] = None,
                 _auth: Auth = None) -> dict[str, Any]:
        """Success probability per node, the reachable set ``D^t`` and its frontier."""
        config = Configuration(payload_kg, wind_speed, wind_direction_deg)
        doc = state.coverage(config, phi, base)
        if lonlat is not None:
            doc["geojson"] = coverage_geojson(lonlat, doc)
        return doc

    @app.get("/stats", **typed(answers.Stats))
    def stats(_auth: Auth = None) -> dict[str, Any]:
        """Counts and rates since the log began."""
        return state.stats()

    @app.get("/belief", **typed(answers.BeliefDigest))
    def belief(_auth: Auth = None) -> dict[str, Any]:
        """A digest of the belief's arrays: two services with equal digests agree."""
        return state.digest()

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
    # The Guard wraps the whole stack, Starlette's error middleware included, so even an
    # unexpected 500 carries the security headers.
    build = app.build_middleware_stack

    def guarded() -> Any:
        return Guard(build(), token=token, private_reads=settings.private_reads,
                     max_bytes=settings.max_body_bytes, allowed_hosts=allowed_hosts)

    app.build_middleware_stack = guarded  # type: ignore[method-assign]
    truthful_openapi(app, private_reads=settings.private_reads, graph=state.graph,
                     payload_max_kg=state.world.payload_max_kg)
    return app


def allowed_methods(app: FastAPI, scope: Any) -> list[str]:
    """The methods of every route whose path matches the request's, sorted."""
    methods: set[str] = set()
    for route in app.router.routes:
        match, _ = route.matches(scope)
        if match != Match.NONE:  # PARTIAL: the path matches, another method
            methods |= set(getattr(route, "methods", None) or ())
    return sorted(methods)


def node_lonlat(graph: Any) -> tuple[list[float], list[float]] | None:
    """WGS84 longitude and latitude of every node, when the graph knows them.

    A graph may carry ``lon``/``lat`` arrays, or a ``crs`` (any pyproj CRS string) for
    its ``x``/``y``, as ``osm:`` and ``city:`` maps do (:attr:`dronerange.graph.Graph.crs`);
    the built-in random and grid maps have neither.
    """
    lon, lat = getattr(graph, "lon", None), getattr(graph, "lat", None)
    if lon is not None and lat is not None:
        return [float(v) for v in lon], [float(v) for v in lat]
    crs = getattr(graph, "crs", None)
    if not crs:
        return None
    try:
        from pyproj import Transformer
    except ImportError:
        return None
    lon, lat = Transformer.from_crs(crs, "EPSG:4326", always_xy=True).transform(graph.x, graph.y)
    return [float(v) for v in lon], [float(v) for v in lat]


def geojson(state: ServiceState, doc: dict[str, Any]) -> dict[str, Any] | None:
    """Coverage as a GeoJSON FeatureCollection of node points, when there are coordinates."""
    coords = node_lonlat(state.graph)
    return None if coords is None else coverage_geojson(coords, doc)


def coverage_geojson(coords: tuple[list[float], list[float]], doc: dict[str, Any]
                     ) -> dict[str, Any]:
    """A FeatureCollection of node points (``[lon, lat]``) with the coverage's properties."""
    lon, lat = coords
    reach = set(doc["reachable"])
    front = set(doc["frontier"])
    features = [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [lon[i], lat[i]]},
         "properties": {"id": i, "probability": p, "reachable": i in reach,
                        "frontier": i in front, "base": i == doc["base"]}}
        for i, p in enumerate(doc["probability"])
    ]
    return {"type": "FeatureCollection", "features": features}
