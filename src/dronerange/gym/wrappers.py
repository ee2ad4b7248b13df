"""Wrappers for RL libraries: flat observations, and action masks reachable through wrappers.

Stable-Baselines3 and sb3-contrib take a flat ``Box`` observation (its ``check_env`` warns
about the 2-D ``Box``es of the ``Dict``) and ask the outermost environment for
``action_masks()``, which Gymnasium's wrappers (``TimeLimit``, ``OrderEnforcing``, the
passive checker) do not forward.

* :class:`FlatObservation` flattens the ``Dict`` into one float32 ``Box`` (Gymnasium's
  ``flatten``: the keys in the space's sorted order, each array in C order; ``unflatten``
  inverts it) and forwards ``action_masks()`` to the environment inside.
* ``dronerange/DroneRangeFlat-v0`` is ``DroneRange-v0`` with :class:`FlatObservation`
  outermost (after the ``TimeLimit``), so ``gymnasium.make(...).action_masks()`` works.
  On any wrapped env, ``env.get_wrapper_attr("action_masks")()`` works too.
* :class:`~dronerange.gym.fleet_wrappers.FlatFleet` does the same for every agent of the
  PettingZoo fleet (the ``gym`` extra).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import Env, ObservationWrapper, spaces
from gymnasium.utils import RecordConstructorArgs


class FlatObservation(ObservationWrapper[np.ndarray, Any, Any], RecordConstructorArgs):
    """The ``Dict`` observation as one float32 ``Box``; ``action_masks()`` forwarded.

    Examples
    --------
    >>> from dronerange.gym import DroneRangeEnv
    >>> env = FlatObservation(DroneRangeEnv("grid:n=6,seed=3", requests=5))
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape == env.observation_space.shape and obs.dtype == np.float32
    True
    >>> bool((env.action_masks() == info["action_mask"]).all())
    True
    """

    def __init__(self, env: Env[Any, Any]) -> None:
        RecordConstructorArgs.__init__(self)
        ObservationWrapper.__init__(self, env)
        self.observation_space = flat_box(env.observation_space)

    def observation(self, observation: Any) -> np.ndarray:
        """The flattened observation (float32)."""
        return np.asarray(spaces.flatten(self.env.observation_space, observation),
                          dtype=np.float32)

    def action_masks(self) -> np.ndarray:
        """The inner environment's action mask (``bool``, one per action)."""
        masks = self.env.get_wrapper_attr("action_masks")
        return np.asarray(masks(), dtype=bool)


def flat_box(space: spaces.Space[Any]) -> spaces.Box:
    """The float32 ``Box`` of a flattened space (Gymnasium's bounds of a ``Dict`` are float64).

    Examples
    --------
    >>> flat_box(spaces.Dict({"a": spaces.Box(0, 1, (2, 2)), "b": spaces.Discrete(3)})).shape
    (7,)
    """
    box = spaces.flatten_space(space)
    if not isinstance(box, spaces.Box):
        raise TypeError(f"{space} does not flatten to a Box")
    return spaces.Box(box.low.astype(np.float32), box.high.astype(np.float32), dtype=np.float32)
