"""The paper's eq. 3 with building shelter (the default ground truth).

``eps(e; l, s, psi) = A_c D_c (m0 + l) (va^2 B_c + C_c) L / cos(beta) + E_c`` with
``va^2 = (s' sin d)^2 + (V_max - s' cos d)^2`` and ``cos(beta) = (V_max - s' cos d) / va``
(DESIGN §4). The module-level :func:`edge_energy` and :func:`edge_energies` are the
default constants' model, kept for every caller of the old ``dronerange.physics``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from dronerange import constants as k
from dronerange.configuration import Configuration
from dronerange.errors import EnergyModelError
from dronerange.graph import FloatArray, Graph
from dronerange.physics.base import EnergyModel, heading_trig


@dataclass(frozen=True)
class PaperModel(EnergyModel):
    """Eq. 3; the defaults are DESIGN §4's constants (about 1 kJ per 100 m in calm air).

    ``ad`` is ``A_c D_c``, ``b`` and ``c`` are ``B_c`` and ``C_c`` (m^2/s^2), ``e`` is
    ``E_c`` (J per edge), ``mass_kg`` is ``m0`` and ``airspeed`` is ``V_max`` (m/s),
    which must exceed the largest wind so that ``cos(beta) > 0``.
    """

    id = "paper"
    version = "1"

    ad: float = k.AD_C
    b: float = k.B_C
    c: float = k.C_C
    e: float = k.E_C
    mass_kg: float = k.MASS_KG
    airspeed: float = k.AIRSPEED_MAX

    def __post_init__(self) -> None:
        """Finite constants, a positive mass and an airspeed above the largest wind."""
        for name, value in asdict(self).items():
            if not math.isfinite(value):
                raise EnergyModelError(f"paper model: {name} must be finite, got {value}")
        if self.airspeed <= k.WIND_SPEED_MAX:
            raise EnergyModelError(
                f"paper model: airspeed {self.airspeed} m/s must exceed the largest wind "
                f"{k.WIND_SPEED_MAX} m/s")
        if self.mass_kg <= 0:
            raise EnergyModelError(f"paper model: mass_kg must be positive, got {self.mass_kg}")

    def _per_kg(self, graph: Graph, shelter: FloatArray, config: Configuration) -> FloatArray:
        """Eq. 3 without ``A_c D_c m`` and ``E_c``: the wind's part, shared by both legs.

        ``cos d`` comes from the cached heading trig (``cos(a - h) = cos a cos h +
        sin a sin h``) and ``|v_a|^2 = along^2 + s^2 sin^2 d``, so no trigonometry
        runs per edge.
        """
        cos_h, sin_h = heading_trig(graph)
        toward = math.radians(config.wind_direction_deg + 180.0)
        # The same arithmetic as the formulas in the docstring, in place on a few buffers.
        cos_d = math.cos(toward) * cos_h
        tmp = math.sin(toward) * sin_h
        cos_d += tmp
        s_eff = np.subtract(1.0, shelter, dtype=np.float64)
        if s_eff.shape != cos_d.shape:  # a scalar shelter: one value for every edge
            s_eff = np.broadcast_to(s_eff, cos_d.shape).copy()
        s_eff *= config.wind_speed
        along = np.multiply(s_eff, cos_d)
        np.subtract(self.airspeed, along, out=along)
        np.multiply(cos_d, cos_d, out=tmp)
        np.subtract(1.0, tmp, out=tmp)
        s_eff *= s_eff
        s_eff *= tmp
        va2 = along * along
        va2 += s_eff
        np.sqrt(va2, out=tmp)
        np.divide(along, tmp, out=along)  # cos(beta)
        va2 *= self.b
        va2 += self.c
        va2 *= graph.length_m
        va2 /= along
        return va2

    def edge_energy(self, graph: Graph, shelter: FloatArray, config: Configuration
                    ) -> FloatArray:
        """True energy in joules of every edge under ``config`` (vectorised over edges)."""
        return self.ad * (self.mass_kg + config.payload_kg) * self._per_kg(
            graph, shelter, config) + self.e

    def edge_energies(self, graph: Graph, shelter: FloatArray, config: Configuration
                      ) -> tuple[FloatArray, FloatArray]:
        """``edge_energy`` under ``config`` and under ``config.empty()``, sharing the wind part.

        Both are equal to what :meth:`edge_energy` returns for each configuration.
        """
        wind = self._per_kg(graph, shelter, config)
        return (self.ad * (self.mass_kg + config.payload_kg) * wind + self.e,
                self.ad * (self.mass_kg + 0.0) * wind + self.e)

    def native_energies(self, graph: Graph, shelter: FloatArray, config: Configuration
                        ) -> tuple[FloatArray, FloatArray]:
        """:meth:`edge_energies` in one compiled call (``native/src/physics.rs``): same bits.

        Used by worlds on the native engine (``World.true_energies``); it needs
        ``dronerange_native``.
        """
        from dronerange.engines import native_module
        module = native_module()
        if module is None:
            return self.edge_energies(graph, shelter, config)
        toward = math.radians(config.wind_direction_deg + 180.0)
        n = graph.n_edges
        shelter_e = shelter
        if not (isinstance(shelter, np.ndarray) and shelter.shape == (n,)
                and shelter.dtype == np.float64 and shelter.flags.c_contiguous):
            shelter_e = np.ascontiguousarray(np.broadcast_to(np.asarray(shelter, np.float64),
                                                             (n,)))
        return module.paper_energies(  # type: ignore[no-any-return]
            heading_trig(graph), shelter_e, np.ascontiguousarray(graph.length_m, np.float64),
            (math.cos(toward), math.sin(toward), float(config.wind_speed)),
            (float(self.airspeed), float(self.b), float(self.c)),
            (self.ad * (self.mass_kg + config.payload_kg), self.ad * (self.mass_kg + 0.0),
             float(self.e)))

    @property
    def prior_k_j_per_m(self) -> float:
        """``A_c D_c (m0 + l_max / 2) (V_max^2 B_c + C_c)``; the default is ``PRIOR_K_J_PER_M``."""
        return self.ad * (self.mass_kg + k.PAYLOAD_MAX_KG / 2) * (
            self.airspeed**2 * self.b + self.c)

    def describe(self) -> dict[str, Any]:
        """Id, version and the six constants."""
        return {"model": self.id, "version": self.version, "constants": asdict(self)}


DEFAULT = PaperModel()


def edge_energy(graph: Graph, shelter: FloatArray, config: Configuration) -> FloatArray:
    """True energy in joules of every edge under ``config`` (eq. 3, default constants)."""
    return DEFAULT.edge_energy(graph, shelter, config)


def edge_energies(graph: Graph, shelter: FloatArray, config: Configuration
                  ) -> tuple[FloatArray, FloatArray]:
    """``edge_energy`` under ``config`` and ``config.empty()`` (eq. 3, default constants)."""
    return DEFAULT.edge_energies(graph, shelter, config)
