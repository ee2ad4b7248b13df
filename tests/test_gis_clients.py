"""osmnx, geopandas and pyogrio, nobody's code here, run on the project's own output (issue 23).

osmnx: stats, plot, nearest nodes, routing, graph_from_gdfs and a GraphML round trip on
``geo.to_networkx`` / ``geo.to_geodataframes``, for a generated map and an OSM one; and the
docs' own example (``geo.from_networkx`` on sydney_cbd.graphml). geopandas with pyogrio:
the GeoJSON split by ``kind`` and the GeoPackage's two layers, with their column types.
"""

from __future__ import annotations

import itertools
import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from _helpers import cli
from dronerange import geo, osm
from dronerange.configuration import Configuration
from dronerange.errors import MapDataError, MapDataWarning
from dronerange.maps import World, load_world

ox = pytest.importorskip("osmnx")
gpd = pytest.importorskip("geopandas")
pyogrio = pytest.importorskip("pyogrio")

FIXTURES = Path(__file__).parent / "fixtures" / "osm"
GRID6 = FIXTURES / "grid6.osm"
SPECS = ["grid:n=4,spacing=50", f"osm:path={GRID6}"]


@pytest.fixture(autouse=True)
def _private_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(osm.CACHE_DIR_ENV, str(tmp_path / "cache"))


def same_world(a: World, b: World) -> None:
    for name in ("x", "y", "tail", "head", "length_m", "shape_ptr", "shape_xy", "osm_id"):
        left, right = getattr(a.graph, name), getattr(b.graph, name)
        assert (left is None) == (right is None), name
        if left is not None:
            np.testing.assert_allclose(left, right, rtol=0, atol=1e-6, err_msg=name)
    assert a.graph.crs == b.graph.crs and a.budget_j == pytest.approx(b.budget_j)


# --- osmnx ----------------------------------------------------------------------------------


def test_osmnx_basic_stats_by_hand_on_a_grid() -> None:
    world = load_world("grid:n=4,spacing=50")
    stats = ox.stats.basic_stats(geo.to_networkx(world))
    # 16 nodes; 24 streets of 50 m, each flown both ways; corners meet 2 streets, the
    # other border nodes 3, the four inner ones 4.
    assert stats["n"] == 16 and stats["m"] == 48
    assert stats["street_length_total"] == pytest.approx(24 * 50.0)
    assert stats["streets_per_node_avg"] == pytest.approx((4 * 2 + 8 * 3 + 4 * 4) / 16)
    assert stats["streets_per_node_counts"] == {0: 0, 1: 0, 2: 4, 3: 8, 4: 4}


@pytest.mark.parametrize("spec", SPECS)
def test_osmnx_stats_plot_nearest_and_route(spec: str, tmp_path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from scipy.sparse.csgraph import dijkstra

    world = load_world(spec)
    g = world.graph
    nxg = geo.to_networkx(world)
    assert nxg.is_multigraph() and nxg.is_directed()
    assert ox.projection.is_projected(nxg.graph["crs"])
    stats = ox.stats.basic_stats(nxg)
    assert stats["n"] == g.n_nodes and stats["m"] == g.n_edges
    # plot_graph draws every edge as its own line, shapes included.
    _fig, ax = ox.plot_graph(nxg, show=False, close=False, save=True,
                            filepath=str(tmp_path / "g.png"))
    drawn = [seg for coll in ax.collections if hasattr(coll, "get_segments")
             for seg in coll.get_segments()]
    assert len(drawn) == g.n_edges
    lengths = sorted(float(np.hypot(*np.diff(s, axis=0).T).sum()) for s in drawn)
    np.testing.assert_allclose(lengths, sorted(geo.line_lengths(g)), rtol=1e-9)
    assert (tmp_path / "g.png").stat().st_size > 0
    # nearest_nodes against brute force, at random points over the map.
    rng = np.random.default_rng(7)
    px = rng.uniform(g.x.min(), g.x.max(), 25)
    py = rng.uniform(g.y.min(), g.y.max(), 25)
    want = [int(np.argmin(np.hypot(g.x - a, g.y - b))) for a, b in zip(px, py, strict=True)]
    assert list(ox.distance.nearest_nodes(nxg, X=px, Y=py)) == want
    # Routing by length against scipy's Dijkstra on the flight graph.
    dist = dijkstra(g.csr(), indices=[g.base])[0]
    for target in (0, g.n_nodes - 1, int(np.argmax(dist))):
        route = ox.routing.shortest_path(nxg, g.base, target, weight="length")
        assert route[0] == g.base and route[-1] == target
        got = sum(g.length_m[g.edge_ids([a], [b])[0]] for a, b in itertools.pairwise(route))
        assert got == pytest.approx(dist[target])


@pytest.mark.parametrize("spec", SPECS)
def test_graph_from_gdfs_and_graphml_round_trip(spec: str, tmp_path: Path) -> None:
    world = load_world(spec)
    nodes, edges = geo.to_geodataframes(world)
    assert nodes.index.name == "id" and edges.index.names == ["u", "v", "key"]
    assert {"x", "y", "street_count", "geometry"} <= set(nodes.columns)
    assert {"length", "geometry"} <= set(edges.columns) and "length_m" not in edges.columns
    rebuilt = ox.convert.graph_from_gdfs(nodes, edges)
    assert rebuilt.number_of_nodes() == world.graph.n_nodes
    assert rebuilt.number_of_edges() == world.graph.n_edges
    same_world(geo.from_networkx(rebuilt, seed=world.seed), world)
    # osmnx's own GraphML writer and reader, then back into a World.
    path = tmp_path / "world.graphml"
    ox.io.save_graphml(geo.to_networkx(world), filepath=path)
    loaded = ox.io.load_graphml(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # our own frame: nothing to warn about
        again = geo.from_networkx(loaded, seed=world.seed)
    same_world(again, world)
    assert ox.stats.basic_stats(loaded)["n"] == world.graph.n_nodes


def test_shapes_reach_osmnx_as_geometry(tmp_path: Path) -> None:
    """grid6's corners fold into their roads: those edges carry an L-shaped geometry."""
    world = load_world(f"osm:path={GRID6}")
    g = world.graph
    nxg = geo.to_networkx(world)
    bent = [(u, v, d) for u, v, d in nxg.edges(data=True) if "geometry" in d]
    assert g.shape_ptr is not None and len(bent) == int((np.diff(g.shape_ptr) > 0).sum()) > 0
    for _, _, d in bent:
        assert d["geometry"].length == pytest.approx(d["length"], rel=0.01)
    _nodes, edges = geo.to_geodataframes(world)
    np.testing.assert_allclose(edges.geometry.length, g.length_m, rtol=0.01)


def test_from_networkx_refuses_an_unreadable_crs_in_one_line() -> None:
    import networkx as nx

    graph = nx.MultiDiGraph(crs="not a crs at all")
    for i in range(12):
        graph.add_node(i, x=100.0 * (i % 4), y=100.0 * (i // 4))
    graph.add_edge(0, 1)
    with pytest.raises(MapDataError, match="cannot place its x/y") as info:
        geo.from_networkx(graph)
    assert "\n" not in str(info.value)


def test_the_docs_example_warns_and_flies_the_right_headings() -> None:
    """docs/geo.md: sydney_cbd.graphml declares EPSG:27700, a frame 164 deg off north there."""
    try:
        folder = osm.resolve_data_dir()
    except MapDataError:
        pytest.skip("the shared data folder ../shared/data is absent")
    path = folder / "osm" / "sydney_cbd.graphml"
    if not path.is_file():
        pytest.skip(f"{path} is absent (the shared OSM extracts)")
    with pytest.warns(MapDataWarning, match="EPSG:27700 is no local frame") as record:
        world = geo.from_networkx(ox.load_graphml(path), seed=1)
    assert len(record) == 1 and "\n" not in str(record[0].message)
    city = load_world("city:sydney").graph
    g = world.graph
    assert g.crs == city.crs == "EPSG:32756"
    assert g.osm_id is not None and city.osm_id is not None
    heading = {(int(city.osm_id[t]), int(city.osm_id[h])): d
               for t, h, d in zip(city.tail, city.head, city.heading_deg, strict=True)}
    off = [abs((d - heading[key] + 180.0) % 360.0 - 180.0)
           for t, h, d in zip(g.tail, g.head, g.heading_deg, strict=True)
           if (key := (int(g.osm_id[t]), int(g.osm_id[h]))) in heading]
    assert len(off) > 500 and max(off) < 1e-6


# --- geopandas with pyogrio -----------------------------------------------------------------


def geojson_of(tmp_path: Path, spec: str, belief: Any = None) -> Path:
    doc = geo.reachability_geojson(load_world(spec), Configuration(0.3, 4.0, 120.0),
                                   belief=belief)
    return geo.write_geojson(doc, tmp_path / "map.geojson")


def test_the_geojson_splits_by_kind_with_booleans_as_booleans(tmp_path: Path) -> None:
    path = geojson_of(tmp_path, f"osm:path={GRID6}")
    nodes = gpd.read_file(path, engine="pyogrio", where="kind = 'node'")
    streets = gpd.read_file(path, engine="pyogrio", where="kind = 'edge'")
    assert set(nodes.geom_type) == {"Point"} and set(streets.geom_type) == {"LineString"}
    assert nodes["base"].dtype == bool and nodes["truly_reachable"].dtype == bool
    assert streets["two_way"].dtype == bool and streets["truly_reachable"].dtype == bool
    # Each half writes to a Shapefile, which holds one geometry type a file.
    for name, frame in (("nodes", nodes), ("streets", streets)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Shapefile truncates names past 10 letters
            frame.dropna(axis=1, how="all").to_file(tmp_path / f"{name}.shp",
                                                    engine="pyogrio")
        assert len(gpd.read_file(tmp_path / f"{name}.shp")) == len(frame)


@pytest.mark.parametrize("spec", SPECS)
def test_the_geopackage_has_two_typed_layers(spec: str, tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "map.gpkg"
    code, stdout, err = cli(capsys, monkeypatch, "reachable", "--map", spec, "--payload-kg",
                            "0.3", "--wind-speed", "4", "--wind-direction-deg", "120",
                            "--gpkg", str(out), "--geojson", str(tmp_path / "map.geojson"))
    assert code == 0, err
    assert f"wrote {out}" in stdout
    layers = {name: kind for name, kind in pyogrio.list_layers(out)}
    assert layers == {"nodes": "Point", "streets": "LineString"}
    nodes = gpd.read_file(out, layer="nodes", engine="pyogrio")
    streets = gpd.read_file(out, layer="streets", engine="pyogrio")
    for frame, column in ((nodes, "base"), (nodes, "truly_reachable"),
                          (streets, "two_way"), (streets, "truly_reachable")):
        assert frame[column].dtype == bool, column
    assert nodes["id"].dtype.kind == "i" and streets["u"].dtype.kind == "i"
    assert "learned_reachable" not in nodes.columns  # no belief: not written empty
    # The same features as the GeoJSON, value for value.
    doc = json.loads((tmp_path / "map.geojson").read_text())
    want = {f["properties"]["id"]: f for f in doc["features"]
            if f["properties"]["kind"] == "node"}
    for row in nodes.itertuples():
        props = want[row.id]["properties"]
        assert row.base == props["base"] and row.truly_reachable == props["truly_reachable"]
        assert (row.geometry.x, row.geometry.y) == pytest.approx(
            tuple(want[row.id]["geometry"]["coordinates"]), abs=1e-6)
    lines = {f["properties"]["id"]: f["geometry"]["coordinates"] for f in doc["features"]
             if f["properties"]["kind"] == "edge"}
    assert sorted(streets["id"]) == sorted(lines)
    for row in streets.itertuples():
        np.testing.assert_allclose(np.asarray(row.geometry.coords), lines[row.id], atol=1e-6)
    world = load_world(spec)
    if world.graph.crs:
        assert nodes.crs.to_epsg() == 4326
        metres = streets.to_crs(world.graph.crs).geometry.length.to_numpy()
        np.testing.assert_allclose(metres, world.graph.length_m[streets["id"]], rtol=0.01)
    else:
        assert nodes.crs is not None and nodes.crs.to_epsg() is None
        assert nodes.crs.axis_info[0].unit_name == "metre"


def test_the_geopackage_carries_a_belief_and_refuses_other_suffixes(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    from dronerange.sim import SimulationSettings, simulate

    world = load_world("grid:n=5,seed=8")
    belief = simulate(world, SimulationSettings(requests=40, seed=2)).belief
    out = geo.write_gpkg(world, Configuration(0.2, 0.0, 0.0), tmp_path / "b.gpkg",
                         belief=belief, phi=0.8)
    nodes = gpd.read_file(out, layer="nodes", engine="pyogrio")
    assert nodes["learned_reachable"].dtype == bool and nodes["frontier"].dtype == bool
    streets = gpd.read_file(out, layer="streets", engine="pyogrio")
    assert streets["flown"].dtype == bool and streets["flown"].any()
    code, _, err = cli(capsys, monkeypatch, "map", "--map", "grid:n=4", "--gpkg",
                       str(tmp_path / "x.shp"))
    assert code == 2 and "--gpkg" in err and ".gpkg" in err
