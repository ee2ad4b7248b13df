"""Coordinate frames: a map's place on Earth, the local frame of generated maps, line lengths."""

from __future__ import annotations

from typing import Any

import numpy as np

from dronerange.graph import FloatArray, Graph

WGS84 = "EPSG:4326"
LOCAL_CRS_NOTE = ("local metres: x east, y north from the map's own origin; a generated map "
                  "has no place on Earth")
# The ``crs`` member of a generated map's GeoJSON: a WKT2 engineering CRS, which GDAL (so
# QGIS and geopandas) reads as a local frame in metres instead of assuming WGS84.
LOCAL_CRS_WKT = ('ENGCRS["dronerange local metres (x east, y north; no place on Earth)",'
                 'EDATUM["map origin"],CS[Cartesian,2],'
                 'AXIS["x (E)",east,ORDER[1],LENGTHUNIT["metre",1]],'
                 'AXIS["y (N)",north,ORDER[2],LENGTHUNIT["metre",1]]]')
LOCAL_PROJECTED_NAME = "dronerange local metres (projected stand-in; no place on Earth)"
# The ``crs`` of a generated map's networkx graph and GeoDataFrames. osmnx needs a projected
# CRS to treat x/y as metres (nearest nodes, plots, simplification), and an engineering CRS
# is not one; this transverse Mercator at 0 N 0 E with scale 1 is metres near its origin.
# Taken back to lon/lat it lands at 0 N 0 E, which means nothing: the map is nowhere.
LOCAL_PROJECTED_CRS = (
    f'PROJCRS["{LOCAL_PROJECTED_NAME}",'
    'BASEGEOGCRS["WGS 84",DATUM["World Geodetic System 1984",'
    'ELLIPSOID["WGS 84",6378137,298.257223563,LENGTHUNIT["metre",1]]],'
    'PRIMEM["Greenwich",0,ANGLEUNIT["degree",0.0174532925199433]]],'
    'CONVERSION["transverse Mercator at 0 N 0 E, scale 1",'
    'METHOD["Transverse Mercator",ID["EPSG",9807]],'
    'PARAMETER["Latitude of natural origin",0,ANGLEUNIT["degree",0.0174532925199433]],'
    'PARAMETER["Longitude of natural origin",0,ANGLEUNIT["degree",0.0174532925199433]],'
    'PARAMETER["Scale factor at natural origin",1,SCALEUNIT["unity",1]],'
    'PARAMETER["False easting",0,LENGTHUNIT["metre",1]],'
    'PARAMETER["False northing",0,LENGTHUNIT["metre",1]]],'
    'CS[Cartesian,2],AXIS["easting (x)",east,ORDER[1],LENGTHUNIT["metre",1]],'
    'AXIS["northing (y)",north,ORDER[2],LENGTHUNIT["metre",1]]]')


def is_local_crs(crs: Any) -> bool:
    """Whether ``crs`` (a string or pyproj CRS) names a generated map's local frame."""
    if crs is None:
        return False
    from pyproj import CRS

    try:
        name = CRS.from_user_input(crs).name
    except Exception:  # pyproj CRSError: not a CRS, so not ours either
        return False
    return name in (LOCAL_PROJECTED_NAME, CRS.from_wkt(LOCAL_CRS_WKT).name)


def lonlat(graph: Graph) -> tuple[FloatArray, FloatArray] | None:
    """WGS84 longitude and latitude of every node, or None for a map without a ``crs``."""
    if not graph.crs:
        return None
    return to_lonlat(graph.crs, graph.x, graph.y)


def to_lonlat(crs: str, x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Points ``x``/``y`` in ``crs`` as WGS84 longitude and latitude."""
    from pyproj import Transformer

    lon, lat = Transformer.from_crs(crs, WGS84, always_xy=True).transform(x, y)
    return np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64)


def frame_crs(graph: Graph) -> str:
    """The CRS of ``graph``'s metres: its own, or the local stand-in of a generated map."""
    return graph.crs or LOCAL_PROJECTED_CRS


def street_edges(graph: Graph) -> np.ndarray:
    """Edge ids of one direction per road segment (``u < v``, or a one-way edge), ascending."""
    reverse = graph.tail > graph.head
    has_twin = np.zeros(graph.n_edges, dtype=bool)
    if reverse.any():
        keys = graph.tail * graph.n_nodes + graph.head
        twin = graph.head[reverse] * graph.n_nodes + graph.tail[reverse]
        pos = np.minimum(np.searchsorted(keys, twin), len(keys) - 1)
        has_twin[np.flatnonzero(reverse)] = keys[pos] == twin
    return np.flatnonzero(~has_twin)


def edge_lines(graph: Graph) -> list[FloatArray]:
    """Every edge's line as drawn, ``(k, 2)`` points tail to head (:meth:`Graph.edge_line`)."""
    ends = np.stack([np.column_stack([graph.x[graph.tail], graph.y[graph.tail]]),
                     np.column_stack([graph.x[graph.head], graph.y[graph.head]])], axis=1)
    if graph.shape_ptr is None:
        return list(ends)
    return [graph.edge_line(e) for e in range(graph.n_edges)]


def line_lengths(graph: Graph) -> FloatArray:
    """The length in metres of every edge's line as drawn (its shape, else straight)."""
    return np.array([float(np.hypot(*np.diff(line, axis=0).T).sum())
                     for line in edge_lines(graph)])


def shapely_lines(lines: list[FloatArray]) -> Any:
    """The shapely LineStrings of ragged ``(k, 2)`` point arrays, built in one call."""
    from shapely import linestrings

    if not lines:
        return np.array([], dtype=object)
    sizes = np.array([len(line) for line in lines])
    return linestrings(np.concatenate(lines), indices=np.repeat(np.arange(len(lines)), sizes))
