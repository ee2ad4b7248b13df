"""A calibrated model's uncertainty carried into the belief's prior (``--prior-from-fit``).

``dronerange calibrate --out FIT.json`` writes the fitted constants' covariance ``S``.
The **predictive spread** of the fit is the relative standard deviation of what the
prior is scaled by, the calm-air joules per metre ``k`` at half the maximum payload, by
the delta method: ``spread = sqrt(g' S g) / k`` with ``g = dk / d(constants)`` (central
differences). The paper's prior has ``sigma = k L / sqrt(12)`` (``mu = r k L``,
``r ~ U(0.5, 1.5)``); a ``k`` that is itself uncertain by ``spread`` adds its variance::

    sigma' = sqrt(sigma^2 + (spread k L)^2) = sigma sqrt(1 + 12 spread^2)

``physics=FIT.json+prior`` (what ``simulate --physics FIT.json --prior-from-fit`` puts
in the map spec) loads the file's model wrapped in :class:`FitPrior`, whose
``prior_sigma_scale`` is that factor; the simulator hands it to the belief as its
``sigma_scale`` (which also scales the regression's sigma of unknown edges).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from dronerange.configuration import Configuration
from dronerange.errors import EnergyModelError
from dronerange.graph import FloatArray, Graph
from dronerange.physics.base import EnergyModel, WrappedModel
from dronerange.physics.liu import LiuModel
from dronerange.physics.paper import PaperModel

SUFFIX = "+prior"
_STEP = 1e-6  # relative step of the central differences


def _with_constants(model: EnergyModel, values: dict[str, float]) -> EnergyModel:
    if isinstance(model, LiuModel):
        return LiuModel(drone=model.drone, coefficients=replace(model.coef, **values))
    if isinstance(model, PaperModel):
        return replace(model, **values)
    raise EnergyModelError(f"no predictive spread for energy model {model.id!r}")


def predictive_spread(model: EnergyModel, names: tuple[str, ...] | list[str],
                      covariance: FloatArray | list[list[float]]) -> float:
    """Relative sd of ``model.prior_k_j_per_m`` under the constants' ``covariance``."""
    cov = np.asarray(covariance, dtype=np.float64)
    constants = model.describe()["constants"]
    base = model.prior_k_j_per_m
    grad = np.zeros(len(names))
    for i, name in enumerate(names):
        h = _STEP * max(abs(float(constants[name])), 1e-12)
        up = _with_constants(model, {name: constants[name] + h}).prior_k_j_per_m
        down = _with_constants(model, {name: max(constants[name] - h, 0.0)}).prior_k_j_per_m
        grad[i] = (up - down) / (h + min(h, float(constants[name])))
    variance = float(grad @ cov @ grad)
    return math.sqrt(max(variance, 0.0)) / base


def sigma_scale(spread: float) -> float:
    """``sqrt(1 + 12 spread^2)``: the prior sigma's factor for a relative spread of ``k``."""
    return math.sqrt(1.0 + 12.0 * spread * spread)


@dataclass(frozen=True)
class FitPrior(WrappedModel):
    """``inner``'s energies; its prior sigma widened by the fit's predictive ``spread``."""

    spread: float

    id = "fit-prior"
    version = "1"

    def __post_init__(self) -> None:
        """A finite, non-negative spread."""
        if not (math.isfinite(self.spread) and self.spread >= 0):
            raise EnergyModelError(f"prior spread must be a finite fraction >= 0, "
                                   f"got {self.spread}")

    def edge_energy(self, graph: Graph, shelter: FloatArray, config: Configuration
                    ) -> FloatArray:
        """The wrapped model's energies."""
        return self.inner.edge_energy(graph, shelter, config)

    @property
    def prior_sigma_scale(self) -> float:
        """``sqrt(1 + 12 spread^2)``."""
        return sigma_scale(self.spread)

    def describe(self) -> dict[str, Any]:
        """The wrapped model's description plus the spread."""
        return {**self.inner.describe(), "prior_spread": self.spread}


def fit_prior_from_file(data: dict[str, Any], model: EnergyModel, *, source: str) -> FitPrior:
    """``model`` (read from ``data``) wrapped with the spread its file's covariance gives."""
    cov = data.get("covariance")
    if not isinstance(cov, dict) or "names" not in cov or "matrix" not in cov:
        raise EnergyModelError(f"{source}: the model file has no covariance, so there is no "
                               "fit spread to carry into the prior (write it with "
                               "`dronerange calibrate --logs DIR --out FILE.json`)")
    try:
        spread = predictive_spread(model, list(cov["names"]), cov["matrix"])
    except (KeyError, TypeError, ValueError) as exc:
        raise EnergyModelError(f"{source}: bad covariance ({exc})") from None
    return FitPrior(model, spread)
