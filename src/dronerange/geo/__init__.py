"""Where a map is on Earth, and its export to GIS tools (GeoJSON, GeoPackage, networkx, geopandas).

Functions over a :class:`~dronerange.maps.World` (the map layer never imports this one):

=================================  ===========================================================
name                               what it gives
=================================  ===========================================================
``reachability_geojson``,          one RFC 7946 FeatureCollection of nodes and streets with
``write_geojson``                  their reachability (``--geojson``)
``write_gpkg``                     a GeoPackage with ``nodes`` and ``streets`` layers (``--gpkg``)
``write_exports``                  the ``--geojson`` and ``--gpkg`` files a command was given
``from_networkx``                  a World from an osmnx / networkx graph
``to_networkx``                    an osmnx-ready MultiDiGraph
``to_geodataframes``               ``(nodes, edges)`` in osmnx's ``graph_to_gdfs`` layout
``lonlat``, ``line_lengths``,      node lon/lat; each street's length as drawn; one edge a
``street_edges``, ``edge_lines``   road segment; every edge's line as it runs
=================================  ===========================================================

networkx, pyproj, shapely and geopandas are imported only when called (they come with the
``osm`` extra); the core never needs them. docs/geo.md has examples.
"""

from __future__ import annotations

from dronerange.geo._crs import (
    LOCAL_CRS_NOTE,
    LOCAL_CRS_WKT,
    LOCAL_PROJECTED_CRS,
    WGS84,
    edge_lines,
    frame_crs,
    is_local_crs,
    line_lengths,
    lonlat,
    street_edges,
    to_lonlat,
)
from dronerange.geo._features import (
    GPKG_LAYERS,
    Features,
    check_geojson_path,
    check_gpkg_path,
    reachability_features,
    reachability_geojson,
    write_exports,
    write_geojson,
    write_gpkg,
)
from dronerange.geo._networkx import (
    NETWORKX_KIND,
    from_networkx,
    street_counts,
    to_geodataframes,
    to_networkx,
)

__all__ = [
    "GPKG_LAYERS", "LOCAL_CRS_NOTE", "LOCAL_CRS_WKT", "LOCAL_PROJECTED_CRS", "NETWORKX_KIND",
    "WGS84", "Features", "check_geojson_path", "check_gpkg_path", "edge_lines", "frame_crs",
    "from_networkx", "is_local_crs", "line_lengths", "lonlat", "reachability_features",
    "reachability_geojson", "street_counts", "street_edges", "to_geodataframes", "to_lonlat",
    "to_networkx", "write_exports", "write_geojson", "write_gpkg",
]
