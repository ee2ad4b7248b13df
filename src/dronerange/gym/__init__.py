"""Gymnasium face of the simulator: ``gymnasium.make("dronerange/DroneRange-v0")``.

Importing :mod:`dronerange.gym` registers the environments and imports nothing else: an
environment's module loads when ``gymnasium.make`` builds one (or on first use of a name
below). :mod:`dronerange` registers them too when gymnasium is already imported.

* ``dronerange/DroneRange-v0`` (:mod:`dronerange.gym.env`): ``Dict`` observations; on the
  env that ``gymnasium.make`` returns the masks are
  ``env.get_wrapper_attr("action_masks")()`` (or ``info["action_mask"]``);
* ``dronerange/DroneRangeFlat-v0``: the same env with one flat float32 ``Box`` observation and
  ``env.action_masks()`` on the outermost wrapper (:mod:`dronerange.gym.wrappers`), as
  Stable-Baselines3 and sb3-contrib take it.

``max_episode_steps`` (the TimeLimit) defaults to the run length, 1,000 requests; pass
``requests=N, max_episode_steps=N`` to ``gymnasium.make`` for another length.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

import gymnasium
from gymnasium.envs.registration import WrapperSpec

if TYPE_CHECKING:
    from dronerange.gym.env import Candidate, DroneRangeEnv, frontier_policy
    from dronerange.gym.wrappers import FlatObservation

ENV_ID = "dronerange/DroneRange-v0"
FLAT_ENV_ID = "dronerange/DroneRangeFlat-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="dronerange.gym.env:DroneRangeEnv",
                       max_episode_steps=1000)
if FLAT_ENV_ID not in gymnasium.registry:
    gymnasium.register(
        id=FLAT_ENV_ID, entry_point="dronerange.gym.env:DroneRangeEnv", max_episode_steps=1000,
        additional_wrappers=(WrapperSpec("FlatObservation",
                                         "dronerange.gym.wrappers:FlatObservation", {}),))

_LAZY = {"Candidate": "env", "DroneRangeEnv": "env", "frontier_policy": "env",
         "FlatObservation": "wrappers"}


def __getattr__(name: str) -> Any:
    """The environments' names, imported on first use (PEP 562)."""
    if name not in _LAZY:
        raise AttributeError(f"module 'dronerange.gym' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"dronerange.gym.{_LAZY[name]}"), name)
    globals()[name] = value
    return value


__all__ = ["ENV_ID", "FLAT_ENV_ID", "Candidate", "DroneRangeEnv", "FlatObservation",
           "frontier_policy"]
