"""dronerange: learning the range of delivery drones by exploration.

The public API: build a world from a map spec, pick a strategy and a belief, and simulate.

==========================================  ==============================================
name                                        what it is
==========================================  ==============================================
``load_world``, ``World``                   a map spec's graph, hidden shelter and budget
``parse_spec``, ``normalise_spec``,         map specs (``kind:key=value,...``) and their
``fingerprint``                             canonical form and hash
``Graph``, ``Configuration``                the flight graph; payload and wind of a leg
``Belief``, ``make_belief``,                what the base has learned; ``BELIEFS`` maps
``load_belief``, ``save_belief``            ids to classes (read-only)
``Strategy``, ``make_strategy``,            deciding a ``Request``: a ``Decision`` with a
``register_strategy``, ``Decision``,        ``Trip``, from a ``PlanningContext``;
``Trip``, ``Request``, ``PlanningContext``, ``STRATEGIES`` maps ids to classes (read-only)
``StrategyParams``
``simulate``, ``SimulationSettings``,       one seeded run: rows, summary, final belief
``SimulationResult``
``batch_run``                               a grid of runs as one DataFrame
``__version__``                             the installed distribution's version
==========================================  ==============================================

Importing the package imports nothing heavy: every name above is loaded on first use.
The Gymnasium environment ``dronerange/DroneRange-v0`` is registered through the
``gymnasium.envs`` entry point, so ``import gymnasium`` finds it.
docs/core.md maps the packages and says where a newcomer starts reading.

Examples
--------
>>> from dronerange import load_world, simulate, SimulationSettings
>>> world = load_world("grid:n=5,seed=1")
>>> result = simulate(world, SimulationSettings(strategy="frontier", requests=20))
>>> sorted(result.summary)[:3]
['acceptance_rate', 'belief', 'budget_j']
"""

from __future__ import annotations

import importlib
import sys
from typing import TYPE_CHECKING, Any

# PEP 562: every public name is imported on first use, so ``import dronerange`` (and
# ``import dronerange.graph``, which runs this file first) costs almost nothing, and
# ``dronerange --version`` starts at once.
_LAZY = {
    "BELIEFS": "dronerange.belief", "Belief": "dronerange.belief",
    "load_belief": "dronerange.belief", "make_belief": "dronerange.belief",
    "save_belief": "dronerange.belief",
    "Configuration": "dronerange.configuration",
    "batch_run": "dronerange.experiments.batch",
    "Graph": "dronerange.graph",
    "World": "dronerange.maps", "fingerprint": "dronerange.maps",
    "load_world": "dronerange.maps", "normalise_spec": "dronerange.maps",
    "parse_spec": "dronerange.maps",
    "SimulationResult": "dronerange.sim", "SimulationSettings": "dronerange.sim",
    "simulate": "dronerange.sim",
    "STRATEGIES": "dronerange.strategies", "Decision": "dronerange.strategies",
    "PlanningContext": "dronerange.strategies", "Request": "dronerange.strategies",
    "Strategy": "dronerange.strategies", "StrategyParams": "dronerange.strategies",
    "Trip": "dronerange.strategies", "make_strategy": "dronerange.strategies",
    "register_strategy": "dronerange.strategies",
}

if TYPE_CHECKING:
    from dronerange.belief import BELIEFS, Belief, load_belief, make_belief, save_belief
    from dronerange.configuration import Configuration
    from dronerange.experiments.batch import batch_run
    from dronerange.graph import Graph
    from dronerange.maps import World, fingerprint, load_world, normalise_spec, parse_spec
    from dronerange.sim import SimulationResult, SimulationSettings, simulate
    from dronerange.strategies import (
        STRATEGIES,
        Decision,
        PlanningContext,
        Request,
        Strategy,
        StrategyParams,
        Trip,
        make_strategy,
        register_strategy,
    )


def __getattr__(name: str) -> Any:
    """Import a public name's module on first use (PEP 562)."""
    if name == "__version__":
        from dronerange.about import package_version

        value: Any = package_version()
    elif name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
    else:
        raise AttributeError(f"module 'dronerange' has no attribute {name!r}")
    globals()[name] = value  # the next lookup is a plain attribute
    return value


def _register_env() -> None:
    """Register ``dronerange/DroneRange-v0`` if gymnasium is loaded already (costs nothing)."""
    if "gymnasium" in sys.modules:
        importlib.import_module("dronerange.gym")


_register_env()


def __dir__() -> list[str]:
    """The public names (imported or not yet)."""
    return sorted({*globals(), *__all__})


__all__ = [
    "BELIEFS", "STRATEGIES", "Belief", "Configuration", "Decision", "Graph",
    "PlanningContext", "Request", "SimulationResult", "SimulationSettings", "Strategy",
    "StrategyParams", "Trip", "World", "__version__", "batch_run", "fingerprint", "load_belief",
    "load_world", "make_belief", "make_strategy", "normalise_spec", "parse_spec",
    "register_strategy", "save_belief", "simulate",
]
