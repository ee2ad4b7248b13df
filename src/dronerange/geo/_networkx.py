"""Worlds to and from networkx and geopandas, in the layout osmnx's own functions expect.

``to_networkx`` gives a ``MultiDiGraph`` keyed ``(u, v, key)`` with a ``crs`` always (the
local UTM zone of an OSM map, :data:`LOCAL_PROJECTED_CRS` for a generated one), node
``x``/``y`` and ``street_count``, edge ``length`` in metres and, where the street is not
straight, its ``geometry``; ``to_geodataframes`` gives osmnx's ``graph_to_gdfs`` layout, so
``osmnx.convert.graph_from_gdfs`` rebuilds the graph. ``from_networkx`` reads an osmnx
graph (or either of ours) back, checking a declared CRS against the nodes' lat/lon as the
``city:`` loader does.
"""

from __future__ import annotations

import hashlib
import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

from dronerange.errors import MapDataError, MapDataWarning, ParameterError
from dronerange.geo._crs import frame_crs, is_local_crs, lonlat
from dronerange.graph import FloatArray, Graph

if TYPE_CHECKING:
    import geopandas as gpd
    import networkx as nx

    from dronerange.maps import World

NETWORKX_KIND = "networkx"


def _digest(graph: Graph) -> str:
    h = hashlib.sha256()
    for array in (graph.x, graph.y, graph.tail, graph.head, graph.length_m):
        h.update(np.ascontiguousarray(array).tobytes())
    return h.hexdigest()[:16]


def _osm_ids(nxg: nx.MultiDiGraph, ids: list[Any], crs: str | None) -> np.ndarray | None:
    """OSM ids: the nodes' ``osm_id`` attributes (as ``to_networkx`` writes) or their keys.

    A graph in local metres (no ``crs``: a generated map's) has no OSM ids: its keys are
    only node numbers.
    """
    try:
        if all("osm_id" in nxg.nodes[n] for n in ids):
            return np.array([int(nxg.nodes[n]["osm_id"]) for n in ids], dtype=np.int64)
        if crs is None:
            return None
        return np.array([int(n) for n in ids], dtype=np.int64)
    except (TypeError, ValueError):
        return None


def _positions(nxg: nx.MultiDiGraph, ids: list[Any]) -> tuple[FloatArray, FloatArray,
                                                               str | None, Any]:
    """Node positions in metres, their CRS, and the map of edge shapes into them.

    No CRS (or our local frame) means local metres, kept as they are. Any other CRS is
    taken to lon/lat and projected to the local UTM zone, as the ``city:`` loader does
    (x/y already in that zone are kept exactly). Two checks, each a one-line
    :class:`~dronerange.errors.MapDataWarning`: a CRS that the nodes' own ``lat``/``lon``
    disprove loses to them, and a projected CRS that is no local frame at the map (grid
    north or scale off, as EPSG:27700 is in Sydney) is named. An unreadable CRS without
    lat/lon to fall back on is a one-line MapDataError.
    """
    from pyproj import CRS

    from dronerange.osm._pipeline import _declared_lonlat, _node_lonlat, _project

    try:
        x = np.array([float(nxg.nodes[n]["x"]) for n in ids])
        y = np.array([float(nxg.nodes[n]["y"]) for n in ids])
    except (KeyError, TypeError, ValueError):
        raise MapDataError("from_networkx: every node needs numeric 'x' and 'y' attributes "
                           "(as osmnx graphs have)") from None
    crs = nxg.graph.get("crs")
    if crs is None or str(crs) in ("", "None") or is_local_crs(crs):
        return x, y, None, lambda sx, sy: (np.asarray(sx), np.asarray(sy))
    declared = _declared_lonlat(nxg, x, y)
    if declared is None and _node_lonlat(nxg, ids) is None:
        raise MapDataError(f"from_networkx: the graph's crs {str(crs)[:60]!r} cannot place "
                           "its x/y on Earth and its nodes carry no lat/lon; give a valid "
                           "crs, or none for local metres")
    notes: list[str] = []
    px, py, utm, to_metres = _project(nxg, ids, notes)
    source = CRS.from_user_input(crs) if declared is not None else None
    if not notes and source is not None and source == CRS.from_user_input(utm):
        return x, y, utm, lambda sx, sy: (np.asarray(sx), np.asarray(sy))
    if not notes and source is not None and source.is_projected:
        off = _grid_offset(source, declared)  # type: ignore[arg-type]
        if off is not None:
            notes.append(f"the declared CRS {crs} is no local frame here ({off}); "
                         f"positions reprojected to the local UTM zone {utm}, as city: does")
    for note in notes:
        warnings.warn(MapDataWarning(f"from_networkx: {note}"), stacklevel=3)
    return px, py, utm, to_metres


# A projected CRS whose grid north or scale at the map is further off than this is no local
# frame: its headings or distances would mislead the physics (wind acts on headings).
GRID_NORTH_TOLERANCE_DEG = 1.0
GRID_SCALE_TOLERANCE = 0.01


def _grid_offset(source: Any, lonlat: tuple[FloatArray, FloatArray]) -> str | None:
    """How ``source`` misstates north or metres at the centre of ``lonlat``; None if it won't."""
    from pyproj import Geod, Transformer

    lon0, lat0 = float(np.mean(lonlat[0])), float(np.mean(lonlat[1]))
    lon1, lat1 = lon0, lat0 + 0.001
    fwd = Transformer.from_crs("EPSG:4326", source, always_xy=True)
    (x0, x1), (y0, y1) = fwd.transform([lon0, lon1], [lat0, lat1])
    true_m = Geod(ellps="WGS84").inv(lon0, lat0, lon1, lat1)[2]
    north = (float(np.degrees(np.arctan2(x1 - x0, y1 - y0))) + 180.0) % 360.0 - 180.0
    scale = float(np.hypot(x1 - x0, y1 - y0)) / true_m
    if abs(north) <= GRID_NORTH_TOLERANCE_DEG and abs(scale - 1.0) <= GRID_SCALE_TOLERANCE:
        return None
    return f"grid north {north:+.0f} deg from true north, scale {scale:.3g}"


def from_networkx(nxg: nx.MultiDiGraph | nx.DiGraph | nx.Graph, *, seed: int = 0,
                        both_ways: bool = True) -> World:
    """A World from a networkx graph such as osmnx returns (or :func:`to_networkx` gives).

    Node positions come from ``x``/``y`` in the graph's ``crs`` (see :func:`_positions`:
    lon/lat is projected to the local UTM zone, no ``crs`` means local metres, a CRS that
    the nodes' lat/lon disprove loses to them with a warning), edge lengths from
    ``length`` (the straight line where it is missing), shapes from ``geometry``,
    headings from the coordinates. ``both_ways`` flies every street in both directions
    (DESIGN §3). The world's ``seed`` places the buildings and calibrates the budget;
    its spec is ``networkx:sha=DIGEST,seed=S`` (a record of the graph, not loadable by
    spec).
    """
    from dronerange.maps import map_streams, world_from_graph
    from dronerange.osm._pipeline import edge_shapes

    ids = _node_order(nxg)
    if not ids:
        raise MapDataError("from_networkx: the graph has no nodes")
    index = {node: i for i, node in enumerate(ids)}
    x, y, crs, to_metres = _positions(nxg, ids)  # type: ignore[arg-type]
    edges = list(nxg.edges(data=True))
    if not edges:
        raise MapDataError("from_networkx: the graph has no edges")
    tail = np.array([index[u] for u, _, _ in edges], dtype=np.int64)
    head = np.array([index[v] for _, v, _ in edges], dtype=np.int64)
    raw = np.array([np.nan if d.get("length") is None else float(d["length"])
                    for _, _, d in edges])
    length = np.where(np.isfinite(raw), raw, np.hypot(x[head] - x[tail], y[head] - y[tail]))
    shapes = edge_shapes(nxg, edges, to_metres)  # type: ignore[arg-type]
    if both_ways or not nxg.is_directed():  # add the reverse of every one-way edge
        missing = np.array([not nxg.has_edge(v, u) for u, v, _ in edges], dtype=bool)
        if not nxg.is_directed():
            missing[:] = True
        tail, head = np.concatenate([tail, head[missing]]), np.concatenate([head, tail[missing]])
        length = np.concatenate([length, length[missing]])
        if shapes is not None:
            shapes += [None if s is None else s[::-1]
                       for s, m in zip(shapes, missing, strict=True) if m]
    graph = Graph.from_edges(x, y, tail, head, length_m=length, osm_id=_osm_ids(nxg, ids, crs),
                             source="networkx graph", crs=crs, shapes=shapes)
    _, buildings, panel = map_streams(seed)
    spec = f"{NETWORKX_KIND}:sha={_digest(graph)},seed={seed}"
    return world_from_graph(spec, seed, graph, buildings, panel)


def _node_order(nxg: nx.MultiDiGraph) -> list[Any]:
    """The nodes in ascending key order when the keys are integers (else as stored).

    The same graph then gives the same world however it was built: osmnx's
    ``graph_from_gdfs`` adds nodes in another order than ``to_networkx`` did.
    """
    ids = list(nxg.nodes)
    if all(isinstance(n, int | np.integer) for n in ids):
        return sorted(ids)
    return ids


def street_counts(graph: Graph) -> np.ndarray:
    """Streets meeting at each node, as osmnx counts them: distinct neighbours either way."""
    u = np.minimum(graph.tail, graph.head)
    v = np.maximum(graph.tail, graph.head)
    pairs = np.unique(np.column_stack([u, v]), axis=0)
    return np.bincount(pairs.ravel(), minlength=graph.n_nodes).astype(np.int64)


def _shapes(world: World) -> list[Any]:
    """Each edge's shapely LineString in the graph's metres, or None for a straight edge."""
    from shapely import LineString

    g = world.graph
    if g.shape_ptr is None:
        return [None] * g.n_edges
    bent = np.diff(g.shape_ptr) > 0
    return [LineString(g.edge_line(e)) if bent[e] else None for e in range(g.n_edges)]


def to_networkx(world: World) -> nx.MultiDiGraph:
    """The flight graph as an osmnx-ready MultiDiGraph keyed ``(u, v, 0)``.

    Graph: ``crs`` (the graph's, or :data:`LOCAL_PROJECTED_CRS` for a generated map),
    ``name`` (the spec), ``base``, ``simplified`` (True: one edge per street between
    intersections, as osmnx's simplification leaves it). Nodes ``0..n-1``: ``x``/``y`` in
    metres in that CRS, ``street_count``, ``lon``/``lat`` when known, ``osm_id``,
    ``base``. Edges: ``id``, ``length`` (metres), ``heading_deg`` and, for a street
    that is not straight, its ``geometry`` (a shapely LineString in the same metres).
    :func:`from_networkx` reads it back, also from an osmnx GraphML round trip.
    """
    import networkx as nx

    g = world.graph
    out = nx.MultiDiGraph(crs=frame_crs(g), name=world.spec, base=g.base, simplified=True)
    coords = lonlat(g)
    streets = street_counts(g)
    for i in range(g.n_nodes):
        attrs: dict[str, Any] = {"x": float(g.x[i]), "y": float(g.y[i]),
                                 "street_count": int(streets[i]), "base": i == g.base}
        if coords is not None:
            attrs["lon"], attrs["lat"] = float(coords[0][i]), float(coords[1][i])
        if g.osm_id is not None:
            attrs["osm_id"] = int(g.osm_id[i])
        out.add_node(i, **attrs)
    for e, shape in enumerate(_shapes(world)):
        attrs = {"id": e, "length": float(g.length_m[e]),
                 "heading_deg": float(g.heading_deg[e])}
        if shape is not None:
            attrs["geometry"] = shape
        out.add_edge(int(g.tail[e]), int(g.head[e]), key=0, **attrs)
    return out


def to_geodataframes(world: World) -> tuple[gpd.GeoDataFrame, gpd.GeoDataFrame]:
    """``(nodes, edges)`` GeoDataFrames in the layout of ``osmnx.convert.graph_to_gdfs``.

    Nodes are indexed by node id, with ``x``, ``y``, ``street_count``, ``base`` (and
    ``osm_id``) and Point geometries; edges by ``(u, v, key)``, with ``id``, ``length``
    (metres), ``heading_deg`` and each street's line as it runs. Both are in the graph's
    CRS (metres; ``.to_crs(4326)`` for lon/lat), or :data:`LOCAL_PROJECTED_CRS` for a
    generated map, so ``osmnx.convert.graph_from_gdfs(nodes, edges)`` rebuilds the graph.
    """
    try:
        import geopandas as gpd
        import pandas as pd
        from shapely import points
    except ImportError as exc:  # pragma: no cover - the osm extra brings both
        raise ParameterError("to_geodataframes needs geopandas (pip install "
                             "'dronerange[osm]')") from exc
    from dronerange.geo._crs import edge_lines, shapely_lines

    g = world.graph
    crs = frame_crs(g)
    node_index = pd.Index(np.arange(g.n_nodes), name="id")
    nodes = gpd.GeoDataFrame(
        {"x": g.x, "y": g.y, "street_count": street_counts(g),
         "base": np.arange(g.n_nodes) == g.base},
        geometry=points(np.column_stack([g.x, g.y])), crs=crs, index=node_index)
    if g.osm_id is not None:
        nodes["osm_id"] = g.osm_id
    edge_index = pd.MultiIndex.from_arrays([g.tail, g.head, np.zeros(g.n_edges, np.int64)],
                                           names=["u", "v", "key"])
    edges = gpd.GeoDataFrame(
        {"id": np.arange(g.n_edges), "length": g.length_m, "heading_deg": g.heading_deg},
        geometry=shapely_lines(edge_lines(g)), crs=crs, index=edge_index)
    return nodes, edges
