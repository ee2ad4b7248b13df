"""The ``paper`` belief: one global ridge regression, blended in near measurements."""

from __future__ import annotations

from typing import Any

import numpy as np

from dronerange.belief.base import Belief, Moments
from dronerange.belief.buckets import CENTRES, regression_line
from dronerange.graph import FloatArray, IntArray


class PaperBelief(Belief):
    """The paper's belief: one global ridge regression blended in near measurements.

    Its bucket vectors fold the model into the blend: ``w L``, ``w L cos d`` and the
    prior's ``(1 - w)`` parts are cached per flight, so a bucket costs a handful of array
    operations (equal to :meth:`Belief.blended` up to rounding). A subclass that
    overrides :meth:`model` gets the plain blend instead.
    """

    name = "paper"
    _folds_model = True

    def __init_subclass__(cls, **kwargs: object) -> None:
        super().__init_subclass__(**kwargs)
        cls._folds_model = cls.model is PaperBelief.model

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self._fold_key: object = None
        self._fold: dict[object, Any] = {}
        self._shared_var: tuple[int, FloatArray] = (-1, np.zeros(self.graph.n_edges))

    def model(self, bucket: int) -> Moments:
        """The regression's mean and its RMS residual, times each edge's length."""
        per_m = self.regression_per_m(bucket)
        _, sigma_per_m = self.fit()
        length = self.graph.length_m
        return per_m * length, sigma_per_m * length

    def _moments_rows(self, buckets: list[int]) -> tuple[FloatArray, FloatArray]:
        """The folded blend of several buckets at once (a trip's two legs).

        The sigma part is the same for every bucket and is cached per update. Where few
        edges are near a flown one (``w > 0``: the learning zone, a metro map's few
        kilometres around its flights), the model's terms are added on the zone only:
        elsewhere ``w = 0`` and they add exactly zero, so the result is the same bit for bit.
        """
        if not self.regression_active or not self._folds_model:
            return super()._moments_rows(buckets)
        _, sigma_per_m = self.fit()
        prior_part, sigma_part, wl = self._folded()
        lines = [regression_line(self._coef_list, bucket) for bucket in buckets]
        zone = self._zone()
        mu = np.empty((len(buckets), self.graph.n_edges))
        for row, bucket in enumerate(buckets):
            np.multiply(self._prior.row(bucket), prior_part, out=mu[row])
        if zone is None:
            tmp = np.multiply(wl, np.array([a for a, _ in lines])[:, None])
            mu += tmp
            directions = {CENTRES[b][2] for b in buckets}
            if len(directions) == 1:
                wl_cos = self._wl_cos(directions.pop())
                mu += np.multiply(wl_cos, np.array([b for _, b in lines])[:, None], out=tmp)
            else:
                for row, bucket in enumerate(buckets):
                    mu[row] += self._wl_cos(CENTRES[bucket][2]) * lines[row][1]
        else:
            wl_zone = self._fold["wl_zone"]
            for row, bucket in enumerate(buckets):
                a, b = lines[row]
                part = mu[row, zone]
                part += wl_zone * a
                part += self._wl_cos_zone(CENTRES[bucket][2]) * b
                mu[row, zone] = part
        var = np.empty_like(mu)
        var[:] = self._shared_variance(zone, sigma_per_m, sigma_part, wl)
        return mu, var

    def _shared_variance(self, zone: IntArray | None, sigma_per_m: float,
                         sigma_part: FloatArray, wl: FloatArray) -> FloatArray:
        """Every bucket's variance before its measured edges, cached per update."""
        if self._shared_var[0] != self.version:
            if zone is None:
                sigma = np.multiply(wl, sigma_per_m)
                sigma += sigma_part
                shared = np.multiply(sigma, sigma, out=sigma)
            else:
                shared = self.prior_sigma * self.prior_sigma
                near = self._fold["wl_zone"] * sigma_per_m
                near += sigma_part[zone]
                shared[zone] = near * near
            self._shared_var = (self.version, shared)
        return self._shared_var[1]

    def _native_terms(self, buckets: list[int]
                      ) -> tuple[list[Any], FloatArray, FloatArray] | None:
        """The fold's terms of each bucket (whole-map arrays; big maps keep numpy's zone)."""
        if self._prior.lazy or type(self)._moments_rows is not PaperBelief._moments_rows:
            return None
        if not self.regression_active:
            return self._prior_terms(buckets)
        if not self._folds_model:
            return None
        _, sigma_per_m = self.fit()
        prior_part, sigma_part, wl = self._folded()
        terms = [(wl, self._wl_cos(CENTRES[b][2]), *regression_line(self._coef_list, b))
                 for b in buckets]
        return terms, prior_part, self._shared_variance(None, sigma_per_m, sigma_part, wl)

    # The zone path pays while the learning zone is a small part of the map.
    ZONE_MAX_SHARE = 0.25

    def _zone(self) -> IntArray | None:
        """Edges with ``w > 0`` on big maps while they are few; None: use whole arrays."""
        if not self._prior.lazy:
            return None
        w, _ = self.blend_weights()
        if self._fold.get("zone_key") != self._blend_key:
            zone = np.flatnonzero(w)
            self._fold["zone_key"] = self._blend_key
            self._fold["zone"] = zone
            self._fold["wl_zone"] = self._fold["wl"][zone]
        zone = self._fold["zone"]
        return zone if len(zone) <= self.ZONE_MAX_SHARE * self.graph.n_edges else None

    def _folded(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(1-w) k L``, ``(1-w) sigma0`` and ``w L`` for this flight."""
        w, one_minus_w = self.blend_weights()
        if self._fold_key != self._blend_key:
            self._fold.clear()
            self._fold_key = self._blend_key
            self._fold["prior"] = one_minus_w * self.prior_scale
            self._fold["sigma"] = one_minus_w * self.prior_sigma
            self._fold["wl"] = w * self.graph.length_m
        return self._fold["prior"], self._fold["sigma"], self._fold["wl"]

    def _wl_cos_zone(self, direction: float) -> FloatArray:
        """``w L cos d`` on the learning zone for this flight and a bucket direction."""
        key = ("zone", direction)
        hit = self._fold.get(key)
        if hit is None:
            hit = self._fold["wl_zone"] * self.cos_d(direction)[self._fold["zone"]]
            self._fold[key] = hit
        return hit

    def _wl_cos(self, direction: float) -> FloatArray:
        """``w L cos d`` for this flight and a bucket direction."""
        wl_cos = self._fold.get(direction)
        if wl_cos is None:
            wl_cos = self._fold["wl"] * self.cos_d(direction)
            self._fold[direction] = wl_cos
        return wl_cos
