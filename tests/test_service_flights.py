"""Flights that always end (issue 24): deadlines, ``overdue``, abort, and ``fly`` settling.

A drone whose report is refused or never comes used to block its ``drone_id`` for ever.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from dronerange import constants as k
from dronerange.configuration import Configuration
from dronerange.service.app import create_app
from dronerange.service.client import fly, settle_lost, telemetry_for
from dronerange.service.state import ServiceSettings, ServiceState

SPEC = "grid:n=6,seed=4"
TOKEN = "flights-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
WINDY = Configuration(0.3, 6.0, 120.0)


def state_at(db: Path, **options: Any) -> ServiceState:
    return ServiceState(ServiceSettings(map_spec=SPEC, db_path=db, seed=2,
                                        strategy="shortest-path", **options))


def accepted(state: ServiceState, drone: int | None) -> dict[str, Any]:
    for dest in state.graph.destinations:
        answer = state.request_delivery(int(dest), WINDY, drone_id=drone)
        if answer["accepted"]:
            return answer
    raise AssertionError("nothing accepted")


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    state = state_at(tmp_path / "log.sqlite3", flight_margin=0.5, flight_grace_s=60.0)
    with TestClient(create_app(state, token=TOKEN)) as c:
        yield c


def test_a_flight_is_overdue_after_its_planned_duration_and_margin(client: TestClient) -> None:
    state: ServiceState = client.app.state.service  # type: ignore[attr-defined]
    now = 1_800_000_000.0
    state.clock = lambda: now
    answer = accepted(state, 3)
    trip = answer["trip"]
    # By hand: every edge against the full wind, at the paper drone's airspeed.
    edges = trip["outbound_edges"] + trip["return_edges"]
    planned = sum(float(state.graph.length_m[e]) for e in edges) / (k.AIRSPEED_MAX - 6.0)
    assert answer["planned_duration_s"] == pytest.approx(planned, rel=1e-12)
    deadline = datetime.fromisoformat(answer["deadline"]).timestamp()
    assert deadline == pytest.approx(now + 1.5 * planned + 60.0, abs=1e-3)
    fleet = client.get("/fleet").json()
    assert fleet["overdue"] == 0 and fleet["flights"][0]["overdue"] is False
    assert fleet["flights"][0]["deadline"] == answer["deadline"]
    now = deadline + 1
    fleet = client.get("/fleet").json()
    assert fleet["overdue"] == 1 and fleet["flights"][0]["overdue"] is True


def test_abort_ends_the_flight_and_frees_the_drone(client: TestClient, tmp_path: Path) -> None:
    state: ServiceState = client.app.state.service  # type: ignore[attr-defined]
    answer = accepted(state, 5)
    path = f"/deliveries/{answer['id']}/abort"
    busy = client.post("/deliveries", headers=AUTH, json={
        "destination": answer["destination"], "payload_kg": 0.0, "wind_speed": 0.0,
        "wind_direction_deg": 0.0, "drone_id": 5})
    assert busy.status_code == 409 and path in busy.json()["detail"]
    assert client.post(path).status_code == 401
    ended = client.post(path, headers=AUTH)
    assert ended.status_code == 200
    doc = ended.json()
    assert doc["aborted"] is True and doc["success"] is False and doc["measurements"] == 0
    assert client.post(path, headers=AUTH).json() == doc  # idempotent
    assert client.get("/fleet").json()["in_flight"] == 0
    body = telemetry_for(state.world, answer)
    late = client.post(f"/deliveries/{answer['id']}/telemetry", headers=AUTH, json=body)
    assert late.status_code == 409 and "aborted" in late.json()["detail"]
    assert client.get(f"/deliveries/{answer['id']}").json()["telemetry"] == doc
    digest = client.get("/belief").json()
    stats = client.get("/stats").json()
    assert stats["aborted"] == 1 and stats["reported"] == 0
    # The drone flies again; a reported flight cannot be aborted; an unknown one is 404.
    again = accepted(state, 5)
    client.post(f"/deliveries/{again['id']}/telemetry", headers=AUTH,
                json=telemetry_for(state.world, again)).raise_for_status()
    assert client.post(f"/deliveries/{again['id']}/abort", headers=AUTH).status_code == 409
    assert client.post("/deliveries/999/abort", headers=AUTH).status_code == 404
    # A restart keeps the flight ended and learned nothing from it.
    state.close()
    restarted = state_at(tmp_path / "log.sqlite3")
    assert restarted.fleet.snapshot()["in_flight"] == 0
    assert restarted.stats()["aborted"] == 1 and restarted.stats()["reported"] == 1
    assert digest["measurements"] == 0
    restarted.close()


def test_a_refused_report_says_how_to_end_the_flight(client: TestClient) -> None:
    state: ServiceState = client.app.state.service  # type: ignore[attr-defined]
    answer = accepted(state, 1)
    body = telemetry_for(state.world, answer)
    edge = body["measurements"][0]["edge"]
    body["measurements"][0]["energy_j"] = 1.01 * float(state.max_edge_energy_j[edge])
    body["energy_used_j"] = math.fsum(m["energy_j"] for m in body["measurements"])
    refused = client.post(f"/deliveries/{answer['id']}/telemetry", headers=AUTH, json=body)
    assert refused.status_code == 422
    assert f"POST /deliveries/{answer['id']}/abort ends it" in refused.json()["detail"]
    assert client.get("/fleet").json()["drones_in_flight"] == [1]


def test_fly_settles_the_flights_it_lost(client: TestClient,
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """Lost flights are reported from their trip on the board, or aborted if refused."""
    state: ServiceState = client.app.state.service  # type: ignore[attr-defined]
    client.headers.update(AUTH)
    lost = accepted(state, None)  # a `fly` killed before it reported
    other = accepted(state, 7)  # another client's drone: not ours to settle
    summary = fly(client, None, 3, seed=1)
    assert summary["settled"] == 1
    tel = client.get(f"/deliveries/{lost['id']}").json()["telemetry"]
    assert tel["energy_used_j"] == telemetry_for(state.world, lost)["energy_used_j"]
    assert client.get("/fleet").json()["drones_in_flight"] == [7]
    # A flight whose report the server refuses is aborted; a drone of `fly --drones 8`.
    import dronerange.service.client as client_module

    def zero(world: Any, answer: dict[str, Any]) -> dict[str, Any]:
        body = telemetry_for(world, answer)
        for m in body["measurements"]:
            m["energy_j"] = 0.0
        return {**body, "energy_used_j": 0.0}

    monkeypatch.setattr(client_module, "telemetry_for", zero)
    assert settle_lost(client, state.world, set(range(8))) == 1
    assert client.get(f"/deliveries/{other['id']}").json()["telemetry"]["aborted"] is True
    assert client.get("/fleet").json()["in_flight"] == 0
