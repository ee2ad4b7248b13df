"""A fixed energy per structure: eq. 3's ``E_c`` charged on edges at buildings.

The paper handles a building on an edge by "replacing the edge with multiple edges"
(its section III, near line 291), each sub-edge paying the constant ``E_c`` of eq. 3.
Here an edge with shelter ``h_e > 0`` (it passes a building, DESIGN §4) pays
``structure_j`` joules on top of the wrapped model's energy, on both legs: one extra
sub-edge per sheltered edge. Off by default (map key ``structure_j=0``); the sensitivity
study (``dronerange reproduce sensitivity``) turns it on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from dronerange.configuration import Configuration
from dronerange.errors import EnergyModelError
from dronerange.graph import FloatArray, Graph
from dronerange.physics.base import EnergyModel, WrappedModel


@dataclass(frozen=True)
class StructureCost(WrappedModel):
    """``inner``'s energies plus ``structure_j`` on every sheltered edge (``h_e > 0``).

    The learner is not told about structures: the prior is the wrapped model's.
    """

    structure_j: float

    id = "structures"
    version = "1"

    def __post_init__(self) -> None:
        """A finite, non-negative joule count."""
        if not math.isfinite(self.structure_j) or self.structure_j < 0:
            raise EnergyModelError(f"structure_j must be a finite number of joules >= 0, "
                                   f"got {self.structure_j}")

    def edge_energies(self, graph: Graph, shelter: FloatArray, config: Configuration
                      ) -> tuple[FloatArray, FloatArray]:
        """The wrapped model's two legs, each plus ``structure_j`` where ``h_e > 0``."""
        loaded, empty = self.inner.edge_energies(graph, shelter, config)
        extra = np.where(np.asarray(shelter) > 0, self.structure_j, 0.0)
        return loaded + extra, empty + extra

    def describe(self) -> dict[str, Any]:
        """The wrapped model's description plus ``structure_j``."""
        return {**self.inner.describe(), "structure_j": self.structure_j}


def with_structures(model: EnergyModel, structure_j: float) -> EnergyModel:
    """``model`` itself when ``structure_j`` is 0, else :class:`StructureCost` around it."""
    return model if structure_j == 0 else StructureCost(model, float(structure_j))
