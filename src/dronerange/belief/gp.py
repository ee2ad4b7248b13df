"""The ``gp`` belief: a Gaussian process over energy per metre, with covariances.

The energy per metre of edge ``e`` under configuration ``c`` is ``f(e, c) = psi(e, c) . w``
with a Gaussian weight vector ``w`` (a Bayesian linear model in weight space, which is a GP
with the kernel ``psi(z) Sigma_0 psi(z')``). The features ``psi`` are

* the paper's six regression features ``[1, l, s^2, l s^2, s cos d, l s cos d]`` (the global
  physics, prior mean ``[k, 0, ...]``, so the prior mean is the paper prior's mean ``k``);
* ``D`` random Fourier features (Rahimi & Recht 2007) of an RBF kernel of amplitude
  ``sigma_f`` on ``u = (mid_x / l_s, mid_y / l_s, cos theta / l_h, sin theta / l_h,
  l / l_l, w_east / l_w, w_north / l_w)``: the edge midpoint, heading, payload and the wind
  vector (the direction it blows toward times its speed). They learn what the global
  regression cannot: local shelter, which changes with the wind.

Measurements ``y = joules / L`` have noise ``sigma_n`` per metre. The posterior is kept as
the precision matrix ``A = Sigma_0^-1 + Psi^T Psi / sigma_n^2`` and ``b``, so an update costs
``O(measured edges x (6 + D)^2)`` and a refit one Cholesky of ``(6 + D)^2``, never
``O(measurements)``. An edge's energy is ``L psi . w``; a trip's is ``a . w`` with
``a = sum L psi`` over both legs (each at its own configuration), so its variance is
``a^T A^-1 a`` = ``1^T Sigma 1`` over its edges, with every covariance
(:meth:`GPBelief.trip_variance`). Means of every edge cost two matrix-vector products per
configuration (``cos(p + q) = cos p cos q - sin p sin q`` with the edge part ``p`` cached);
the variances of every edge (:meth:`moments_for`, for the evaluation and for strategies that
plan on variances) cost ``O(E (6 + D)^2)``.

The features are fixed by a constant seed, so a saved belief restores exactly.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.linalg import cho_factor, cho_solve, solve_triangular

from dronerange import constants as k
from dronerange.belief.base import Belief
from dronerange.belief.buckets import bucket_centre, features
from dronerange.configuration import Configuration
from dronerange.graph import FloatArray, Graph, IntArray

N_RFF = 128  # D, random Fourier features
SIGMA_F = 0.15 * k.PRIOR_K_J_PER_M  # RBF amplitude, J/m
SIGMA_N = 0.02 * k.PRIOR_K_J_PER_M  # measurement noise, J/m
LENGTH_M = 150.0  # l_s: midpoints
LENGTH_HEADING = 1.0  # l_h: on (cos, sin) of the heading
LENGTH_PAYLOAD_KG = 0.5  # l_l
LENGTH_WIND = 4.0  # l_w: m/s on the wind vector
# Prior sd of the six linear weights: half of k at each feature's largest value.
_LINEAR_MAX = np.array([1.0, 1.0, 100.0, 100.0, 10.0, 10.0])
RFF_SEED = 0x6A5  # fixes the random features (not the prior): restores need no arrays


class GPBelief(Belief):
    """A GP over energy per metre (6 regression + ``D`` random Fourier features).

    Parameters
    ----------
    graph, rng
        As every belief (``rng`` draws the unused bucket prior, keeping streams aligned).
    n_features
        ``D``; larger approximates the RBF kernel better and costs ``O(D^2)`` per edge.
    **params
        The base belief's (``c1``, ``c2``, ...), kept for its bookkeeping.
    """

    name = "gp"
    joint_moments = True  # trip_mean_variance: 1^T Sigma 1 over a trip (belief/protocol.py)

    def __init__(self, graph: Graph, rng: np.random.Generator, *, n_features: int = N_RFF,
                 **params: object) -> None:
        super().__init__(graph, rng, **params)  # type: ignore[arg-type]
        self.n_features = int(n_features)
        dim = 6 + self.n_features
        frng = np.random.default_rng(RFF_SEED)
        omega = frng.standard_normal((7, self.n_features))
        phase = frng.uniform(0.0, 2 * np.pi, self.n_features)
        theta = np.radians(graph.heading_deg)
        edge_u = np.column_stack([graph.mid_x / LENGTH_M, graph.mid_y / LENGTH_M,
                                  np.sin(theta) / LENGTH_HEADING,
                                  np.cos(theta) / LENGTH_HEADING])
        p = edge_u @ omega[:4] + phase
        self._omega_cfg = omega[4:]
        amp = SIGMA_F * np.sqrt(2.0 / self.n_features)
        self._cos_p, self._sin_p = amp * np.cos(p), amp * np.sin(p)
        self._rff_stack = np.hstack([self._cos_p, -self._sin_p])  # means in one product
        self._cos_h, self._sin_h = np.cos(theta), np.sin(theta)
        prior_sd = np.concatenate([0.5 * k.PRIOR_K_J_PER_M / _LINEAR_MAX,
                                   np.ones(self.n_features)])
        self._prior_precision = 1.0 / prior_sd**2
        w0 = np.zeros(dim)
        w0[0] = k.PRIOR_K_J_PER_M
        self.gp_a = np.diag(self._prior_precision)
        self.gp_b = self._prior_precision * w0
        self._post_version = -1
        self._chol: tuple[FloatArray, bool] | None = None
        self._mean_w = w0
        self._moment_cache: dict[tuple[float, float, float], tuple[int, FloatArray,
                                                                   FloatArray]] = {}
        self._mean_cache: dict[tuple[float, float, float], tuple[int, FloatArray]] = {}

    # --- features ----------------------------------------------------------------

    def _config_phase(self, config: Configuration) -> tuple[FloatArray, FloatArray]:
        toward = np.radians(config.wind_direction_deg + 180.0)
        u = np.array([config.payload_kg / LENGTH_PAYLOAD_KG,
                      config.wind_speed * np.sin(toward) / LENGTH_WIND,
                      config.wind_speed * np.cos(toward) / LENGTH_WIND])
        q = u @ self._omega_cfg
        return np.cos(q), np.sin(q)

    def psi(self, config: Configuration, edges: IntArray | Sequence[int] | None = None
            ) -> FloatArray:
        """Feature rows ``psi(e, config)`` of ``edges`` (all edges by default), per metre."""
        idx = np.arange(self.graph.n_edges) if edges is None else np.asarray(edges, np.intp)
        cq, sq = self._config_phase(config)
        lin = features(config, self.graph.heading_deg[idx])
        rff = self._cos_p[idx] * cq - self._sin_p[idx] * sq
        return np.hstack([lin, rff])

    # --- learning ------------------------------------------------------------------

    def update(self, config: Configuration, edges: IntArray | Sequence[int],
               energy_j: FloatArray | Sequence[float]) -> None:
        """Learn one leg: the base bookkeeping (flown edges, buckets), then the GP."""
        super().update(config, edges, energy_j)
        idx = np.asarray(edges, dtype=np.intp)
        if not len(idx):
            return
        x = self.psi(config, idx)
        y = np.asarray(energy_j, dtype=np.float64) / self.graph.length_m[idx]
        self.gp_a += (x.T @ x) / SIGMA_N**2
        self.gp_b += (x.T @ y) / SIGMA_N**2

    def _posterior(self) -> tuple[tuple[FloatArray, bool], FloatArray]:
        """Cholesky factor of ``A`` and the posterior mean ``A^-1 b``, once per version."""
        if self._post_version != self.version or self._chol is None:
            self._chol = cho_factor(self.gp_a, lower=True)
            self._mean_w = cho_solve(self._chol, self.gp_b)
            self._post_version = self.version
        return self._chol, self._mean_w

    # --- beliefs -----------------------------------------------------------------

    def _key(self, config: Configuration) -> tuple[float, float, float]:
        return (config.payload_kg, config.wind_speed, config.wind_direction_deg)

    def _per_metre(self, config: Configuration, w: FloatArray) -> FloatArray:
        """``psi(e, config) . w`` of every edge.

        The regression part as ``a + b cos d``, the Fourier part as one matrix-vector product.
        """
        cq, sq = self._config_phase(config)
        load, s = config.payload_kg, config.wind_speed
        toward = np.radians(config.wind_direction_deg + 180.0)
        cos_d = np.cos(toward) * self._cos_h
        cos_d += np.sin(toward) * self._sin_h
        a = w[0] + load * w[1] + s * s * w[2] + load * s * s * w[3]
        b = s * w[4] + load * s * w[5]
        out = self._rff_stack @ np.concatenate([cq * w[6:], sq * w[6:]])
        out += a
        out += b * cos_d
        return np.asarray(out)

    def mean_energies(self, config: Configuration) -> FloatArray:
        """Posterior mean joules of every edge (read-only; clamped to ``1e-3 L``)."""
        key = self._key(config)
        hit = self._mean_cache.get(key)
        if hit is not None and hit[0] == self.version:
            return hit[1]
        _, w = self._posterior()
        mu = np.maximum(self._per_metre(config, w) * self.graph.length_m, self._min_mu)
        mu.setflags(write=False)
        if len(self._mean_cache) >= 8:
            self._mean_cache.clear()
        self._mean_cache[key] = (self.version, mu)
        return mu

    def moments_for(self, config: Configuration) -> tuple[FloatArray, FloatArray]:
        """Mean and marginal variance of every edge's joules under ``config``."""
        key = self._key(config)
        hit = self._moment_cache.get(key)
        if hit is not None and hit[0] == self.version:
            return hit[1], hit[2]
        chol, _ = self._posterior()
        mu = self.mean_energies(config)
        x = self.psi(config)
        half = solve_triangular(chol[0], x.T, lower=True, check_finite=False)
        var = np.einsum("ij,ij->j", half, half) * self.graph.length_m**2
        var.setflags(write=False)
        if len(self._moment_cache) >= 8:
            self._moment_cache.clear()
        self._moment_cache[key] = (self.version, mu, var)
        return mu, var

    def moments(self, bucket: int) -> tuple[FloatArray, FloatArray]:
        """The moments at the bucket's centre (the GP has no buckets)."""
        return self.moments_for(bucket_centre(bucket))

    def model(self, bucket: int) -> tuple[FloatArray, FloatArray]:
        """The GP's mean and sd at the bucket centre (the hook every belief has)."""
        mu, var = self.moments(bucket)
        return mu, np.sqrt(var)

    def path_vectors(self, config: Configuration, paths: Sequence[Sequence[int]]
                     ) -> FloatArray:
        """``sum L psi`` over each path's edges under ``config``: one row per path.

        The features of the union of their edges are computed once.
        """
        out = np.zeros((len(paths), 6 + self.n_features))
        sizes = [len(path) for path in paths]
        if not sum(sizes):
            return out
        flat = np.concatenate([np.asarray(path, dtype=np.intp) for path in paths])
        rows = self.psi(config, flat)
        rows *= self.graph.length_m[flat, None]
        start = 0
        for i, size in enumerate(sizes):
            if size:
                np.add.reduce(rows[start:start + size], axis=0, out=out[i])
            start += size
        return out

    def whiten(self, vectors: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Posterior means ``a . w`` and whitened rows ``h = R^-1 a`` of trip vectors ``a``.

        With ``A = R R^T``, a variance is ``h . h`` and a covariance ``h_i . h_j``.
        """
        chol, w = self._posterior()
        half = solve_triangular(chol[0], np.atleast_2d(vectors).T, lower=True,
                                check_finite=False).T
        return np.atleast_2d(vectors) @ w, half

    def trip_vector(self, config: Configuration, out_edges: Sequence[int],
                    back_edges: Sequence[int]) -> FloatArray:
        """``a = sum L psi`` over the trip (outbound at ``config``, return at its empty twin)."""
        return (self.path_vectors(config, [out_edges])[0]
                + self.path_vectors(config.empty(), [back_edges])[0])

    def trip_mean_variance(self, config: Configuration, out_edges: Sequence[int],
                           back_edges: Sequence[int]) -> tuple[float, float]:
        """A trip's posterior mean and variance ``a^T A^-1 a`` (every covariance)."""
        mean, half = self.whiten(self.trip_vector(config, out_edges, back_edges))
        return float(mean[0]), float(half[0] @ half[0])

    def trip_variance(self, config: Configuration, out_edges: Sequence[int],
                      back_edges: Sequence[int]) -> float:
        """``1^T Sigma 1`` over the trip's edges, both legs, with every covariance."""
        return self.trip_mean_variance(config, out_edges, back_edges)[1]

    def covariance(self, config: Configuration, edges: Sequence[int]) -> FloatArray:
        """The joint covariance (joules^2) of ``edges``' energies under ``config``."""
        chol, _ = self._posterior()
        idx = np.asarray(edges, dtype=np.intp)
        x = self.psi(config, idx) * self.graph.length_m[idx, None]
        half = solve_triangular(chol[0], x.T, lower=True, check_finite=False)
        return np.asarray(half.T @ half)

    def sample_energies(self, config: Configuration, rng: np.random.Generator
                        ) -> tuple[FloatArray, FloatArray]:
        """One joint posterior draw of the loaded and empty legs' edge energies."""
        chol, w = self._posterior()
        z = rng.standard_normal(len(w))
        draw = w + solve_triangular(chol[0].T, z, lower=False, check_finite=False)
        length = self.graph.length_m
        return (self._per_metre(config, draw) * length,
                self._per_metre(config.empty(), draw) * length)

    # --- persistence -----------------------------------------------------------------

    def state(self) -> dict[str, np.ndarray]:
        """The base arrays plus the GP's ``A`` and ``b`` (features come from a fixed seed)."""
        return {**super().state(), "gp_a": self.gp_a, "gp_b": self.gp_b,
                "gp_features": np.array(self.n_features)}

    def restore(self, state: dict[str, np.ndarray]) -> None:
        """The base arrays, then ``A`` and ``b``; another feature count is a ``KeyError``."""
        super().restore(state)
        if int(state["gp_features"]) != self.n_features:
            raise KeyError("gp_features (a different number of random features)")
        self.gp_a, self.gp_b = state["gp_a"].copy(), state["gp_b"].copy()
