"""The coverage page in headless Chromium (the system browser, never ``playwright install``).

Asserts on what is drawn: one circle per node, each carrying the probability
``/coverage`` gives, colours that change when a slider moves, the frontier set,
recent trips, and a refresh when new telemetry arrives.
"""

from __future__ import annotations

import shutil
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from dronerange.service.app import create_app
from dronerange.service.client import connect, fly
from dronerange.service.state import ServiceSettings, ServiceState

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium"
                                        if Path("/usr/bin/chromium").exists() else None)
sync_api = pytest.importorskip("playwright.sync_api",
                               reason="playwright is not installed (pip install playwright)")
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="no system Chromium at /usr/bin/chromium (apt-get install "
                             "chromium); CI's .ci/run installs it")
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]
SPEC = "random:n=50,seed=6"
TOKEN = "browser-token"


class ThreadServer:
    """uvicorn on a free loopback port in a thread of this process."""

    def __init__(self, tmp: Path, **options: Any) -> None:
        import uvicorn

        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = int(s.getsockname()[1])
        self.state = ServiceState(ServiceSettings(map_spec=SPEC, db_path=tmp / "log.sqlite3",
                                                  **options))
        app = create_app(self.state, token=TOKEN)
        self.server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port,
                                                    log_level="warning"))
        self.thread = threading.Thread(target=self.server.run, daemon=True)
        self.thread.start()
        self.url = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 30
        while not self.server.started:  # readiness, bounded
            assert self.thread.is_alive() and time.monotonic() < deadline, "server not up"
            time.sleep(0.02)

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=10)


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
        yield b
        b.close()


@pytest.fixture
def server(tmp_path: Path) -> Iterator[ThreadServer]:
    s = ThreadServer(tmp_path)
    yield s
    s.stop()


def drawn(page: Any) -> list[dict[str, Any]]:
    return list(page.eval_on_selector_all("circle.node", """els => els.map(e => ({
        id: Number(e.dataset.nodeId), p: Number(e.dataset.probability),
        fill: e.getAttribute('fill'),
        base: e.dataset.base === 'true', frontier: e.classList.contains('frontier'),
        reachable: e.dataset.reachable === 'true'}))"""))


def coverage(url: str, payload: float, speed: float, direction: float, phi: float = 0.95
             ) -> dict[str, Any]:
    return dict(httpx.get(f"{url}/coverage", params={
        "payload_kg": payload, "wind_speed": speed, "wind_direction_deg": direction,
        "phi": phi}).json())


def set_slider(page: Any, selector: str, value: float) -> None:
    page.eval_on_selector(selector, """(el, v) => { el.value = String(v);
        el.dispatchEvent(new Event('input', {bubbles: true})); }""", value)


def test_page_draws_the_coverage_and_follows_sliders_and_telemetry(
        browser: Any, server: ThreadServer) -> None:
    with connect(server.url, TOKEN) as client:
        fly(client, SPEC, 30, seed=1)
    page = browser.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    requests: list[str] = []
    page.on("request", lambda r: requests.append(r.url))
    page.goto(f"{server.url}/?poll=150")
    page.wait_for_selector("#map[data-coverage-key='0,0,0']", timeout=20_000)

    g = server.state.graph
    nodes = drawn(page)
    assert len(nodes) == g.n_nodes
    assert page.locator("line.edge").count() == g.n_edges
    assert [n["id"] for n in nodes if n["base"]] == [g.base]
    cov = coverage(server.url, 0, 0, 0)
    assert [n["p"] for n in sorted(nodes, key=lambda n: n["id"])] == cov["probability"]
    assert {n["id"] for n in nodes if n["reachable"]} == set(cov["reachable"])
    assert {n["id"] for n in nodes if n["frontier"]} == set(cov["frontier"]) - {g.base}
    # Colour encodes probability: P = 1 is green (hue 120), P = 0 red (hue 0).
    for n in nodes:
        assert n["fill"] == f"hsl({round(120 * n['p'])}, 70%, 40%)"
    recent = httpx.get(f"{server.url}/deliveries", params={"limit": 10}).json()
    flown = [d for d in recent if d["telemetry"] is not None]
    assert page.locator("polyline.trip").count() == len(flown) > 0
    # Moving the sliders to a heavy, windy configuration recolours the map.
    before = {n["id"]: n["fill"] for n in nodes}
    set_slider(page, "#payload", 1)
    set_slider(page, "#wind-speed", 10)
    set_slider(page, "#wind-dir", 90)
    page.wait_for_selector("#map[data-coverage-key='1,10,90']", timeout=20_000)
    heavy = drawn(page)
    cov = coverage(server.url, 1, 10, 90)
    assert [n["p"] for n in sorted(heavy, key=lambda n: n["id"])] == cov["probability"]
    assert sum(before[n["id"]] != n["fill"] for n in heavy) > 0
    assert sum(n["p"] for n in heavy) < sum(n["p"] for n in nodes)
    # New telemetry arrives: the page refreshes itself (it polls /stats).
    with connect(server.url, TOKEN) as client:
        fly(client, SPEC, 10, seed=2)
    stats = httpx.get(f"{server.url}/stats").json()
    page.wait_for_selector(f"#map[data-measurements='{stats['measurements']}']",
                           timeout=20_000)
    assert page.get_attribute("#stats", "data-deliveries") == str(stats["deliveries"])
    cov = coverage(server.url, 1, 10, 90)
    assert [n["p"] for n in sorted(drawn(page), key=lambda n: n["id"])] == cov["probability"]
    # The promise threshold: a lower phi shows a larger reachable set.
    assert page.get_attribute("#map", "data-phi") == "0.95"
    set_slider(page, "#phi", 0.5)
    page.wait_for_selector("#map[data-phi='0.5']", timeout=20_000)
    loose = coverage(server.url, 1, 10, 90, phi=0.5)
    shown = {n["id"] for n in drawn(page) if n["reachable"]}
    assert shown == set(loose["reachable"]) and set(cov["reachable"]) <= shown
    assert not errors
    # Nothing from a CDN or a tile server: every request goes to the base (or is inline).
    assert all(url.startswith((server.url, "data:")) for url in requests), requests
    page.close()


def test_private_page_asks_for_the_token(browser: Any, tmp_path: Path) -> None:
    s = ThreadServer(tmp_path, private_reads=True)
    try:
        page = browser.new_page()
        page.goto(f"{s.url}/?poll=150")
        page.wait_for_selector("#token-form:not([hidden])", timeout=20_000)
        assert page.locator("circle.node").count() == 0
        page.fill("#token-input", TOKEN)
        page.click("#token-form button")
        page.wait_for_selector("#map[data-coverage-key='0,0,0']", timeout=20_000)
        assert page.locator("circle.node").count() == s.state.graph.n_nodes
        assert page.is_hidden("#token-form")
        page.close()
    finally:
        s.stop()
