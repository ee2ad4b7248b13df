"""The fleet's observations flattened, for SuperSuit's vector envs and an ``MlpPolicy``.

Needs the ``gym`` extra (``pettingzoo``). SuperSuit's ``pettingzoo_env_to_vec_env_v1``
takes :class:`~dronerange.gym.fleet_env.FleetParallelEnv` as it is (``Dict`` observations,
one vector slot per drone); Stable-Baselines3's ``MlpPolicy`` wants a flat ``Box``, which
:class:`FlatFleet` gives (SuperSuit's own ``flatten_v0`` takes ``Box`` observations only).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo.utils.wrappers import BaseParallelWrapper

from dronerange.gym.wrappers import flat_box


class FlatFleet(BaseParallelWrapper):  # type: ignore[type-arg]
    """A PettingZoo parallel env whose observations are flat float32 ``Box``es.

    Everything but the observations (agents, actions, rewards, infos with
    ``action_mask``, ``render_mode``) is the wrapped env's; ``spaces.unflatten`` with the
    wrapped env's ``observation_space(agent)`` gives the ``Dict`` back.

    Examples
    --------
    >>> from dronerange.gym.fleet_env import FleetParallelEnv
    >>> env = FlatFleet(FleetParallelEnv("grid:n=6,seed=3", drones=2, max_steps=3))
    >>> observations, infos = env.reset(seed=0)
    >>> env.observation_space("drone_1").contains(observations["drone_1"])
    True
    """

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        self._dict_spaces = {a: env.observation_space(a) for a in env.possible_agents}
        self._flat_spaces = {a: flat_box(space) for a, space in self._dict_spaces.items()}

    def observation_space(self, agent: str) -> spaces.Space[Any]:
        """The flat ``Box`` of ``agent``'s observation."""
        return self._flat_spaces[agent]

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """The wrapped env's reset, observations flattened."""
        observations, infos = self.env.reset(seed=seed, options=options)
        return self._flatten(observations), infos

    def step(self, actions: dict[str, Any]) -> tuple[Any, ...]:
        """The wrapped env's step, observations flattened."""
        observations, *rest = self.env.step(actions)
        return (self._flatten(observations), *rest)

    def _flatten(self, observations: dict[str, Any]) -> dict[str, np.ndarray]:
        return {a: np.asarray(spaces.flatten(self._dict_spaces[a], obs), dtype=np.float32)
                for a, obs in observations.items()}
