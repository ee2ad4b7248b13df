"""The service flies a fleet: drones in flight, the board rebuilt from the log, GET /fleet."""

from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from dronerange.configuration import Configuration
from dronerange.errors import ConflictError, ServiceError
from dronerange.maps import load_world
from dronerange.service.app import create_app
from dronerange.service.client import telemetry_for
from dronerange.service.fleet import router as fleet_router
from dronerange.service.state import ServiceSettings, ServiceState, TelemetryReport
from dronerange.service.store import Measurement

SPEC = "grid:n=6,seed=3"
CALM = Configuration(0.1, 1.0, 0.0)
TOKEN = "fleet-token"


def state_at(db: Path) -> ServiceState:
    return ServiceState(ServiceSettings(map_spec=SPEC, db_path=db, seed=7, strategy="frontier",
                                        beta=0.0))


def accepted(state: ServiceState, drone: int | None, start: int = 0) -> dict:
    """The first accepted delivery to a destination from ``start`` on, for ``drone``."""
    for dest in range(start, state.graph.n_nodes):
        if dest == state.graph.base:
            continue
        answer = state.request_delivery(dest, CALM, drone_id=drone)
        if answer["accepted"]:
            return answer
    raise AssertionError("nothing accepted")


def report(state: ServiceState, answer: dict) -> dict:
    body = telemetry_for(load_world(SPEC), answer)
    ms = tuple(Measurement(m["leg"], m["index"], m["edge"], m["energy_j"])
               for m in body["measurements"])
    return state.report(answer["id"], TelemetryReport(ms, True, body["energy_used_j"]))


def test_one_delivery_in_flight_per_drone_and_the_board_follows(tmp_path: Path) -> None:
    state = state_at(tmp_path / "log.sqlite3")
    try:
        a = accepted(state, 0)
        assert a["drone_id"] == 0
        with pytest.raises(ConflictError, match=f"drone 0 is flying delivery {a['id']}"):
            state.request_delivery(a["destination"], CALM, drone_id=0)
        b = accepted(state, 1, start=a["destination"] + 1)
        # B was decided while A was in the air: the strategy saw exactly A's trip.
        (seen,) = state.ctx.in_flight
        assert (seen.drone, seen.outbound_edges, seen.return_edges) == (
            0, tuple(a["trip"]["outbound_edges"]), tuple(a["trip"]["return_edges"]))
        snap = state.fleet.snapshot()
        assert snap["in_flight"] == 2 and snap["drones_in_flight"] == [0, 1]
        assert [f["delivery_id"] for f in snap["flights"]] == [a["id"], b["id"]]
        report(state, b)  # the later trip lands first
        assert state.fleet.snapshot()["drones_in_flight"] == [0]
        again = accepted(state, 1)
        assert again["drone_id"] == 1
        no_drone = accepted(state, None)
        assert "drone_id" not in no_drone  # answers without a drone are as before
        assert state.fleet.snapshot()["in_flight"] == 3
        with pytest.raises(ServiceError, match="drone_id must be >= 0"):
            state.request_delivery(a["destination"], CALM, drone_id=-1)
    finally:
        state.close()
    # A restart rebuilds the board from the log: accepted deliveries without telemetry.
    restarted = state_at(tmp_path / "log.sqlite3")
    try:
        snap = restarted.fleet.snapshot()
        assert [f["delivery_id"] for f in snap["flights"]] == [a["id"], again["id"],
                                                              no_drone["id"]]
        assert snap["drones_in_flight"] == [0, 1]
        with pytest.raises(ConflictError):
            restarted.request_delivery(a["destination"], CALM, drone_id=0)
        report(restarted, a)
        assert restarted.fleet.snapshot()["drones_in_flight"] == [1]
    finally:
        restarted.close()


def test_get_fleet(tmp_path: Path) -> None:
    state = state_at(tmp_path / "log.sqlite3")
    app = create_app(state, token=TOKEN)
    if "/fleet" not in {getattr(r, "path", None) for r in app.routes}:
        app.include_router(fleet_router)
    with TestClient(app) as client:
        assert client.get("/fleet").json() == {"in_flight": 0, "drones_in_flight": [],
                                                "overdue": 0, "flights": []}
        a = accepted(state, 3)
        doc = client.get("/fleet").json()
        assert doc["drones_in_flight"] == [3]
        (flight,) = doc["flights"]
        assert flight["delivery_id"] == a["id"] and flight["drone_id"] == 3
        assert flight["outbound_edges"] == a["trip"]["outbound_edges"]
        assert flight["destination"] == a["destination"]
