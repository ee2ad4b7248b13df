"""Gymnasium face of the simulator: ``gymnasium.make("dronerange/DroneRange-v0")``.

Importing :mod:`dronerange` registers the environments (see :mod:`dronerange.gym.env`):

* ``dronerange/DroneRange-v0``: ``Dict`` observations; on the env that ``gymnasium.make``
  returns the masks are ``env.get_wrapper_attr("action_masks")()`` (or
  ``info["action_mask"]``);
* ``dronerange/DroneRangeFlat-v0``: the same env with one flat float32 ``Box`` observation and
  ``env.action_masks()`` on the outermost wrapper (:mod:`dronerange.gym.wrappers`), as
  Stable-Baselines3 and sb3-contrib take it.

``max_episode_steps`` (the TimeLimit) defaults to the run length, 1,000 requests; pass
``requests=N, max_episode_steps=N`` to ``gymnasium.make`` for another length.
"""

from __future__ import annotations

import gymnasium
from gymnasium.envs.registration import WrapperSpec

from dronerange.gym.env import Candidate, DroneRangeEnv, frontier_policy
from dronerange.gym.wrappers import FLAT_ENV_ID, FlatObservation

ENV_ID = "dronerange/DroneRange-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="dronerange.gym.env:DroneRangeEnv",
                       max_episode_steps=1000)
if FLAT_ENV_ID not in gymnasium.registry:
    gymnasium.register(
        id=FLAT_ENV_ID, entry_point="dronerange.gym.env:DroneRangeEnv", max_episode_steps=1000,
        additional_wrappers=(WrapperSpec("FlatObservation",
                                         "dronerange.gym.wrappers:FlatObservation", {}),))

__all__ = ["ENV_ID", "FLAT_ENV_ID", "Candidate", "DroneRangeEnv", "FlatObservation",
           "frontier_policy"]
