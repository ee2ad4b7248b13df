"""Rollouts of a policy on ``DroneRange-v0``: demonstrations to imitate, and evaluations.

A policy here is a function ``(observation, info) -> action``. :func:`expert` makes one of
the two rule policies, ``frontier`` (Algorithm 1, :func:`~dronerange.gym.frontier_policy`) or
``shortest-path`` (fly the mean-shortest trip iff it passes ``P >= phi``), with the env's own
``phi`` and ``beta``; a learned policy reads the observation and ``info["action_mask"]``.

* :func:`demonstrations` records what a policy sees and does on given run seeds (the
  observations, masks, actions and the discounted returns that follow each step).
* :func:`evaluate` runs a policy on given run seeds and reports, per seed, the return, the
  success and delivery rates, the final recall and precision, and how often the policy chose
  what Frontier would have chosen in the same state (its agreement with Frontier).

Both need nothing beyond Gymnasium; :mod:`dronerange.gym.imitation` trains a
Stable-Baselines3 policy on the demonstrations (the ``rl`` extra).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd

from dronerange.errors import ParameterError
from dronerange.gym.env import DroneRangeEnv, frontier_policy

Policy = Callable[[Any, dict[str, Any]], int]
EXPERTS = ("frontier", "shortest-path")


def _unwrapped(env: gym.Env[Any, Any]) -> DroneRangeEnv:
    base = env.unwrapped
    if not isinstance(base, DroneRangeEnv):
        raise ParameterError(f"expected a DroneRange-v0 environment, got {base!r}")
    return base


def expert(name: str, env: gym.Env[Any, Any]) -> Policy:
    """The rule policy ``name`` (one of :data:`EXPERTS`) with ``env``'s ``phi`` and ``beta``.

    Examples
    --------
    >>> from dronerange.gym import DroneRangeEnv
    >>> env = DroneRangeEnv("grid:n=6,seed=3", requests=3)
    >>> obs, info = env.reset(seed=0)
    >>> expert("shortest-path", env)(obs, info) == int(info["decision_probability"][0] >= 0.95)
    True
    """
    params = _unwrapped(env).params
    if name == "frontier":
        return lambda obs, info: frontier_policy(info, phi=params.phi, beta=params.beta)
    if name == "shortest-path":
        return lambda obs, info: int(info["decision_probability"][0] >= params.phi)
    raise ParameterError(f"unknown expert {name!r}; the experts are {', '.join(EXPERTS)}")


@dataclass(frozen=True)
class Demonstrations:
    """What a policy saw and did, one row per step, episodes in seed order."""

    observations: np.ndarray  # (steps, ...) as the env gives them (flat with FlatObservation)
    masks: np.ndarray  # (steps, actions) bool
    actions: np.ndarray  # (steps,) int64
    returns: np.ndarray  # (steps,) float32, the discounted rewards from each step on
    seeds: tuple[int, ...]

    def __len__(self) -> int:
        return len(self.actions)


def demonstrations(env: gym.Env[Any, Any], policy: Policy, seeds: Iterable[int], *,
                   gamma: float = 0.99) -> Demonstrations:
    """Run ``policy`` for one episode per run seed and record every step.

    ``returns`` are the rewards from each step to the episode's end, discounted by ``gamma``
    (a target for a value function; the TimeLimit's truncation ends them).
    """
    if not 0.0 <= gamma <= 1.0:
        raise ParameterError(f"gamma must be in [0, 1], got {gamma}")
    obs_rows, masks, actions, returns = [], [], [], []
    seeds = tuple(int(s) for s in seeds)
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        rewards, done = [], False
        while not done:
            action = int(policy(obs, info))
            obs_rows.append(obs)
            masks.append(np.asarray(info["action_mask"], dtype=bool))
            actions.append(action)
            obs, reward, terminated, truncated, info = env.step(action)
            rewards.append(float(reward))
            done = terminated or truncated
        running, to_go = 0.0, np.empty(len(rewards))
        for i in range(len(rewards) - 1, -1, -1):
            running = rewards[i] + gamma * running
            to_go[i] = running
        returns.append(to_go)
    return Demonstrations(np.asarray(obs_rows), np.asarray(masks), np.asarray(actions, np.int64),
                          np.concatenate(returns).astype(np.float32) if returns else
                          np.zeros(0, np.float32), seeds)


def evaluate(env: gym.Env[Any, Any], policy: Policy, seeds: Iterable[int]) -> pd.DataFrame:
    """Run ``policy`` for one episode per run seed; one row per seed.

    The columns: ``seed``, ``return``, ``steps``, ``agreement`` (the share of steps where
    ``policy`` chose Frontier's action in the same state), ``masked`` (steps where it chose
    an action the mask rules out) and the episode's summary (``success_rate``,
    ``delivery_rate``, ``acceptance_rate``, ``recall``, ``precision``, ``edge_coverage``).

    Examples
    --------
    >>> from dronerange.gym import DroneRangeEnv
    >>> env = DroneRangeEnv("grid:n=6,seed=3", requests=20)
    >>> evaluate(env, expert("frontier", env), [0, 1])["agreement"].tolist()
    [1.0, 1.0]
    """
    frontier = expert("frontier", env)
    rows = []
    for seed in seeds:
        obs, info = env.reset(seed=int(seed))
        total, steps, agree, masked, done = 0.0, 0, 0, 0, False
        while not done:
            action = int(policy(obs, info))
            agree += action == frontier(obs, info)
            masked += not bool(info["action_mask"][action])
            obs, reward, terminated, truncated, info = env.step(action)
            total, steps = total + float(reward), steps + 1
            done = terminated or truncated
        rows.append({"seed": int(seed), "return": total, "steps": steps,
                     "agreement": agree / steps, "masked": masked, **info["summary"]})
    return pd.DataFrame(rows)
