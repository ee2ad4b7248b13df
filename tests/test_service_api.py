"""The service's HTTP API in-process: answers checked against the core and by hand.

Every bad request must get a 4xx with a message saying what is wrong, and leave
the log, the counters and the belief exactly as they were.
"""

from __future__ import annotations

import heapq
import itertools
import json
import math
import os
import sqlite3
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from fastapi.testclient import TestClient

from dronerange import constants as k
from dronerange.belief import make_belief
from dronerange.configuration import Configuration
from dronerange.errors import DroneRangeError, ParameterError
from dronerange.maps import fingerprint, load_world
from dronerange.service import ServiceError
from dronerange.service.app import create_app
from dronerange.service.client import fly, telemetry_for
from dronerange.service.state import (
    ServiceSettings,
    ServiceState,
    check_db_location,
    prior_rng,
    resolve_token,
)
from dronerange.service.store import parse_db_url
from dronerange.strategies import PlanningContext, Request, ShortestPath, StrategyParams

SPEC = "random:n=40,seed=2"
TOKEN = "s3cret-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


def make_client(tmp_path: Path, **options: Any) -> tuple[TestClient, ServiceState]:
    settings = ServiceSettings(map_spec=SPEC, db_path=tmp_path / "log.sqlite3",
                               strategy=options.pop("strategy", "shortest-path"), **options)
    state = ServiceState(settings)
    return TestClient(create_app(state, token=TOKEN)), state


@pytest.fixture
def service(tmp_path: Path) -> Iterator[tuple[TestClient, ServiceState]]:
    client, state = make_client(tmp_path)
    with client:
        yield client, state


def by_distance(state: ServiceState) -> list[int]:
    g = state.graph
    d = np.hypot(g.x - g.x[g.base], g.y - g.y[g.base])
    return [int(v) for v in np.argsort(d) if v != g.base]


def request(client: TestClient, destination: int, payload: float = 0.0, speed: float = 0.0,
            direction: float = 0.0) -> dict[str, Any]:
    r = client.post("/deliveries", headers=AUTH, json={
        "destination": destination, "payload_kg": payload, "wind_speed": speed,
        "wind_direction_deg": direction})
    assert r.status_code == 201, r.text
    return r.json()


def accepted(client: TestClient, state: ServiceState) -> dict[str, Any]:
    for node in by_distance(state):
        answer = request(client, node)
        if answer["accepted"]:
            return answer
    raise AssertionError("no destination accepted")


def rejected(client: TestClient, state: ServiceState) -> dict[str, Any]:
    for node in reversed(by_distance(state)):
        answer = request(client, node, 1.0, 10.0, 90.0)
        if not answer["accepted"]:
            return answer
    raise AssertionError("every destination accepted")


def snapshot(client: TestClient, state: ServiceState) -> tuple[Any, ...]:
    """Everything a bad request must leave alone."""
    conn = sqlite3.connect(state.db_path)
    rows = tuple(conn.execute(f"SELECT COUNT(*) FROM {t}").fetchone()[0]
                 for t in ("deliveries", "telemetry", "measurements"))
    conn.close()
    return rows, client.get("/stats").json(), client.get("/belief").json()


# --- the map and the decisions ------------------------------------------------------


def test_map_is_the_reachable_layout_without_ground_truth(service: tuple[TestClient,
                                                                      ServiceState]) -> None:
    client, state = service
    doc = client.get("/map").json()
    g = state.graph
    assert doc["fingerprint"] == fingerprint(SPEC)
    assert doc["base"] == g.base
    assert doc["budget_j"] == state.world.budget_j and doc["budget_source"] == "demo"
    assert [n["id"] for n in doc["nodes"]] == list(range(g.n_nodes))
    assert [n["x"] for n in doc["nodes"]] == g.x.tolist()
    assert [(e["u"], e["v"]) for e in doc["edges"]] == list(zip(g.tail.tolist(),
                                                                g.head.tolist(), strict=True))
    assert [e["length_m"] for e in doc["edges"]] == g.length_m.tolist()
    assert not {"energy_loaded_j", "energy_empty_j", "reachable"} & (doc["edges"][0].keys()
                                                                     | doc.keys())
    health = client.get("/health").json()
    assert health["status"] == "ok" and health["budget_source"] == "demo"


def test_budget_option_overrides_the_demo_budget(tmp_path: Path) -> None:
    client, _ = make_client(tmp_path, budget_j=5000.0)
    with client:
        doc = client.get("/map").json()
        assert (doc["budget_j"], doc["budget_source"]) == (5000.0, "option")
        assert client.get("/health").json()["budget_j"] == 5000.0


def test_first_decision_is_the_core_strategys_on_the_seeded_prior(
        service: tuple[TestClient, ServiceState]) -> None:
    client, state = service
    g, world = state.graph, state.world
    dest = by_distance(state)[3]
    answer = request(client, dest, 0.4, 3.0, 200.0)
    config = Configuration(0.4, 3.0, 200.0)
    belief = make_belief("paper", g, prior_rng(0))
    ctx = PlanningContext(g, world.kernel, belief, world.budget_j, StrategyParams())
    expected = ShortestPath().decide(Request(dest, config), ctx, np.random.default_rng(0))
    assert answer["id"] == 1 and answer["accepted"] == expected.accepted
    assert answer["predicted_energy_j"] == expected.predicted_energy_j
    assert answer["decision_probability"] == expected.decision_probability
    trip = answer["trip"]
    assert expected.trip is not None and trip is not None
    assert trip["outbound_edges"] == list(expected.trip.outbound_edges)
    # The trip is a walk base -> dest -> base whose edges join its nodes.
    assert trip["outbound_nodes"][0] == g.base and trip["outbound_nodes"][-1] == dest
    assert trip["return_nodes"][0] == dest and trip["return_nodes"][-1] == g.base
    for nodes, edges in ((trip["outbound_nodes"], trip["outbound_edges"]),
                         (trip["return_nodes"], trip["return_edges"])):
        assert [(int(g.tail[e]), int(g.head[e])) for e in edges] == list(itertools.pairwise(nodes))
    # The probability by hand: Phi((B - sum mu) / sqrt(sum var)) on the prior's moments.
    lm, lv = belief.moments_for(config)
    em, ev = belief.moments_for(config.empty())
    mean = lm[trip["outbound_edges"]].sum() + em[trip["return_edges"]].sum()
    var = lv[trip["outbound_edges"]].sum() + ev[trip["return_edges"]].sum()
    z = (world.budget_j - mean) / math.sqrt(var)
    assert answer["success_probability"] == pytest.approx(0.5 * (1 + math.erf(z / math.sqrt(2))),
                                                          rel=1e-12)
    assert client.get(f"/deliveries/{answer['id']}").json() == {**answer, "telemetry": None}


def test_telemetry_is_learned_and_idempotent(service: tuple[TestClient, ServiceState]
                                             ) -> None:
    client, state = service
    answer = accepted(client, state)
    report = telemetry_for(state.world, answer)
    before = client.get("/belief").json()
    r = client.post(f"/deliveries/{answer['id']}/telemetry", headers=AUTH, json=report)
    assert r.status_code == 200, r.text
    ack = r.json()
    assert ack["success"] == (report["energy_used_j"] <= state.budget_j)
    assert ack["measurements"] == len(report["measurements"])
    after = client.get("/belief").json()
    assert after["digest"] != before["digest"]
    assert after["measurements"] == len(report["measurements"])
    # A single measurement makes an edge known in its bucket: mean = the measured value.
    config = Configuration(answer["payload_kg"], answer["wind_speed"],
                           answer["wind_direction_deg"])
    mu, var = state.belief.moments_for(config)
    out = [m for m in report["measurements"] if m["leg"] == "outbound"]
    assert mu[[m["edge"] for m in out]].tolist() == [m["energy_j"] for m in out]
    assert not var[[m["edge"] for m in out]].any()
    # The same body again: the same answer, nothing changes.
    state_before = snapshot(client, state)
    again = client.post(f"/deliveries/{answer['id']}/telemetry", headers=AUTH, json=report)
    assert again.status_code == 200 and again.json() == ack
    assert snapshot(client, state) == state_before
    # A different body for a reported delivery: 409, nothing changes.
    other = {**report, "delivered": not report["delivered"]}
    r = client.post(f"/deliveries/{answer['id']}/telemetry", headers=AUTH, json=other)
    assert r.status_code == 409 and "already has a different" in r.json()["detail"]
    assert snapshot(client, state) == state_before
    stats = client.get("/stats").json()
    assert (stats["reported"], stats["measurements"]) == (1, len(report["measurements"]))
    assert stats["delivery_rate"] == pytest.approx(stats["acceptance_rate"]
                                                   * stats["success_rate"])
    assert client.get(f"/deliveries/{answer['id']}").json()["telemetry"] == ack
    recent = client.get("/deliveries", params={"limit": 1}).json()
    assert [d["id"] for d in recent] == [answer["id"]] and recent[0]["telemetry"] == ack


def test_rejected_and_unknown_deliveries_take_no_telemetry(
        service: tuple[TestClient, ServiceState]) -> None:
    client, state = service
    no = rejected(client, state)
    assert no["trip"] is None and no["reason"] and "phi" in no["reason"]
    body = {"measurements": [], "delivered": False, "energy_used_j": 0.0}
    before = snapshot(client, state)
    r = client.post(f"/deliveries/{no['id']}/telemetry", headers=AUTH, json=body)
    assert r.status_code == 409 and "was rejected" in r.json()["detail"]
    r = client.post("/deliveries/999/telemetry", headers=AUTH, json=body)
    assert r.status_code == 404 and r.json()["detail"] == "no delivery 999"
    assert client.get("/deliveries/999").status_code == 404
    assert client.get("/deliveries/abc").status_code == 422
    assert snapshot(client, state) == before


# --- bad input changes nothing ------------------------------------------------------------

GOOD_REQUEST = {"destination": 1, "payload_kg": 0.2, "wind_speed": 3.0,
                "wind_direction_deg": 45.0}


@pytest.mark.parametrize(("body", "status", "fragment"), [
    (b'{"destination": 1, "payload_kg": ', 400, "malformed JSON"),
    (b'{"destination": 1, "payload_kg": NaN, "wind_speed": 1, "wind_direction_deg": 0}', 422,
     "payload_kg: Input should be a finite number"),
    ({**GOOD_REQUEST, "payload_kg": -0.1}, 422, "payload_kg"),
    ({**GOOD_REQUEST, "payload_kg": 1.5}, 422, "payload_kg: Input should be less than or equal"),
    ({**GOOD_REQUEST, "wind_speed": 10.5}, 422, "wind_speed: Input should be less than or equal"),
    # Strict numbers: no strings, booleans or underscores for a float.
    ({**GOOD_REQUEST, "payload_kg": "0.5"}, 422, "payload_kg: Input should be a valid number"),
    ({**GOOD_REQUEST, "payload_kg": True}, 422, "payload_kg: Input should be a valid number"),
    ({**GOOD_REQUEST, "wind_speed": "5_0"}, 422, "wind_speed: Input should be a valid number"),
    ({**GOOD_REQUEST, "destination": True}, 422, "destination: Value error, must be a JSON "
                                                  "integer"),
    (b'{"destination": 1, "payload_kg": 0, "wind_speed": 1, "wind_direction_deg": Infinity}',
     422, "wind_direction_deg: Input should be a finite number"),
    ({**GOOD_REQUEST, "destination": 40}, 422, "destination 40 is not a node"),
    ({**GOOD_REQUEST, "destination": -1}, 422, "destination: Input should be greater than or"),
    ({**GOOD_REQUEST, "destination": "3"}, 422, "destination: Value error, must be a JSON "
                                                 "integer"),
    ({**GOOD_REQUEST, "destination": 2.5}, 422, "destination"),
    ({**GOOD_REQUEST, "colour": "red"}, 422, "colour: Extra inputs are not permitted"),
    ({"destination": 1}, 422, "payload_kg: Field required"),
    ([1, 2], 422, "Input should be a valid dictionary"),
])
def test_bad_delivery_requests(service: tuple[TestClient, ServiceState], body: Any,
                               status: int, fragment: str) -> None:
    client, state = service
    before = snapshot(client, state)
    content = body if isinstance(body, bytes) else json.dumps(body).encode()
    r = client.post("/deliveries", content=content,
                    headers={**AUTH, "content-type": "application/json"})
    assert r.status_code == status, r.text
    assert fragment in r.json()["detail"]
    assert snapshot(client, state) == before


def test_destination_cannot_be_the_base(service: tuple[TestClient, ServiceState]) -> None:
    client, state = service
    r = client.post("/deliveries", headers=AUTH,
                    json={**GOOD_REQUEST, "destination": state.graph.base})
    assert r.status_code == 422 and "is the base" in r.json()["detail"]


def _mutations(report: dict[str, Any], n_edges: int) -> list[tuple[str, Any, str]]:
    ms = report["measurements"]

    def edit(i: int, **change: Any) -> dict[str, Any]:
        new = [dict(m) for m in ms]
        new[i].update(change)
        total = math.fsum(m["energy_j"] for m in new if isinstance(m["energy_j"], float))
        return {**report, "measurements": new, "energy_used_j": total}

    swapped = [dict(m) for m in ms]
    swapped[0], swapped[-1] = swapped[-1], swapped[0]
    return [
        ("missing edge", {**report, "measurements": ms[:-1]}, "send one measurement per edge"),
        ("extra edge", {**report, "measurements": [*ms, ms[-1]]},
         "send one measurement per edge"),
        ("out of order", {**report, "measurements": swapped}, "in trip order"),
        ("wrong edge", edit(0, edge=(ms[0]["edge"] + 1) % n_edges), "the trip's edge number 0"),
        ("unknown edge", edit(0, edge=n_edges + 5), f"edge {n_edges + 5} is not an edge"),
        ("wrong leg", edit(0, leg="return"), "(leg=return, index=0"),
        ("bad leg", edit(0, leg="sideways"), "leg: Input should be 'outbound' or 'return'"),
        ("wrong index", edit(0, index=1), "index=1"),
        ("negative index", edit(0, index=-1), "index: Input should be greater than or equal"),
        ("negative energy", edit(0, energy_j=-1.0), "energy_j: Input should be greater"),
        ("string energy", edit(0, energy_j="lots"), "energy_j: Input should be a valid number"),
        ("sum mismatch", {**report, "energy_used_j": report["energy_used_j"] * (1 + 1e-5)},
         "is not the sum of the measurements"),
        ("negative total", {**report, "energy_used_j": -1.0}, "energy_used_j: Input should be"),
        ("delivered not bool", {**report, "delivered": "yes"}, "delivered: Input should be a "
                                                               "valid boolean"),
        ("extra key", {**report, "battery": 3}, "battery: Extra inputs are not permitted"),
    ]


def test_bad_telemetry_changes_nothing(service: tuple[TestClient, ServiceState]) -> None:
    client, state = service
    answer = accepted(client, state)
    report = telemetry_for(state.world, answer)
    assert len(report["measurements"]) >= 2
    before = snapshot(client, state)
    # A report that does not match its trip conflicts with the stored trip: 409.
    conflicts = {"missing edge", "extra edge", "out of order", "wrong edge", "wrong leg",
                 "wrong index"}
    for name, body, fragment in _mutations(report, state.graph.n_edges):
        r = client.post(f"/deliveries/{answer['id']}/telemetry", headers=AUTH, json=body)
        assert r.status_code == (409 if name in conflicts else 422), (name, r.text)
        assert fragment in r.json()["detail"], (name, r.json()["detail"])
        assert snapshot(client, state) == before, name
    nan = json.dumps(report).replace(str(report["energy_used_j"]), "NaN", 1)
    r = client.post(f"/deliveries/{answer['id']}/telemetry", content=nan.encode(),
                    headers={**AUTH, "content-type": "application/json"})
    assert r.status_code == 422 and "finite number" in r.json()["detail"]
    # Within 1e-6 relative the total is accepted.
    ok = {**report, "energy_used_j": report["energy_used_j"] * (1 + 5e-7)}
    assert client.post(f"/deliveries/{answer['id']}/telemetry", headers=AUTH,
                       json=ok).status_code == 200


# --- security --------------------------------------------------------------------------


@pytest.mark.parametrize("headers", [{}, {"Authorization": "Bearer wrong"},
                                     {"Authorization": f"Basic {TOKEN}"},
                                     {"Authorization": TOKEN}])
def test_writes_need_the_token(service: tuple[TestClient, ServiceState],
                               headers: dict[str, str]) -> None:
    client, state = service
    before = snapshot(client, state)
    for path in ("/deliveries", "/deliveries/1/telemetry"):
        r = client.post(path, headers=headers, content=b"not even json")
        assert r.status_code == 401, r.text
        assert "bearer token" in r.json()["detail"]
        assert r.headers["www-authenticate"] == "Bearer"
    assert snapshot(client, state) == before


@pytest.mark.parametrize(("path", "allow"), [
    ("/deliveries", "GET, POST"), ("/deliveries/1", "GET"), ("/fleet", "GET"),
    ("/bases", "GET"), ("/quarantine", "GET"), ("/view", "GET"), ("/coverage", "GET")])
def test_a_wrong_method_is_405_with_every_method_of_the_path(
        service: tuple[TestClient, ServiceState], path: str, allow: str) -> None:
    """The Allow header lists the path's methods, whichever router holds its routes."""
    client, _ = service
    r = client.put(path, headers=AUTH)
    assert (r.status_code, r.headers["allow"]) == (405, allow)


def test_private_reads(tmp_path: Path) -> None:
    client, _ = make_client(tmp_path, private_reads=True)
    with client:
        for path in ("/map", "/coverage", "/stats", "/deliveries", "/deliveries/1", "/belief"):
            assert client.get(path).status_code == 401, path
            assert client.get(path, headers={"Authorization": "Bearer no"}).status_code == 401
        for path in ("/map", "/coverage", "/stats", "/deliveries", "/belief"):
            assert client.get(path, headers=AUTH).status_code == 200, path
        assert client.get("/").status_code == 200
        assert client.get("/static/app.js").status_code == 200
        health = client.get("/health").json()
        assert health == {"status": "ok", "private_reads": True}


def test_body_size_limit(service: tuple[TestClient, ServiceState]) -> None:
    client, state = service
    before = snapshot(client, state)
    big = b" " * (1 << 20) + b"{}"
    r = client.post("/deliveries", content=big, headers={**AUTH,
                                                          "content-type": "application/json"})
    assert r.status_code == 413 and "larger than 1048576 bytes" in r.json()["detail"]
    # Without a content-length (chunked), the limit holds while the body streams in.
    chunks = iter([b" " * 700_000, b" " * 700_000, b"{}"])
    r = client.post("/deliveries/1/telemetry", content=chunks,
                    headers={**AUTH, "content-type": "application/json"})
    assert r.status_code == 413
    assert snapshot(client, state) == before


def test_no_file_outside_the_static_folder(service: tuple[TestClient, ServiceState]) -> None:
    client, _ = service
    page = client.get("/")
    assert page.status_code == 200 and 'id="map"' in page.text
    assert "http" not in page.text.replace("http://www.w3.org", "")  # no CDN
    for path in ("/static/../app.py", "/static/%2e%2e/app.py", "/static/..%2fstate.py",
                 "/static//etc/passwd"):
        assert client.get(path).status_code == 404, path
    schema = client.get("/openapi.json").json()
    assert {"/deliveries", "/deliveries/{delivery_id}/telemetry", "/coverage",
            "/stats"} <= schema["paths"].keys()
    assert client.get("/docs").status_code == 200


def test_token_sources(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    db = tmp_path / "state" / "log.sqlite3"
    monkeypatch.delenv("DRONERANGE_TOKEN", raising=False)
    token, source = resolve_token(None, db)
    assert source == "generated" and len(token) >= 32
    path = db.parent / "token"
    assert path.stat().st_mode & 0o777 == 0o600
    assert resolve_token(None, db) == (token, "file")
    monkeypatch.setenv("DRONERANGE_TOKEN", "from-env")
    assert resolve_token(None, db) == ("from-env", "environment")
    assert resolve_token("explicit", db) == ("explicit", "option")
    monkeypatch.delenv("DRONERANGE_TOKEN")
    path.chmod(0o644)
    with pytest.raises(ServiceError, match="readable by other users; chmod 600"):
        resolve_token(None, db)


# --- coverage ---------------------------------------------------------------------------


def _dijkstra(n: int, arcs: list[tuple[int, int, float, float]], source: int
              ) -> tuple[list[float], list[float]]:
    """Heap Dijkstra returning distance and the variance summed along the tree path."""
    adj: dict[int, list[tuple[int, float, float]]] = {}
    for u, v, w, s2 in arcs:
        adj.setdefault(u, []).append((v, w, s2))
    dist, var = [math.inf] * n, [0.0] * n
    dist[source] = 0.0
    heap = [(0.0, source)]
    done = [False] * n
    while heap:
        d, u = heapq.heappop(heap)
        if done[u]:
            continue
        done[u] = True
        for v, w, s2 in adj.get(u, []):
            if d + w < dist[v]:
                dist[v], var[v] = d + w, var[u] + s2
                heapq.heappush(heap, (dist[v], v))
    return dist, var


def test_coverage_matches_a_slow_reference(service: tuple[TestClient, ServiceState]) -> None:
    client, state = service
    answer = accepted(client, state)
    client.post(f"/deliveries/{answer['id']}/telemetry", headers=AUTH,
                json=telemetry_for(state.world, answer))
    g, budget = state.graph, state.budget_j
    params = {"payload_kg": 0.0, "wind_speed": 0.0, "wind_direction_deg": 0.0, "phi": 0.9}
    cov = client.get("/coverage", params=params).json()
    assert cov["measurements"] > 0 and cov["phi"] == 0.9
    config = Configuration(0.0, 0.0, 0.0)
    lm, lv = state.belief.moments_for(config)
    em, ev = state.belief.moments_for(config.empty())
    n = g.n_nodes
    edges = list(zip(g.tail.tolist(), g.head.tolist(), strict=True))
    out, out_var = _dijkstra(n, [(u, v, lm[e], lv[e]) for e, (u, v) in enumerate(edges)],
                             g.base)
    back, back_var = _dijkstra(n, [(v, u, em[e], ev[e]) for e, (u, v) in enumerate(edges)],
                               g.base)
    for v in range(n):
        mean, var = out[v] + back[v], out_var[v] + back_var[v]
        p = (0.5 * (1 + math.erf((budget - mean) / math.sqrt(2 * var))) if var > 0
             else float(mean <= budget))
        assert cov["probability"][v] == pytest.approx(p, rel=1e-9, abs=1e-12), v
    assert cov["probability"][g.base] == 1.0
    reach = {v for v in range(n) if v != g.base and cov["probability"][v] >= 0.9}
    assert set(cov["reachable"]) == reach
    inside = reach | {g.base}
    frontier = {v for v in reach
                if any(v in (u, w) and (w if u == v else u) not in inside for u, w in edges)}
    assert set(cov["frontier"]) == frontier


@pytest.mark.parametrize(("params", "fragment"), [
    ({"payload_kg": 2}, "payload_kg: Input should be less than or equal to 1"),
    ({"wind_speed": 11}, "wind_speed: Input should be less than or equal to 10"),
    ({"wind_speed": "nan"}, "wind_speed"),
    ({"wind_direction_deg": "inf"}, "wind_direction_deg: Input should be a finite number"),
    ({"phi": 1.5}, "phi: Input should be less than or equal to 1"),
    ({"payload_kg": "heavy"}, "payload_kg: Input should be a valid number"),
])
def test_bad_coverage_queries(service: tuple[TestClient, ServiceState],
                              params: dict[str, Any], fragment: str) -> None:
    client, _ = service
    r = client.get("/coverage", params=params)
    assert r.status_code == 422 and fragment in r.json()["detail"], r.text


# --- settings -------------------------------------------------------------------------------


def test_settings_are_checked(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="needs the true energies"):
        ServiceState(ServiceSettings(map_spec=SPEC, db_path=tmp_path / "a.db",
                                     strategy="optimal"))
    assert not (tmp_path / "a.db").exists()
    with pytest.raises(ParameterError, match="budget"):
        ServiceSettings(map_spec=SPEC, budget_j=-1.0)
    ServiceState(ServiceSettings(map_spec=SPEC, db_path=tmp_path / "b.db")).close()
    with pytest.raises(ServiceError, match="seed: log has '0', asked for '1'"):  # twice: a
        ServiceState(ServiceSettings(map_spec=SPEC, db_path=tmp_path / "b.db", seed=1))
    with pytest.raises(ServiceError, match="seed: log has '0', asked for '1'"):  # refusal unlocks
        ServiceState(ServiceSettings(map_spec=SPEC, db_path=tmp_path / "b.db", seed=1))
    with pytest.raises(ServiceError, match="map: log has"):
        ServiceState(ServiceSettings(map_spec="random:n=30", db_path=tmp_path / "b.db"))
    # The same spec on a graph that changed (another data file or loader): refused.
    conn = sqlite3.connect(tmp_path / "b.db")
    conn.execute("UPDATE meta SET value = 'feedc0de' WHERE key = 'graph'")
    conn.commit()
    conn.close()
    with pytest.raises(ServiceError, match="graph: log has 'feedc0de'"):
        ServiceState(ServiceSettings(map_spec=SPEC, db_path=tmp_path / "b.db"))
    (tmp_path / "junk.db").write_bytes(b"this is not sqlite" * 100)
    with pytest.raises(ServiceError, match="not a usable SQLite database"):
        ServiceState(ServiceSettings(map_spec=SPEC, db_path=tmp_path / "junk.db"))


def test_log_never_goes_into_the_map_data_folder(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    data = tmp_path / "data"
    data.mkdir()
    (data / "town.osm").write_text("<osm/>")
    spec = f"osm:path={data / 'town.osm'}"
    with pytest.raises(ServiceError, match="inside the map data folder"):
        check_db_location(data / "log.sqlite3", spec)
    with pytest.raises(ServiceError, match="inside the map data folder"):
        check_db_location(data / "sub" / "log.sqlite3", spec)
    check_db_location(tmp_path / "state" / "log.sqlite3", spec)
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("DRONERANGE_STATE_DIR", raising=False)
    default = ServiceSettings(map_spec=SPEC).resolved_db()
    assert default == Path("state") / f"service-{fingerprint(SPEC)}.sqlite3"


def test_db_urls() -> None:
    assert parse_db_url("sqlite:///a/b.db") == Path("a/b.db")
    assert parse_db_url("sqlite:////abs/b.db") == Path("/abs/b.db")
    assert parse_db_url("plain.db") == Path("plain.db")
    for bad in ("postgres://x/y", "sqlite://", "sqlite:///"):
        with pytest.raises(DroneRangeError, match="sqlite:///PATH"):
            parse_db_url(bad)


def test_world_is_shared_but_its_kernel_is_not_used_by_readers(
        service: tuple[TestClient, ServiceState]) -> None:
    _, state = service
    assert state.world is load_world(SPEC)
    assert state.reader_kernel() is not state.world.kernel
    assert state.ctx.kernel is not state.world.kernel
    assert os.path.exists(state.db_path)


def test_huge_ids_and_odd_paths(tmp_path: Path) -> None:
    client, _ = make_client(tmp_path / "we?ird #dir")
    with client:
        answer = client.post("/deliveries", headers=AUTH, json=GOOD_REQUEST)
        assert answer.status_code == 201
        assert client.get(f"/deliveries/{answer.json()['id']}").status_code == 200
        for bad in ("0", "-3", str(2**70)):
            r = client.get(f"/deliveries/{bad}")
            assert r.status_code == 422 and "delivery_id" in r.json()["detail"], bad
        r = client.post(f"/deliveries/{2**70}/telemetry", headers=AUTH,
                        json={"measurements": [], "delivered": True, "energy_used_j": 0})
        assert r.status_code == 422


def test_geojson_when_the_graph_has_coordinates() -> None:
    from types import SimpleNamespace

    from dronerange.service.app import geojson

    doc = {"probability": [1.0, 0.5, 0.0], "reachable": [1], "frontier": [1], "base": 0}
    none = SimpleNamespace(graph=SimpleNamespace(x=np.zeros(3), y=np.zeros(3)))
    assert geojson(none, doc) is None  # type: ignore[arg-type]
    lonlat = SimpleNamespace(graph=SimpleNamespace(lon=[13.4, 13.5, 13.6], lat=[52.5] * 3))
    geo = geojson(lonlat, doc)  # type: ignore[arg-type]
    assert geo is not None and geo["type"] == "FeatureCollection"
    assert [f["geometry"]["coordinates"] for f in geo["features"]] == [[13.4, 52.5],
                                                                       [13.5, 52.5],
                                                                       [13.6, 52.5]]
    assert [f["properties"]["reachable"] for f in geo["features"]] == [False, True, False]
    assert geo["features"][0]["properties"]["base"] is True
    pytest.importorskip("pyproj")
    # UTM zone 33N: easting 500 km on the central meridian (15 E), northing 0 at the equator.
    utm = SimpleNamespace(graph=SimpleNamespace(x=np.array([500000.0] * 3),
                                                y=np.zeros(3), crs="EPSG:32633"))
    geo = geojson(utm, doc)  # type: ignore[arg-type]
    assert geo is not None
    lon, lat = geo["features"][0]["geometry"]["coordinates"]
    assert lon == pytest.approx(15.0) and lat == pytest.approx(0.0, abs=1e-9)


class LossyTransport(httpx.BaseTransport):
    """Forwards to the app, then loses the answer of the first telemetry post."""

    def __init__(self, inner: TestClient) -> None:
        self.inner = inner
        self.lost = 0

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        response = self.inner.send(request)
        response.read()
        if request.url.path.endswith("/telemetry") and not self.lost:
            self.lost += 1
            raise httpx.ReadError("connection reset after the server committed")
        return httpx.Response(response.status_code, headers=response.headers,
                              content=response.content)


def test_fly_retries_a_lost_acknowledgement(service: tuple[TestClient, ServiceState]) -> None:
    client, _ = service
    transport = LossyTransport(client)
    with httpx.Client(transport=transport, base_url="http://testserver", headers=AUTH) as lossy:
        with pytest.raises(httpx.ReadError):
            fly(lossy, SPEC, 20, seed=4)
        reported = client.get("/stats").json()["reported"]
        assert reported == 1  # committed, though the client never heard so
        transport.lost = 0
        summary = fly(lossy, SPEC, 20, seed=4, retries=2, backoff_s=0.0)
    stats = client.get("/stats").json()
    assert transport.lost == 1 and summary["accepted"] >= 1
    assert stats["reported"] == reported + summary["accepted"]  # the retry counted once


def test_a_log_that_cannot_be_written_is_a_503_and_nothing_changes(
        service: tuple[TestClient, ServiceState], monkeypatch: pytest.MonkeyPatch) -> None:
    client, state = service
    answer = accepted(client, state)
    before = snapshot(client, state)

    def full(*_args: Any, **_kwargs: Any) -> None:
        raise sqlite3.OperationalError("database or disk is full")

    monkeypatch.setattr(state.store, "insert_delivery", full)
    monkeypatch.setattr(state.store, "insert_telemetry", full)
    r = client.post("/deliveries", headers=AUTH, json=GOOD_REQUEST)
    assert r.status_code == 503 and "disk is full" in r.json()["detail"]
    assert r.headers["retry-after"] == "5"
    r = client.post(f"/deliveries/{answer['id']}/telemetry", headers=AUTH,
                    json=telemetry_for(state.world, answer))
    assert r.status_code == 503 and "nothing was recorded" in r.json()["detail"]
    assert snapshot(client, state) == before
    monkeypatch.undo()
    assert request(client, 1)["id"] == answer["id"] + 1  # no id was used up


def test_a_full_disk_is_a_503_that_says_so(service: tuple[TestClient, ServiceState]) -> None:
    """A real SQLITE_FULL (page limit reached): the cause is in the message, not the failed
    ROLLBACK's "no transaction is active"; nothing changes; ids continue once there is room."""
    client, state = service
    first = accepted(client, state)
    writer = state.store._writer
    (pages,) = writer.execute("PRAGMA page_count").fetchone()
    writer.execute(f"PRAGMA max_page_count = {pages}")
    before = snapshot(client, state)
    big = {**GOOD_REQUEST}
    answers = []
    for _ in range(200):  # fill the last pages; each delivery row is ~1 kB of JSON
        r = client.post("/deliveries", headers=AUTH, json=big)
        answers.append(r)
        if r.status_code != 201:
            break
    r = answers[-1]
    assert r.status_code == 503, r.text
    detail = r.json()["detail"]
    assert "disk holding the log is full" in detail and "nothing was recorded" in detail
    assert "no transaction" not in detail and r.headers["retry-after"] == "5"
    stored = len(answers) - 1
    assert snapshot(client, state)[0][0] == before[0][0] + stored
    writer.execute("PRAGMA max_page_count = 1073741823")
    assert request(client, 1)["id"] == first["id"] + stored + 1  # no id was used up


def reported(client: TestClient, state: ServiceState) -> tuple[dict[str, Any], dict[str, Any]]:
    answer = accepted(client, state)
    report = telemetry_for(state.world, answer)
    r = client.post(f"/deliveries/{answer['id']}/telemetry", headers=AUTH, json=report)
    assert r.status_code == 200, r.text
    return answer, report


def test_a_resent_body_differing_only_in_the_total_is_409(
        service: tuple[TestClient, ServiceState]) -> None:
    """energy_used_j is part of the idempotency hash: only the very same body is a retry."""
    client, state = service
    answer, report = reported(client, state)
    before = snapshot(client, state)
    nudged = report["energy_used_j"] * (1 + 1e-9)  # still the sum to 1e-6: valid alone
    assert nudged != report["energy_used_j"]
    r = client.post(f"/deliveries/{answer['id']}/telemetry", headers=AUTH,
                    json={**report, "energy_used_j": nudged})
    assert r.status_code == 409 and "already has a different" in r.json()["detail"]
    assert snapshot(client, state) == before


def test_implausible_energies_are_refused_and_change_nothing(
        service: tuple[TestClient, ServiceState]) -> None:
    """1e308 J overflowed the sum (500); 1e300 J with a matching sum poisoned the belief."""
    client, state = service
    answer = accepted(client, state)
    report = telemetry_for(state.world, answer)
    before = snapshot(client, state)
    url = f"/deliveries/{answer['id']}/telemetry"
    n = len(report["measurements"])
    for value, fragment in ((1e308, "less than or equal to"), (1e300, "less than or equal to"),
                            (1e9, "more than edge")):
        ms = [{**m, "energy_j": value} for m in report["measurements"]]
        total = 1e308 if value == 1e308 else value * n
        r = client.post(url, headers=AUTH, json={**report, "measurements": ms,
                                                 "energy_used_j": total})
        assert r.status_code == 422, r.text
        assert fragment in r.json()["detail"], value
        assert snapshot(client, state) == before
    assert "--max-energy-factor" in r.json()["detail"]
    # The bound itself is K x 1.5 x k x length: exactly at it passes, one ulp above fails.
    edge = report["measurements"][0]["edge"]
    bound = (state.settings.max_energy_factor * k.PRIOR_RATIO_RANGE[1] * k.PRIOR_K_J_PER_M
             * float(state.graph.length_m[edge]))
    assert float(state.max_edge_energy_j[edge]) == pytest.approx(bound, rel=1e-12)
    at = float(state.max_edge_energy_j[edge])
    for value, status in ((math.nextafter(at, math.inf), 422), (at, 200)):
        ms = [{**report["measurements"][0], "energy_j": value}, *report["measurements"][1:]]
        total = math.fsum(m["energy_j"] for m in ms)
        r = client.post(url, headers=AUTH, json={**report, "measurements": ms,
                                                 "energy_used_j": total})
        assert r.status_code == status, r.text


def test_the_index_of_each_measurement_is_checked(
        service: tuple[TestClient, ServiceState]) -> None:
    """Right leg and edge at the right place, wrong index: 409 naming the index."""
    client, state = service
    answer = accepted(client, state)
    report = telemetry_for(state.world, answer)
    before = snapshot(client, state)
    for i in (0, len(report["measurements"]) - 1):
        ms = [dict(m) for m in report["measurements"]]
        ms[i]["index"] += 1
        r = client.post(f"/deliveries/{answer['id']}/telemetry", headers=AUTH,
                        json={**report, "measurements": ms})
        assert r.status_code == 409, r.text
        assert f"measurements[{i}] is (leg={ms[i]['leg']}, index={ms[i]['index']}" in \
            r.json()["detail"]
        assert snapshot(client, state) == before


def test_delivery_ids_must_be_canonical(service: tuple[TestClient, ServiceState]) -> None:
    client, state = service
    answer, report = reported(client, state)
    assert answer["id"] == 1
    assert client.get("/deliveries/1").status_code == 200
    for spelling in ("+1", "0001", "%201", "1%20", "01", "1.0", "1e0", "-1", "0"):
        r = client.get(f"/deliveries/{spelling}")
        assert r.status_code in (404, 422), (spelling, r.status_code)
        r = client.post(f"/deliveries/{spelling}/telemetry", headers=AUTH, json=report)
        assert r.status_code in (404, 422), (spelling, r.status_code)
