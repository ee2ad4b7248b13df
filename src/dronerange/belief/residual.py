"""The ``residual`` belief: the paper's regression plus a smoothed local residual."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from dronerange import constants as k
from dronerange.belief.base import Belief, Moments
from dronerange.belief.buckets import N_FEATURES
from dronerange.graph import FloatArray, Graph, IntArray

if TYPE_CHECKING:
    from scipy.sparse import csr_matrix


class ResidualBelief(Belief):
    """The paper's regression plus a spatially smoothed residual of nearby flown edges.

    For every flown edge it keeps the sums of its per-metre targets and features,
    so its mean residual under the *current* regression costs O(features) to
    compute and a refit never replays measurements. The residual field at an edge
    is a Gaussian-kernel mean (bandwidth ``RESIDUAL_BANDWIDTH_M``) of flown edges'
    residuals, shrunk toward zero by one pseudo-observation (residual 0, weight 1);
    so a sheltered street teaches its neighbours. The residual pools all
    configurations of an edge: shelter acts on the wind term, so this is an
    approximation.
    """

    name = "residual"

    def __init__(self, graph: Graph, rng: np.random.Generator, **params: object) -> None:
        super().__init__(graph, rng, **params)  # type: ignore[arg-type]
        self.res_y = np.zeros(graph.n_edges)
        self.res_x = np.zeros((graph.n_edges, N_FEATURES))
        self.res_n = np.zeros(graph.n_edges)
        self._kernel_key = -1
        self._kernel: csr_matrix | None = None
        self._field_version = -1
        self._field = np.zeros(graph.n_edges)

    def observe(self, x: FloatArray, y: FloatArray, edges: IntArray) -> None:
        """Add each measurement's target and features to its edge's sums."""
        np.add.at(self.res_y, edges, y)
        np.add.at(self.res_x, edges, x)
        np.add.at(self.res_n, edges, 1.0)

    def _kernel_matrix(self) -> tuple[csr_matrix, IntArray]:
        from scipy.sparse import csr_matrix
        from scipy.spatial import cKDTree
        flown = np.flatnonzero(self.flown)
        if self._kernel_key != len(flown) or self._kernel is None:
            g = self.graph
            if self._midpoint_tree is None:
                self._midpoint_tree = cKDTree(np.column_stack([g.mid_x, g.mid_y]))
            flown_mids = np.column_stack([g.mid_x[flown], g.mid_y[flown]])
            pairs = self._midpoint_tree.sparse_distance_matrix(
                cKDTree(flown_mids), k.RESIDUAL_CUTOFF_M, output_type="coo_matrix")
            # scipy 1.17 keeps zero distances (an edge and its reverse twin share a
            # midpoint); whether it does or not, each flown edge weighs itself exactly once.
            other = pairs.row != flown[pairs.col]
            weight = np.exp(-0.5 * (pairs.data[other] / k.RESIDUAL_BANDWIDTH_M) ** 2)
            rows = np.concatenate([pairs.row[other], flown])
            cols = np.concatenate([pairs.col[other], np.arange(len(flown))])
            vals = np.concatenate([weight, np.ones(len(flown))])
            self._kernel = csr_matrix((vals, (rows, cols)), shape=(g.n_edges, len(flown)))
            self._kernel_key = len(flown)
        return self._kernel, flown

    def residual_field(self) -> FloatArray:
        """Smoothed mean residual per metre at every edge under the current fit.

        ``sum_j K_ij r_j / (sum_j K_ij + 1)`` over flown edges ``j`` (the ``+ 1`` is
        the pseudo-observation of residual 0).
        """
        if self._field_version != self.version:
            coef, _ = self.fit()
            kernel, flown = self._kernel_matrix()
            resid = (self.res_y[flown] - self.res_x[flown] @ coef) / self.res_n[flown]
            self._field = (kernel @ resid) / (kernel @ np.ones(len(flown)) + 1.0)
            self._field_version = self.version
        return self._field

    def model(self, bucket: int) -> Moments:
        """The regression plus the residual field, times each edge's length."""
        per_m = self.regression_per_m(bucket)
        _, sigma_per_m = self.fit()
        length = self.graph.length_m
        return (per_m + self.residual_field()) * length, sigma_per_m * length

    def _native_terms(self, buckets: list[int]
                      ) -> tuple[list[Any], FloatArray, FloatArray] | None:
        """The plain blend's terms of each bucket (``Belief.blended``), its model in numpy."""
        cls = type(self)
        if (self._prior.lazy or cls.model is not ResidualBelief.model
                or cls._moments_rows is not Belief._moments_rows
                or cls.blended is not Belief.blended):
            return None
        if not self.regression_active:
            return self._prior_terms(buckets)
        w, one_minus_w = self.blend_weights()
        models = [self.model(b) for b in buckets]
        sigma = one_minus_w * self.prior_sigma + w * models[0][1]
        return ([(one_minus_w, w, mean) for mean, _ in models], self.prior_scale,
                sigma * sigma)

    def state(self) -> dict[str, np.ndarray]:
        """The base arrays plus the per-edge residual sums."""
        return {**super().state(), "res_y": self.res_y, "res_x": self.res_x,
                "res_n": self.res_n}

    def restore(self, state: dict[str, np.ndarray]) -> None:
        """The base arrays plus the per-edge residual sums."""
        super().restore(state)
        self.res_y, self.res_x = state["res_y"].copy(), state["res_x"].copy()
        self.res_n = state["res_n"].copy()
