"""Streets as they curve (issue 23 item 2): each edge keeps its OSM shape through cleaning,
the OSM pipeline and its cache, and is drawn with it; a drawn line is as long as its edge."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from dronerange import geo, osm
from dronerange.errors import MapDataError
from dronerange.graph import Graph
from dronerange.maps import load_world
from dronerange.osm import _pipeline

pytest.importorskip("osmnx")

FIXTURES = Path(__file__).parent / "fixtures" / "osm"
_spec = importlib.util.spec_from_file_location("make_fixtures", FIXTURES / "make_fixtures.py")
assert _spec is not None and _spec.loader is not None
make_fixtures = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(make_fixtures)


@pytest.fixture(autouse=True)
def _private_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(osm.CACHE_DIR_ENV, str(tmp_path / "cache"))


def shared_file(name: str) -> Path:
    try:
        folder = osm.resolve_data_dir()
    except MapDataError:
        pytest.skip("the shared data folder ../shared/data is absent")
    path = folder / "osm" / name
    if not path.is_file():
        pytest.skip(f"{path} is absent (the shared OSM extracts)")
    return path


# --- Graph: shapes survive cleaning ---------------------------------------------------------


def square() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    x, y = np.array([0.0, 100.0, 100.0, 0.0]), np.array([0.0, 0.0, 100.0, 100.0])
    tail, head = np.array([0, 1, 1, 2, 2, 3, 3, 0]), np.array([1, 0, 2, 1, 3, 2, 0, 3])
    return x, y, tail, head


def test_from_edges_keeps_each_edges_shape_in_csr_order() -> None:
    x, y, tail, head = square()
    bend = np.array([[50.0, -20.0]])  # 0 -> 1 bows south
    shapes: list[Any] = [None] * len(tail)
    shapes[0], shapes[1] = bend, bend[::-1]
    # Feed the edges reversed: the graph sorts them, and each shape must follow its edge.
    order = np.arange(len(tail))[::-1]
    g = Graph.from_edges(x, y, tail[order], head[order], min_nodes=2,
                         shapes=[shapes[i] for i in order])
    assert g.shape_ptr is not None and len(g.shape_ptr) == g.n_edges + 1
    e01, e10, e12 = g.edge_ids([0, 1, 1], [1, 0, 2])
    np.testing.assert_array_equal(g.edge_line(e01), [[0, 0], [50, -20], [100, 0]])
    np.testing.assert_array_equal(g.edge_line(e10), [[100, 0], [50, -20], [0, 0]])
    np.testing.assert_array_equal(g.edge_line(e12), [[100, 0], [100, 100]])  # straight
    lengths = geo.line_lengths(g)
    assert lengths[e01] == pytest.approx(2 * math.hypot(50, 20))
    assert lengths[e12] == pytest.approx(100.0)


def test_a_merged_parallel_edge_keeps_the_shape_of_the_edge_kept() -> None:
    x, y, tail, head = square()
    tail, head = np.append(tail, [0, 0]), np.append(head, [1, 0])  # a parallel 0->1, a loop
    long_way = np.array([[50.0, -80.0]])
    shapes: list[Any] = [None] * (len(tail) - 2) + [long_way, np.array([[5.0, 5.0]])]
    length = np.hypot(x[head] - x[tail], y[head] - y[tail])
    length[-2] = 2 * math.hypot(50, 80)  # the bent one is longer: the straight one stays
    g = Graph.from_edges(x, y, tail, head, length_m=length, min_nodes=2, shapes=shapes)
    assert g.report.parallel_edges == 1 and g.report.self_loops == 1
    assert g.shape_ptr is None  # no kept edge is bent
    length[-2] = 50.0  # now the bent one is the shorter: it stays, with its shape
    g = Graph.from_edges(x, y, tail, head, length_m=length, min_nodes=2, shapes=shapes)
    (e01,) = g.edge_ids([0], [1])
    np.testing.assert_array_equal(g.edge_line(e01), [[0, 0], [50, -80], [100, 0]])


def test_shape_arrays_must_match_the_edges() -> None:
    x, y, tail, head = square()
    g = Graph.from_edges(x, y, tail, head, min_nodes=2)
    with pytest.raises(MapDataError, match="shape_ptr"):
        Graph(x=g.x, y=g.y, tail=g.tail, head=g.head, length_m=g.length_m, base=0,
              shape_ptr=np.zeros(3, dtype=np.int64), shape_xy=np.zeros((0, 2)))


# --- the OSM pipeline and its cache ---------------------------------------------------------


def write_bends(path: Path) -> dict[int, tuple[float, float]]:
    """A 4 x 4 grid of 200 m blocks; row 1's first two blocks are S-bent streets.

    Simplification folds the four corners into their roads (an L each); the 12 other
    crossings stay nodes.
    """
    offset = make_fixtures.offset
    nodes = {10 * r + c: offset(200.0 * r, 200.0 * c) for r in range(4) for c in range(4)}
    bends = {}
    for c in range(2):  # the middle row: two blocks, each bent through three OSM nodes
        for j, (east, north) in enumerate(((50.0, 60.0), (100.0, -60.0), (150.0, 60.0))):
            bends[900 + 10 * c + j] = offset(200.0 + north, 200.0 * c + east)
    nodes.update(bends)
    road = {"highway": "residential"}
    ways = [(1, [10, 900, 901, 902, 11, 910, 911, 912, 12, 13], road)]
    ways += [(2 + r, [10 * r + c for c in range(4)], road) for r in (0, 2, 3)]
    ways += [(10 + c, [c, 10 + c, 20 + c, 30 + c], road) for c in range(4)]
    make_fixtures_write(path, nodes, ways)
    return nodes


def make_fixtures_write(path: Path, nodes: dict[int, tuple[float, float]],
                        ways: list[tuple[int, list[int], dict[str, str]]]) -> None:
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', '<osm version="0.6">']
    lines += [f' <node id="{i}" version="1" lat="{lat:.7f}" lon="{lon:.7f}"/>'
              for i, (lat, lon) in sorted(nodes.items())]
    for way_id, refs, tags in ways:
        lines.append(f' <way id="{way_id}" version="1">')
        lines += [f'  <nd ref="{ref}"/>' for ref in refs]
        lines += [f'  <tag k="{k}" v="{v}"/>' for k, v in tags.items()]
        lines.append(" </way>")
    path.write_text("\n".join([*lines, "</osm>"]) + "\n")


def test_an_s_bend_is_kept_through_simplification_and_drawn_as_long_as_its_edge(
        tmp_path: Path) -> None:
    from pyproj import Transformer

    path = tmp_path / "bends.osm"
    nodes = write_bends(path)
    g = osm.load_file(path, crop_m=0)
    assert g.crs == "EPSG:32632" and g.n_nodes == 12 and g.osm_id is not None
    where = {int(osm_id): i for i, osm_id in enumerate(g.osm_id)}
    (bent,) = g.edge_ids([where[10]], [where[11]])
    (back,) = g.edge_ids([where[11]], [where[10]])
    utm = Transformer.from_crs("EPSG:4326", g.crs, always_xy=True)
    want = np.array([utm.transform(nodes[i][1], nodes[i][0]) for i in (10, 900, 901, 902, 11)])
    np.testing.assert_allclose(g.edge_line(bent), want, atol=1e-6)
    np.testing.assert_allclose(g.edge_line(back), want[::-1], atol=1e-6)
    # The edge's length is the street's (haversine along it, as osmnx measures), not the
    # 200 m chord; the drawn line agrees with it to 1%, straight edges too.
    assert g.length_m[bent] == pytest.approx(2 * math.hypot(50, 60) + 2 * math.hypot(50, 120),
                                             rel=0.01)
    ratio = geo.line_lengths(g) / g.length_m
    assert np.all(np.abs(ratio - 1.0) < 0.01), ratio
    bent = np.diff(g.shape_ptr) > 0  # type: ignore[arg-type]
    assert bent.sum() == 2 * (2 + 4)  # the two S-bends and the four corners' Ls, both ways


def test_the_cache_keeps_the_shapes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "bends.osm"
    write_bends(path)
    first = osm.load_file(path, crop_m=0)

    def no_parse(*_args: Any) -> None:
        raise AssertionError("the second load must come from the cache")

    monkeypatch.setattr(_pipeline, "_parse", no_parse)
    second = osm.load_file(path, crop_m=0)
    assert first.shape_ptr is not None and second.shape_ptr is not None
    np.testing.assert_array_equal(second.shape_ptr, first.shape_ptr)
    np.testing.assert_array_equal(second.shape_xy, first.shape_xy)  # type: ignore[arg-type]


def test_shapes_in_a_wrong_declared_frame_follow_the_nodes_to_their_lat_lon(
        tmp_path: Path) -> None:
    """A GraphML whose x/y (and so its geometries) are in a frame its CRS does not describe.

    The nodes' lat/lon place them (as for sydney_cbd.graphml); an affine map fitted on the
    nodes carries each geometry's interior points into the same metres.
    """
    from test_osm import SYDNEY_LATLON, british_grid_ladder, utm56s, write_graphml

    xy = british_grid_ladder()
    path = tmp_path / "liar.graphml"
    write_graphml(path, crs="EPSG:27700", xy=xy, latlon=SYDNEY_LATLON)
    text = path.read_text()
    # Bend the first rung (nodes 100 -> 101, 250 m east) 40 m north at its middle, drawn
    # from 101 back to 100 as an undirected file may store it.
    (x0, y0), (x1, y1) = xy[0], xy[1]
    wkt = f"LINESTRING ({x1} {y1}, {(x0 + x1) / 2} {y0 + 40.0}, {x0} {y0})"
    text = text.replace('<key attr.name="x"', '<key attr.name="geometry" attr.type="string" '
                        'for="edge" id="geometry"/><key attr.name="x"', 1)
    text = text.replace('<data key="length">0.0</data></edge>',
                        f'<data key="length">0.0</data><data key="geometry">{wkt}</data></edge>',
                        1)
    path.write_text(text)
    g = osm.load_file(path, crop_m=0, use_cache=False)
    assert g.crs == "EPSG:32756" and g.osm_id is not None
    where = {int(osm_id): i for i, osm_id in enumerate(g.osm_id)}
    (e,) = g.edge_ids([where[100]], [where[101]])
    line = g.edge_line(e)
    assert len(line) == 3
    # The fitted map carries the ladder's frame onto its Sydney positions: half-way along
    # the rung from node 100 to 101, and 40/250 of the way from node 100 towards the row
    # 250 m north of it, which is the opposite of the next row (node 102) down.
    ex, ey = utm56s(SYDNEY_LATLON[:3])
    p0, p1, p2 = (np.array([ex[i], ey[i]]) for i in range(3))
    np.testing.assert_allclose(line[1], p0 + 0.5 * (p1 - p0) - 0.16 * (p2 - p0), atol=0.5)


# --- the shared extracts: the Berlin numbers ----------------------------------------


@pytest.mark.parametrize("name", ["berlin_mitte.osm", "sydney_cbd.graphml"])
def test_every_street_of_a_shared_extract_is_drawn_as_long_as_its_edge(name: str) -> None:
    graph = osm.load_file(shared_file(name), crop_m=0)
    ratio = geo.line_lengths(graph) / graph.length_m
    worst = int(np.argmax(np.abs(ratio - 1.0)))
    assert abs(ratio[worst] - 1.0) < 0.01, (worst, graph.length_m[worst], ratio[worst])
    assert graph.shape_ptr is not None and (np.diff(graph.shape_ptr) > 0).sum() > 50


def test_the_picture_draws_the_streets_shapes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                              ) -> None:
    """Every street on the picture is a line with the edge's own points."""
    import matplotlib.collections

    from dronerange.configuration import Configuration
    from dronerange.mapview import plot_map

    path = tmp_path / "bends.osm"
    write_bends(path)
    world = load_world(f"osm:path={path},crop=0")
    drawn: list[np.ndarray] = []
    original = matplotlib.collections.LineCollection.__init__

    def spy(self: Any, segments: Any, *args: Any, **kwargs: Any) -> None:
        drawn.extend(np.asarray(s) for s in segments)
        original(self, segments, *args, **kwargs)

    monkeypatch.setattr(matplotlib.collections.LineCollection, "__init__", spy)
    plot_map(world, Configuration(0.0, 0.0, 0.0), tmp_path / "bends.png")
    g = world.graph
    streets = geo.street_edges(g)
    assert len(drawn) == len(streets)
    lengths = sorted(float(np.hypot(*np.diff(s, axis=0).T).sum()) for s in drawn)
    np.testing.assert_allclose(lengths, sorted(g.length_m[streets]), rtol=0.01)
