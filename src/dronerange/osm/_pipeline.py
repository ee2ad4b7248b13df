"""The cleaning pipeline: project, crop, simplify, directions, clean; ``load_file``."""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dronerange.errors import MapDataError
from dronerange.graph import Graph
from dronerange.osm._cache import CACHE_DIR_ENV, _cache_path, _load_cached, _save_cached
from dronerange.osm._filters import DEFAULT_NETWORK
from dronerange.osm._options import DEFAULT_CROP_M, LoadOptions
from dronerange.osm._readers import _first_line, _read_graphml, _read_osm, _suffix_kind

if TYPE_CHECKING:
    import networkx as nx

log = logging.getLogger("dronerange.osm")

PROJECTED_CRS_KEY = "dronerange_crs"  # networkx graph attribute: the CRS of px/py
SHAPE_MAP_KEY = "dronerange_shape_map"  # networkx graph attribute: declared frame -> px/py



def _utm_epsg(lon: float, lat: float) -> int:
    zone = int((lon + 180.0) // 6.0) % 60 + 1
    return (32600 if lat >= 0 else 32700) + zone


# Declared CRS and node lat/lon further apart than this (metres) disagree: trust lat/lon.
CRS_DISAGREEMENT_M = 50.0


def _node_lonlat(graph: nx.MultiDiGraph, ids: list[Any]) -> tuple[np.ndarray, np.ndarray] | None:
    """The nodes' own ``lon``/``lat`` attributes (osmnx GraphML keeps them), when all have them."""
    try:
        lon = np.array([float(graph.nodes[n]["lon"]) for n in ids], dtype=np.float64)
        lat = np.array([float(graph.nodes[n]["lat"]) for n in ids], dtype=np.float64)
    except (KeyError, TypeError, ValueError):
        return None
    if not (np.all(np.isfinite(lon)) and np.all(np.abs(lat) <= 90) and np.all(np.abs(lon) <= 180)):
        return None
    return lon, lat


def _declared_lonlat(graph: nx.MultiDiGraph, x: np.ndarray, y: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray] | None:
    """``x``/``y`` read in the graph's declared CRS, as lon/lat; None if that fails."""
    from pyproj import CRS, Transformer

    try:
        source = CRS.from_user_input(graph.graph.get("crs", "epsg:4326"))
        if source.is_geographic:
            lon, lat = x, y
        else:
            lon, lat = Transformer.from_crs(source, "EPSG:4326", always_xy=True).transform(x, y)
    except Exception:  # pyproj CRSError: an unreadable CRS
        return None
    lon, lat = np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64)
    if not (np.all(np.isfinite(lon)) and np.all(np.abs(lat) <= 90)):
        return None
    return lon, lat


ToMetres = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
# Where the declared CRS is wrong, edge shapes (in that wrong frame) are mapped by the affine
# fit of the nodes' declared x/y onto their true positions, if it fits them this closely.
SHAPE_FIT_M = 1.0


def _project(graph: nx.MultiDiGraph, ids: list[Any], notes: list[str] | None = None
             ) -> tuple[np.ndarray, np.ndarray, str, ToMetres | None]:
    """Node positions in metres in the local UTM zone, that zone's CRS, and the shape map.

    Positions come from ``x``/``y`` in the graph's declared CRS. Where the nodes also
    carry ``lat``/``lon`` (osmnx GraphML does) and the declared CRS puts them more than
    :data:`CRS_DISAGREEMENT_M` away (a file that declares EPSG:27700 over wrong x/y),
    the nodes' lat/lon win and a note says so. The last value maps points given in the
    declared frame (edge geometries) to the same metres; None when no map is trustworthy
    (the edges are then drawn straight, and a note says so).
    """
    from pyproj import Transformer

    x = np.array([graph.nodes[n]["x"] for n in ids], dtype=np.float64)
    y = np.array([graph.nodes[n]["y"] for n in ids], dtype=np.float64)
    declared = _declared_lonlat(graph, x, y)
    own = _node_lonlat(graph, ids)
    trusted = True
    if own is not None:
        off = (np.inf if declared is None
               else float(np.max(_great_circle_m(declared[0], declared[1], own[0], own[1]))))
        if off > CRS_DISAGREEMENT_M:
            if notes is not None:
                where = ("cannot be read" if declared is None
                         else f"puts nodes up to {off / 1000:,.0f} km from their lat/lon")
                notes.append(f"the declared CRS {declared_crs(graph)} {where}; positions "
                             "taken from the nodes' lat/lon")
            declared, trusted = own, False
    if declared is None:
        raise ValueError("node positions are not valid coordinates")
    lon, lat = declared
    utm = f"EPSG:{_utm_epsg(float(np.mean(lon)), float(np.mean(lat)))}"
    px, py = Transformer.from_crs("EPSG:4326", utm, always_xy=True).transform(lon, lat)
    px, py = np.asarray(px, dtype=np.float64), np.asarray(py, dtype=np.float64)
    if trusted:
        to_utm = Transformer.from_crs(declared_crs(graph), utm, always_xy=True)

        def to_metres(sx: np.ndarray, sy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            mx, my = to_utm.transform(sx, sy)
            return np.asarray(mx, dtype=np.float64), np.asarray(my, dtype=np.float64)

        return px, py, utm, to_metres
    return px, py, utm, _affine_fit(x, y, px, py, notes)


def declared_crs(graph: nx.MultiDiGraph) -> str:
    """The CRS a networkx graph declares (osmnx's ``crs`` attribute; lon/lat by default)."""
    return str(graph.graph.get("crs") or "epsg:4326")


def _affine_fit(x: np.ndarray, y: np.ndarray, px: np.ndarray, py: np.ndarray,
                notes: list[str] | None) -> ToMetres | None:
    """The affine map of ``(x, y)`` onto ``(px, py)`` if it is exact to ``SHAPE_FIT_M``."""
    design = np.column_stack([x - x.mean(), y - y.mean(), np.ones_like(x)])
    target = np.column_stack([px, py])
    coef, *_ = np.linalg.lstsq(design, target, rcond=None)
    worst = float(np.max(np.hypot(*(design @ coef - target).T))) if len(x) else np.inf
    if not worst <= SHAPE_FIT_M:
        if notes is not None:
            notes.append("edge shapes are in the wrong frame too and cannot be mapped "
                         f"(an affine fit misses by {worst:,.0f} m); streets drawn straight")
        return None
    cx, cy = float(x.mean()), float(y.mean())

    def to_metres(sx: np.ndarray, sy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = np.column_stack([sx - cx, sy - cy, np.ones_like(sx)]) @ coef
        return out[:, 0], out[:, 1]

    return to_metres


def _great_circle_m(lon1: np.ndarray, lat1: np.ndarray, lon2: np.ndarray, lat2: np.ndarray
                    ) -> np.ndarray:
    """Haversine distances in metres (a sphere of radius 6,371 km)."""
    p1, p2 = np.radians(lat1), np.radians(lat2)
    dp, dl = p2 - p1, np.radians(lon2 - lon1)
    h = np.sin(dp / 2) ** 2 + np.cos(p1) * np.cos(p2) * np.sin(dl / 2) ** 2
    return np.asarray(2 * 6_371_000.0 * np.arcsin(np.sqrt(np.clip(h, 0.0, 1.0))))


def _crop(graph: nx.MultiDiGraph, path: Path, options: LoadOptions,
          notes: list[str]) -> nx.MultiDiGraph:
    """The square of side ``crop_m`` around the centre (nodes inside; edges between them)."""
    from pyproj import Transformer

    ids = list(graph.nodes)
    try:
        x, y, utm, to_metres = _project(graph, ids, notes)
    except Exception as exc:  # pyproj CRSError, bad coordinates
        raise MapDataError(f"{path}: cannot project node positions to metres "
                           f"({_first_line(exc)})") from None
    for node, px, py in zip(ids, x, y, strict=True):
        graph.nodes[node]["px"] = float(px)
        graph.nodes[node]["py"] = float(py)
    graph.graph[PROJECTED_CRS_KEY] = utm  # the frame of px/py, kept by subgraph and simplify
    graph.graph[SHAPE_MAP_KEY] = to_metres
    if options.crop_m <= 0:
        return graph
    if options.centre is None:
        cx, cy = (x.min() + x.max()) / 2, (y.min() + y.max()) / 2
        where = "the data's centre"
    else:
        lat, lon = options.centre
        cx, cy = Transformer.from_crs("EPSG:4326", utm, always_xy=True).transform(lon, lat)
        where = f"centre={lat}/{lon}"
    half = options.crop_m / 2
    inside = (np.abs(x - cx) <= half) & (np.abs(y - cy) <= half)
    if inside.all():
        notes.append(f"crop skipped: the extract ({(x.max() - x.min()) / 1000:.1f} x "
                     f"{(y.max() - y.min()) / 1000:.1f} km) fits inside the "
                     f"{options.crop_m / 1000:g} km square")
        return graph
    kept = graph.subgraph([n for n, keep in zip(ids, inside, strict=True) if keep]).copy()
    if kept.number_of_edges() == 0:
        raise MapDataError(
            f"{path}: no roads inside the {options.crop_m:g} m square around {where}; the "
            f"data spans {(x.max() - x.min()):.0f} x {(y.max() - y.min()):.0f} m — move "
            f"centre=LAT/LON or enlarge crop="
        )
    return kept


def _simplify(graph: nx.MultiDiGraph) -> nx.MultiDiGraph:
    import osmnx as ox

    if graph.graph.get("simplified"):
        return graph
    graph.remove_nodes_from([n for n, d in graph.degree() if d == 0])
    return ox.simplify_graph(graph)


def _to_graph(graph: nx.MultiDiGraph, path: Path, options: LoadOptions) -> Graph:
    graph.remove_nodes_from([n for n, d in graph.degree() if d == 0])
    ids = list(graph.nodes)
    index = {node: i for i, node in enumerate(ids)}
    x = np.array([graph.nodes[n]["px"] for n in ids], dtype=np.float64)
    y = np.array([graph.nodes[n]["py"] for n in ids], dtype=np.float64)
    edges = list(graph.edges(data=True))
    tail = np.array([index[u] for u, _, _ in edges], dtype=np.int64)
    head = np.array([index[v] for _, v, _ in edges], dtype=np.int64)
    length = np.array([np.nan if d.get("length") is None else float(d["length"])
                       for _, _, d in edges])
    straight = np.hypot(x[head] - x[tail], y[head] - y[tail])
    length = np.where(np.isfinite(length), length, straight)
    shapes = edge_shapes(graph, edges, graph.graph.get(SHAPE_MAP_KEY))
    if options.oneway == "ignore":  # fly every segment both ways: add missing reverses
        missing = np.array([not graph.has_edge(v, u) for u, v, _ in edges], dtype=bool)
        tail, head = np.concatenate([tail, head[missing]]), np.concatenate([head, tail[missing]])
        length = np.concatenate([length, length[missing]])
        if shapes is not None:
            shapes += [None if s is None else s[::-1] for s, m in zip(shapes, missing,
                                                                       strict=True) if m]
    try:
        osm_id: np.ndarray | None = np.array([int(n) for n in ids], dtype=np.int64)
    except (TypeError, ValueError):
        osm_id = None
    crs = graph.graph.get(PROJECTED_CRS_KEY)
    return Graph.from_edges(x, y, tail, head, length_m=length, osm_id=osm_id,
                            source=str(path), crs=None if crs is None else str(crs),
                            shapes=shapes)


def edge_shapes(graph: nx.MultiDiGraph, edges: list[tuple[Any, Any, dict[str, Any]]],
                to_metres: ToMetres | None) -> list[np.ndarray | None] | None:
    """Each edge's interior points in metres, tail to head (None: straight, or no map).

    The points come from the edge's ``geometry`` (a shapely LineString in the graph's
    declared frame, as osmnx's simplification and GraphML files give it), turned to run
    from tail to head (an undirected file stores one line for both directions) and mapped
    with ``to_metres``.
    """
    if to_metres is None:
        return None
    inner: list[np.ndarray | None] = []
    for u, v, data in edges:
        line = data.get("geometry")
        coords = None if line is None else np.asarray(getattr(line, "coords", ()), float)
        if coords is None or coords.ndim != 2 or len(coords) < 3:
            inner.append(None)
            continue
        start = np.array([graph.nodes[u]["x"], graph.nodes[u]["y"]], dtype=np.float64)
        end = np.array([graph.nodes[v]["x"], graph.nodes[v]["y"]], dtype=np.float64)
        if np.hypot(*(coords[0, :2] - end)) < np.hypot(*(coords[0, :2] - start)):
            coords = coords[::-1]
        inner.append(coords[1:-1, :2])
    if all(s is None for s in inner):
        return None
    flat = np.concatenate([s for s in inner if s is not None])
    mx, my = to_metres(flat[:, 0], flat[:, 1])
    metres = np.column_stack([mx, my])
    out: list[np.ndarray | None] = []
    at = 0
    for s in inner:
        if s is None:
            out.append(None)
        else:
            out.append(metres[at: at + len(s)])
            at += len(s)
    return out


def _clean(graph: nx.MultiDiGraph, path: Path, options: LoadOptions, notes: list[str],
           *, simplified_input: bool) -> Graph:
    if simplified_input:  # GraphML is simplified already: crop what is there
        graph = _crop(graph, path, options, notes)
    else:
        graph = _crop(graph, path, options, notes)
        if options.simplify:
            graph = _simplify(graph)
    return _to_graph(graph, path, options)


def _parse(path: Path, options: LoadOptions) -> tuple[Graph, list[str]]:
    kind = _suffix_kind(path)
    respect = options.oneway == "respect"
    if kind == "graphml":
        graph, notes = _read_graphml(path, options.network, respect)
        return _clean(graph, path, options, notes, simplified_input=True), notes
    notes = []
    graph = _read_osm(path, options.network, respect)
    return _clean(graph, path, options, notes, simplified_input=False), notes


def load_file(path: str | Path, *, network: str = DEFAULT_NETWORK, oneway: str = "ignore",
              simplify: bool = True, crop_m: float = DEFAULT_CROP_M,
              centre: tuple[float, float] | None = None, use_cache: bool = True,
              label: str | None = None) -> Graph:
    """Read, clean and cache one OSM XML / PBF / GraphML file as a flight graph.

    ``label`` prefixes the notes (crop skipped, filter drops, cleaning report),
    which go to the ``dronerange.osm`` logger.
    """
    options = LoadOptions(network=network, oneway=oneway, simplify=simplify, crop_m=crop_m,
                          centre=centre)
    file = Path(path).expanduser()
    if not file.is_file():
        raise MapDataError(f"{file}: map file not found (looked at {file.resolve()})")
    _suffix_kind(file)
    cached_path = _cache_path(file, options) if use_cache else None
    cached = _load_cached(cached_path) if cached_path is not None and cached_path.exists() \
        else None
    if cached is not None:
        graph, notes = cached
    else:
        graph, notes = _parse(file, options)
        if cached_path is not None:
            try:
                _save_cached(cached_path, graph, notes)
            except OSError as exc:
                log.warning("note: cannot write the map cache %s (%s); set %s to a writable "
                            "folder", cached_path, exc, CACHE_DIR_ENV)
    prefix = f"{label}: " if label else ""
    for note in notes:
        log.warning("note: %s%s: %s", prefix, file.name, note)
    log.info("%s%s: %d nodes, %d edges; %s", prefix, file.name, graph.n_nodes,
             graph.n_edges, graph.report.describe())
    return graph
