"""The coverage page in headless Chromium (the system browser, never ``playwright install``).

Asserts on what is drawn: one circle per node, each carrying the probability
``/coverage`` gives, in the colours of the ``dronerange map`` pictures; the street
layer, drawn as the streets run; HTML tooltips on hover and on tap; a header that counts
what is drawn; colours that change when a slider moves (configuration, phi, and the
time slider of snapshots replayed from the log); the frontier set, recent trips, the wind
arrow; a refresh when new telemetry arrives; zoom and pan changing the view box with the
scale bar following; an OSM map drawn from its lon/lat.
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
import numpy as np
import pytest

from dronerange.configuration import Configuration
from dronerange.mapview import COLOURS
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

    def __init__(self, tmp: Path, spec: str = SPEC, **options: Any) -> None:
        import uvicorn

        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = int(s.getsockname()[1])
        self.state = ServiceState(ServiceSettings(map_spec=spec, db_path=tmp / "log.sqlite3",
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
        fill: e.getAttribute('fill'), title: e.dataset.tip,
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


def expected_fill(node: int, reachable: set[int], base: int) -> str:
    """The colours of the ``dronerange map`` pictures (Okabe-Ito), by category."""
    if node == base:
        return COLOURS["base"]
    return COLOURS["reachable"] if node in reachable else COLOURS["unreachable"]


def assert_painted(nodes: list[dict[str, Any]], probability: list[float], reachable: set[int],
                   frontier: set[int], base: int) -> None:
    assert [n["p"] for n in sorted(nodes, key=lambda n: n["id"])] == probability
    assert {n["id"] for n in nodes if n["reachable"]} == reachable
    assert {n["id"] for n in nodes if n["frontier"]} == frontier - {base}
    for n in nodes:
        assert n["fill"] == expected_fill(n["id"], reachable, base)


def view_box(page: Any) -> list[float]:
    return [float(v) for v in page.get_attribute("#map", "viewBox").split()]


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
    page.wait_for_selector("#map[data-coverage-key='0,0,0'][data-frames]", timeout=20_000)

    g = server.state.graph
    nodes = drawn(page)
    assert len(nodes) == g.n_nodes
    segments = {(min(t, h), max(t, h)) for t, h in zip(g.tail.tolist(), g.head.tolist(),
                                                         strict=True)}
    assert page.locator(".street").count() == len(segments)  # the street layer
    assert [n["id"] for n in nodes if n["base"]] == [g.base]
    cov = coverage(server.url, 0, 0, 0)
    assert_painted(nodes, cov["probability"], set(cov["reachable"]), set(cov["frontier"]),
                   g.base)
    # Streets inside the reachable area take the pictures' reachable-street colour.
    inside = set(cov["reachable"]) | {g.base}
    for street in page.eval_on_selector_all(".street", """els => els.map(e => ({
            u: Number(e.dataset.u), v: Number(e.dataset.v), stroke: e.getAttribute('stroke')
            }))"""):
        want = "reachable_edge" if {street["u"], street["v"]} <= inside else "edge"
        assert street["stroke"] == COLOURS[want]
    # Tooltips: node id, P, the predicted trip energy and reachability.
    for n in nodes:
        energy = round(cov["expected_energy_j"][n["id"]])
        assert n["title"].startswith(f"node {n['id']}: P = {n['p']:.3f}"), n["title"]
        assert f"predicted trip {energy} J" in n["title"]
        kind = "base" if n["base"] else "reachable" if n["reachable"] else "not reachable"
        assert kind in n["title"]
    # The legend names the pictures' categories in their colours.
    legend = {item["key"]: item["colour"] for item in page.eval_on_selector_all(
        "#legend li", "els => els.map(e => ({key: e.dataset.key, colour: e.dataset.colour}))")}
    assert legend["reachable"] == COLOURS["reachable"]
    assert legend["unreachable"] == COLOURS["unreachable"]
    assert legend["frontier"] == COLOURS["frontier"] and legend["base"] == COLOURS["base"]
    assert legend["street"] == COLOURS["edge"]
    recent = httpx.get(f"{server.url}/deliveries", params={"limit": 10}).json()
    flown = [d for d in recent if d["telemetry"] is not None]
    assert page.locator("polyline.trip").count() == len(flown) > 0
    # Moving the sliders to a heavy, windy configuration recolours the map.
    assert page.is_hidden("#wind")  # calm: no wind arrow
    assert page.is_hidden("#attribution")  # a generated map: no OSM data to credit
    set_slider(page, "#payload", 1)
    set_slider(page, "#wind-speed", 10)
    set_slider(page, "#wind-dir", 90)
    page.wait_for_selector("#map[data-coverage-key='1,10,90']", timeout=20_000)
    heavy = drawn(page)
    cov = coverage(server.url, 1, 10, 90)
    assert_painted(heavy, cov["probability"], set(cov["reachable"]), set(cov["frontier"]),
                   g.base)
    assert sum(n["p"] for n in heavy) < sum(n["p"] for n in nodes)
    # The wind arrow points where a wind from 90 degrees blows to (west, 270).
    assert page.is_visible("#wind")
    assert page.get_attribute("#wind", "data-toward-deg") == "270"
    assert page.get_attribute("#wind-arrow", "transform") == "rotate(270)"
    # New telemetry arrives: the page refreshes itself (it polls /stats).
    with connect(server.url, TOKEN) as client:
        fly(client, SPEC, 10, seed=2)
    stats = httpx.get(f"{server.url}/stats").json()
    page.wait_for_selector(f"#map[data-measurements='{stats['measurements']}']",
                           timeout=20_000)
    # A rejected last request adds a delivery but no measurement: wait for both counts.
    page.wait_for_selector(f"#stats[data-deliveries='{stats['deliveries']}']",
                           timeout=20_000)
    cov = coverage(server.url, 1, 10, 90)
    assert_painted(drawn(page), cov["probability"], set(cov["reachable"]),
                   set(cov["frontier"]), g.base)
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


def test_time_slider_replays_the_learned_area_from_the_log(
        browser: Any, server: ThreadServer) -> None:
    with connect(server.url, TOKEN) as client:
        fly(client, SPEC, 40, seed=3)
    reports = httpx.get(f"{server.url}/stats").json()["reported"]
    page = browser.new_page()
    page.goto(f"{server.url}/?poll=150&every=5")
    page.wait_for_selector("#map[data-frames][data-shown='live']", timeout=20_000)
    history = httpx.get(f"{server.url}/history", params={"every": 5}).json()
    frames = history["frames"]
    assert [f["reports"] for f in frames] == sorted({0, *range(5, reports + 1, 5), reports})
    assert page.get_attribute("#map", "data-frames") == str(len(frames))
    assert page.get_attribute("#time", "max") == str(len(frames) - 1)
    g = server.state.graph
    live = drawn(page)
    for index in (0, 1, len(frames) // 2):
        set_slider(page, "#time", index)
        page.wait_for_selector(f"#map[data-shown='{index}']", timeout=20_000)
        frame = frames[index]
        assert page.text_content("#time-value") == f"after {frame['reports']} reports"
        assert_painted(drawn(page), frame["probability"], set(frame["reachable"]),
                       set(frame["frontier"]), g.base)
    # The prior (0 reports) and the live belief colour the map differently.
    set_slider(page, "#time", 0)
    page.wait_for_selector("#map[data-shown='0']", timeout=20_000)
    assert [n["fill"] for n in drawn(page)] != [n["fill"] for n in live]
    set_slider(page, "#time", len(frames) - 1)  # back to live
    page.wait_for_selector("#map[data-shown='live']", timeout=20_000)
    assert [n["fill"] for n in drawn(page)] == [n["fill"] for n in live]
    page.close()


def test_zoom_and_pan_change_the_view_box_and_the_scale_bar_follows(
        browser: Any, server: ThreadServer) -> None:
    page = browser.new_page(viewport={"width": 1200, "height": 900})
    page.goto(f"{server.url}/?poll=150")
    page.wait_for_selector("#map[data-coverage-key='0,0,0']", timeout=20_000)

    def pixels_per_metre() -> float:
        return float(page.evaluate("""() => { const s = document.getElementById('map');
            const b = s.viewBox.baseVal;
            return Math.min(s.clientWidth / b.width, s.clientHeight / b.height); }"""))

    def check_scale_bar() -> float:
        metres = float(page.get_attribute("#scale", "data-metres") or "nan")
        pixels = float(page.get_attribute("#scale", "data-pixels") or "nan")
        assert pixels == pytest.approx(metres * pixels_per_metre(), rel=1e-6)  # float32 box
        assert 40 <= pixels <= 300
        drawn_px = page.evaluate("() => document.getElementById('scale-bar')"
                                 ".getBoundingClientRect().width")
        assert drawn_px == pytest.approx(pixels, abs=0.05)  # layout rounds to 1/64 px
        return metres

    whole = view_box(page)
    # The whole map is in view: every node inside the view box (SVG y points south).
    g = server.state.graph
    assert whole[0] < g.x.min() and whole[0] + whole[2] > g.x.max()
    assert whole[1] < -g.y.max() and whole[1] + whole[3] > -g.y.min()
    metres = check_scale_bar()
    page.click("#zoom-in")
    zoomed = view_box(page)
    assert zoomed[2] == pytest.approx(whole[2] / 1.5, rel=1e-4)
    centre = (whole[0] + whole[2] / 2, zoomed[0] + zoomed[2] / 2)
    assert centre[0] == pytest.approx(centre[1], abs=1e-2)  # zoomed about the centre
    assert check_scale_bar() <= metres
    # The wheel zooms about the pointer; a drag pans without zooming.
    box = page.locator("#map").bounding_box()
    page.mouse.move(box["x"] + box["width"] * 0.3, box["y"] + box["height"] * 0.4)
    page.mouse.wheel(0, -100)
    page.wait_for_function(f"() => document.getElementById('map').viewBox.baseVal.width"
                           f" < {zoomed[2] - 1e-3}")
    wheeled = view_box(page)
    assert wheeled[2] == pytest.approx(zoomed[2] / 1.25, rel=1e-3)
    check_scale_bar()
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] * 0.5, box["y"] + box["height"] * 0.6, steps=4)
    page.mouse.up()
    panned = view_box(page)
    assert panned[2:] == pytest.approx(wheeled[2:])
    assert panned[0] < wheeled[0] and panned[1] < wheeled[1]  # dragged right and down
    # Node circles keep their size on screen at every zoom.
    radius = float(page.get_attribute("circle.node:not(.base)", "r") or "nan")
    assert radius * pixels_per_metre() == pytest.approx(5.0, rel=1e-5)
    page.click("#zoom-reset")
    assert view_box(page) == pytest.approx(whole)
    # The keyboard does the same: + zooms, an arrow pans a tenth of the view, 0 resets.
    page.focus("#map")
    page.keyboard.press("+")
    keyed = view_box(page)
    assert keyed[2] == pytest.approx(whole[2] / 1.5, rel=1e-4)
    page.keyboard.press("ArrowRight")
    assert view_box(page)[0] == pytest.approx(keyed[0] + 0.1 * keyed[2], rel=1e-4)
    page.keyboard.press("0")
    assert view_box(page) == pytest.approx(whole)
    page.close()


def test_an_osm_map_is_drawn_from_its_lon_lat(browser: Any, tmp_path: Path) -> None:
    fixture = Path(__file__).parent / "fixtures" / "osm" / "grid6.osm"
    s = ThreadServer(tmp_path, spec=f"osm:path={fixture}")
    try:
        page = browser.new_page()
        page.goto(f"{s.url}/?poll=150")
        page.wait_for_selector("#map[data-coverage-key='0,0,0']", timeout=20_000)
        assert page.get_attribute("#map", "data-frame") == "lonlat"
        assert page.is_visible("#attribution")
        assert "© OpenStreetMap contributors" in page.text_content("#attribution")
        assert page.text_content("#map-name").startswith(f"osm:path={fixture} ·")
        g = s.state.graph
        where = {int(c["id"]): (c["x"], c["y"]) for c in page.eval_on_selector_all(
            "circle.node", """els => els.map(e => ({id: e.dataset.nodeId,
            x: Number(e.getAttribute('cx')), y: Number(e.getAttribute('cy'))}))""")}
        # Drawn from lon/lat, yet distances are the graph's metres (UTM) to 0.5%.
        for e in range(0, g.n_edges, 7):
            u, v = int(g.tail[e]), int(g.head[e])
            drawn_m = float(np.hypot(where[u][0] - where[v][0], where[u][1] - where[v][1]))
            utm_m = float(np.hypot(g.x[u] - g.x[v], g.y[u] - g.y[v]))
            assert drawn_m == pytest.approx(utm_m, rel=5e-3)
        north = max(where, key=lambda n: g.y[n])
        assert where[north][1] == min(y for _, y in where.values())  # north is up
        page.close()
    finally:
        s.stop()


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


def test_tooltips_are_html_and_show_on_hover_and_on_tap(browser: Any, server: ThreadServer
                                                        ) -> None:
    """A touch screen has no hover, and never shows an SVG <title>: the tooltip is a div."""
    page = browser.new_page()
    page.goto(f"{server.url}/?poll=150")
    page.wait_for_selector("#map[data-coverage-key='0,0,0']", timeout=20_000)
    assert page.locator("#map title").count() == 0
    node = "circle.node:not(.base)"
    want = page.get_attribute(node, "data-tip")
    assert want and want.startswith("node ")
    assert page.is_hidden("#tooltip")
    page.hover(node)
    assert page.is_visible("#tooltip")
    text = page.text_content("#tooltip") or ""
    assert text.replace(" ", "") == want.replace(" · ", "").replace(" ", "")
    assert page.get_attribute("#tooltip", "data-node-id") == page.get_attribute(
        node, "data-node-id")
    page.mouse.move(1, 1)  # off the node: closed
    assert page.is_hidden("#tooltip")
    page.close()

    touch = browser.new_context(has_touch=True, is_mobile=True,
                                viewport={"width": 800, "height": 900})
    phone = touch.new_page()
    phone.goto(f"{server.url}/?poll=150")
    phone.wait_for_selector("#map[data-coverage-key='0,0,0']", timeout=20_000)
    ids = phone.eval_on_selector_all("circle.node", "els => els.map(e => e.dataset.nodeId)")
    for target in ids[:3]:
        box = phone.locator(f"circle.node[data-node-id='{target}']").bounding_box()
        assert box is not None
        x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        hit = phone.evaluate("([x, y]) => document.elementFromPoint(x, y).dataset.nodeId",
                             [x, y])
        if hit != target:  # covered by a neighbour at this zoom: tap another one
            continue
        phone.touchscreen.tap(x, y)
        phone.wait_for_selector("#tooltip:not([hidden])", timeout=5_000)
        assert phone.get_attribute("#tooltip", "data-node-id") == target
        assert (phone.text_content("#tooltip") or "").startswith(f"node {target}: P = ")
        break
    else:
        pytest.fail("no node could be tapped on its own")
    # A tap on empty map closes it.
    wrap = phone.locator("#map").bounding_box()
    assert wrap is not None
    phone.touchscreen.tap(wrap["x"] + 2, wrap["y"] + 2)
    phone.wait_for_selector("#tooltip[hidden]", state="attached", timeout=5_000)
    touch.close()


def test_the_header_counts_what_the_page_draws(browser: Any, server: ThreadServer) -> None:
    page = browser.new_page()
    page.goto(f"{server.url}/?poll=150")
    page.wait_for_selector("#map[data-coverage-key='0,0,0']", timeout=20_000)
    g = server.state.graph
    nodes, streets = page.locator("circle.node").count(), page.locator(".street").count()
    assert nodes == g.n_nodes and streets < g.n_edges  # two-way streets are one line each
    assert f"{nodes} nodes, {streets} streets" in (page.text_content("#map-name") or "")
    page.close()


def test_an_osm_map_draws_its_streets_as_they_run(browser: Any, tmp_path: Path) -> None:
    """grid6's corners fold into their roads: those streets are drawn as an L, not a chord."""
    from dronerange.geo import street_edges

    fixture = Path(__file__).parent / "fixtures" / "osm" / "grid6.osm"
    s = ThreadServer(tmp_path, spec=f"osm:path={fixture}")
    try:
        page = browser.new_page()
        page.goto(f"{s.url}/?poll=150")
        page.wait_for_selector("#map[data-coverage-key='0,0,0']", timeout=20_000)
        g = s.state.graph
        drawn = page.eval_on_selector_all(".street", """els => els.map(e => ({
            u: Number(e.dataset.u), v: Number(e.dataset.v),
            points: e.getAttribute('points').split(' ').map(p => p.split(',').map(Number))
            }))""")
        assert len(drawn) == len(street_edges(g))
        bent = [d for d in drawn if len(d["points"]) > 2]
        assert g.shape_ptr is not None and len(bent) == int((np.diff(g.shape_ptr) > 0).sum()) // 2
        for d in drawn:  # drawn from lon/lat, as long as the edge to 1%
            (e,) = g.edge_ids([d["u"]], [d["v"]])
            pts = np.array(d["points"])
            assert float(np.hypot(*np.diff(pts, axis=0).T).sum()) == pytest.approx(
                float(g.length_m[e]), rel=0.01)
        page.close()
    finally:
        s.stop()


def test_the_page_lists_overdue_flights(browser: Any, tmp_path: Path) -> None:
    """A flight past its deadline is named under the header; it goes when aborted."""
    s = ThreadServer(tmp_path, flight_margin=0.0, flight_grace_s=0.0)
    try:
        state = s.state
        answer = next(a for a in (state.request_delivery(int(d), Configuration(0, 0, 0),
                                                         drone_id=4)
                                  for d in state.graph.destinations) if a["accepted"])
        page = browser.new_page()
        page.goto(f"{s.url}/?poll=150")
        page.wait_for_selector("#stats[data-deliveries]", timeout=20_000)
        page.wait_for_selector("#overdue[data-overdue='0']", state="attached", timeout=20_000)
        page.wait_for_selector("#overdue", state="hidden", timeout=20_000)
        state.clock = lambda: 4_000_000_000.0  # long after the deadline
        page.wait_for_selector("#overdue[data-overdue='1']", timeout=20_000)
        text = page.text_content("#overdue") or ""
        assert f"delivery {answer['id']} (drone 4)" in text and answer["deadline"] in text
        state.abort(answer["id"])
        page.wait_for_selector("#overdue[data-overdue='0']", state="hidden", timeout=20_000)
        page.close()
    finally:
        s.stop()
