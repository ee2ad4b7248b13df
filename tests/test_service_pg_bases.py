"""Several bases, one belief, on a real PostgreSQL server (in-process bases, one state each).

Notifications and the polling fallback, decisions that use every committed report,
equal digests after the same reports, ``GET /bases``, ``/coverage?base=NAME``, ``fly``
against any base, and the operator's page starring every base.
"""

from __future__ import annotations

import shutil
import socket
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from fastapi.testclient import TestClient

from _helpers import as_report, drive
from dronerange.configuration import Configuration
from dronerange.errors import ServiceError
from dronerange.service import replication
from dronerange.service.app import create_app
from dronerange.service.client import fly, telemetry_for
from dronerange.service.state import ServiceSettings, ServiceState, belief_digest
from test_service_pg import pg_state

psycopg = pytest.importorskip("psycopg", reason="pip install 'dronerange[postgres]' (psycopg 3)")
TOKEN = "bases-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


def until(condition: Callable[[], bool], what: str, timeout_s: float = 15.0) -> None:
    """Wait for ``condition`` (bounded): a base applies a report asynchronously."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting until {what}"
        time.sleep(0.01)


@pytest.fixture
def three(pg_url: str) -> Iterator[list[ServiceState]]:
    states = [pg_state(pg_url, name, node) for name, node in (("a", 3), ("b", 11), ("c", 20))]
    yield states
    for s in states:
        s.close()


def test_a_notification_brings_every_base_the_report(
        pg_url: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(replication, "POLL_S", 60.0)  # no poll within the test: NOTIFY only
    a, b = pg_state(pg_url, "a", 3), pg_state(pg_url, "b", 11)
    try:
        drive(a, np.random.default_rng(3), 12)
        head = a.applied_seq
        assert head >= 3
        until(lambda: b.applied_seq == head, "b applied a's reports")
        assert b.follower is not None and b.follower.notified >= 1
        assert b.digest() == a.digest()
        assert b.digest()["seq"] == head
    finally:
        a.close()
        b.close()


def test_without_notifications_a_base_still_follows_by_polling(
        pg_url: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(replication, "POLL_S", 0.05)

    def deaf(follower: replication.Follower) -> Any:  # listens on a channel nobody uses
        conn = follower.state.store.connect("listener")  # type: ignore[attr-defined]
        conn.execute("LISTEN nobody_talks_here")
        return conn

    monkeypatch.setattr(replication.Follower, "_listen", deaf)
    a, b = pg_state(pg_url, "a", 3), pg_state(pg_url, "b", 11)
    try:
        drive(a, np.random.default_rng(4), 12)
        until(lambda: b.applied_seq == a.applied_seq, "b polled a's reports")
        assert b.follower is not None and b.follower.notified == 0
        assert b.digest() == a.digest()
    finally:
        a.close()
        b.close()


def test_a_decision_uses_every_report_committed_before_it(three: list[ServiceState]) -> None:
    a, b, c = three
    for s in three:  # nothing applies in the background: only the decision's own catch-up
        assert s.follower is not None
        s.follower.stop()
    rng = np.random.default_rng(6)
    for round_ in range(4):
        for writer in (a, c):
            drive(writer, rng, 4)
        before = b.applied_seq
        head = b.store.last_seq()
        dest = int(rng.choice(b.graph.destinations))
        answer = b.request_delivery(dest, Configuration(0.5, 3.0, 90.0))
        assert b.applied_seq == head > before or head == before == 0, round_
        # The decision is the one a base that replayed the whole log would make.
        fresh = ServiceState(ServiceSettings(**{**b.settings.__dict__, "base": "fresh"}))
        try:
            assert fresh.digest()["digest"] == b.digest()["digest"]
        finally:
            fresh.close()
        assert answer["id"] > 0
    assert a.catch_up() == b.catch_up() == c.catch_up()
    assert len({s.digest()["digest"] for s in three}) == 1


def test_the_same_reports_give_equal_digests_whoever_took_them(
        three: list[ServiceState]) -> None:
    threads = [threading.Thread(target=drive, args=(s, np.random.default_rng(i), 15))
               for i, s in enumerate(three)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    head = three[0].store.last_seq()
    until(lambda: all(s.applied_seq == head for s in three), "every base applied the log")
    digests = {s.digest()["digest"] for s in three}
    assert len(digests) == 1
    # ... and the log replayed from scratch gives that belief too.
    fresh = pg_state(three[0].settings.db_url or "", "late", 7)
    try:
        assert fresh.digest() == {**three[0].digest(), "seq": head}
        assert fresh.stats() == three[1].stats()
    finally:
        fresh.close()


def test_bases_and_each_bases_coverage(three: list[ServiceState]) -> None:
    a, b, c = three
    drive(a, np.random.default_rng(1), 20)
    until(lambda: b.applied_seq == c.applied_seq == a.applied_seq, "bases caught up")
    client = TestClient(create_app(a, token=TOKEN))
    doc = client.get("/bases").json()
    assert doc["base"] == "a" and doc["log_seq"] == a.applied_seq
    rows = {r["name"]: r for r in doc["bases"]}
    assert {n: r["node"] for n, r in rows.items()} == {"a": 3, "b": 11, "c": 20}
    assert [r["this"] for r in doc["bases"]] == [True, False, False]
    assert all(r["alive"] and r["last_seen_s"] < replication.ALIVE_S for r in rows.values())
    query = {"payload_kg": 0.5, "wind_speed": 4.0, "wind_direction_deg": 200.0}
    for state in three:
        own = TestClient(create_app(state, token=TOKEN)).get("/coverage", params=query).json()
        seen = client.get("/coverage", params={**query, "base": state.base_name}).json()
        assert seen["base"] == state.graph.base and seen["base_name"] == state.base_name
        for key in ("probability", "reachable", "frontier", "expected_energy_j"):
            assert seen[key] == own[key], key
    assert client.get("/coverage", params={**query, "base": "b"}).json()["reachable"] != \
        client.get("/coverage", params={**query, "base": "c"}).json()["reachable"]
    missing = client.get("/coverage", params={"base": "nowhere"})
    assert missing.status_code == 404 and "GET /bases lists them" in missing.json()["detail"]


def test_fly_works_against_any_base(three: list[ServiceState], pg_url: str) -> None:
    for state in three:
        client = TestClient(create_app(state, token=TOKEN), headers=AUTH)
        summary = fly(client, None, 15, seed=state.graph.base)
        assert summary["requests"] == 15
    with psycopg.connect(pg_url) as conn:
        rows = conn.execute("SELECT base, answer::json->'trip'->'outbound_nodes'->>0,"
                            " destination FROM deliveries").fetchall()
    nodes = {s.base_name: s.graph.base for s in three}
    assert {r[0] for r in rows} == set(nodes)
    for base, first, destination in rows:
        assert destination != nodes[base]
        assert first is None or int(first) == nodes[base]  # trips leave from their base
    head = three[0].store.last_seq()
    until(lambda: all(s.applied_seq == head for s in three), "bases caught up")
    assert len({s.digest()["digest"] for s in three}) == 1


def test_telemetry_for_another_bases_delivery_lands_it_there(
        three: list[ServiceState]) -> None:
    a, b, _ = three
    rng = np.random.default_rng(2)
    while True:
        answer = a.request_delivery(int(rng.choice(a.graph.destinations)),
                                    Configuration(0.2, 1.0, 10.0), drone_id=0)
        if answer["accepted"]:
            break
    with pytest.raises(ServiceError, match="drone 0 is flying"):
        a.request_delivery(int(a.graph.destinations[0]), Configuration(0.0, 0.0, 0.0),
                           drone_id=0)
    b.report(answer["id"], as_report(telemetry_for(a.world, answer)))
    until(lambda: a.fleet.snapshot()["in_flight"] == 0, "a landed its drone")
    a.request_delivery(int(a.graph.destinations[0]), Configuration(0.0, 0.0, 0.0), drone_id=0)


# --- the operator's page ------------------------------------------------------------------

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium"
                                        if Path("/usr/bin/chromium").exists() else None)


@pytest.mark.skipif(CHROMIUM is None, reason="no system Chromium (apt-get install chromium)")
def test_the_page_stars_every_base_and_shows_each_bases_coverage(
        three: list[ServiceState]) -> None:
    import uvicorn

    sync_api = pytest.importorskip("playwright.sync_api")
    drive(three[0], np.random.default_rng(1), 15)
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = int(sock.getsockname()[1])
    b = three[1]
    server = uvicorn.Server(uvicorn.Config(create_app(b, token=TOKEN), host="127.0.0.1",
                                           port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    url = f"http://127.0.0.1:{port}"
    until(lambda: server.started, "the server is up", 30)
    until(lambda: b.applied_seq == three[0].applied_seq, "b caught up")
    try:
        with sync_api.sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True,
                                        args=["--no-sandbox", "--disable-gpu"])
            page = browser.new_page()
            errors: list[str] = []
            page.on("pageerror", lambda exc: errors.append(str(exc)))
            page.goto(f"{url}/?poll=150")
            page.wait_for_selector("#map[data-bases='3'][data-shown='live']", timeout=20_000)
            stars = page.eval_on_selector_all("path.base-star", """els => els.map(e => ({
                name: e.dataset.baseName, node: Number(e.dataset.nodeId),
                mine: e.classList.contains('this'),
                title: e.dataset.tip}))""")
            assert sorted((s["name"], s["node"], s["mine"]) for s in stars) == [
                ("a", 3, False), ("b", 11, True), ("c", 20, False)]
            assert all(s["title"].startswith(f"base {s['name']} at node {s['node']}")
                       for s in stars)
            tips = page.eval_on_selector_all("circle.node", """els => Object.fromEntries(
                els.map(e => [e.dataset.nodeId, e.dataset.tip]))""")
            assert tips["20"].endswith("· base c") and tips["11"].endswith("· base b (this server)")
            assert page.locator("#map title").count() == 0  # tooltips are HTML
            page.select_option("#base", "c")
            page.wait_for_selector("#map[data-shown-base='c']", timeout=20_000)
            drawn = page.eval_on_selector_all("circle.node", """els => els.filter(
                e => e.dataset.reachable === 'true').map(e => Number(e.dataset.nodeId))""")
            want = httpx.get(f"{url}/coverage", params={"base": "c"}).json()["reachable"]
            assert sorted(drawn) == want
            browser.close()
            assert errors == []
    finally:
        server.should_exit = True
        thread.join(timeout=10)


def test_digest_names_the_reports_applied(three: list[ServiceState]) -> None:
    a = three[0]
    drive(a, np.random.default_rng(9), 6)
    doc = a.digest()
    assert doc["seq"] == a.store.last_seq() and doc["digest"] == belief_digest(a.belief)
