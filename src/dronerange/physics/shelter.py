"""Building shelter: the share of the wind each edge does not feel (DESIGN §4)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from dronerange import constants as k
from dronerange.graph import FloatArray, Graph

if TYPE_CHECKING:
    pass


def place_shelter(graph: Graph, rng: np.random.Generator) -> FloatArray:
    """Per-edge shelter ``h_e`` in [0, SHELTER_CAP] from random building sites.

    Sites lie at uniform random points along edges (chosen in proportion to
    length), ``BUILDING_SITES_PER_KM2`` per km^2 of the map's bounding box. A site
    shelters an edge midpoint at distance ``r`` by ``h0 * exp(-(r / R)^2)``; shelters
    of several sites combine as ``1 - prod(1 - h)``, so shelter is spatially
    correlated and a global regression cannot explain it.
    """
    from scipy.spatial import cKDTree
    width = float(graph.x.max() - graph.x.min())
    height = float(graph.y.max() - graph.y.min())
    area_km2 = max(width * height, 1.0) / 1e6
    sites = max(1, round(k.BUILDING_SITES_PER_KM2 * area_km2))
    weights = graph.length_m / graph.length_m.sum()
    edge = rng.choice(graph.n_edges, size=sites, p=weights)
    t = rng.uniform(0.0, 1.0, sites)
    sx = graph.x[graph.tail[edge]] * (1 - t) + graph.x[graph.head[edge]] * t
    sy = graph.y[graph.tail[edge]] * (1 - t) + graph.y[graph.head[edge]] * t
    strength = rng.uniform(*k.BUILDING_SHELTER_RANGE, sites)
    radius = rng.uniform(*k.BUILDING_RADIUS_RANGE_M, sites)

    mids = np.column_stack([graph.mid_x, graph.mid_y])
    reach = 3.0 * k.BUILDING_RADIUS_RANGE_M[1]
    tree = cKDTree(np.column_stack([sx, sy]))
    pairs = tree.sparse_distance_matrix(cKDTree(mids), reach, output_type="coo_matrix")
    site_idx, edge_idx, dist = pairs.row, pairs.col, pairs.data
    h = strength[site_idx] * np.exp(-((dist / radius[site_idx]) ** 2))
    log_open = np.zeros(graph.n_edges)
    np.add.at(log_open, edge_idx, np.log1p(-h))
    return np.minimum(1.0 - np.exp(log_open), k.SHELTER_CAP)
