"""RL clients without torch: action masks through Gymnasium's wrappers and vector envs, the flat
observation, what Frontier decides on in the observation, rollouts, and the fleet through
SuperSuit's vector envs (the Stable-Baselines3 side is tests/test_gym_rl.py, `make test-rl`)."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import pandas as pd
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env

from dronerange.errors import ParameterError
from dronerange.gym import ENV_ID, FLAT_ENV_ID, DroneRangeEnv, FlatObservation, frontier_policy
from dronerange.gym.rollouts import demonstrations, evaluate, expert
from dronerange.maps import load_world
from dronerange.sim import SimulationSettings, simulate

SMALL = "grid:n=6,seed=3"


def make(env_id: str, n: int = 40, **kwargs: Any) -> gymnasium.Env:  # type: ignore[type-arg]
    return gymnasium.make(env_id, map_spec=SMALL, requests=n, max_episode_steps=n, **kwargs)


def test_masks_through_gymnasium_make_by_get_wrapper_attr_and_on_the_flat_env() -> None:
    dict_env, flat_env = make(ENV_ID), make(FLAT_ENV_ID)
    with pytest.raises(AttributeError):
        dict_env.action_masks  # noqa: B018  (Gymnasium's wrappers do not forward it)
    _, info = dict_env.reset(seed=2)
    flat_env.reset(seed=2)
    seen_masked = False
    for _ in range(40):
        mask = dict_env.get_wrapper_attr("action_masks")()
        np.testing.assert_array_equal(mask, info["action_mask"])
        np.testing.assert_array_equal(flat_env.action_masks(), mask)  # the outermost wrapper
        seen_masked |= not mask.all()
        action = int(np.flatnonzero(mask)[-1])
        _, _, _, _, info = dict_env.step(action)
        flat_env.step(action)
    assert seen_masked  # some expansion duplicated an earlier one, so masks were not all-true


def test_a_gymnasium_vector_env_calls_action_masks_on_every_copy() -> None:
    vec = gymnasium.vector.SyncVectorEnv([lambda: make(FLAT_ENV_ID) for _ in range(3)])
    vec.reset(seed=[0, 1, 2])
    masks = vec.call("action_masks")
    singles = [make(FLAT_ENV_ID) for _ in range(3)]
    for seed, (env, mask) in enumerate(zip(singles, masks, strict=True)):
        env.reset(seed=seed)
        np.testing.assert_array_equal(mask, env.action_masks())


def test_the_flat_observation_is_the_dict_observation_flattened_exactly() -> None:
    dict_env, flat_env = make(ENV_ID), make(FLAT_ENV_ID)
    box = flat_env.observation_space
    assert isinstance(box, spaces.Box) and box.dtype == np.float32 and len(box.shape) == 1
    assert np.isfinite(box.low).all() and np.isfinite(box.high).all()
    obs, _ = dict_env.reset(seed=5)
    flat, _ = flat_env.reset(seed=5)
    for _ in range(15):
        assert box.contains(flat)
        back = spaces.unflatten(dict_env.observation_space, flat)
        assert back.keys() == obs.keys()
        for key in obs:
            np.testing.assert_array_equal(back[key], obs[key])
        obs = dict_env.step(1)[0]
        flat = flat_env.step(1)[0]


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
def test_the_flat_env_passes_the_gymnasium_env_checker() -> None:
    check_env(FlatObservation(DroneRangeEnv(SMALL, requests=30)), skip_render_check=True)


@pytest.mark.parametrize(("phi", "beta"), [(0.95, 0.05), (0.7, 0.4)])
def test_the_observation_holds_what_frontier_decides_on(phi: float, beta: float) -> None:
    """Algorithm 1 from the observation alone (passes, explores) is frontier_policy on the
    exact probabilities, at every step; and passes is P >= phi with the env's phi."""
    env = DroneRangeEnv("random:n=60,seed=2", requests=250, phi=phi, beta=beta)
    obs, info = env.reset(seed=1)
    chosen = set()
    for _ in range(250):
        p = info["decision_probability"]
        np.testing.assert_array_equal(obs["passes"], (p >= phi).astype(np.float32))
        assert obs["explores"][0] == float(info["explore_draw"] < beta)
        explores, passes = obs["explores"][0] == 1.0, obs["passes"] == 1.0
        from_obs = 1 if not explores and passes[0] else 2 if passes[1] else 0
        assert from_obs == frontier_policy(info, phi=phi, beta=beta)
        chosen.add(from_obs)
        obs, _, _, _, info = env.step(from_obs)
    assert chosen == {0, 1, 2}


def test_evaluating_frontier_gives_the_simulators_summary_and_rewards() -> None:
    world, n, c = load_world("random:n=60,seed=2"), 120, 2.0
    env = gymnasium.make(ENV_ID, map_spec=world, requests=n, max_episode_steps=n,
                         failure_cost=c)
    table = evaluate(env, expert("frontier", env), [3, 4])
    for row in table.to_dict("records"):
        sim = simulate(world, SimulationSettings(strategy="frontier", requests=n,
                                                 seed=row["seed"]))
        delivered = int(sim.rows["success"].fillna(False).sum())
        failed = int(sim.rows["accepted"].sum()) - delivered
        assert row["steps"] == n and row["agreement"] == 1.0 and row["masked"] == 0
        assert row["success_rate"] == sim.summary["success_rate"]
        assert row["recall"] == sim.summary["recall"]
        assert failed > 0 and row["return"] == pytest.approx(delivered - c * failed)


def test_shortest_path_expert_is_the_shortest_path_strategy() -> None:
    world, n = load_world("random:n=60,seed=2"), 120
    env = DroneRangeEnv(world, requests=n)
    row = evaluate(env, expert("shortest-path", env), [6]).iloc[0]
    sim = simulate(world, SimulationSettings(strategy="shortest-path", requests=n, seed=6))
    assert row["acceptance_rate"] == sim.summary["acceptance_rate"]
    assert row["recall"] == sim.summary["recall"]
    assert row["agreement"] < 1.0  # it never explores, Frontier does


def test_demonstrations_record_each_step_and_its_discounted_return() -> None:
    env = make(FLAT_ENV_ID, n=12, failure_cost=1.5)
    demos = demonstrations(env, expert("frontier", env), [7, 8], gamma=0.5)
    assert len(demos) == 24 and demos.seeds == (7, 8)
    assert demos.observations.shape == (24, *env.observation_space.shape)
    assert demos.masks.dtype == bool and demos.masks.shape == (24, 5)
    again, all_rewards = make(FLAT_ENV_ID, n=12, failure_cost=1.5), []
    for episode, seed in enumerate((7, 8)):
        obs, info = again.reset(seed=seed)
        for t in range(12):
            row = episode * 12 + t
            np.testing.assert_array_equal(demos.observations[row], obs)
            assert demos.actions[row] == frontier_policy(info)
            obs, reward, _, _, info = again.step(int(demos.actions[row]))
            all_rewards.append(reward)
    for episode in range(2):  # sum of 0.5^(j - t) r_j within the episode, written out
        r = all_rewards[episode * 12:(episode + 1) * 12]
        for t in range(12):
            want = sum(0.5 ** (j - t) * r[j] for j in range(t, 12))
            assert demos.returns[episode * 12 + t] == pytest.approx(want)
    assert {1.0, 0.0} <= set(all_rewards) and len(set(demos.actions.tolist())) >= 2


def test_bad_rollout_arguments_raise_one_line() -> None:
    env = DroneRangeEnv(SMALL, requests=3)
    with pytest.raises(ParameterError, match="unknown expert 'nope'"):
        expert("nope", env)
    with pytest.raises(ParameterError, match="gamma"):
        demonstrations(env, expert("frontier", env), [0], gamma=1.5)
    with pytest.raises(ParameterError, match="DroneRange-v0"):
        expert("frontier", gymnasium.make("CartPole-v1"))


def test_evaluate_counts_masked_choices_and_disagreement() -> None:
    env = DroneRangeEnv(SMALL, expansions=6, requests=40)
    last = evaluate(env, lambda obs, info: 6, [3]).iloc[0]  # always the last expansion
    assert last["masked"] > 0 and last["agreement"] < 0.5
    assert isinstance(evaluate(env, lambda obs, info: 0, []), pd.DataFrame)
