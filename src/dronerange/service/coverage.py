"""What the base can promise: each node's success probability, ``D^t`` and its frontier.

A coverage read holds the belief's lock only to fetch two bucket moment vectors
(immutable arrays, cached per belief version), then runs its shortest-path trees
outside the lock on its own per-thread
:class:`~dronerange.planning.TreeKernel` (a kernel overwrites its CSR data on
every call, so it is never shared between threads). Answers are cached per
(loaded bucket, empty bucket, phi) and belief version: moments depend on the
configuration only through its two buckets. Where the graph knows where its nodes are,
coverage is also a GeoJSON FeatureCollection of node points (:func:`coverage_geojson`).
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from dronerange.belief import Belief, bucket_of
from dronerange.configuration import Configuration
from dronerange.evaluation import frontier_set
from dronerange.maps import World
from dronerange.planning import TreeKernel, probabilistic_reachable, success_probability
from dronerange.strategies import StrategyParams

COVERAGE_CACHE_SIZE = 256


class CoverageReader:
    """Coverage at a configuration from the live belief, for any number of reader threads."""

    def __init__(self, world: World, belief: Belief, belief_lock: threading.Lock,
                 budget_j: float) -> None:
        self.world = world
        self.graph = world.graph
        self.engine = world.engine
        self.belief = belief
        self.belief_lock = belief_lock
        self.budget_j = budget_j
        self._local = threading.local()
        self._cache: dict[tuple[int, int, float, float], tuple[int, dict[str, Any]]] = {}

    def kernel(self) -> TreeKernel:
        """The calling thread's own tree kernel (never the world's, never another thread's)."""
        kernel: TreeKernel | None = getattr(self._local, "kernel", None)
        if kernel is None:
            kernel = self._local.kernel = TreeKernel(self.graph, engine=self.engine)
        return kernel

    def _compute(self, moments: tuple[np.ndarray, ...], phi: float, budget_j: float
                 ) -> dict[str, Any]:
        lm, lv, em, ev = moments
        kernel = self.kernel()
        out = kernel.tree(lm, lv, outbound=True)
        back = kernel.tree(em, ev, outbound=False)
        p = success_probability(out.dist + back.dist, out.variance + back.variance, budget_j)
        learned = probabilistic_reachable(out, back, budget_j, phi)
        frontier = frontier_set(self.world, learned)
        return {
            "probability": [float(v) for v in p],
            "expected_energy_j": [float(v) for v in out.dist + back.dist],
            "reachable": [int(v) for v in np.flatnonzero(learned)],
            "frontier": [int(v) for v in np.flatnonzero(frontier)],
        }

    def coverage(self, config: Configuration, phi: float) -> dict[str, Any]:
        """Each node's success probability (alpha = 0), ``D^t`` and its frontier set."""
        StrategyParams(phi=phi)
        # The edges get the budget left after take-off and landing (all of it under paper).
        budget_j = self.budget_j - self.world.trip_fixed_j(config)
        key = (bucket_of(config), bucket_of(config.empty()), phi, budget_j)
        moments: tuple[np.ndarray, ...] = ()
        with self.belief_lock:
            version = self.belief.version
            cached = self._cache.get(key)
            if cached is None or cached[0] != version:
                cached = None
                moments = (*self.belief.moments_for(config),
                           *self.belief.moments_for(config.empty()))
            n_measurements = self.belief.n_measurements
        if cached is None:
            part = self._compute(moments, phi, budget_j)
            if len(self._cache) >= COVERAGE_CACHE_SIZE:
                self._cache.clear()
            self._cache[key] = cached = (version, part)
        return {
            "payload_kg": config.payload_kg, "wind_speed": config.wind_speed,
            "wind_direction_deg": config.wind_direction_deg, "phi": phi,
            "budget_j": self.budget_j, "base": self.graph.base,
            "measurements": n_measurements, **cached[1],
        }


def node_lonlat(graph: Any) -> tuple[list[float], list[float]] | None:
    """WGS84 longitude and latitude of every node, when the graph knows them.

    A graph may carry ``lon``/``lat`` arrays, or a ``crs`` (any pyproj CRS string) for
    its ``x``/``y``, as ``osm:`` and ``city:`` maps do (:attr:`dronerange.graph.Graph.crs`);
    the built-in random and grid maps have neither.
    """
    lon, lat = getattr(graph, "lon", None), getattr(graph, "lat", None)
    if lon is not None and lat is not None:
        return [float(v) for v in lon], [float(v) for v in lat]
    crs = getattr(graph, "crs", None)
    if not crs:
        return None
    try:
        from pyproj import Transformer
    except ImportError:
        return None
    lon, lat = Transformer.from_crs(crs, "EPSG:4326", always_xy=True).transform(graph.x, graph.y)
    return [float(v) for v in lon], [float(v) for v in lat]


def coverage_geojson(coords: tuple[list[float], list[float]], doc: dict[str, Any]
                     ) -> dict[str, Any]:
    """A FeatureCollection of node points (``[lon, lat]``) with the coverage's properties."""
    lon, lat = coords
    reach = set(doc["reachable"])
    front = set(doc["frontier"])
    features = [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [lon[i], lat[i]]},
         "properties": {"id": i, "probability": p, "reachable": i in reach,
                        "frontier": i in front, "base": i == doc["base"]}}
        for i, p in enumerate(doc["probability"])
    ]
    return {"type": "FeatureCollection", "features": features}
