"""OpenStreetMap road networks as flight graphs: the ``osm`` and ``city`` map kinds.

Reads OSM XML (``.osm``, ``.osm.gz``, ``.osm.bz2``) and OSM PBF (``.osm.pbf``)
through pyosmium, OSMnx GraphML (``.graphml``, projected or not) through osmnx,
and downloads ``osm:place=...`` / ``osm:point=LAT/LON`` through osmnx when the
machine is online. osmnx and pyosmium are the optional ``osm`` extra: they are
imported inside the functions that need them, never at module import, so the
core runs without them.

Pipeline (each step an option of the spec, defaults in brackets; docs/maps.md):

1. **read** the ways of the requested ``network`` type [``drive``], using the
   same tag filters as osmnx's ``network_type`` (``drive``, ``drive_service``,
   ``walk``, ``bike``, ``all``, ``all_public``);
2. **project** node positions to metres in the local UTM zone (pyproj); the
   zone's CRS becomes :attr:`dronerange.graph.Graph.crs`;
3. **crop** a square of side ``crop`` metres [2000; ``city`` presets use the
   paper's side] around ``centre=LAT/LON`` [the data's centre]; skipped, with a
   note, when the extract already fits inside the square; ``crop=0`` disables it;
4. **simplify** with ``osmnx.simplify_graph`` [true]: chains of degree-2 nodes
   become one edge whose length is the road's length along its geometry;
5. **directions**: every road segment flown both ways [``oneway=ignore``];
   ``oneway=respect`` keeps one-way streets one-way;
6. **clean** with :meth:`dronerange.graph.Graph.from_edges`: self-loops dropped,
   parallel edges merged keeping the shortest, zero lengths raised to 0.1 m, the
   largest strongly connected component kept. Node ids become ``0..n-1``; the
   OSM node id is kept as ``osm_id``. Heading = bearing from tail to head.

A cleaned graph is cached on disk (``DRONERANGE_CACHE_DIR``, else
``$XDG_CACHE_HOME/dronerange``, else ``~/.cache/dronerange``), keyed by the
file's SHA-256 and the options, so a sweep parses each city once.

The package, by task (osmnx's layout: private helpers, one public surface here):
``_filters`` (network-type tag filters), ``_options`` (load options), ``_readers``
(XML/PBF/GraphML), ``_pipeline`` (project, crop, simplify, clean; ``load_file``),
``_cache`` (cleaned graphs on disk), ``_cities`` (data folder, presets),
``_download`` (osmnx downloads), ``_kinds`` (the ``osm``/``city`` map kinds).
"""

from __future__ import annotations

# The public surface; the private helpers live in their modules (``osm._cache`` ...).
from dronerange.errors import MapDataError, MapSpecError
from dronerange.osm._cache import (
    CACHE_DIR_ENV,
    CACHE_FORMAT,
    cache_dir,
)
from dronerange.osm._cities import (
    CITIES,
    DATA_DIR_ENV,
    City,
    city_file,
    city_specs,
    data_dir_candidates,
    describe_cities,
    resolve_data_dir,
)
from dronerange.osm._download import (
    DOWNLOAD_TIMEOUT_S,
    download,
)
from dronerange.osm._filters import DEFAULT_NETWORK, NETWORK_FILTERS, way_passes
from dronerange.osm._kinds import (
    build_city,
    build_osm,
)
from dronerange.osm._options import (
    DEFAULT_CROP_M,
    ONEWAY_MODES,
    LoadOptions,
    parse_point,
)
from dronerange.osm._pipeline import (
    PROJECTED_CRS_KEY,
    load_file,
)
from dronerange.osm._readers import (
    GRAPHML_SUFFIXES,
    PBF_SUFFIXES,
    XML_SUFFIXES,
)

__all__ = [
    "CACHE_DIR_ENV", "CACHE_FORMAT", "CITIES", "DATA_DIR_ENV", "DEFAULT_CROP_M",
    "DEFAULT_NETWORK", "DOWNLOAD_TIMEOUT_S", "GRAPHML_SUFFIXES", "NETWORK_FILTERS",
    "ONEWAY_MODES", "PBF_SUFFIXES", "PROJECTED_CRS_KEY", "XML_SUFFIXES", "City", "LoadOptions",
    "MapDataError", "MapSpecError", "build_city", "build_osm", "cache_dir", "city_file",
    "city_specs", "data_dir_candidates", "describe_cities", "download", "load_file",
    "parse_point", "resolve_data_dir", "way_passes",
]
