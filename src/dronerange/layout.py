"""A world's node and edge layout at one configuration, as JSON-ready data.

``dronerange reachable --json`` prints it and the service's ``/map`` serves it (with
longitudes and latitudes added): nodes with their metres (and OSM ids), edges with their
true energies, and the truly reachable set. An edge that is not straight also carries its
``shape``: the street's points between its two ends, ``[[x, y], ...]`` in the nodes'
metres, and for a map on Earth ``shape_lonlat``, the same as ``[[lon, lat], ...]``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dronerange.configuration import Configuration


def layout(world: Any, config: Configuration) -> dict[str, Any]:
    """The node/edge layout shared by ``reachable --json`` and the service's ``/map``."""
    from dronerange.planning import truly_reachable

    g = world.graph
    loaded = world.true_energy(config)
    empty = world.true_energy(config.empty())
    mask, _, _ = truly_reachable(world.kernel, loaded, empty, world.budget_for(config))
    nodes = [{"id": i, "x": float(g.x[i]), "y": float(g.y[i])} for i in range(g.n_nodes)]
    if g.osm_id is not None:
        for node, osm in zip(nodes, g.osm_id, strict=True):
            node["osm_id"] = int(osm)
    edges = [
        {"id": e, "u": int(g.tail[e]), "v": int(g.head[e]), "length_m": float(g.length_m[e]),
         "heading_deg": float(g.heading_deg[e]), "energy_loaded_j": float(loaded[e]),
         "energy_empty_j": float(empty[e])}
        for e in range(g.n_edges)
    ]
    _add_shapes(g, edges)
    return {"map": world.spec, "budget_j": world.budget_j, "base": g.base,
            "payload_kg": config.payload_kg, "wind_speed": config.wind_speed,
            "wind_direction_deg": config.wind_direction_deg, "nodes": nodes, "edges": edges,
            "reachable": [int(v) for v in np.flatnonzero(mask)]}


def _add_shapes(g: Any, edges: list[dict[str, Any]]) -> None:
    """Give each bent edge its ``shape`` (metres) and, on Earth, ``shape_lonlat``."""
    if g.shape_ptr is None:
        return
    ptr, xy = g.shape_ptr, g.shape_xy
    lonlat = None
    if g.crs:
        from dronerange.geo import to_lonlat

        lon, lat = to_lonlat(g.crs, xy[:, 0], xy[:, 1])
        lonlat = np.column_stack([lon, lat])
    for e in np.flatnonzero(np.diff(ptr) > 0):
        start, stop = int(ptr[e]), int(ptr[e + 1])
        edges[e]["shape"] = [[round(float(a), 3), round(float(b), 3)] for a, b in xy[start:stop]]
        if lonlat is not None:
            edges[e]["shape_lonlat"] = [[round(float(a), 7), round(float(b), 7)]
                                        for a, b in lonlat[start:stop]]
