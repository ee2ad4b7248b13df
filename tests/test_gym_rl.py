"""Stable-Baselines3 and sb3-contrib on DroneRange-v0 (the rl extra; `make test-rl`): SB3's
env checker without warnings, sb3-contrib's action masks through wrappers and VecEnvs,
MaskablePPO on a tiny map, SuperSuit's fleet vector env under SB3, behaviour cloning of
Frontier (>= 95% agreement on held-out seeds) and the example script."""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import pandas as pd
import pytest

pytest.importorskip("sb3_contrib")  # the rl extra; `make test-rl` installs it

import torch
from sb3_contrib import MaskablePPO
from sb3_contrib.common.maskable.utils import get_action_masks, is_masking_supported
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.vec_env import DummyVecEnv
from supersuit import concat_vec_envs_v1, pettingzoo_env_to_vec_env_v1

from dronerange.gym import ENV_ID, FLAT_ENV_ID, DroneRangeEnv, FlatObservation
from dronerange.gym.fleet_env import FleetParallelEnv
from dronerange.gym.fleet_wrappers import FlatFleet
from dronerange.gym.imitation import behaviour_clone, policy_of
from dronerange.gym.rollouts import demonstrations, evaluate, expert
from dronerange.maps import load_world

pytestmark = pytest.mark.rl
SMALL = "grid:n=6,seed=3"
torch.set_num_threads(1)  # small networks: threads only contend with the env on 2 cores
ROOT = Path(__file__).resolve().parents[1]


def make(env_id: str = FLAT_ENV_ID, n: int = 100, **kwargs: Any) -> gymnasium.Env:  # type: ignore[type-arg]
    return gymnasium.make(env_id, map_spec=SMALL, requests=n, max_episode_steps=n, **kwargs)


def test_sb3_check_env_accepts_the_flat_env_without_a_warning() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(FlatObservation(DroneRangeEnv(SMALL, requests=30)))
        check_env(make())
    with pytest.warns(UserWarning):  # the Dict of 2-D Boxes is what SB3 warns about
        check_env(DroneRangeEnv(SMALL, requests=30))


@pytest.mark.parametrize("env_id", [ENV_ID, FLAT_ENV_ID])
def test_sb3_contrib_gets_the_masks_of_a_vec_env_through_the_wrappers(env_id: str) -> None:
    vec = DummyVecEnv([lambda: make(env_id) for _ in range(2)])
    assert is_masking_supported(vec)
    vec.seed(4)
    vec.reset()
    singles = [make(env_id) for _ in range(2)]
    for i, env in enumerate(singles):
        env.reset(seed=4 + i)
    for _ in range(10):
        masks = get_action_masks(vec)
        want = np.stack([env.get_wrapper_attr("action_masks")() for env in singles])
        np.testing.assert_array_equal(masks, want)
        actions = [int(np.flatnonzero(m)[-1]) for m in masks]
        vec.step(np.array(actions))
        for env, a in zip(singles, actions, strict=True):
            env.step(a)


class Recorder(gymnasium.Wrapper):  # type: ignore[type-arg]
    """Counts the steps whose action the mask ruled out."""

    def __init__(self, env: gymnasium.Env) -> None:  # type: ignore[type-arg]
        super().__init__(env)
        self.steps = self.masked = 0

    def step(self, action: Any) -> Any:
        mask = self.env.get_wrapper_attr("action_masks")()
        self.steps += 1
        self.masked += not mask[int(action)]
        return self.env.step(action)

    def action_masks(self) -> np.ndarray:
        return self.env.get_wrapper_attr("action_masks")()


def test_maskable_ppo_learns_a_few_hundred_steps_within_the_masks() -> None:
    env = Recorder(make(expansions=6))  # K = 6: duplicate expansions are masked often
    model = MaskablePPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=2, seed=0,
                        device="cpu")
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(384)
    assert env.steps >= 384 and env.masked == 0
    assert any(not torch.equal(a, b) for a, b in zip(before, model.policy.parameters(),
                                                     strict=True))
    table = evaluate(make(expansions=6), policy_of(model), [0])
    assert table["masked"].tolist() == [0] and table["steps"].tolist() == [100]


def test_sb3_trains_on_supersuits_fleet_vector_env() -> None:
    # (the Python engine: concat_vec_envs_v1 pickles the env; the native kernel does not pickle)
    fleet = FlatFleet(FleetParallelEnv(load_world(SMALL, engine="python"), drones=2,
                                       max_steps=20))
    vec = concat_vec_envs_v1(pettingzoo_env_to_vec_env_v1(fleet), 2,
                             base_class="stable_baselines3")
    assert vec.num_envs == 4
    torch.manual_seed(0)  # (SuperSuit's ConcatVecEnv has no seed(), which PPO(seed=) calls)
    model = PPO("MlpPolicy", vec, n_steps=32, batch_size=64, n_epochs=1, device="cpu")
    model.learn(128)
    assert model.num_timesteps >= 128


def test_a_policy_cloned_from_frontier_agrees_with_it_on_held_out_seeds() -> None:
    """Can MaskablePPO's own policy network represent Frontier? Clone 30 runs of 100
    requests; on 10 other run seeds the clone, acting on its own, picks Frontier's action
    in >= 95% of the states it meets (and so earns about Frontier's return)."""
    torch.manual_seed(0)
    env = make()
    demos = demonstrations(env, expert("frontier", env), range(100, 130))
    model = MaskablePPO("MlpPolicy", env, seed=0, device="cpu")
    untrained = evaluate(env, policy_of(model), range(2))["agreement"].mean()
    losses = behaviour_clone(model.policy, demos, epochs=30, seed=0)
    assert losses[-1] < losses[0]
    clone = evaluate(env, policy_of(model), range(10))
    frontier = evaluate(env, expert("frontier", env), range(10))
    assert clone["agreement"].mean() >= 0.95 > untrained
    assert clone["masked"].sum() == 0
    assert abs(clone["return"].mean() - frontier["return"].mean()) <= 0.1 * frontier[
        "return"].mean()


def test_the_example_script_runs_as_a_user_would(tmp_path: Path) -> None:
    out = tmp_path / "results.csv"
    result = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "train_maskable_ppo.py"), "--map", SMALL,
         "--requests", "40", "--train-seeds", "6", "--test-seeds", "2", "--epochs", "5",
         "--steps", "256", "--n-steps", "128", "--out", str(out)],
        capture_output=True, text=True, timeout=600, check=False)
    assert result.returncode == 0, result.stderr
    for name in ("frontier", "shortest-path", "bc", "ppo"):
        assert name in result.stdout
    table = pd.read_csv(out)
    assert set(table["policy"]) == {"frontier", "shortest-path", "bc", "ppo"}
    assert len(table) == 8 and table["steps"].eq(40).all()
    bad = subprocess.run([sys.executable, str(ROOT / "examples" / "train_maskable_ppo.py"),
                          "--steps", "0"], capture_output=True, text=True, check=False)
    assert bad.returncode == 2 and "steps" in bad.stderr and "Traceback" not in bad.stderr
