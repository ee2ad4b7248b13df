"""Where on Earth a map is: ``Graph.crs`` from the OSM loaders, its cache, and GeoJSON.

The fixtures of tests/fixtures/osm sit at 48 N on 9 E, the central meridian of UTM
zone 32 (EPSG:32632); make_fixtures.offset gives every node's latitude/longitude.
"""

from __future__ import annotations

import importlib.util
import json
import math
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from _helpers import cli
from dronerange import osm
from dronerange.graph import Graph
from dronerange.maps import load_world
from dronerange.osm import _cache, _pipeline
from dronerange.service.app import create_app, node_lonlat
from dronerange.service.state import ServiceSettings, ServiceState

pytest.importorskip("pyproj")

FIXTURES = Path(__file__).parent / "fixtures" / "osm"
GRID6 = FIXTURES / "grid6.osm"
UTM32 = "EPSG:32632"
TOKEN = "geo-token"

_spec = importlib.util.spec_from_file_location("make_fixtures", FIXTURES / "make_fixtures.py")
assert _spec is not None and _spec.loader is not None
make_fixtures = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(make_fixtures)


@pytest.fixture(autouse=True)
def _private_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Never touch the user's cache (nor another test's)."""
    monkeypatch.setenv(osm.CACHE_DIR_ENV, str(tmp_path / "cache"))


def grid6_lonlat(osm_id: int) -> tuple[float, float]:
    """Longitude/latitude the fixture wrote for grid6 node ``osm_id`` (1e-7 degrees)."""
    row, col = divmod(osm_id - 1, 6)
    lat, lon = make_fixtures.offset(100.0 * row, 100.0 * col)
    return round(lon, 7), round(lat, 7)


def assert_lonlat_round_trip(graph: Graph) -> None:
    """x/y in ``graph.crs`` convert back to the source coordinates (to ~1 mm)."""
    assert graph.osm_id is not None
    coords = node_lonlat(graph)
    assert coords is not None
    lon, lat = coords
    expected = np.array([grid6_lonlat(int(i)) for i in graph.osm_id])
    np.testing.assert_allclose(lon, expected[:, 0], rtol=0, atol=1e-8)
    np.testing.assert_allclose(lat, expected[:, 1], rtol=0, atol=1e-8)


# --- Graph.crs -----------------------------------------------------------------------------------


def test_from_edges_keeps_the_crs_and_generated_maps_have_none() -> None:
    x = np.array([0.0, 100.0, 100.0])
    y = np.array([0.0, 0.0, 100.0])
    tail, head = np.array([0, 1, 2, 1, 2, 0]), np.array([1, 2, 0, 0, 1, 2])
    assert Graph.from_edges(x, y, tail, head, min_nodes=2).crs is None
    assert Graph.from_edges(x, y, tail, head, min_nodes=2, crs="EPSG:32633").crs == "EPSG:32633"
    for spec in ("random:n=20,seed=3", "grid:n=4"):
        graph = load_world(spec).graph
        assert graph.crs is None, spec
        assert node_lonlat(graph) is None, spec


def test_osm_fixture_graph_is_in_the_local_utm_zone_and_round_trips() -> None:
    graph = load_world(f"osm:path={GRID6}").graph
    assert graph.crs == UTM32
    assert graph.n_nodes == 32  # simplified: the four corners fold into their roads
    assert_lonlat_round_trip(graph)
    # Not simplified or cropped: every node still converts back.
    assert_lonlat_round_trip(osm.load_file(GRID6, simplify=False, crop_m=350.0,
                                           use_cache=False))


def test_city_map_has_a_crs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A city preset reads its file from the data folder; here the grid6 fixture stands in."""
    data = tmp_path / "data"
    (data / "osm").mkdir(parents=True)
    shutil.copy(GRID6, data / "osm" / osm.CITIES["berlin"].file)
    monkeypatch.setenv(osm.DATA_DIR_ENV, str(data))
    # A seed of its own: load_world keeps worlds per spec, and city:berlin may be the real one.
    graph = load_world("city:berlin,seed=5505").graph
    assert graph.crs == UTM32  # the fixture's zone, not Berlin's (33)
    assert_lonlat_round_trip(graph)


def test_shared_graphml_in_its_own_utm_zone() -> None:
    try:
        folder = osm.resolve_data_dir()
    except Exception:
        pytest.skip("shared data folder ../shared/data is absent")
    path = folder / "osm" / "almaty_1km.graphml"
    if not path.exists():
        pytest.skip(f"{path} is absent")
    graph = osm.load_file(path, use_cache=False)
    assert graph.crs == "EPSG:32643"  # Almaty, 76.9 E: zone 43 north
    coords = node_lonlat(graph)
    assert coords is not None
    assert 76.5 < float(np.mean(coords[0])) < 77.5
    assert 43.0 < float(np.mean(coords[1])) < 43.5


# --- the disk cache ------------------------------------------------------------------------------


def test_cache_stores_and_restores_the_crs(monkeypatch: pytest.MonkeyPatch) -> None:
    first = osm.load_file(GRID6)
    cached = osm._cache._cache_path(GRID6, osm.LoadOptions())
    assert cached.exists()

    def no_parse(*_args: Any) -> None:
        raise AssertionError("the second load must come from the cache")

    monkeypatch.setattr(_pipeline, "_parse", no_parse)
    second = osm.load_file(GRID6)
    assert second.crs == first.crs == UTM32
    np.testing.assert_array_equal(second.x, first.x)
    assert_lonlat_round_trip(second)


def test_cache_entries_of_the_old_format_are_not_used(monkeypatch: pytest.MonkeyPatch) -> None:
    new_path = osm._cache._cache_path(GRID6, osm.LoadOptions())
    graph = osm.load_file(GRID6, use_cache=False)
    with monkeypatch.context() as patch:  # write an entry as version 1 did (minus the crs)
        patch.setattr(_cache, "CACHE_FORMAT", "dronerange-osm-graph-1")
        old_path = osm._cache._cache_path(GRID6, osm.LoadOptions())
        osm._cache._save_cached(old_path, graph, [])
    assert old_path != new_path  # version 1 entries live under other names
    assert osm._cache._load_cached(old_path) is None  # and a renamed one is refused by its format
    assert osm.load_file(GRID6).crs == UTM32


# --- the service ---------------------------------------------------------------------------------


def serve(tmp_path: Path, spec: str) -> Iterator[tuple[TestClient, ServiceState]]:
    settings = ServiceSettings(map_spec=spec, db_path=tmp_path / "log.sqlite3",
                               strategy="shortest-path")
    state = ServiceState(settings)
    with TestClient(create_app(state, token=TOKEN)) as client:
        yield client, state


@pytest.fixture
def osm_service(tmp_path: Path) -> Iterator[tuple[TestClient, ServiceState]]:
    yield from serve(tmp_path, f"osm:path={GRID6}")


def check_point_feature(feature: dict[str, Any]) -> tuple[float, float]:
    """An RFC 7946 Point feature; returns its ``[lon, lat]``."""
    assert feature["type"] == "Feature"
    assert isinstance(feature["properties"], dict)
    geometry = feature["geometry"]
    assert geometry["type"] == "Point"
    lon, lat = geometry["coordinates"]
    assert math.isfinite(lon) and math.isfinite(lat)
    assert -180.0 <= lon <= 180.0 and -90.0 <= lat <= 90.0
    return lon, lat


def test_coverage_geojson_on_an_osm_map(osm_service: tuple[TestClient, ServiceState]) -> None:
    client, state = osm_service
    doc = client.get("/coverage", params={"payload_kg": 0.5, "wind_speed": 4.0,
                                          "wind_direction_deg": 90.0}).json()
    geo = doc["geojson"]
    assert geo["type"] == "FeatureCollection"
    features = geo["features"]
    assert len(features) == state.graph.n_nodes
    assert state.graph.osm_id is not None
    reachable, frontier = set(doc["reachable"]), set(doc["frontier"])
    for node, feature in enumerate(features):
        lon, lat = check_point_feature(feature)
        props = feature["properties"]
        assert props["id"] == node
        assert props["probability"] == doc["probability"][node]
        assert 0.0 <= props["probability"] <= 1.0
        assert props["reachable"] == (node in reachable)
        assert props["frontier"] == (node in frontier)
        assert props["base"] == (node == doc["base"])
        want = grid6_lonlat(int(state.graph.osm_id[node]))
        assert (lon, lat) == pytest.approx(want, abs=1e-8)
    assert features[doc["base"]]["properties"]["probability"] == 1.0
    geometry = pytest.importorskip("shapely.geometry")  # an independent GeoJSON reader
    points = [geometry.shape(f["geometry"]) for f in features]
    assert all(p.geom_type == "Point" and p.is_valid for p in points)


def test_map_nodes_carry_lon_lat_on_an_osm_map(
        osm_service: tuple[TestClient, ServiceState]) -> None:
    client, state = osm_service
    doc = client.get("/map").json()
    assert state.graph.osm_id is not None
    for node in doc["nodes"]:
        assert node["x"] == float(state.graph.x[node["id"]])
        want = grid6_lonlat(node["osm_id"])
        assert (node["lon"], node["lat"]) == pytest.approx(want, abs=1e-8)


def test_a_random_map_has_no_geojson_and_no_lon_lat(tmp_path: Path) -> None:
    for client, _state in serve(tmp_path, "random:n=20,seed=3"):
        doc = client.get("/coverage").json()
        assert "geojson" not in doc
        assert len(doc["probability"]) == 20
        nodes = client.get("/map").json()["nodes"]
        assert all("lon" not in n and "lat" not in n for n in nodes)


# --- the GeoJSON export (reachable/map --geojson) and the networkx/geopandas conversions -------


def osm_bounds(path: Path) -> tuple[float, float, float, float]:
    """``(min lon, min lat, max lon, max lat)`` of every node of an OSM XML file."""
    import xml.etree.ElementTree as ET

    nodes = ET.parse(path).getroot().iter("node")
    lonlat = np.array([(float(n.get("lon", "nan")), float(n.get("lat", "nan"))) for n in nodes])
    return (float(lonlat[:, 0].min()), float(lonlat[:, 1].min()),
            float(lonlat[:, 0].max()), float(lonlat[:, 1].max()))


def split(doc: dict[str, Any]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    nodes = [f for f in doc["features"] if f["properties"]["kind"] == "node"]
    edges = [f for f in doc["features"] if f["properties"]["kind"] == "edge"]
    return nodes, edges


def test_reachable_geojson_of_an_osm_map_is_lon_lat_inside_the_extract(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    from shapely.geometry import box, shape

    from _helpers import ref_truly_reachable
    from dronerange.configuration import Configuration

    spec = f"osm:path={GRID6}"
    out = tmp_path / "grid6.geojson"
    code, stdout, err = cli(capsys, monkeypatch, "reachable", "--map", spec,
                                "--payload-kg", "0.5", "--wind-speed", "6",
                                "--wind-direction-deg", "270", "--geojson", str(out))
    assert code == 0, err
    assert f"wrote {out}" in stdout
    doc = json.loads(out.read_text())  # strict JSON: NaN would not parse in every reader
    assert doc["type"] == "FeatureCollection" and "crs" not in doc  # RFC 7946: WGS84
    world = load_world(spec)
    nodes, edges = split(doc)
    assert len(nodes) == world.graph.n_nodes
    extract = box(*osm_bounds(GRID6)).buffer(1e-7)  # coordinates are rounded to 1e-7 deg
    for feature in nodes:
        point = shape(feature["geometry"])
        assert point.geom_type == "Point" and extract.contains(point)
        node = feature["properties"]["id"]
        assert feature["properties"]["osm_id"] == int(world.graph.osm_id[node])  # type: ignore[index]
        assert (point.x, point.y) == pytest.approx(
            grid6_lonlat(feature["properties"]["osm_id"]), abs=2e-7)
    truth = ref_truly_reachable(world, Configuration(0.5, 6.0, 270.0))
    assert {f["properties"]["id"] for f in nodes if f["properties"]["truly_reachable"]} == truth
    assert all(f["properties"]["probability"] is None for f in nodes)  # no belief given
    # Every road segment once, drawn from one end to the other through the OSM nodes
    # between them (the corners that simplification folded into their roads).
    pairs = {tuple(sorted((int(t), int(h))))
             for t, h in zip(world.graph.tail, world.graph.head, strict=True)}
    assert len(edges) == len(pairs)
    where = {f["properties"]["id"]: f["geometry"]["coordinates"] for f in nodes}
    for feature in edges:
        line = shape(feature["geometry"])
        props = feature["properties"]
        assert line.geom_type == "LineString" and extract.contains(line)
        coords = feature["geometry"]["coordinates"]
        assert coords[0] == where[props["u"]] and coords[-1] == where[props["v"]]
        for lon, lat in coords[1:-1]:
            osm_id = min(range(1, 37), key=lambda i: math.dist(grid6_lonlat(i), (lon, lat)))
            assert (lon, lat) == pytest.approx(grid6_lonlat(osm_id), abs=2e-7)
        e = world.graph.edge_ids([props["u"]], [props["v"]])[0]
        assert props["length_m"] == pytest.approx(world.graph.length_m[e], abs=1e-3)
    # Properties are flat scalars, as kepler.gl and QGIS read them.
    assert all(not isinstance(v, dict | list) for f in doc["features"]
               for v in f["properties"].values())
    ids = [f["id"] for f in doc["features"]]
    assert len(set(ids)) == len(ids)  # unique feature ids: GDAL keeps them


def test_map_geojson_with_a_belief_carries_the_learned_set(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    from dronerange.belief import save_belief
    from dronerange.configuration import Configuration
    from dronerange.evaluation import frontier_set, learned_reachable
    from dronerange.sim import SimulationSettings, simulate

    spec = "grid:n=6,seed=2"
    world = load_world(spec)
    result = simulate(world, SimulationSettings(requests=60, seed=1, eval_every=60))
    belief_file = tmp_path / "belief.npz"
    save_belief(result.belief, belief_file, map_fingerprint=world.fingerprint, spec=world.spec)
    out = tmp_path / "grid.geojson"
    code, _, err = cli(capsys, monkeypatch, "map", "--map", spec, "--load-belief",
                           str(belief_file), "--wind-speed", "3", "--phi", "0.9",
                           "--geojson", str(out))
    assert code == 0, err
    doc = json.loads(out.read_text())
    nodes, edges = split(doc)
    config = Configuration(0.0, 3.0, 0.0)
    learned = learned_reachable(world, result.belief, config, 0.9)
    frontier = frontier_set(world, learned)
    props = [f["properties"] for f in sorted(nodes, key=lambda f: f["properties"]["id"])]
    assert [p["learned_reachable"] for p in props] == learned.tolist()
    assert [p["frontier"] for p in props] == frontier.tolist()
    for p in props:
        assert 0.0 <= p["probability"] <= 1.0
        assert p["learned_reachable"] == (p["probability"] >= 0.9 and not p["base"])
    assert props[world.graph.base]["probability"] == 1.0
    flown = {tuple(sorted((int(world.graph.tail[e]), int(world.graph.head[e]))))
             for e in np.flatnonzero(result.belief.flown)}
    assert {(f["properties"]["u"], f["properties"]["v"]) for f in edges
            if f["properties"]["flown"]} == flown
    # A generated map has no place on Earth: local metres, and a crs that says so.
    assert "metres" in doc["crs"]["properties"]["name"]
    xy = {(float(world.graph.x[i]), float(world.graph.y[i])) for i in range(world.graph.n_nodes)}
    assert {tuple(f["geometry"]["coordinates"]) for f in nodes} == xy


def test_gdal_reads_the_crs_of_both_kinds(tmp_path: Path) -> None:
    """GDAL's GeoJSON driver is what QGIS opens files with (pyogrio bundles it)."""
    gpd = pytest.importorskip("geopandas")
    pytest.importorskip("pyogrio")
    from dronerange.configuration import Configuration
    from dronerange.geo import reachability_geojson, write_geojson

    config = Configuration(0.2, 2.0, 45.0)
    osm_file = write_geojson(reachability_geojson(load_world(f"osm:path={GRID6}"), config),
                             tmp_path / "osm.geojson")
    frame = gpd.read_file(osm_file)
    assert frame.crs.to_epsg() == 4326
    assert set(frame.geom_type) == {"Point", "LineString"}
    grid_file = write_geojson(reachability_geojson(load_world("grid:n=4"), config),
                              tmp_path / "grid.geojson")
    local = gpd.read_file(grid_file)
    assert local.crs is not None and local.crs.to_epsg() is None  # not read as WGS84
    assert local.crs.axis_info[0].unit_name == "metre"
    with pytest.raises(Exception, match=r"must end in \.geojson"):
        write_geojson({}, tmp_path / "x.txt")


def test_from_networkx_takes_lengths_from_the_graph_and_headings_from_coordinates() -> None:
    nx = pytest.importorskip("networkx")
    # An osmnx-like graph in lon/lat: a 4 x 3 lattice of ~100 m around 48 N, 9 E, one-way
    # edges (east and north) whose lengths are 1.5 x the straight line.
    g = nx.MultiDiGraph(crs="epsg:4326")
    for row in range(3):
        for col in range(4):
            lat, lon = make_fixtures.offset(100.0 * row, 100.0 * col)
            g.add_node(10 * row + col + 1, x=lon, y=lat)
    for row in range(3):
        for col in range(4):
            here = 10 * row + col + 1
            if col < 3:
                g.add_edge(here, here + 1, length=150.0)
            if row < 2:
                g.add_edge(here, here + 10, length=150.0)
    from dronerange import geo

    world = geo.from_networkx(g, seed=4)
    graph = world.graph
    assert graph.crs == UTM32 and graph.n_nodes == 12
    assert graph.n_edges == 2 * g.number_of_edges()  # every street both ways
    np.testing.assert_array_equal(graph.length_m, 150.0)
    assert graph.osm_id is not None
    for e in range(graph.n_edges):
        a, b = int(graph.osm_id[graph.tail[e]]), int(graph.osm_id[graph.head[e]])
        want = {1: 90.0, -1: 270.0, 10: 0.0, -10: 180.0}[b - a]
        off = (graph.heading_deg[e] - want + 180.0) % 360.0 - 180.0
        assert abs(off) < 0.5  # UTM grid north is within a degree of true north here
    assert_lonlat_round_trip_of(world)
    assert world.spec.startswith("networkx:") and world.budget_j > 0
    # And back: the round trip keeps every array, the budget and the crs.
    again = geo.from_networkx(geo.to_networkx(world), seed=4)
    for name in ("x", "y", "tail", "head", "length_m", "osm_id"):
        np.testing.assert_array_equal(getattr(again.graph, name), getattr(graph, name))
    assert again.budget_j == world.budget_j and again.graph.crs == graph.crs


def assert_lonlat_round_trip_of(world: Any) -> None:
    coords = node_lonlat(world.graph)
    assert coords is not None and world.graph.osm_id is not None
    for lon, lat, osm_id in zip(*coords, world.graph.osm_id, strict=True):
        row, col = divmod(int(osm_id) - 1, 10)
        want_lat, want_lon = make_fixtures.offset(100.0 * row, 100.0 * col)
        assert (lon, lat) == pytest.approx((want_lon, want_lat), abs=1e-8)


def test_to_networkx_and_to_geodataframes_of_a_generated_map() -> None:
    pytest.importorskip("geopandas")
    from dronerange import geo

    world = load_world("grid:n=4,spacing=50")
    g = world.graph
    nxg = geo.to_networkx(world)
    assert nxg.graph["crs"] == geo.LOCAL_PROJECTED_CRS and nxg.number_of_edges() == g.n_edges
    assert all(d["length"] == pytest.approx(50.0) for _, _, d in nxg.edges(data=True))
    same = geo.from_networkx(nxg)  # the local frame: local metres kept as they are
    np.testing.assert_array_equal(same.graph.x, g.x)
    assert same.graph.crs is None and same.graph.n_edges == g.n_edges
    nodes, edges = geo.to_geodataframes(world)
    assert len(nodes) == g.n_nodes and len(edges) == g.n_edges
    assert nodes.crs is not None and nodes.crs.is_projected and nodes.crs.to_epsg() is None
    assert int(nodes["base"].sum()) == 1 and bool(nodes.loc[g.base, "base"])
    np.testing.assert_allclose(edges.geometry.length, g.length_m)  # straight 50 m lines
    assert edges.index.names == ["u", "v", "key"]
    assert edges.index.get_level_values("u").tolist() == g.tail.tolist()
    osm_nodes, _ = geo.to_geodataframes(load_world(f"osm:path={GRID6}"))
    assert osm_nodes.crs.to_epsg() == 32632
    lon_lat = osm_nodes.to_crs(4326)
    assert lon_lat.geometry.x.between(8.99, 9.01).all()


def test_a_city_extract_exports_inside_its_bounding_box(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """The shared Berlin extract: every exported point inside the bounding box of its nodes."""
    from shapely.geometry import box, shape

    try:
        folder = osm.resolve_data_dir()
    except osm.MapDataError:
        pytest.skip("shared data folder ../shared/data is absent")
    extract = folder / "osm" / osm.CITIES["berlin"].file
    if not extract.exists():
        pytest.skip(f"{extract} is absent")
    area = box(*osm_bounds(extract)).buffer(1e-7)  # coordinates are rounded to 1e-7 deg
    out = tmp_path / "berlin.geojson"
    code, _, err = cli(capsys, monkeypatch, "--data-dir", str(folder), "reachable",
                           "--map", "city:berlin", "--wind-speed", "4", "--geojson", str(out))
    assert code == 0, err
    doc = json.loads(out.read_text())
    nodes, edges = split(doc)
    assert len(nodes) == load_world("city:berlin").graph.n_nodes > 10
    for feature in nodes + edges:
        assert area.contains(shape(feature["geometry"])), feature["properties"]
    # RFC 7946: the bbox covers every coordinate, the streets' shapes included.
    every = [p for f in nodes for p in [f["geometry"]["coordinates"]]] + [
        p for f in edges for p in f["geometry"]["coordinates"]]
    lon, lat = zip(*every, strict=True)
    assert doc["bbox"] == [min(lon), min(lat), max(lon), max(lat)]


def test_reachable_and_map_write_the_same_geojson_given_a_belief(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    from dronerange.belief import save_belief
    from dronerange.sim import SimulationSettings, simulate

    spec = "grid:n=5,seed=8"
    world = load_world(spec)
    result = simulate(world, SimulationSettings(requests=40, seed=2))
    belief_file = tmp_path / "b.npz"
    save_belief(result.belief, belief_file, map_fingerprint=world.fingerprint, spec=world.spec)
    docs = []
    for command in ("reachable", "map"):
        out = tmp_path / f"{command}.geojson"
        code, _, err = cli(capsys, monkeypatch, command, "--map", spec, "--load-belief",
                               str(belief_file), "--phi", "0.8", "--payload-kg", "0.2",
                               "--geojson", str(out))
        assert code == 0, err
        docs.append(json.loads(out.read_text()))
    assert docs[0]["features"] == docs[1]["features"]
    nodes, _ = split(docs[0])
    assert any(f["properties"]["learned_reachable"] for f in nodes)
    assert all(f["properties"]["probability"] is not None for f in nodes)
