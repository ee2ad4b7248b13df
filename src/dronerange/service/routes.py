"""The base station's own routes: the page, its map, deliveries, telemetry and coverage.

Each route reads the one :class:`~dronerange.service.state.ServiceState` from
``request.app.state`` (as the operator's, fleet's and quarantine's routers do), with the
map document and node coordinates :func:`~dronerange.service.app.create_app` made once.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Query, Security
from fastapi import Path as PathParam
from fastapi.responses import FileResponse, Response
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from starlette.requests import Request

from dronerange.configuration import Configuration
from dronerange.errors import NotFoundError
from dronerange.layout import layout
from dronerange.service import answers
from dronerange.service.answers import typed
from dronerange.service.coverage import coverage_geojson
from dronerange.service.schemas import (
    CONFLICT,
    INVALID,
    MAX_ID,
    NOT_FOUND,
    UNAVAILABLE,
    DeliveryRequest,
    PayloadQuery,
    PhiQuery,
    TelemetryIn,
    WindDirectionQuery,
    WindSpeedQuery,
    responses,
)
from dronerange.service.state import ServiceState, TelemetryReport, graph_digest
from dronerange.service.store import Measurement

STATIC_DIR = Path(__file__).parent / "static"
GROUND_TRUTH_KEYS = ("energy_loaded_j", "energy_empty_j")

# Documents the bearer scheme in OpenAPI; the check itself is in :class:`~.http.Guard`.
BEARER = HTTPBearer(auto_error=False, description="the service token")
Auth = Annotated[HTTPAuthorizationCredentials | None, Security(BEARER)]
DeliveryId = Annotated[int, PathParam(ge=1, le=MAX_ID, description="a delivery id, "
                                      "in decimal without sign or leading zeros")]
CANONICAL_ID = re.compile(r"[1-9][0-9]{0,18}")

router = APIRouter()


def map_document(state: ServiceState, lonlat: tuple[list[float], list[float]] | None
                 ) -> dict[str, Any]:
    """``GET /map``: the layout of ``dronerange reachable --json`` without ground truth."""
    base_layout = layout(state.world, Configuration(0.0, 0.0, 0.0))
    if lonlat is not None:
        for node, lon, lat in zip(base_layout["nodes"], *lonlat, strict=True):
            node["lon"], node["lat"] = lon, lat
    return {
        "map": state.world.spec, "fingerprint": state.world.fingerprint,
        "graph_sha256": graph_digest(state.map_world.graph),  # the map's, whatever the base
        "budget_j": state.budget_j, "budget_source": state.budget_source,
        "base": base_layout["base"], "nodes": base_layout["nodes"],
        "edges": [{key: v for key, v in e.items() if key not in GROUND_TRUTH_KEYS}
                  for e in base_layout["edges"]],
        "phi": state.params.phi, "strategy": state.settings.strategy,
        "belief": state.settings.belief,
    }


def _state(request: Request) -> ServiceState:
    state: ServiceState = request.app.state.service
    return state


def _canonical(request: Request, delivery_id: int) -> int:
    """Refuse ids spelled other than canonically (``+1``, ``0001``, `` 1``): 404."""
    raw = str(request.path_params.get("delivery_id", ""))
    if not CANONICAL_ID.fullmatch(raw):
        raise NotFoundError(f"no delivery {raw!r}: ids are written in decimal without sign, "
                            "spaces or leading zeros")
    return delivery_id


@router.get("/", include_in_schema=False)
def page() -> FileResponse:
    """The live coverage map (static/index.html)."""
    return FileResponse(STATIC_DIR / "index.html", media_type="text/html")


@router.get("/health", **typed(answers.Health))
def health(request: Request) -> dict[str, Any]:
    """Liveness and what this base serves (the budget is a demo value unless set)."""
    state = _state(request)
    settings = state.settings
    doc: dict[str, Any] = {"status": "ok", "private_reads": settings.private_reads}
    if not settings.private_reads:
        doc.update(map=state.world.spec, label=settings.map_spec,
                   fingerprint=state.world.fingerprint,
                   budget_j=state.budget_j, budget_source=state.budget_source,
                   strategy=settings.strategy, belief=settings.belief,
                   engine=state.world.engine, replayed_reports=state.replayed_reports)
    return doc


@router.get("/map", response_class=Response,
            responses={200: {"model": answers.MapDocument, "description": "the map layout"}})
def get_map(request: Request, _auth: Auth = None) -> Response:
    """Nodes and edges as in ``dronerange reachable --json`` without ground truth."""
    return Response(request.app.state.map_bytes, media_type="application/json")


@router.post("/deliveries", status_code=201, **typed(answers.DeliveryAnswer),
             responses=responses(CONFLICT, INVALID, UNAVAILABLE))  # 409: drone in flight
def post_delivery(request: Request, body: DeliveryRequest, _auth: Auth = None
                  ) -> dict[str, Any]:
    """Accept or reject a request; the delivery and its trip are stored first."""
    config = Configuration(body.payload_kg, body.wind_speed, body.wind_direction_deg)
    return _state(request).request_delivery(body.destination, config, drone_id=body.drone_id)


@router.get("/deliveries", **typed(list[answers.DeliveryRecord]))
def recent(request: Request, limit: Annotated[int, Query(ge=1, le=500)] = 20,
           _auth: Auth = None) -> list[dict[str, Any]]:
    """The most recent deliveries, newest first, with their telemetry answers."""
    return _state(request).recent(limit)


@router.get("/deliveries/{delivery_id}", responses=responses(NOT_FOUND, INVALID),
            **typed(answers.DeliveryRecord))
def get_delivery(request: Request, delivery_id: DeliveryId, _auth: Auth = None
                 ) -> dict[str, Any]:
    """One delivery's answer and, once reported, its telemetry answer."""
    return _state(request).delivery(_canonical(request, delivery_id))


@router.post("/deliveries/{delivery_id}/telemetry", **typed(answers.TelemetryAnswer),
             responses=responses(NOT_FOUND, CONFLICT, INVALID, UNAVAILABLE))
def post_telemetry(request: Request, delivery_id: DeliveryId, body: TelemetryIn,
                   _auth: Auth = None) -> dict[str, Any]:
    """Record a flight; answered only once committed. Same body again: same answer."""
    _canonical(request, delivery_id)
    report = TelemetryReport(
        tuple(Measurement(m.leg, m.index, m.edge, m.energy_j) for m in body.measurements),
        body.delivered, body.energy_used_j)
    return _state(request).report(delivery_id, report)


@router.post("/deliveries/{delivery_id}/abort", **typed(answers.TelemetryAnswer),
             responses=responses(NOT_FOUND, CONFLICT, INVALID, UNAVAILABLE))
def post_abort(request: Request, delivery_id: DeliveryId, _auth: Auth = None
               ) -> dict[str, Any]:
    """End a flight without telemetry (lost, crashed, refused): the drone is free."""
    return _state(request).abort(_canonical(request, delivery_id))


@router.get("/coverage", responses=responses(NOT_FOUND, INVALID), **typed(answers.Coverage))
def coverage(request: Request,
             payload_kg: PayloadQuery = 0.0,
             wind_speed: WindSpeedQuery = 0.0,
             wind_direction_deg: WindDirectionQuery = 0.0,
             phi: PhiQuery = None,
             base: Annotated[str | None, Query(
                 max_length=40, description="another base of the log (GET /bases)")] = None,
             _auth: Auth = None) -> dict[str, Any]:
    """Success probability per node, the reachable set ``D^t`` and its frontier."""
    config = Configuration(payload_kg, wind_speed, wind_direction_deg)
    doc = _state(request).coverage(config, phi, base)
    lonlat = request.app.state.lonlat
    if lonlat is not None:
        doc["geojson"] = coverage_geojson(lonlat, doc)
    return doc


@router.get("/stats", **typed(answers.Stats))
def stats(request: Request, _auth: Auth = None) -> dict[str, Any]:
    """Counts and rates since the log began."""
    return _state(request).stats()


@router.get("/belief", **typed(answers.BeliefDigest))
def belief(request: Request, _auth: Auth = None) -> dict[str, Any]:
    """A digest of the belief's arrays: two services with equal digests agree."""
    return _state(request).digest()
