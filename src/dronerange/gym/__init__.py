"""Gymnasium face of the simulator: ``gymnasium.make("dronerange/DroneRange-v0")``.

Importing :mod:`dronerange.gym` registers the environment (see :mod:`dronerange.gym.env`)
and imports nothing else: the environment's module loads when ``gymnasium.make`` builds one
(or on first use of a name below). :mod:`dronerange` registers it too when gymnasium is
already imported. ``max_episode_steps`` (the TimeLimit) defaults to the run length, 1,000
requests; pass ``requests=N, max_episode_steps=N`` to ``gymnasium.make`` for another length.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

import gymnasium

if TYPE_CHECKING:
    from dronerange.gym.env import Candidate, DroneRangeEnv, frontier_policy

ENV_ID = "dronerange/DroneRange-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="dronerange.gym.env:DroneRangeEnv",
                       max_episode_steps=1000)

_LAZY = ("Candidate", "DroneRangeEnv", "frontier_policy")


def __getattr__(name: str) -> Any:
    """The environment's names, imported on first use (PEP 562)."""
    if name not in _LAZY:
        raise AttributeError(f"module 'dronerange.gym' has no attribute {name!r}")
    value = getattr(importlib.import_module("dronerange.gym.env"), name)
    globals()[name] = value
    return value


__all__ = ["ENV_ID", "Candidate", "DroneRangeEnv", "frontier_policy"]
