"""OSM loaders: exact expectations on hand-made fixtures, every shared extract, bad input.

The fixtures (tests/fixtures/osm/make_fixtures.py documents them) sit on the
central meridian of UTM zone 32, so projected headings equal true bearings to
well under 0.01 degrees. Expected lengths are great-circle sums computed here
with a haversine written independently of osmnx.
"""

from __future__ import annotations

import bz2
import gzip
import importlib.util
import itertools
import json
import logging
import math
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("osmnx")
pytest.importorskip("osmium")

from dronerange import osm
from dronerange.errors import MapDataError, MapSpecError
from dronerange.graph import Graph
from dronerange.maps import load_world, normalise_spec, parse_spec

FIXTURES = Path(__file__).parent / "fixtures" / "osm"
TOWN = FIXTURES / "town.osm"
GRID6 = FIXTURES / "grid6.osm"
TINY = FIXTURES / "tiny.osm"
EARTH_RADIUS_M = 6_371_009.0  # the mean radius osmnx uses for great-circle lengths

_spec = importlib.util.spec_from_file_location("make_fixtures", FIXTURES / "make_fixtures.py")
assert _spec is not None and _spec.loader is not None
make_fixtures = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(make_fixtures)


def shared_osm_dir() -> Path | None:
    try:
        folder = osm.resolve_data_dir()
    except MapDataError:
        return None
    return folder / "osm" if (folder / "osm").is_dir() else folder


SHARED = shared_osm_dir()
SHARED_FILES = sorted(p.name for p in SHARED.iterdir()
                      if p.name.endswith((".osm", ".pbf", ".graphml"))) if SHARED else []



@pytest.fixture(scope="session")
def session_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("osm-cache")


@pytest.fixture(autouse=True)
def _private_cache(session_cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Never touch the user's cache: one cache folder per test session."""
    monkeypatch.setenv(osm.CACHE_DIR_ENV, str(session_cache))


# --- the town fixture ----------------------------------------------------------------------------

TOWN_POSITIONS = {  # OSM id -> (north, east) metres from the fixture origin
    **{r * 4 + c + 1: (100.0 * r, 100.0 * c) for r in range(3) for c in range(4)},
    201: (30.0, 340.0), 202: (0.0, 380.0), 301: (140.0, 50.0),
    401: (200.0, -60.0), 402: (260.0, -60.0),
}


def latlon(node: int) -> tuple[float, float]:
    """Where the fixture put ``node``, at OSM's precision (1e-7 degrees)."""
    lat, lon = make_fixtures.offset(*TOWN_POSITIONS[node])
    return round(lat, 7), round(lon, 7)


def haversine(a: tuple[float, float], b: tuple[float, float]) -> float:
    lat1, lon1, lat2, lon2 = map(math.radians, (*a, *b))
    h = (math.sin((lat2 - lat1) / 2) ** 2
         + math.cos(lat1) * math.cos(lat2) * math.sin((lon2 - lon1) / 2) ** 2)
    return 2 * EARTH_RADIUS_M * math.asin(math.sqrt(h))


def road_length(*nodes: int) -> float:
    return sum(haversine(latlon(u), latlon(v)) for u, v in itertools.pairwise(nodes))


WGS84_A, WGS84_E2 = 6_378_137.0, 0.006_694_379_990_14


def local_metres(u: int, v: int) -> tuple[float, float]:
    """East and north metres from ``u`` to ``v`` on the WGS84 ellipsoid (local flat frame).

    Positions are projected on the ellipsoid (UTM), lengths are osmnx's spherical
    great-circle sums: the two differ by ~0.3% east-west at 48 N.
    """
    (lat1, lon1), (lat2, lon2) = latlon(u), latlon(v)
    phi = math.radians((lat1 + lat2) / 2)
    w = 1 - WGS84_E2 * math.sin(phi) ** 2
    meridian = WGS84_A * (1 - WGS84_E2) / w**1.5
    normal = WGS84_A / math.sqrt(w)
    return (math.radians(lon2 - lon1) * normal * math.cos(phi),
            math.radians(lat2 - lat1) * meridian)


def bearing(u: int, v: int) -> float:
    """Bearing from ``u`` to ``v``, degrees clockwise from north."""
    east, north = local_metres(u, v)
    return math.degrees(math.atan2(east, north)) % 360.0


def by_osm(graph: Graph) -> dict[tuple[int, int], int]:
    assert graph.osm_id is not None
    return {(int(graph.osm_id[t]), int(graph.osm_id[h])): e
            for e, (t, h) in enumerate(zip(graph.tail, graph.head, strict=True))}


def town(**options: object) -> Graph:
    return osm.load_file(TOWN, use_cache=False, **options)  # type: ignore[arg-type]


def test_town_both_directions_by_default() -> None:
    g = town()
    # Corners 1 and 12 have two neighbours: simplification folds them into their roads.
    # 202 (the spur's end) is kept because drones ignore its one-way tag.
    assert g.osm_id is not None
    assert sorted(g.osm_id.tolist()) == [2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 202]
    assert (g.n_nodes, g.n_edges) == (11, 32)
    assert g.report.self_loops == 2  # the loop at node 9, both directions
    assert g.report.parallel_edges == 2  # the bent 5-301-6 way beside 5-6, both directions
    assert (g.report.dropped_nodes, g.report.dropped_edges) == (0, 0)
    edges = by_osm(g)
    assert all((v, u) in edges for u, v in edges)
    assert (9, 10) in edges and (10, 9) in edges  # the one-way top row, flown both ways
    assert list(range(g.n_nodes)) == sorted(set(g.tail.tolist()))  # ids are 0..n-1


def expected_town_edge(u: int, v: int) -> tuple[float, float]:
    """Road length and straight tail-to-head bearing of the town edge ``u -> v``."""
    via = {frozenset((2, 5)): (2, 1, 5), frozenset((8, 11)): (8, 12, 11),
           frozenset((4, 202)): (4, 201, 202)}.get(frozenset((u, v)))
    if via is None:
        return road_length(u, v), bearing(u, v)
    path = via if via[0] == u else via[::-1]
    return road_length(*path), bearing(u, v)


def test_town_lengths_are_road_lengths_and_headings_are_tail_to_head_bearings() -> None:
    g = town()
    for (u, v), e in by_osm(g).items():
        length, heading = expected_town_edge(u, v)
        assert g.length_m[e] == pytest.approx(length, rel=1e-9), (u, v)
        diff = (g.heading_deg[e] - heading + 180.0) % 360.0 - 180.0
        assert abs(diff) < 0.01, (u, v, g.heading_deg[e], heading)
    edges = by_osm(g)
    # The folded corner: a 200 m road, flown as the straight diagonal (south-east).
    assert g.length_m[edges[(5, 2)]] == pytest.approx(200.0, abs=0.1)
    assert g.heading_deg[edges[(5, 2)]] == pytest.approx(135.0, abs=0.2)
    # The bent spur 4-201-202: 2 x 50 m of road, due east tail to head.
    assert g.length_m[edges[(4, 202)]] == pytest.approx(100.0, abs=0.05)
    assert g.heading_deg[edges[(4, 202)]] == pytest.approx(90.0, abs=0.01)
    # Parallel edges merged keeping the shortest: the straight 100 m, not the bent 128 m.
    assert g.length_m[edges[(5, 6)]] == pytest.approx(road_length(5, 6), rel=1e-9)
    assert road_length(5, 301, 6) > 120.0


def test_town_positions_are_metres_with_the_base_nearest_the_centre() -> None:
    g = town()
    assert g.osm_id is not None
    ids = g.osm_id.tolist()
    p2, p3 = ids.index(2), ids.index(3)
    east, north = local_metres(2, 3)
    utm_scale = 0.9996  # UTM's scale on its central meridian
    assert g.x[p3] - g.x[p2] == pytest.approx(east * utm_scale, abs=0.01)
    assert g.y[p3] - g.y[p2] == pytest.approx(north * utm_scale, abs=0.01)
    cx, cy = (g.x.min() + g.x.max()) / 2, (g.y.min() + g.y.max()) / 2
    d = np.hypot(g.x - cx, g.y - cy)
    assert d[g.base] == d.min()


def test_oneway_respect_keeps_one_way_streets_and_prunes_the_dead_end() -> None:
    g = town(oneway="respect")
    edges = by_osm(g)
    assert g.osm_id is not None
    assert 202 not in g.osm_id.tolist()  # reachable, but no way back: outside the SCC
    assert (g.report.dropped_nodes, g.report.dropped_edges) == (1, 1)
    # Node 12 now joins a one-way and a two-way road, so simplification keeps it.
    assert sorted(g.osm_id.tolist()) == list(range(2, 13))
    assert (9, 10) in edges and (10, 9) not in edges
    assert (11, 12) in edges and (12, 11) not in edges
    assert g.n_edges == 29


def test_network_types_follow_osmnx_filters() -> None:
    walk = town(network="walk")
    assert walk.osm_id is not None
    assert 1 in walk.osm_id.tolist()  # the footway makes corner 1 a junction
    assert (1, 6) in by_osm(walk)
    assert (walk.n_nodes, walk.n_edges) == (12, 36)
    for g in (town(), walk, town(network="all")):
        assert g.osm_id is not None
        assert not set(g.osm_id.tolist()) & {501, 502, 503, 504}  # building outline
    assert osm.way_passes({"highway": "service", "service": "driveway"}, "drive") is False
    assert osm.way_passes({"highway": "primary", "access": "private"}, "drive") is False
    assert osm.way_passes({"highway": "primary", "access": "private"}, "all") is True
    assert osm.way_passes({"highway": "cycleway"}, "bike") is True
    assert osm.way_passes({"building": "yes"}, "all") is False


def test_no_simplification_keeps_every_osm_node() -> None:
    g = town(simplify=False)
    assert g.osm_id is not None
    assert {1, 12, 201, 301, 401, 402}.issubset(set(g.osm_id.tolist()))
    assert g.report.self_loops == 0 and g.report.parallel_edges == 0


# --- formats agree -------------------------------------------------------------------------------


def same_graph(a: Graph, b: Graph, *, atol: float = 1e-6) -> None:
    """The same nodes (by OSM id, positions within ``atol``) and the same edges."""
    assert a.osm_id is not None and b.osm_id is not None
    assert sorted(a.osm_id.tolist()) == sorted(b.osm_id.tolist())
    ia, ib = np.argsort(a.osm_id), np.argsort(b.osm_id)
    np.testing.assert_allclose(a.x[ia], b.x[ib], atol=atol)
    np.testing.assert_allclose(a.y[ia], b.y[ib], atol=atol)
    ea, eb = by_osm(a), by_osm(b)
    assert sorted(ea) == sorted(eb)
    for pair, e in ea.items():
        assert a.length_m[e] == pytest.approx(b.length_m[eb[pair]], rel=1e-6)


def test_compressed_xml_pbf_and_graphml_give_the_same_graph(tmp_path: Path) -> None:
    import osmium
    import osmnx as ox

    reference = town()
    raw = TOWN.read_bytes()
    (tmp_path / "town.osm.gz").write_bytes(gzip.compress(raw))
    (tmp_path / "town.osm.bz2").write_bytes(bz2.compress(raw))
    with osmium.SimpleWriter(str(tmp_path / "town.osm.pbf")) as writer:
        for obj in osmium.FileProcessor(str(TOWN)):
            writer.add(obj)
    for name in ("town.osm.gz", "town.osm.bz2", "town.osm.pbf"):
        same_graph(osm.load_file(tmp_path / name, use_cache=False), reference)

    # OSMnx GraphML of the same drive network, unprojected and projected.
    nxg = ox.simplify_graph(osm._readers._read_osm(TOWN, "drive", respect_oneway=False))
    ox.save_graphml(nxg, tmp_path / "town.graphml")
    ox.save_graphml(ox.project_graph(nxg), tmp_path / "town_utm.graphml")
    same_graph(osm.load_file(tmp_path / "town.graphml", use_cache=False), reference)
    same_graph(osm.load_file(tmp_path / "town_utm.graphml", use_cache=False), reference,
               atol=1e-3)


# --- crop ----------------------------------------------------------------------------------------


def grid6_id(row: int, col: int) -> int:
    return row * 6 + col + 1


def test_crop_keeps_the_square_around_the_data_centre() -> None:
    g = osm.load_file(GRID6, crop_m=350.0, simplify=False, use_cache=False)
    assert g.osm_id is not None
    inner = sorted(grid6_id(r, c) for r in range(1, 5) for c in range(1, 5))
    assert sorted(g.osm_id.tolist()) == inner
    assert (g.n_nodes, g.n_edges) == (16, 48)
    assert g.x.max() - g.x.min() == pytest.approx(300.0, rel=0.005)  # ellipsoid
    # Simplified, the crop's own corners fold into their roads.
    simplified = osm.load_file(GRID6, crop_m=350.0, use_cache=False)
    assert (simplified.n_nodes, simplified.n_edges) == (12, 40)


def test_crop_around_a_given_centre() -> None:
    centre = make_fixtures.offset(100.0, 100.0)  # node (1, 1)
    g = osm.load_file(GRID6, crop_m=450.0, centre=centre, simplify=False, use_cache=False)
    assert g.osm_id is not None
    assert sorted(g.osm_id.tolist()) == sorted(grid6_id(r, c) for r in range(4)
                                               for c in range(4))


def test_crop_larger_than_the_extract_is_skipped_with_a_note(
        caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.WARNING, logger="dronerange.osm"):
        g = osm.load_file(GRID6, crop_m=2000.0, simplify=False, use_cache=False)
    assert g.n_nodes == 36
    assert "crop skipped" in caplog.text and "grid6.osm" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="dronerange.osm"):
        assert osm.load_file(GRID6, crop_m=0.0, simplify=False, use_cache=False).n_nodes == 36
    assert "crop skipped" not in caplog.text


def one_line_error(exc: pytest.ExceptionInfo[BaseException], *needles: str) -> None:
    text = str(exc.value)
    assert "\n" not in text
    for needle in needles:
        assert needle in text, text


def test_crop_with_no_roads_and_too_few_nodes() -> None:
    with pytest.raises(MapDataError) as exc:
        osm.load_file(GRID6, crop_m=300.0, centre=(48.2, 9.2), use_cache=False)
    one_line_error(exc, "grid6.osm", "no roads inside the 300 m square", "centre=48.2/9.2")
    centre = make_fixtures.offset(100.0, 100.0)
    with pytest.raises(MapDataError) as exc:  # 3 x 3 nodes survive the crop
        osm.load_file(GRID6, crop_m=250.0, centre=centre, simplify=False, use_cache=False)
    one_line_error(exc, "grid6.osm", "only 9 nodes remain")


# --- bad input -----------------------------------------------------------------------------------


def test_missing_file() -> None:
    with pytest.raises(MapDataError) as exc:
        osm.load_file("/no/such/berlin.osm")
    one_line_error(exc, "/no/such/berlin.osm", "not found")
    with pytest.raises(MapDataError) as exc:
        load_world("osm:no_such_extract.osm")
    one_line_error(exc, "no_such_extract.osm", "not found", "looked in")


def test_truncated_and_non_osm_xml(tmp_path: Path) -> None:
    truncated = tmp_path / "truncated.osm"
    truncated.write_bytes(TOWN.read_bytes()[:1500])
    with pytest.raises(MapDataError) as exc:
        osm.load_file(truncated, use_cache=False)
    one_line_error(exc, "truncated.osm", "not a readable OSM file", "XML parsing error")
    html = tmp_path / "page.osm"
    html.write_text("<html><body>not a map</body></html>\n")
    with pytest.raises(MapDataError) as exc:
        osm.load_file(html, use_cache=False)
    one_line_error(exc, "page.osm", "not a readable OSM file", "html")
    wrong = tmp_path / "graph.graphml"
    wrong.write_text("<osm version='0.6'></osm>\n")
    with pytest.raises(MapDataError) as exc:
        osm.load_file(wrong, use_cache=False)
    one_line_error(exc, "graph.graphml", "not a readable OSMnx GraphML file")
    other = tmp_path / "notes.txt"
    other.write_text("hello\n")
    with pytest.raises(MapDataError) as exc:
        osm.load_file(other, use_cache=False)
    one_line_error(exc, "notes.txt", "unknown map file type")


def test_empty_pbf_and_files_without_roads(tmp_path: Path) -> None:
    import osmium

    empty = tmp_path / "empty.osm.pbf"
    osmium.SimpleWriter(str(empty)).close()
    with pytest.raises(MapDataError) as exc:
        osm.load_file(empty, use_cache=False)
    one_line_error(exc, "empty.osm.pbf", "no highway ways")
    footways = tmp_path / "paths.osm"
    footways.write_text(TOWN.read_text().replace('v="residential"', 'v="footway"')
                        .replace('v="living_street"', 'v="footway"'))
    with pytest.raises(MapDataError) as exc:
        osm.load_file(footways, use_cache=False)
    one_line_error(exc, "paths.osm", "no roads of network type 'drive'")


def test_fewer_than_ten_nodes() -> None:
    with pytest.raises(MapDataError) as exc:
        osm.load_file(TINY, use_cache=False)
    one_line_error(exc, "tiny.osm", "only 5 nodes remain", "at least 10")


def test_download_fails_with_one_line_offline_or_returns_a_graph() -> None:
    try:
        graph = load_world("osm:point=52.52/13.40,crop=300").graph
    except MapDataError as exc:
        text = str(exc)
        assert "\n" not in text and "osm:point=52.52/13.40" in text
        assert "osm:path=FILE" in text
    else:  # pragma: no cover - only on a machine with internet access
        assert graph.n_nodes >= 10


def test_spec_errors() -> None:
    with pytest.raises(MapSpecError, match="exactly one of path"):
        load_world(f"osm:path={TOWN},place=Berlin")
    with pytest.raises(MapSpecError, match="exactly one of path"):
        load_world("osm:crop=100")
    with pytest.raises(MapSpecError, match="unknown network type 'roads'"):
        load_world(f"osm:{TOWN},network=roads")
    with pytest.raises(MapSpecError, match="oneway must be"):
        load_world(f"osm:{TOWN},oneway=sometimes")
    with pytest.raises(MapSpecError, match="expected LAT/LON"):
        load_world(f"osm:{TOWN},centre=52.5")
    with pytest.raises(MapSpecError, match="crop must be"):
        load_world(f"osm:{TOWN},crop=-5")
    with pytest.raises(MapSpecError, match="unknown city 'paris'"):
        load_world("city:paris")
    with pytest.raises(MapSpecError, match="crop='big'"):
        load_world("city:berlin,crop=big")


# --- specs, worlds and the cache -----------------------------------------------------------------


def test_osm_spec_shorthand_and_keys() -> None:
    kind, params = parse_spec(f"osm:{TOWN},oneway=respect,seed=4")
    assert kind == "osm" and params["path"] == str(TOWN) and params["seed"] == 4
    assert params["crop"] == osm.DEFAULT_CROP_M and params["network"] == "drive"
    world = load_world(f"osm:{TOWN},oneway=respect")
    assert (world.graph.n_nodes, world.graph.n_edges) == (11, 29)
    assert world.budget_j > 0
    assert load_world(f"osm:path={TOWN}").graph.n_edges == 32


def test_city_spec_does_not_depend_on_the_data_folder(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    before = normalise_spec("city:berlin")
    monkeypatch.setenv(osm.DATA_DIR_ENV, str(tmp_path))
    assert normalise_spec("city:berlin") == before
    assert str(tmp_path) not in before


def test_cache_is_reused_and_keyed_by_content_and_options(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    cache = tmp_path / "cache"
    monkeypatch.setenv(osm.CACHE_DIR_ENV, str(cache))
    data = tmp_path / "data"
    data.mkdir()
    source = data / "town.osm"
    source.write_bytes(TOWN.read_bytes())
    first = osm.load_file(source)
    files = sorted((cache / "osm").glob("*.npz"))
    assert len(files) == 1 and list(data.iterdir()) == [source]  # never next to the input

    def no_parse(*_args: object) -> None:
        raise AssertionError("parsed again despite the cache")

    from dronerange.osm import _pipeline

    monkeypatch.setattr(_pipeline, "_parse", no_parse)
    second = osm.load_file(source)
    same_graph(first, second, atol=0.0)
    assert second.report == first.report and second.base == first.base
    monkeypatch.undo()
    monkeypatch.setenv(osm.CACHE_DIR_ENV, str(cache))
    osm.load_file(source, oneway="respect")
    assert len(list((cache / "osm").glob("*.npz"))) == 2
    source.write_text(source.read_text().replace("residential", "tertiary", 1))
    osm.load_file(source)
    assert len(list((cache / "osm").glob("*.npz"))) == 3
    files[0].write_bytes(b"corrupt")  # a broken cache file is rebuilt, never trusted
    osm.load_file(source, use_cache=True)


# --- presets and the shared extracts -------------------------------------------------------------


def test_city_presets_resolve_and_say_when_they_are_stand_ins(
        caplog: pytest.LogCaptureFixture) -> None:
    folder = shared_osm_dir()
    if folder is None or not (folder / "abu_dhabi_1km.graphml").exists():
        pytest.skip("shared data folder ../shared/data/osm is absent")
    assert osm.city_specs() == [f"city:{name}" for name in osm.CITIES]
    with caplog.at_level(logging.WARNING, logger="dronerange.osm"):
        graph = load_world("city:dubai").graph
    assert graph.n_nodes >= 10
    assert "stand-in" in caplog.text and "Abu Dhabi" in caplog.text


def test_missing_data_folder_and_file_say_where_they_looked(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(osm.DATA_DIR_ENV, str(tmp_path / "nowhere"))
    with pytest.raises(MapDataError) as exc:
        load_world("city:berlin,seed=7")
    one_line_error(exc, str(tmp_path / "nowhere"), "--data-dir", osm.DATA_DIR_ENV)
    assert osm.city_specs() == []
    (tmp_path / "data" / "osm").mkdir(parents=True)
    monkeypatch.setenv(osm.DATA_DIR_ENV, str(tmp_path / "data"))
    with pytest.raises(MapDataError) as exc:
        load_world("city:berlin,seed=8")
    one_line_error(exc, "berlin_mitte.osm not found", str(tmp_path / "data" / "osm"),
                   "--data-dir")
    assert osm.city_specs(tmp_path / "data") == []
    almaty = SHARED / "almaty_1km.graphml" if SHARED is not None else None
    if almaty is not None and almaty.exists():
        (tmp_path / "data" / "osm" / almaty.name).write_bytes(almaty.read_bytes())
        assert osm.city_specs(tmp_path / "data") == ["city:astana"]


@pytest.mark.skipif(SHARED is None, reason="shared data folder ../shared/data/osm is absent")
@pytest.mark.parametrize("name", SHARED_FILES or ["(none)"])
def test_every_shared_extract_loads(name: str) -> None:
    assert SHARED is not None
    g = load_world(f"osm:{SHARED / name}").graph
    check_plausible(g, crop_m=osm.DEFAULT_CROP_M, min_nodes=10)


@pytest.mark.skipif(SHARED is None, reason="shared data folder ../shared/data/osm is absent")
@pytest.mark.parametrize("city", list(osm.CITIES))
def test_every_city_preset_loads(city: str) -> None:
    if city not in [s.partition(":")[2] for s in osm.city_specs()]:
        pytest.skip(f"{osm.CITIES[city].file} is absent from the shared data folder")
    g = load_world(f"city:{city}").graph
    check_plausible(g, crop_m=osm.CITIES[city].crop_m, min_nodes=25)


def check_plausible(g: Graph, *, crop_m: float, min_nodes: int) -> None:
    assert min_nodes <= g.n_nodes <= 20_000
    assert 2.0 <= g.n_edges / g.n_nodes <= 5.0  # streets flown both ways, few junctions
    width, height = g.x.max() - g.x.min(), g.y.max() - g.y.min()
    assert 300.0 <= width <= crop_m * 1.001 and 300.0 <= height <= crop_m * 1.001
    assert g.osm_id is not None and len(np.unique(g.osm_id)) == g.n_nodes
    chord = np.hypot(g.x[g.head] - g.x[g.tail], g.y[g.head] - g.y[g.tail])
    assert np.all(g.length_m >= 0.995 * chord - 0.5)  # a road is never shorter than its chord
    assert np.all(g.length_m > 0) and np.all(g.length_m < 5000)
    assert np.all((g.heading_deg >= 0) & (g.heading_deg < 360))
    assert g.edge_ids(g.head, g.tail).shape == (g.n_edges,)  # every edge has its reverse


def test_simulation_on_a_city() -> None:
    from dronerange.sim import SimulationSettings, simulate

    if SHARED is None or not (SHARED / "abu_dhabi_1km.graphml").exists():
        pytest.skip("shared data folder ../shared/data/osm is absent")
    world = load_world("city:dubai,seed=2")
    settings = SimulationSettings(strategy="frontier", requests=60, seed=1, eval_every=30)
    first = simulate(world, settings)
    again = simulate(world, settings)
    assert len(first.rows) == 60
    assert first.rows.equals(again.rows)
    assert set(first.rows["destination"]) <= set(range(world.graph.n_nodes)) - {
        world.graph.base}
    for key in ("acceptance_rate", "success_rate", "delivery_rate", "recall", "precision"):
        assert 0.0 <= first.summary[key] <= 1.0


def test_reachable_json_on_seoul(monkeypatch: pytest.MonkeyPatch,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    from dronerange import cli

    if SHARED is None or not (SHARED / "seoul_jongno_jung.graphml").exists():
        pytest.skip("shared data folder ../shared/data/osm is absent")
    monkeypatch.setattr(sys, "argv", ["dronerange", "reachable", "--map", "city:seoul",
                                      "--payload-kg", "0.5", "--wind-speed", "5", "--json"])
    try:
        cli.main()
    except SystemExit as exit_info:
        assert exit_info.code in (0, None)
    data = json.loads(capsys.readouterr().out)
    world = load_world("city:seoul")
    assert len(data["nodes"]) == world.graph.n_nodes and len(data["edges"]) == world.graph.n_edges
    assert all("osm_id" in node for node in data["nodes"])
    assert 0 < len(data["reachable"]) < world.graph.n_nodes - 1
    assert data["budget_j"] == pytest.approx(world.budget_j)


def test_cli_reports_bad_map_files_in_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    from dronerange import cli

    bad = tmp_path / "broken.osm"
    bad.write_bytes(TOWN.read_bytes()[:700])
    monkeypatch.setattr(sys, "argv", ["dronerange", "reachable", "--map", f"osm:{bad}"])
    with pytest.raises(SystemExit) as exit_info:
        cli.main()
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "broken.osm" in err[0]


def test_the_experiments_paper_map_set_includes_the_cities() -> None:
    from dronerange.experiments.profiles import map_set

    cities = osm.city_specs()
    if not cities:
        pytest.skip("shared data folder ../shared/data/osm is absent")
    specs, note = map_set("paper")
    assert specs[-len(cities):] == cities
    assert len(specs) == 20 + len(cities)  # the paper's 28 maps when all 8 cities are at hand
    assert f"{len(cities)} OSM cities" in note


def test_the_map_seed_places_buildings_not_roads() -> None:
    if "city:dubai" not in osm.city_specs():
        pytest.skip("abu_dhabi_1km.graphml is absent")
    one, two = load_world("city:dubai,seed=1"), load_world("city:dubai,seed=2")
    same_graph(one.graph, two.graph, atol=0.0)
    assert not np.array_equal(one.shelter, two.shelter)
    assert one.budget_j != two.budget_j


# --- a declared CRS that disagrees with the nodes' lat/lon (issue 14: sydney_cbd.graphml) ---

LADDER_ROWS = 6  # a 2 x 6 ladder: 12 nodes, more than the 10 the cleaner keeps at least
SYDNEY_LATLON = [(-33.8668 - 0.0025 * (i // 2), 151.2034 + 0.003 * (i % 2))
                 for i in range(2 * LADDER_ROWS)]


def write_graphml(path: Path, *, crs: str, xy: list[tuple[float, float]],
                  latlon: list[tuple[float, float]] | None) -> None:
    """An undirected 2 x 6 ladder of residential streets as osmnx 1.x writes GraphML."""
    nodes = []
    for i, (x, y) in enumerate(xy):
        extra = ""
        if latlon is not None:
            extra = (f'<data key="lat">{latlon[i][0]}</data>'
                     f'<data key="lon">{latlon[i][1]}</data>')
        nodes.append(f'<node id="{100 + i}"><data key="y">{y}</data><data key="x">{x}</data>'
                     f'{extra}</node>')
    pairs = [(2 * r, 2 * r + 1) for r in range(LADDER_ROWS)]
    pairs += [(2 * r + c, 2 * r + 2 + c) for r in range(LADDER_ROWS - 1) for c in (0, 1)]
    edges = [f'<edge source="{100 + u}" target="{100 + v}"><data key="osmid">{j}</data>'
             f'<data key="highway">residential</data><data key="oneway">False</data>'
             f'<data key="length">{0.0}</data></edge>' for j, (u, v) in enumerate(pairs)]
    keys = "".join(f'<key attr.name="{n}" attr.type="string" for="{f}" id="{n}"/>'
                   for n, f in [("x", "node"), ("y", "node"), ("lat", "node"), ("lon", "node"),
                                ("osmid", "edge"), ("highway", "edge"), ("oneway", "edge"),
                                ("length", "edge"), ("crs", "graph"), ("simplified", "graph")])
    path.write_text(
        '<?xml version="1.0" encoding="utf-8"?>'
        '<graphml xmlns="http://graphml.graphdrawing.org/xmlns">' + keys
        + f'<graph edgedefault="undirected"><data key="crs">{crs}</data>'
        '<data key="simplified">True</data>' + "".join(nodes) + "".join(edges)
        + "</graph></graphml>")


def british_grid_ladder() -> list[tuple[float, float]]:
    """The ladder's x/y as EPSG:27700 metres in central London, 250 m apart."""
    return [(530000.0 + 250 * (i % 2), 180000.0 - 250 * (i // 2))
            for i in range(2 * LADDER_ROWS)]


def utm56s(latlon: list[tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    from pyproj import Transformer

    t = Transformer.from_crs("EPSG:4326", "EPSG:32756", always_xy=True)
    x, y = t.transform([p[1] for p in latlon], [p[0] for p in latlon])
    return np.asarray(x), np.asarray(y)


def test_declared_crs_that_disagrees_with_lat_lon_loses_to_lat_lon(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    # x/y are plausible British-grid metres (central London), lat/lon are Sydney's:
    # the declared EPSG:27700 puts the nodes 17,000 km from their lat/lon.
    london_xy = british_grid_ladder()
    path = tmp_path / "liar.graphml"
    write_graphml(path, crs="EPSG:27700", xy=london_xy, latlon=SYDNEY_LATLON)
    with caplog.at_level(logging.WARNING, logger="dronerange.osm"):
        g = osm.load_file(path, crop_m=0, use_cache=False)
    assert g.crs == "EPSG:32756"  # UTM zone 56S, where Sydney is
    assert "EPSG:27700" in caplog.text and "lat/lon" in caplog.text
    ex, ey = utm56s(SYDNEY_LATLON)
    assert g.osm_id is not None
    order = np.argsort(g.osm_id)
    np.testing.assert_allclose(g.x[order], ex, atol=1e-6)
    np.testing.assert_allclose(g.y[order], ey, atol=1e-6)


def test_declared_crs_that_agrees_with_lat_lon_is_used_without_a_note(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    from pyproj import Transformer

    # x/y truly in EPSG:27700 for London nodes, lat/lon consistent with them.
    xy = british_grid_ladder()
    back = Transformer.from_crs("EPSG:27700", "EPSG:4326", always_xy=True)
    lon, lat = back.transform([p[0] for p in xy], [p[1] for p in xy])
    latlon = list(zip(lat, lon, strict=True))
    path = tmp_path / "honest.graphml"
    write_graphml(path, crs="EPSG:27700", xy=xy, latlon=latlon)
    with caplog.at_level(logging.WARNING, logger="dronerange.osm"):
        g = osm.load_file(path, crop_m=0, use_cache=False)
    assert g.crs == "EPSG:32630"  # London: UTM zone 30N
    assert "declared CRS" not in caplog.text
    # Without lat/lon the declared CRS is all there is: the same positions.
    write_graphml(path, crs="EPSG:27700", xy=xy, latlon=None)
    h = osm.load_file(path, crop_m=0, use_cache=False)
    np.testing.assert_allclose(np.sort(h.x), np.sort(g.x), atol=1e-3)


@pytest.mark.skipif(SHARED is None or not (SHARED / "sydney_cbd.graphml").is_file(),
                    reason="../shared/data/osm/sydney_cbd.graphml is absent")
def test_city_sydney_reads_the_cbd_extract_in_utm_56s(caplog: pytest.LogCaptureFixture) -> None:
    assert osm.CITIES["sydney"].file == "sydney_cbd.graphml"
    assert SHARED is not None
    with caplog.at_level(logging.WARNING, logger="dronerange.osm"):
        g = osm.load_file(SHARED / "sydney_cbd.graphml", crop_m=5000.0, use_cache=False)
    assert g.crs == "EPSG:32756"
    assert g.n_nodes == 437  # the data README's count after cleaning with `drive`
    assert (g.x.max() - g.x.min()) < 2500 and 2500 < (g.y.max() - g.y.min()) < 3500
    # Every node lies where its own lat/lon says (the x/y of the file are wrong).
    import osmnx as ox

    raw = ox.load_graphml(SHARED / "sydney_cbd.graphml")
    assert g.osm_id is not None
    pts = [(float(raw.nodes[n]["lat"]), float(raw.nodes[n]["lon"])) for n in g.osm_id[:20]]
    ex, ey = utm56s(pts)
    np.testing.assert_allclose(g.x[:20], ex, atol=1e-3)
    np.testing.assert_allclose(g.y[:20], ey, atol=1e-3)
