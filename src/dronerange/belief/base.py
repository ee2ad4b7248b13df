"""The belief interface: per-bucket normal beliefs over edge energies, learned from flights.

A belief holds, for each of the 100 buckets and each edge, either a known mean (of the
measurements in that bucket; variance 0) or a normal belief: the prior blended toward a
learned model near flown edges (DESIGN §5). Bucket vectors are built lazily, only when a
decision or an evaluation asks, and cached until the next update.

A new belief implements **one** public hook, :meth:`Belief.model` (the learned model's mean
and sigma per edge at a bucket centre); it may also override :meth:`Belief.observe` to keep
more statistics per measurement, and :meth:`Belief.state` / :meth:`Belief.restore` to save
them. Everything else (``moments``, ``moments_for``, ``trip_moments``) is derived: a
belief whose moments are not per bucket overrides ``moments_for`` and ``tree_key``, and
``trip_moments`` always goes through ``moments_for``.
"""

from __future__ import annotations

import itertools
from abc import ABC, abstractmethod
from collections.abc import Hashable, Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from dronerange import constants as k
from dronerange.belief.buckets import (
    BUCKETS_PER_PAYLOAD,
    CENTRES,
    N_FEATURES,
    bucket_of,
    cos_toward,
    features,
    regression_line,
)
from dronerange.belief.stats import KnownStats, PriorRatios
from dronerange.configuration import Configuration
from dronerange.errors import MeasurementError, ParameterError
from dronerange.graph import FloatArray, Graph, IntArray

if TYPE_CHECKING:
    from scipy.spatial import cKDTree

_EYE = np.eye(N_FEATURES)
_UIDS = itertools.count()  # a fresh number for every belief object (copies included)

Moments = tuple[FloatArray, FloatArray]


class Belief(ABC):
    """Per-bucket normal beliefs over edge energies, learned from measurements.

    Parameters
    ----------
    graph
        The flight graph.
    rng
        Draws the prior's ratios ``r ~ U(0.5, 1.5)`` per bucket and edge.
    c1, c2
        The blend weight ``w = min(1, c1 exp(-c2 d))`` toward the model.
    ridge, min_measurements
        The regression's ridge and the measurements it needs before it is used.
    prior_ratio
        Given ratios instead of drawn ones (a reloaded belief).
    prior_k_j_per_m
        The prior's calm-air joules per metre ``k`` (the world's energy model sets it).
    sigma_scale
        A factor on the sigma of unknown edges (prior and regression; known edges keep
        sigma 0). 1 (the default) is the paper's belief; the sensitivity study
        (``reproduce sensitivity``) tries an understated sigma (< 1).
    """

    name: ClassVar[str]
    plugin_version: ClassVar[str] = "1"  # the registry's version (bump when moments change)
    joint_moments: ClassVar[bool] = False  # covariances between edges (belief/protocol.py)

    def __init__(self, graph: Graph, rng: np.random.Generator, *,  # noqa: PLR0913  (options)
                 c1: float = k.C1, c2: float = k.C2_PER_M, ridge: float = k.RIDGE,
                 min_measurements: int = k.MIN_REGRESSION_MEASUREMENTS,
                 prior_ratio: FloatArray | None = None,
                 prior_k_j_per_m: float = k.PRIOR_K_J_PER_M,
                 sigma_scale: float = 1.0) -> None:
        self.graph = graph
        self.uid = next(_UIDS)
        self.c1, self.c2, self.ridge, self.min_measurements = c1, c2, ridge, min_measurements
        e = graph.n_edges
        # Big maps redraw the prior's rows on demand instead of holding buckets x edges.
        self._prior = PriorRatios(e, rng, given=prior_ratio, lazy=e >= self.SPATIAL_MIN_EDGES)
        self._stats = KnownStats(e, sparse=e >= self.SPATIAL_MIN_EDGES)
        self.flown = np.zeros(e, dtype=bool)
        self.nearest_flown_m = np.full(e, np.inf)
        self.xtx = np.zeros((N_FEATURES, N_FEATURES))
        self.xty = np.zeros(N_FEATURES)
        self.yty = 0.0
        self.n_measurements = 0
        self.version = 0
        self._cache: dict[int, tuple[int, FloatArray, FloatArray]] = {}
        self._fit_version = -1
        self._coef = np.zeros(N_FEATURES)
        self._coef_list = [0.0] * N_FEATURES
        self._sigma_per_m = 0.0
        # Per-graph and per-flight caches of the bucket vectors' ingredients.
        self.prior_k_j_per_m = float(prior_k_j_per_m)
        scale = prior_k_j_per_m * graph.length_m  # the world's model sets k (physics/)
        self.prior_scale = scale
        self.prior_sigma = np.full(e, k.PRIOR_SIGMA_FACTOR) * scale
        if not (np.isfinite(sigma_scale) and sigma_scale > 0):
            raise ParameterError(f"sigma_scale must be a positive number, got {sigma_scale}")
        self.sigma_scale = float(sigma_scale)
        if self.sigma_scale != 1.0:
            self.prior_sigma *= self.sigma_scale
        self._min_mu = k.MIN_WEIGHT_PER_M * graph.length_m
        self._cos_by_direction: dict[float, FloatArray] = {}
        self._midpoint_tree: cKDTree | None = None
        self._flown_version = 0
        self._blend_key: tuple[int, float, float] | None = None
        self._blend = (np.zeros(e), np.ones(e))
        self._trips: dict[Configuration, tuple[int, tuple[FloatArray, FloatArray,
                                                            FloatArray, FloatArray]]] = {}
        # Per bucket: the measured edges and their mean energies (dropped on update).
        self._known: dict[int, tuple[IntArray, FloatArray]] = {}

    BUCKETS_KEPT = 16  # bucket vectors cached at once at least (a trip uses two)
    # ... and more while they fit in this many bytes: a panel of 16 configurations asks
    # for 16 loaded and up to 16 empty-leg buckets per evaluation, and refilling them
    # cost small maps 25% a request; a metro map keeps the 16.
    BUCKET_CACHE_BYTES = 32 * 2**20

    @property
    def prior_ratio(self) -> FloatArray:
        """The prior's ratios ``r``, ``(buckets, edges)`` (materialised on big maps)."""
        return self._prior.full()

    def prior_row(self, bucket: int) -> FloatArray:
        """The prior's ratios of one bucket."""
        return self._prior.row(bucket)

    @property
    def known_sum(self) -> FloatArray:
        """Measured joules summed per bucket and edge, ``(buckets, edges)`` (do not change it)."""
        return self._stats.dense()[0]

    @property
    def known_count(self) -> IntArray:
        """Measurements per bucket and edge, ``(buckets, edges)`` (do not change it)."""
        return self._stats.dense()[1]

    def __setstate__(self, state: dict[str, object]) -> None:
        """Copies and unpickled beliefs get a uid of their own: they learn apart."""
        self.__dict__.update(state)
        self.uid = next(_UIDS)

    def get_params(self) -> dict[str, Any]:
        """The belief's keyword options and their values (not the prior's ratios).

        ``make_belief(name, graph, rng, **belief.get_params())`` builds the same belief.

        >>> import numpy as np
        >>> from dronerange.belief import make_belief
        >>> from dronerange.maps import load_world
        >>> b = make_belief("paper:sigma_scale=0.5", load_world("grid:n=4").graph,
        ...                 np.random.default_rng(0))
        >>> b.get_params()["sigma_scale"], b.get_params()["c1"] == k.C1
        (0.5, True)
        """
        from dronerange.registry import option_defaults

        return {name: vars(self).get(name, default)
                for name, default in (option_defaults(type(self)) or {}).items()
                if name != "prior_ratio"}

    def tree_key(self, config: Configuration) -> Hashable:
        """The key under which a tree kernel may cache trees of ``trip_moments(config)``.

        ``(uid, version, bucket)`` while the moments depend on the bucket alone (neither
        ``moments_for`` nor ``trip_moments`` overridden), so configurations of one bucket
        share their trees, as the legs of a panel share their empty-leg bucket; else
        ``(uid, version, config)``. It changes whenever the moments can, and two beliefs
        (or a belief and its copy) never share one.
        """
        cls = type(self)
        if cls.moments_for is Belief.moments_for and cls.trip_moments is Belief.trip_moments:
            return (self.uid, self.version, bucket_of(config))
        return (self.uid, self.version, config)

    # --- learning ---------------------------------------------------------------

    def update(self, config: Configuration, edges: IntArray | Sequence[int],
               energy_j: FloatArray | Sequence[float]) -> None:
        """Learn from one leg flown under ``config``: one energy per edge flown.

        Raises :class:`~dronerange.errors.MeasurementError` (and learns nothing) when the
        lengths differ, an edge id is out of range or an energy is negative or not finite.
        """
        edges = np.asarray(edges, dtype=np.int64)
        energy = np.asarray(energy_j, dtype=np.float64)
        if edges.shape != energy.shape:
            raise MeasurementError("edges and energy_j must have the same length")
        if not len(edges):
            return
        if np.minimum.reduce(edges) < 0 or np.maximum.reduce(edges) >= self.graph.n_edges:
            raise MeasurementError(f"edge ids must be in [0, {self.graph.n_edges})")
        if not np.logical_and.reduce(np.isfinite(energy)) or np.minimum.reduce(energy) < 0:
            raise MeasurementError("energies must be finite and non-negative")
        bucket = bucket_of(config)
        self._known.pop(bucket, None)
        if not self._learn_natively(bucket, edges, energy):
            self._stats.add(bucket, edges, energy)
            new = edges[~self.flown[edges]]
            if len(new):
                new = np.unique(new)
                self.flown[new] = True
                self._note_flown(new)
        x = features(config, self.graph.heading_deg[edges])
        y = energy / self.graph.length_m[edges]
        self.xtx += x.T @ x
        self.xty += x.T @ y
        self.yty += float(y @ y)
        self.n_measurements += len(edges)
        self.observe(x, y, edges)
        self.version += 1

    def _learn_natively(self, bucket: int, edges: IntArray, energy: FloatArray) -> bool:
        """The leg's sums, flown mask and nearest-flown distances in one compiled call.

        On the native engine (``native_fill``), where the stats are dense rows and the
        distances brute force (small maps; ``native/src/learn.rs``, the same bits as the
        numpy below). False: nothing done, numpy does it.
        """
        if not (self.native_fill and self._nearest_by_brute_force()) or self._stats.sparse:
            return False
        from dronerange.engines import native_module
        module = native_module()
        if module is None or type(self)._note_flown is not Belief._note_flown:
            return False
        total, count = self._stats.row(bucket)
        g = self.graph
        new = module.learn_leg(total, count, self.flown, self.nearest_flown_m, g.mid_x, g.mid_y,
                               edges, energy)
        if len(new):
            self._flown_version += 1
        return True

    def _note_flown(self, new: IntArray) -> None:
        """Lower ``nearest_flown_m`` with newly flown edges.

        On small maps, by brute force: O(edges) per new edge, squared distances in blocks of
        new edges and one square root per edge at the end (today's arithmetic bit for bit).
        On maps of ``SPATIAL_MIN_EDGES`` edges or more, through a k-d tree of the edge
        midpoints: only edges within :meth:`learning_radius_m` of a new edge are touched.
        """
        if self._nearest_by_brute_force():
            self._note_flown_everywhere(new)
        else:
            self._note_flown_near(new, self.learning_radius_m())
        self._flown_version += 1

    def _nearest_by_brute_force(self) -> bool:
        """Whether new flown edges lower every edge's distance (small maps, or no radius)."""
        return (self.graph.n_edges < self.SPATIAL_MIN_EDGES
                or not np.isfinite(self.learning_radius_m()))

    # The index pays once a map has tens of thousands of edges (a brute-force pass over
    # 30,000 edges costs ~0.2 ms per new edge; the k-d tree touches a disc of the radius).
    SPATIAL_MIN_EDGES = 30_000
    # w below this makes no difference that matters: the blend moves a mean by
    # w |model - prior|, so at W_CUT = 1e-11 by at most 1e-11 times a model-to-prior gap
    # that a regression within 100x the prior keeps under 1e-9 of the mean.
    W_CUT = 1e-11

    def learning_radius_m(self) -> float:
        """The distance beyond which ``w = C1 exp(-C2 d)`` is below ``W_CUT``.

        On big maps ``nearest_flown_m`` stays ``inf`` farther than this from every flown
        edge (so ``w`` is 0 there instead of less than ``W_CUT``); ``inf`` when ``C2 <= 0`` or
        ``W_CUT <= 0`` (every distance matters: the brute force runs), 0 when ``C1 <= W_CUT``.
        """
        if self.c2 <= 0 or self.W_CUT <= 0:
            return np.inf
        if self.c1 <= self.W_CUT:
            return 0.0
        return float(np.log(self.c1 / self.W_CUT) / self.c2)

    def _note_flown_everywhere(self, new: IntArray) -> None:
        g = self.graph
        best: FloatArray | None = None
        for start in range(0, len(new), 8):
            block = new[start:start + 8]
            dx = g.mid_x - g.mid_x[block][:, None]
            dx *= dx
            dy = g.mid_y - g.mid_y[block][:, None]
            dy *= dy
            dx += dy
            d2 = dx.min(axis=0)
            best = d2 if best is None else np.minimum(best, d2, out=best)
        assert best is not None
        np.minimum(self.nearest_flown_m, np.sqrt(best), out=self.nearest_flown_m)

    def _note_flown_near(self, new: IntArray, radius: float) -> None:
        """Every edge within ``radius`` of a new edge, by one k-d tree query of the new edges.

        The distances that can lower ``w`` by ``W_CUT`` or more are all within it. Only the
        edges in the new edges' bounding box grown by ``radius`` are asked for their
        nearest new edge: one flight's new edges are a few hundred metres of street, so
        this touches a disc-sized box instead of every pair within the radius (a flight of
        50 new edges on a metro map: ~15 ms instead of ~60-90 ms for the 1.2 M pairs;
        the same distances bit for bit, tested).
        """
        from scipy.spatial import cKDTree
        g = self.graph
        x, y = g.mid_x[new], g.mid_y[new]
        box = ((g.mid_x >= x.min() - radius) & (g.mid_x <= x.max() + radius)
               & (g.mid_y >= y.min() - radius) & (g.mid_y <= y.max() + radius))
        candidates = np.flatnonzero(box)
        dist, _ = cKDTree(np.column_stack([x, y])).query(
            np.column_stack([g.mid_x[candidates], g.mid_y[candidates]]),
            distance_upper_bound=radius)
        near = dist <= radius
        edges = candidates[near]
        self.nearest_flown_m[edges] = np.minimum(self.nearest_flown_m[edges], dist[near])
        self.nearest_flown_m[new] = 0.0

    def blend_weights(self) -> tuple[FloatArray, FloatArray]:
        """``w = min(1, C1 exp(-C2 d))`` of every edge and ``1 - w``; cached per flight."""
        key = (self._flown_version, self.c1, self.c2)
        if key != self._blend_key:
            d = self.nearest_flown_m
            if self.graph.n_edges >= self.SPATIAL_MIN_EDGES and self.c1 >= 0 and self.c2 > 0:
                # Big maps: d is inf beyond the learning radius, where w is exactly 0;
                # the exponential runs on the edges near a flown one only.
                near = np.flatnonzero(d != np.inf)
                w = np.zeros(len(d))
                w[near] = np.minimum(1.0, self.c1 * np.exp(-self.c2 * d[near]))
            else:
                w = np.minimum(1.0, self.c1 * np.exp(-self.c2 * d))
            self._blend = (w, 1 - w)
            self._blend_key = key
        return self._blend

    def observe(self, x: FloatArray, y: FloatArray, edges: IntArray) -> None:  # noqa: B027
        """Optional hook: keep more statistics per measurement (default: none).

        ``x`` are the measurements' feature rows, ``y`` their joules per metre.
        """

    def fit(self) -> tuple[FloatArray, float]:
        """Ridge coefficients and RMS residual per metre; O(features^3), cached per version."""
        from scipy.linalg.lapack import dgesv
        if self._fit_version != self.version:
            a = self.xtx + self.ridge * _EYE
            _, _, solved, info = dgesv(a, self.xty)  # LAPACK gesv, as np.linalg.solve
            if info != 0:
                solved = np.linalg.solve(a, self.xty)  # raises the usual LinAlgError
            coef = np.asarray(solved, dtype=np.float64)
            rss = float(self.yty - 2 * coef @ self.xty + coef @ self.xtx @ coef)
            self._coef = coef
            self._coef_list = coef.tolist()
            self._sigma_per_m = float(np.sqrt(max(rss, 0.0) / max(self.n_measurements, 1)))
            if getattr(self, "sigma_scale", 1.0) != 1.0:  # old pickles have no attribute
                self._sigma_per_m *= self.sigma_scale
            self._fit_version = self.version
        return self._coef, self._sigma_per_m


    @property
    def regression_active(self) -> bool:
        """Whether the regression has the measurements it needs to be used."""
        return self.n_measurements >= self.min_measurements

    def cos_d(self, direction_deg: float) -> FloatArray:
        """``cos d`` of every edge for wind from ``direction_deg``, cached per direction."""
        cos_d = self._cos_by_direction.get(direction_deg)
        if cos_d is None:
            cos_d = cos_toward(direction_deg, self.graph.heading_deg)
            self._cos_by_direction[direction_deg] = cos_d
        return cos_d

    def regression_per_m(self, bucket: int) -> FloatArray:
        """The regression's joules per metre of every edge at the bucket's centre."""
        self.fit()
        a, b = regression_line(self._coef_list, bucket)
        return a + b * self.cos_d(CENTRES[bucket][2])

    # --- beliefs ------------------------------------------------------------------

    @abstractmethod
    def model(self, bucket: int) -> Moments:
        """The hook: the learned model's mean and sigma (joules) per edge at the bucket centre.

        Fresh or read-only arrays; the blend does not change them.
        """

    def moments(self, bucket: int) -> Moments:
        """Mean and variance of every edge's energy in ``bucket`` (read-only arrays).

        A stale bucket is filled together with its empty-leg partner (``bucket % 25``),
        which a trip asks for next.
        """
        cached = self._cache.get(bucket)
        if cached is None or cached[0] != self.version:
            partner = bucket % BUCKETS_PER_PAYLOAD
            other = self._cache.get(partner)
            fresh = partner == bucket or (other is not None and other[0] == self.version)
            self._fill([bucket] if fresh else [bucket, partner])
            cached = self._cache[bucket]
        return cached[1], cached[2]

    def moments_for(self, config: Configuration) -> Moments:
        """``moments(bucket_of(config))``."""
        return self.moments(bucket_of(config))

    def trip_moments(self, config: Configuration
                     ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``moments_for(config)`` then ``moments_for(config.empty())``: a trip's two legs.

        Cached per configuration and version: a request asks several times.
        """
        hit = self._trips.get(config)
        if hit is not None and hit[0] == self.version:
            return hit[1]
        result = (*self.moments_for(config), *self.moments_for(config.empty()))
        if len(self._trips) >= 4:
            self._trips.clear()
        self._trips[config] = (self.version, result)
        return result

    # The run sets this on the native engine (sim/step.py): a class that gives its bucket
    # terms (:meth:`_native_terms`) then fills its buckets in one compiled call, bit for bit
    # the numpy fill below (``native/src/belief.rs``).
    native_fill = False

    def _native_terms(self, buckets: list[int]
                      ) -> tuple[list[Any], FloatArray, FloatArray] | None:
        """The native fill's inputs: terms per bucket, the prior's scale, the shared variance.

        ``None`` (the default): this class fills with numpy. The terms are ``None`` (the
        prior alone), ``(wl, wl_cos, a, b)`` (the paper fold) or ``(1 - w, w, model mean)``.
        """
        return None

    def _prior_terms(self, buckets: list[int]) -> tuple[list[Any], FloatArray, FloatArray]:
        """The native fill's inputs before the regression (as :meth:`_moments_rows`)."""
        return [None] * len(buckets), self.prior_scale, self.prior_sigma * self.prior_sigma

    def _known_means(self, bucket: int) -> tuple[IntArray, FloatArray]:
        """The bucket's measured edges and mean energies, cached until it is updated."""
        known = self._known.get(bucket)
        if known is None:
            known = self._stats.means(bucket)
            self._known[bucket] = known
        return known

    def _native_rows(self, buckets: list[int]) -> tuple[FloatArray, FloatArray] | None:
        from dronerange.engines import native_module
        module = native_module()
        inputs = None if module is None or self._stats.sparse else self._native_terms(buckets)
        if inputs is None:
            return None
        terms, scale, shared = inputs
        known = [self._stats.row(b) for b in buckets]
        return module.bucket_rows(  # type: ignore[no-any-return, union-attr]
            [np.ascontiguousarray(self._prior.row(b), dtype=np.float64) for b in buckets],
            terms, [kn[0] for kn in known], [kn[1] for kn in known], scale, shared,
            self._min_mu)

    def _fill(self, buckets: list[int]) -> None:
        """Compute and cache the moments of several buckets together."""
        rows = self._native_rows(buckets) if self.native_fill else None
        if rows is not None:
            mu, var = rows
        else:
            mu, var = self._moments_rows(buckets)
            for row, bucket in enumerate(buckets):
                known = self._known_means(bucket)
                if len(known[0]):  # mu and var are this call's own arrays: overwrite in place
                    mu[row, known[0]] = known[1]
                    var[row, known[0]] = 0.0
            np.maximum(mu, self._min_mu, out=mu)
        mu.setflags(write=False)
        var.setflags(write=False)
        for row, bucket in enumerate(buckets):
            self._cache[bucket] = (self.version, mu[row], var[row])
        kept = max(self.BUCKETS_KEPT, self.BUCKET_CACHE_BYTES // (16 * self.graph.n_edges))
        if len(self._cache) > kept:  # stale versions first, then the oldest
            for old in [b for b, c in self._cache.items() if c[0] != self.version]:
                del self._cache[old]
            while len(self._cache) > kept:
                del self._cache[next(iter(self._cache))]

    def _moments_rows(self, buckets: list[int]) -> tuple[FloatArray, FloatArray]:
        """Means and variances of ``buckets`` before the measured edges: fresh (k, E) arrays."""
        if not self.regression_active:
            mu = self._prior.rows(buckets) * self.prior_scale
            var = np.empty_like(mu)
            var[:] = self.prior_sigma * self.prior_sigma
            return mu, var
        mu = np.empty((len(buckets), self.graph.n_edges))
        var = np.empty_like(mu)
        for row, bucket in enumerate(buckets):
            mu[row], sigma = self.blended(bucket)
            np.multiply(sigma, sigma, out=var[row])
        return mu, var

    def blended(self, bucket: int) -> Moments:
        """``(1 - w) prior + w model`` for the mean and the sigma (fresh arrays), DESIGN §5."""
        w, one_minus_w = self.blend_weights()
        model_mu, model_sigma = self.model(bucket)
        mu = one_minus_w * (self._prior.row(bucket) * self.prior_scale) + w * model_mu
        sigma = one_minus_w * self.prior_sigma + w * model_sigma
        return mu, sigma

    # --- persistence -----------------------------------------------------------------

    def state(self) -> dict[str, np.ndarray]:
        """Every array needed to restore this belief (the belief file's keys)."""
        return {
            "prior_ratio": self.prior_ratio, "known_sum": self.known_sum,
            "known_count": self.known_count, "flown": self.flown,
            "nearest_flown_m": self.nearest_flown_m, "xtx": self.xtx, "xty": self.xty,
            "yty": np.array(self.yty), "n_measurements": np.array(self.n_measurements),
            "params": np.array([self.c1, self.c2, self.ridge, self.min_measurements]),
        }

    def restore(self, state: dict[str, np.ndarray]) -> None:
        """Take the learned arrays of :meth:`state` (a ``KeyError`` names a missing one)."""
        self._known.clear()
        self._stats = KnownStats.from_dense(state["known_sum"], state["known_count"],
                                            sparse=self._stats.sparse)
        self.flown = state["flown"].copy()
        self.nearest_flown_m = state["nearest_flown_m"].copy()
        self.xtx, self.xty = state["xtx"].copy(), state["xty"].copy()
        self.yty = float(state["yty"])
        self.n_measurements = int(state["n_measurements"])
        self.version += 1
        self._flown_version += 1
