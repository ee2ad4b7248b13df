"""Reachability as GIS features: one GeoJSON FeatureCollection, or a GeoPackage of two layers.

``reachability_geojson`` writes one RFC 7946 FeatureCollection per map and configuration:
every node a Point, every road segment a LineString drawn as the street runs, with the
truly reachable set, and given a belief the learned set ``D^t``, the frontier set and each
node's success probability (DESIGN §6). Every feature says its ``kind`` (``node`` or
``edge``), so GIS tools split the collection by it (``ogr2ogr -where "kind = 'node'"``).
``write_gpkg`` writes the same features as a GeoPackage with a ``nodes`` and a ``streets``
layer through pyogrio, booleans as booleans. Maps read from OpenStreetMap (they carry
:attr:`~dronerange.graph.Graph.crs`) are written in longitude/latitude (EPSG:4326), so QGIS
and kepler.gl place them as they are; generated maps have no place on Earth and are written
in their local metres, with a CRS that says so.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dronerange import constants as k
from dronerange.configuration import Configuration
from dronerange.errors import ParameterError
from dronerange.geo._crs import (
    LOCAL_CRS_NOTE,
    LOCAL_CRS_WKT,
    WGS84,
    edge_lines,
    shapely_lines,
    street_edges,
    to_lonlat,
)

if TYPE_CHECKING:
    from dronerange.maps import World

GPKG_LAYERS = ("nodes", "streets")
LEARNED_NODE_KEYS = ("learned_reachable", "frontier", "probability", "predicted_trip_energy_j")


def _clean(value: float) -> float | None:
    return None if not math.isfinite(value) else round(float(value), 3)


@dataclass(frozen=True)
class Features:
    """The map's nodes and streets as columns and geometries, in one frame.

    ``points`` is ``(n, 2)``, ``lines`` one ``(k, 2)`` array a street; in lon/lat when
    ``geographic``, else in the map's local metres. ``nodes`` and ``streets`` map a
    column name to its values (plain scalars; None where unknown).
    """

    nodes: dict[str, list[Any]]
    streets: dict[str, list[Any]]
    points: np.ndarray
    lines: list[np.ndarray]
    geographic: bool


def reachability_features(world: World, config: Configuration, *, belief: Any | None = None,
                          phi: float = k.PHI) -> Features:
    """The columns and geometries that the GeoJSON and the GeoPackage are written from."""
    from dronerange.evaluation import frontier_set
    from dronerange.planning import (
        probabilistic_reachable,
        success_probability,
        truly_reachable,
    )

    if not 0.0 <= phi <= 1.0:
        raise ParameterError(f"phi must be in [0, 1], got {phi}")
    g = world.graph
    loaded, empty = world.true_energies(config)
    budget_j = world.budget_for(config)  # less take-off and landing (docs/physics.md)
    truth, out_j, back_j = truly_reachable(world.kernel, loaded, empty, budget_j)
    nodes: dict[str, list[Any]] = {
        "id": list(range(g.n_nodes)),
        "base": [i == g.base for i in range(g.n_nodes)],
        "truly_reachable": [bool(v) for v in truth],
        "true_trip_energy_j": [_clean(v) for v in out_j + back_j],
    }
    if g.osm_id is not None:
        nodes["osm_id"] = [int(v) for v in g.osm_id]
    nodes.update({key: [None] * g.n_nodes for key in LEARNED_NODE_KEYS})
    predicted: np.ndarray | None = None
    if belief is not None:
        lm, lv, em, ev = belief.trip_moments(config)
        out, back = world.kernel.trees([(lm, lv, True), (em, ev, False)])
        learned = probabilistic_reachable(out, back, budget_j, phi)
        p = success_probability(out.dist + back.dist, out.variance + back.variance,
                                budget_j)
        nodes["learned_reachable"] = [bool(v) for v in learned]
        nodes["frontier"] = [bool(v) for v in frontier_set(world, learned)]
        nodes["probability"] = [float(v) for v in p]
        nodes["predicted_trip_energy_j"] = [_clean(v) for v in out.dist + back.dist]
        predicted = np.asarray(lm, dtype=np.float64)

    twin = {(int(t), int(h)): e for e, (t, h) in enumerate(zip(g.tail, g.head, strict=True))}
    rows = []
    for e in street_edges(g):
        u, v = int(g.tail[e]), int(g.head[e])
        r = twin.get((v, u))
        rows.append({
            "id": int(e), "u": u, "v": v, "two_way": r is not None,
            "length_m": _clean(g.length_m[e]), "heading_deg": _clean(g.heading_deg[e]),
            "energy_loaded_j": _clean(loaded[e]), "energy_empty_j": _clean(empty[e]),
            "reverse_energy_loaded_j": None if r is None else _clean(loaded[r]),
            "reverse_energy_empty_j": None if r is None else _clean(empty[r]),
            "truly_reachable": bool((truth[u] or u == g.base) and (truth[v] or v == g.base)),
            "predicted_energy_loaded_j": None if predicted is None else _clean(predicted[e]),
            "flown": None if belief is None else bool(belief.flown[e] or (
                r is not None and belief.flown[r])),
        })
    streets = {key: [row[key] for row in rows] for key in rows[0]} if rows else {}
    metres = edge_lines(g)
    chosen = [metres[int(e)] for e in street_edges(g)]
    points = np.column_stack([g.x, g.y])
    if g.crs:
        flat = np.concatenate([points, *chosen]) if chosen else points
        lon, lat = to_lonlat(g.crs, flat[:, 0], flat[:, 1])
        flat = np.column_stack([lon, lat])
        points, at, lines = flat[:g.n_nodes], g.n_nodes, []
        for line in chosen:
            lines.append(flat[at: at + len(line)])
            at += len(line)
        chosen = lines
    return Features(nodes=nodes, streets=streets, points=points, lines=chosen,
                    geographic=bool(g.crs))


def reachability_geojson(world: World, config: Configuration, *, belief: Any | None = None,
                         phi: float = k.PHI, label: str | None = None) -> dict[str, Any]:
    """A FeatureCollection of the map's nodes (Points) and road segments (LineStrings).

    Node properties: ``kind`` (``"node"``), ``id``, ``base``, ``truly_reachable``,
    ``true_trip_energy_j`` (the cheapest outbound plus return true energy) and, with
    ``belief`` (else null), ``learned_reachable``, ``frontier``, ``probability`` (of the
    mean-shortest trip, alpha = 0) and ``predicted_trip_energy_j``. A segment flown both
    ways is one LineString ``u -> v`` (``kind`` ``"edge"``), drawn through the street's
    own shape where the map has one, with both directions' energies:
    ``energy_loaded_j`` (``u -> v`` with the payload), ``reverse_energy_loaded_j`` and the
    ``_empty_j`` pair, and with a belief ``predicted_energy_loaded_j`` and ``flown``.
    Every value is a plain scalar, so kepler.gl and QGIS read each property as one column.
    Feature ids are unique (node ``i`` is ``i``, edge ``e`` is ``n_nodes + e``), so GDAL
    keeps them as feature ids.
    """
    f = reachability_features(world, config, belief=belief, phi=phi)
    digits = 7 if f.geographic else 3  # ~1 cm in degrees; 1 mm in metres

    def coords(xy: np.ndarray) -> list[list[float]]:
        return [[round(float(a), digits), round(float(b), digits)] for a, b in xy]

    points = coords(f.points)
    n = len(points)
    features: list[dict[str, Any]] = [
        {"type": "Feature", "id": i, "geometry": {"type": "Point", "coordinates": points[i]},
         "properties": {"kind": "node", **{key: values[i] for key, values in
                                           f.nodes.items()}}}
        for i in range(n)
    ]
    for j, line in enumerate(f.lines):
        props = {"kind": "edge", **{key: values[j] for key, values in f.streets.items()}}
        features.append({"type": "Feature", "id": n + int(props["id"]),
                         "geometry": {"type": "LineString", "coordinates": coords(line)},
                         "properties": props})
    doc: dict[str, Any] = {"type": "FeatureCollection"}
    if not f.geographic:
        # RFC 7946 dropped the crs member and means WGS84; GDAL (QGIS) still reads it, so
        # metres are not placed as degrees off the coast of Africa.
        doc["crs"] = {"type": "name", "properties": {"name": LOCAL_CRS_WKT}}
    else:
        xy = np.concatenate([f.points, *f.lines])
        doc["bbox"] = [round(float(v), 7) for v in (*xy.min(axis=0), *xy.max(axis=0))]
    doc["dronerange"] = _metadata(world, config, belief=belief, phi=phi, label=label,
                                  geographic=f.geographic)
    doc["features"] = features
    return doc


def write_gpkg(world: World, config: Configuration, path: str | Path, *,
               belief: Any | None = None, phi: float = k.PHI) -> Path:
    """A GeoPackage of the GeoJSON's features: layers ``nodes`` (Points), ``streets`` (lines).

    Written through geopandas and pyogrio. Each layer has only its own columns, with their
    types (booleans stay booleans); without a belief the learned columns are left out
    rather than written empty. Lon/lat (EPSG:4326) for OSM maps, the local engineering
    CRS for generated maps.
    """
    target = check_gpkg_path(path)
    try:
        import geopandas as gpd
        from shapely import points
    except ImportError as exc:  # pragma: no cover - the osm extra brings both
        raise ParameterError("gpkg needs geopandas and pyogrio (pip install "
                             "'dronerange[osm]')") from exc
    f = reachability_features(world, config, belief=belief, phi=phi)
    crs = WGS84 if f.geographic else LOCAL_CRS_WKT
    node_columns = {key: values for key, values in f.nodes.items()
                    if belief is not None or key not in LEARNED_NODE_KEYS}
    street_columns = {key: values for key, values in f.streets.items()
                      if belief is not None or key not in ("predicted_energy_loaded_j",
                                                           "flown")}
    nodes = gpd.GeoDataFrame(_typed(node_columns), geometry=points(f.points), crs=crs)
    streets = gpd.GeoDataFrame(_typed(street_columns),
                               geometry=shapely_lines(f.lines), crs=crs)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.unlink(missing_ok=True)  # a fresh file: no layers left from an older map
    for name, frame in zip(GPKG_LAYERS, (nodes, streets), strict=True):
        frame.to_file(target, layer=name, driver="GPKG", engine="pyogrio")
    return target


def _typed(columns: dict[str, list[Any]]) -> dict[str, Any]:
    """Columns as numpy arrays where every value is known (bool stays bool), else as given."""
    import pandas as pd

    out: dict[str, Any] = {}
    for key, values in columns.items():
        if all(isinstance(v, bool) for v in values):
            out[key] = np.array(values, dtype=bool)
        elif all(isinstance(v, int) and not isinstance(v, bool) for v in values):
            out[key] = np.array(values, dtype=np.int64)
        else:  # floats with None (an unreachable node's energy) become NaN
            out[key] = pd.array([np.nan if v is None else v for v in values], dtype="float64")
    return out


def check_gpkg_path(path: str | Path) -> Path:
    """``path`` if it names a GeoPackage (.gpkg), else a ParameterError."""
    target = Path(path)
    if target.suffix.lower() != ".gpkg":
        raise ParameterError(f"gpkg must end in .gpkg, got {target}")
    return target


def write_exports(world: World, config: Configuration, *, geojson: Path | None = None,
                  gpkg: Path | None = None, belief: Any | None = None, phi: float = k.PHI,
                  label: str | None = None) -> list[Path]:
    """Write ``--geojson`` and ``--gpkg`` files (those given); returns the paths written."""
    written = []
    if geojson is not None:
        written.append(write_geojson(reachability_geojson(world, config, belief=belief,
                                                          phi=phi, label=label), geojson))
    if gpkg is not None:
        written.append(write_gpkg(world, config, gpkg, belief=belief, phi=phi))
    return written


def _metadata(world: World, config: Configuration, *, belief: Any | None, phi: float,
              label: str | None, geographic: bool) -> dict[str, Any]:
    """What the file shows and how it was made (a foreign member; readers ignore it)."""
    import dronerange

    return {
        "map": world.spec, "label": label or world.spec, "fingerprint": world.fingerprint,
        "coordinates": "lon/lat (EPSG:4326)" if geographic else LOCAL_CRS_NOTE,
        "source_crs": world.graph.crs, "budget_j": round(world.budget_j, 1),
        "payload_kg": config.payload_kg, "wind_speed": config.wind_speed,
        "wind_direction_deg": config.wind_direction_deg,
        "phi": phi if belief is not None else None, "base": world.graph.base,
        "version": getattr(dronerange, "__version__", None),
    }


def check_geojson_path(path: str | Path) -> Path:
    """``path`` if it names a GeoJSON file (.geojson or .json), else a ParameterError."""
    target = Path(path)
    if target.suffix.lower() not in (".geojson", ".json"):
        raise ParameterError(f"geojson must end in .geojson or .json, got {target}")
    return target


def write_geojson(doc: dict[str, Any], path: str | Path) -> Path:
    """Write a GeoJSON document (strict JSON: no NaN) to ``path``; returns the path."""
    target = check_geojson_path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(json.dumps(doc, allow_nan=False, separators=(",", ":")) + "\n",
                      encoding="utf-8")
    return target
