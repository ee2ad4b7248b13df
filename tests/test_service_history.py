"""The operator's map API: ``/view`` (label, legend) and ``/history`` (the time slider).

``/history`` replays the log into a fresh belief; each snapshot is checked against an
independent service that has seen exactly that many reports, and the last against the
live ``/coverage``.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from dronerange.configuration import Configuration
from dronerange.mapview import COLOURS
from dronerange.service.app import create_app
from dronerange.service.client import fly
from dronerange.service.state import ServiceSettings, ServiceState

SPEC = "grid:n=6,seed=4"
TOKEN = "history-token"
CONFIG = {"payload_kg": 0.4, "wind_speed": 5.0, "wind_direction_deg": 200.0}


def service(tmp_path: Path, name: str, **options: Any) -> Iterator[TestClient]:
    state = ServiceState(ServiceSettings(map_spec=SPEC, db_path=tmp_path / f"{name}.sqlite3",
                                         strategy="frontier", seed=3, **options))
    with TestClient(create_app(state, token=TOKEN),
                    headers={"Authorization": f"Bearer {TOKEN}"}) as client:
        yield client


@pytest.fixture
def flown(tmp_path: Path) -> Iterator[TestClient]:
    for client in service(tmp_path, "main"):
        fly(client, SPEC, 25, seed=7)
        yield client


def coverage_part(doc: dict[str, Any]) -> tuple[list[float], list[int], list[int]]:
    return doc["probability"], doc["reachable"], doc["frontier"]


def test_history_snapshots_equal_services_that_saw_that_many_reports(
        flown: TestClient, tmp_path: Path) -> None:
    reports = flown.get("/stats").json()["reported"]
    assert reports >= 10
    doc = flown.get("/history", params={**CONFIG, "every": 1}).json()
    frames = doc["frames"]
    assert [f["reports"] for f in frames] == list(range(reports + 1))
    assert frames[-1]["measurements"] == flown.get("/stats").json()["measurements"]
    live = flown.get("/coverage", params=CONFIG).json()
    assert coverage_part(frames[-1]) == coverage_part(live)  # bit for bit
    # A second base that flew only the first deliveries holds frame k's belief exactly.
    for count in (0, 4, 11):
        for other in service(tmp_path, f"part{count}"):
            if count:
                fly(other, SPEC, count, seed=7)
            k = other.get("/stats").json()["reported"]
            assert coverage_part(frames[k]) == coverage_part(
                other.get("/coverage", params=CONFIG).json())
    # Learning shows: the prior and the last snapshot differ.
    assert frames[0]["probability"] != frames[-1]["probability"]


def test_history_steps_and_bad_input(flown: TestClient) -> None:
    reports = flown.get("/stats").json()["reported"]
    doc = flown.get("/history", params={"every": 4}).json()
    want = sorted({0, *range(4, reports + 1, 4), reports})
    assert [f["reports"] for f in doc["frames"]] == want and doc["every"] == 4
    assert doc["phi"] == 0.95
    default = flown.get("/history").json()
    assert len(default["frames"]) <= 51 and default["frames"][-1]["reports"] == reports
    for params, status in (({"every": 0}, 422), ({"phi": 1.5}, 422),
                           ({"wind_speed": 40}, 422), ({"every": "x"}, 422)):
        answer = flown.get("/history", params=params)
        assert answer.status_code == status, params
        assert answer.json()["detail"]


def test_too_many_snapshots_are_refused_with_the_step_that_fits(tmp_path: Path) -> None:
    import dronerange.service.operator as operator

    for client in service(tmp_path, "many"):
        fly(client, SPEC, 30, seed=1)
        reports = client.get("/stats").json()["reported"]
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(operator, "MAX_FRAMES", 5)
            answer = client.get("/history", params={"every": 1})
            assert answer.status_code == 422
            step = -(-reports // 4)
            assert f"every >= {step}" in answer.json()["detail"]
            assert len(client.get("/history", params={"every": step}).json()["frames"]) <= 5
            assert client.get("/history", params={"every": step - 1}).status_code == 422


def test_view_and_health_show_the_spec_as_typed(tmp_path: Path) -> None:
    for client in service(tmp_path, "label"):
        view = client.get("/view").json()
        assert view["label"] == SPEC and view["map"] != SPEC  # normalised in metadata
        assert view["lonlat"] is False
        colours = {e["key"]: e["colour"] for e in view["legend"]}
        assert colours["reachable"] == COLOURS["reachable"]
        assert colours["frontier"] == COLOURS["frontier"]
        health = client.get("/health").json()
        assert health["label"] == SPEC and health["map"] == view["map"]


def test_private_reads_guard_the_new_endpoints(tmp_path: Path) -> None:
    state = ServiceState(ServiceSettings(map_spec=SPEC, db_path=tmp_path / "p.sqlite3",
                                         private_reads=True))
    with TestClient(create_app(state, token=TOKEN)) as client:
        for path in ("/view", "/history"):
            assert client.get(path).status_code == 401
            assert client.get(path, headers={"Authorization": f"Bearer {TOKEN}"}
                              ).status_code == 200


def test_history_is_cached_per_log_length_and_never_stale(
        flown: TestClient, monkeypatch: pytest.MonkeyPatch) -> None:
    import dronerange.service.quarantine as quarantine

    calls: list[int] = []
    real = quarantine.apply_report

    def counting(*args: Any) -> None:
        calls.append(1)
        real(*args)

    monkeypatch.setattr(quarantine, "apply_report", counting)
    first = flown.get("/history", params={**CONFIG, "every": 3}).json()
    replayed = len(calls)
    assert replayed == first["reports"]
    # Same buckets (another payload in the same payload bucket), same log: no replay.
    again = flown.get("/history", params={**CONFIG, "payload_kg": 0.35, "every": 3}).json()
    assert len(calls) == replayed and again["frames"] == first["frames"]
    assert again["payload_kg"] == 0.35
    fly(flown, SPEC, 5, seed=99)  # new reports: a new key, the live coverage again at the end
    fresh = flown.get("/history", params={**CONFIG, "every": 3}).json()
    assert fresh["reports"] > first["reports"] and len(calls) > replayed
    live = flown.get("/coverage", params=CONFIG).json()
    assert coverage_part(fresh["frames"][-1]) == coverage_part(live)


def test_the_last_snapshot_is_the_live_coverage_under_liu_physics(tmp_path: Path) -> None:
    """Under liu, take-off and landing leave less budget for the edges: both count it."""
    spec = "grid:n=6,seed=4,physics=liu,drone=m100"
    # A budget whose take-off and landing share matters: ~48 kJ of fixed cost, trips of
    # 10-42 kJ on this grid, so ~27 kJ are left for the edges.
    state = ServiceState(ServiceSettings(map_spec=spec, db_path=tmp_path / "liu.sqlite3",
                                         strategy="frontier", seed=3, budget_j=75_000.0))
    assert state.world.trip_fixed_j(Configuration(0.4, 5.0, 200.0)) > 40_000
    with TestClient(create_app(state, token=TOKEN),
                    headers={"Authorization": f"Bearer {TOKEN}"}) as client:
        fly(client, spec, 15, seed=2)
        for payload in (0.0, 0.4):
            params = {**CONFIG, "payload_kg": payload}
            frames = client.get("/history", params=params).json()["frames"]
            live = client.get("/coverage", params=params).json()
            assert coverage_part(frames[-1]) == coverage_part(live)
            assert 0 < len(live["reachable"]) < state.graph.n_nodes - 1  # the budget binds
