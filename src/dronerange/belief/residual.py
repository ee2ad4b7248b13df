"""The ``residual`` belief: the paper's regression plus a smoothed local residual."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from dronerange import constants as k
from dronerange.belief.base import Belief, Moments
from dronerange.belief.buckets import N_FEATURES
from dronerange.graph import FloatArray, Graph, IntArray

if TYPE_CHECKING:
    from scipy.sparse import csc_matrix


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
        self._columns = _KernelColumns.empty()
        self._kernel: csc_matrix | None = None
        self._denominator = np.ones(0)
        self._kernel_flown = np.zeros(0, np.int64)  # the flown edges the columns cover
        self._field_version = -1
        self._field = np.zeros(graph.n_edges)

    def observe(self, x: FloatArray, y: FloatArray, edges: IntArray) -> None:
        """Add each measurement's target and features to its edge's sums."""
        np.add.at(self.res_y, edges, y)
        np.add.at(self.res_x, edges, x)
        np.add.at(self.res_n, edges, 1.0)

    def _kernel_matrix(self) -> tuple[csc_matrix, IntArray]:
        """The Gaussian kernel ``K`` (edges x flown edges, columns in edge-id order).

        Built column by column as edges are first flown: a new flown edge's column is its
        neighbours within ``RESIDUAL_CUTOFF_M`` (one k-d tree query of the new edges) and
        itself, merged into the stored columns. Rebuilding the whole matrix on every new
        flown edge cost a dense city map (Los Angeles, 540,000 pairs) 17 ms a flight.
        ``csc @ v`` adds each row's terms in ascending column order, as the CSR product of
        the whole rebuild did, so the field is the same bits (tested against it).
        """
        from scipy.sparse import csc_matrix
        flown = np.flatnonzero(self.flown)
        if self._kernel is None or self._kernel.shape[1] != len(flown):
            new = np.setdiff1d(flown, self._kernel_flown, assume_unique=True)
            if len(new) + len(self._kernel_flown) != len(flown):  # a restore unflew edges
                self._columns = _KernelColumns.empty()
                new = flown
            self._columns = self._columns.merged(self._new_columns(new))
            rows, weights, edge_of = self._columns
            indptr = np.searchsorted(edge_of, flown).astype(np.int64)
            indptr = np.append(indptr, len(rows))
            self._kernel = csc_matrix((weights, rows, indptr),
                                      shape=(self.graph.n_edges, len(flown)))
            self._denominator = self._kernel @ np.ones(len(flown)) + 1.0
            self._kernel_flown = flown
        return self._kernel, flown

    def _new_columns(self, new: IntArray) -> _KernelColumns:
        """The kernel columns of the newly flown edges ``new`` (ascending), sorted by edge."""
        from scipy.spatial import cKDTree
        g = self.graph
        if self._midpoint_tree is None:
            self._midpoint_tree = cKDTree(np.column_stack([g.mid_x, g.mid_y]))
        pairs = self._midpoint_tree.sparse_distance_matrix(
            cKDTree(np.column_stack([g.mid_x[new], g.mid_y[new]])), k.RESIDUAL_CUTOFF_M,
            output_type="coo_matrix")
        # scipy 1.17 keeps zero distances (an edge and its reverse twin share a
        # midpoint); whether it does or not, each flown edge weighs itself exactly once.
        other = pairs.row != new[pairs.col]
        weight = np.exp(-0.5 * (pairs.data[other] / k.RESIDUAL_BANDWIDTH_M) ** 2)
        rows = np.concatenate([pairs.row[other], new])
        edge_of = np.concatenate([new[pairs.col[other]], new])
        weights = np.concatenate([weight, np.ones(len(new))])
        order = np.argsort(edge_of, kind="stable")
        return _KernelColumns(rows[order].astype(np.int32), weights[order], edge_of[order])

    def residual_field(self) -> FloatArray:
        """Smoothed mean residual per metre at every edge under the current fit.

        ``sum_j K_ij r_j / (sum_j K_ij + 1)`` over flown edges ``j`` (the ``+ 1`` is
        the pseudo-observation of residual 0).
        """
        if self._field_version != self.version:
            coef, _ = self.fit()
            kernel, flown = self._kernel_matrix()
            resid = (self.res_y[flown] - self.res_x[flown] @ coef) / self.res_n[flown]
            self._field = (kernel @ resid) / self._denominator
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
        self._kernel = None  # the flown edges changed: the columns are checked on next use
        self.res_y, self.res_x = state["res_y"].copy(), state["res_x"].copy()
        self.res_n = state["res_n"].copy()


class _KernelColumns(NamedTuple):
    """The residual kernel's stored columns: entries sorted by their column's edge id."""

    rows: IntArray
    weights: FloatArray
    edge_of: IntArray

    @classmethod
    def empty(cls) -> _KernelColumns:
        """No columns yet."""
        return cls(np.zeros(0, np.int32), np.zeros(0), np.zeros(0, np.int64))

    def merged(self, other: _KernelColumns) -> _KernelColumns:
        """Both sets of columns (none shared), still sorted by edge: one O(entries) merge."""
        at = np.searchsorted(self.edge_of, other.edge_of)
        return _KernelColumns(np.insert(self.rows, at, other.rows),
                              np.insert(self.weights, at, other.weights),
                              np.insert(self.edge_of, at, other.edge_of))
