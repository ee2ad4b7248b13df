"""The energy-model interface, and the wind geometry every model shares.

An :class:`EnergyModel` answers two questions about one configuration: the true
energy of every edge (vectorised over edges, both legs at once) and the fixed
cost of one trip (take-off and landing). Shelter acts on the wind an edge feels
(``s' = s (1 - h_e)``) under every model: :func:`wind_components` is the one
place that applies it.
"""

from __future__ import annotations

import math
import weakref
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from dronerange.configuration import Configuration
from dronerange.graph import FloatArray, Graph

_HEADING_TRIG: weakref.WeakKeyDictionary[Graph, tuple[FloatArray, FloatArray]] = (
    weakref.WeakKeyDictionary())


def heading_trig(graph: Graph) -> tuple[FloatArray, FloatArray]:
    """The cosine and sine of every edge heading, computed once per graph."""
    trig = _HEADING_TRIG.get(graph)
    if trig is None:
        heading = np.radians(graph.heading_deg)
        trig = (np.cos(heading), np.sin(heading))
        _HEADING_TRIG[graph] = trig
    return trig


def wind_components(graph: Graph, shelter: FloatArray | float, config: Configuration
                    ) -> tuple[FloatArray, FloatArray]:
    """Per edge: the felt wind along the heading (m/s, + = tailwind) and its square across.

    The felt wind is ``s' = s (1 - h_e)``; ``d`` is the angle between the
    direction the wind blows toward (``from + 180``) and the edge heading, so the
    along-track part is ``s' cos d`` and the cross-track square ``s'^2 (1 - cos^2 d)``.
    """
    cos_h, sin_h = heading_trig(graph)
    toward = math.radians(config.wind_direction_deg + 180.0)
    cos_d = math.cos(toward) * cos_h
    cos_d += math.sin(toward) * sin_h
    felt = np.subtract(1.0, shelter, dtype=np.float64)
    felt = np.broadcast_to(felt, cos_d.shape) * config.wind_speed
    along = felt * cos_d
    np.multiply(cos_d, cos_d, out=cos_d)
    np.subtract(1.0, cos_d, out=cos_d)
    felt *= felt
    felt *= cos_d
    return along, felt


class EnergyModel(ABC):
    """Ground-truth energy of flying the graph's edges (hidden from every learner).

    Subclasses set ``id`` and ``version`` (bump it whenever energies change: sweeps
    key stored results on it) and implement :meth:`edge_energies`.
    """

    id: ClassVar[str]
    version: ClassVar[str] = "1"

    @abstractmethod
    def edge_energies(self, graph: Graph, shelter: FloatArray, config: Configuration
                      ) -> tuple[FloatArray, FloatArray]:
        """Joules per edge under ``config`` (loaded leg) and ``config.empty()`` (return leg)."""

    def edge_energy(self, graph: Graph, shelter: FloatArray, config: Configuration
                    ) -> FloatArray:
        """Joules per edge under ``config`` alone."""
        return self.edge_energies(graph, shelter, config)[0]

    def trip_fixed_j(self, config: Configuration) -> float:
        """Joules charged once per trip whatever its walk (take-off and landing); 0 by default."""
        return 0.0

    @property
    @abstractmethod
    def prior_k_j_per_m(self) -> float:
        """Calm-air joules per metre at half the maximum payload: the belief prior's scale ``k``."""

    @property
    def prior_sigma_scale(self) -> float:
        """A factor on the belief prior's sigma (a calibrated fit's spread: physics/fitprior.py)."""
        return 1.0

    @property
    def payload_max_kg(self) -> float | None:
        """The drone's maximum payload, or ``None`` when the model has no drone."""
        return None

    def check(self, config: Configuration) -> None:
        """Raise :class:`~dronerange.errors.DroneProfileError` if the drone cannot fly it."""
        return None

    @abstractmethod
    def describe(self) -> dict[str, Any]:
        """JSON-ready id, version and constants (what made these energies)."""


@dataclass(frozen=True)
class WrappedModel(EnergyModel):
    """A model around ``inner`` that changes one thing and passes the rest through.

    Subclasses (:class:`~dronerange.physics.fitprior.FitPrior`,
    :class:`~dronerange.physics.structures.StructureCost`) override what they change.
    """

    inner: EnergyModel

    def edge_energies(self, graph: Graph, shelter: FloatArray, config: Configuration
                      ) -> tuple[FloatArray, FloatArray]:
        """The wrapped model's energies."""
        return self.inner.edge_energies(graph, shelter, config)

    def trip_fixed_j(self, config: Configuration) -> float:
        """The wrapped model's take-off and landing."""
        return self.inner.trip_fixed_j(config)

    @property
    def prior_k_j_per_m(self) -> float:
        """The wrapped model's prior scale."""
        return self.inner.prior_k_j_per_m

    @property
    def prior_sigma_scale(self) -> float:
        """The wrapped model's prior sigma factor."""
        return self.inner.prior_sigma_scale

    @property
    def payload_max_kg(self) -> float | None:
        """The wrapped model's payload limit."""
        return self.inner.payload_max_kg

    def check(self, config: Configuration) -> None:
        """The wrapped model's check."""
        self.inner.check(config)

    def describe(self) -> dict[str, Any]:
        """The wrapped model's description."""
        return self.inner.describe()
