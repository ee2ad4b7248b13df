"""The fleet through SuperSuit: pettingzoo_env_to_vec_env_v1 and concat_vec_envs_v1 on
FleetParallelEnv (Dict observations) and on FlatFleet (flat Boxes), and FlatFleet through
PettingZoo's own API test."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("supersuit")

from gymnasium import spaces
from pettingzoo.test import parallel_api_test

# (not `import supersuit`: pytest's doctest finder trips on its module __getattr__)
from supersuit import concat_vec_envs_v1, pettingzoo_env_to_vec_env_v1

from dronerange.gym.fleet_env import FleetParallelEnv
from dronerange.gym.fleet_wrappers import FlatFleet
from dronerange.maps import World, load_world

SMALL = "grid:n=6,seed=3"
AGENTS = ("drone_0", "drone_1", "drone_2")


def actions_at(t: int) -> np.ndarray:
    """A fixed schedule: every drone rejects, flies direct or the first expansion."""
    return np.array([(t + i) % 3 for i in range(len(AGENTS))])


@pytest.mark.parametrize("flat", [False, True])
def test_the_vector_env_is_the_fleet_stacked_per_drone(flat: bool) -> None:
    """Each slot of SuperSuit's vector env is one drone: the observations, rewards and
    truncations of a fleet stepped directly with the same actions; at the episode's end the
    vector env resets by itself and goes on."""
    def fleet() -> FleetParallelEnv | FlatFleet:
        env = FleetParallelEnv(SMALL, drones=3, max_steps=4)
        return FlatFleet(env) if flat else env

    vec = pettingzoo_env_to_vec_env_v1(fleet())
    assert vec.num_envs == 3 and vec.render_mode is None
    direct = fleet()
    obs, _ = vec.reset(seed=9)
    want, _ = direct.reset(seed=9)
    for t in range(4):
        for i, agent in enumerate(AGENTS):
            if flat:
                np.testing.assert_array_equal(obs[i], want[agent])
            else:
                for key in want[agent]:
                    np.testing.assert_array_equal(obs[key][i], want[agent][key])
        obs, rewards, terminations, truncations, infos = vec.step(actions_at(t))
        want, want_rewards, _, want_truncations, want_infos = direct.step(
            {a: int(actions_at(t)[i]) for i, a in enumerate(AGENTS)})
        np.testing.assert_array_equal(rewards, [want_rewards[a] for a in AGENTS])
        assert truncations.tolist() == [int(want_truncations[a]) for a in AGENTS]
        assert not terminations.any()
        assert [info["outcome"] for info in infos] == [want_infos[a]["outcome"] for a in AGENTS]
    assert truncations.all() and "terminal_observation" in infos[0]
    space = vec.observation_space
    assert all(space.contains(o) for o in (obs if flat else
                                           [{k: v[i] for k, v in obs.items()} for i in range(3)]))
    vec.step(actions_at(0))  # the next episode runs


def picklable_world() -> World:
    """concat_vec_envs_v1 copies the env by pickling it: on the default engine (the native
    one where it is built, whose kernel pickles by rebuilding from the graph)."""
    return load_world(SMALL)


def test_concatenated_copies_step_together() -> None:
    vec = concat_vec_envs_v1(
        pettingzoo_env_to_vec_env_v1(
            FlatFleet(FleetParallelEnv(picklable_world(), drones=3, max_steps=4))), 2)
    obs, _ = vec.reset(seed=0)
    assert obs.shape[0] == 6
    for t in range(5):
        obs, rewards, _, _, _ = vec.step(np.concatenate([actions_at(t)] * 2))
        assert rewards.shape == (6,) and set(rewards.tolist()) <= {0.0, 1.0}
    assert obs.shape == (6, *vec.observation_space.shape)


def test_flat_fleet_passes_the_pettingzoo_parallel_api_test_and_unflattens() -> None:
    env = FlatFleet(FleetParallelEnv(SMALL, drones=2, max_steps=6))
    parallel_api_test(env, num_cycles=8)
    inner = FleetParallelEnv(SMALL, drones=2, max_steps=6)
    flat, _ = env.reset(seed=3)
    nested, _ = inner.reset(seed=3)
    for agent in ("drone_0", "drone_1"):
        back = spaces.unflatten(inner.observation_space(agent), flat[agent])
        for key in nested[agent]:
            np.testing.assert_array_equal(back[key], nested[agent][key])
