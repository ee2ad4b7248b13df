"""A world's node and edge layout at one configuration, as JSON-ready data.

``dronerange reachable --json`` prints it and the service's ``/map`` serves it (with
longitudes and latitudes added): nodes with their metres (and OSM ids), edges with their
true energies, and the truly reachable set.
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
    return {"map": world.spec, "budget_j": world.budget_j, "base": g.base,
            "payload_kg": config.payload_kg, "wind_speed": config.wind_speed,
            "wind_direction_deg": config.wind_direction_deg, "nodes": nodes, "edges": edges,
            "reachable": [int(v) for v in np.flatnonzero(mask)]}
