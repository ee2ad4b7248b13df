r"""Fine-tune MaskablePPO from a behaviour-cloned Frontier; compare it with the rule policies.

1. Runs Frontier on ``--train-seeds`` run seeds (1000, 1001, ...) of ``--map`` and records
   what it saw and chose (``dronerange/DroneRangeFlat-v0``: flat observations, masks).
2. Clones it into MaskablePPO's own ``MlpPolicy`` (the actor by the masked cross-entropy of
   Frontier's actions, the critic by the discounted returns that followed).
3. Fine-tunes that policy with MaskablePPO for ``--steps`` environment steps.
4. Evaluates Frontier, ShortestPath, the clone (``bc``) and the fine-tuned policy (``ppo``)
   on ``--test-seeds`` held-out run seeds (0, 1, ...): per policy the mean and standard
   deviation over the seeds of the return (+1 a delivery, ``-failure_cost`` a failure), the
   success and delivery rates, the final recall of the learned reachable set, and the
   agreement with Frontier (the share of steps where the policy chose what Frontier would
   have chosen in the same state). ``--from-scratch`` also trains and evaluates MaskablePPO
   from a random start for the same number of steps (``ppo-scratch``).

    python examples/train_maskable_ppo.py --map random:n=60,seed=2 --steps 20000 \\
        --out out/maskable_ppo.csv

Needs the ``rl`` extra (Stable-Baselines3, sb3-contrib, torch; ``make test-rl`` installs it).
Every number comes from seeded generators: the same arguments print the same table.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import gymnasium
import pandas as pd

from dronerange.errors import DroneRangeError
from dronerange.gym import FLAT_ENV_ID
from dronerange.gym.rollouts import demonstrations, evaluate, expert
from dronerange.maps import load_world

COLUMNS = ("return", "success_rate", "delivery_rate", "recall", "agreement")
TRAIN_SEED0 = 1000


def parse(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--map", default="random:n=60,seed=2", help="map spec")
    parser.add_argument("--requests", type=int, default=200, help="requests per episode")
    parser.add_argument("--failure-cost", type=float, default=1.0, help="c: a failure's -c")
    parser.add_argument("--train-seeds", type=int, default=30, help="Frontier runs to clone")
    parser.add_argument("--test-seeds", type=int, default=10, help="held-out runs")
    parser.add_argument("--epochs", type=int, default=30, help="behaviour-cloning epochs")
    parser.add_argument("--steps", type=int, default=20_000, help="PPO fine-tuning steps")
    parser.add_argument("--n-steps", type=int, default=1024, help="PPO rollout length")
    parser.add_argument("--learning-rate", type=float, default=1e-4, help="PPO step size")
    parser.add_argument("--seed", type=int, default=0, help="seed of the networks and PPO")
    parser.add_argument("--from-scratch", action="store_true",
                        help="also train MaskablePPO from a random start")
    parser.add_argument("--out", type=Path, help="CSV of every policy's per-seed rows")
    args = parser.parse_args(argv)
    for name in ("requests", "train_seeds", "test_seeds", "epochs", "steps", "n_steps"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1")
    if not args.learning_rate > 0 or not args.failure_cost >= 0:
        parser.error("--learning-rate must be > 0 and --failure-cost >= 0")
    return args


def summarise(table: pd.DataFrame) -> pd.DataFrame:
    """Mean and standard deviation over the seeds, one row per policy."""
    stats = table.groupby("policy", sort=False)[list(COLUMNS)].agg(["mean", "std"])
    return pd.DataFrame({c: [f"{m:.3f} ± {s:.3f}" for m, s in stats[c].itertuples(index=False)]
                         for c in COLUMNS}, index=stats.index)


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    try:
        import torch
        from sb3_contrib import MaskablePPO

        from dronerange.gym.imitation import behaviour_clone, policy_of
    except ImportError as exc:
        print(f"error: needs the rl extra ({exc.name} is missing): make test-rl installs it",
              file=sys.stderr)
        return 2
    try:
        world = load_world(args.map)
    except DroneRangeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    torch.manual_seed(args.seed)
    torch.set_num_threads(1)

    def make() -> gymnasium.Env:  # type: ignore[type-arg]
        return gymnasium.make(FLAT_ENV_ID, map_spec=world, requests=args.requests,
                              max_episode_steps=args.requests, failure_cost=args.failure_cost)

    env, start = make(), time.perf_counter()

    def stage(text: str) -> None:
        print(f"[{time.perf_counter() - start:7.1f} s] {text}", flush=True)

    train = range(TRAIN_SEED0, TRAIN_SEED0 + args.train_seeds)
    test = range(args.test_seeds)
    stage(f"{args.map}: Frontier on {args.train_seeds} training runs of {args.requests}")
    demos = demonstrations(env, expert("frontier", env), train)

    def ppo() -> MaskablePPO:
        return MaskablePPO("MlpPolicy", make(), n_steps=args.n_steps,
                           batch_size=min(64, args.n_steps), learning_rate=args.learning_rate,
                           seed=args.seed, device="cpu")

    model = ppo()
    stage(f"cloning {len(demos)} decisions into MaskablePPO's MlpPolicy ({args.epochs} epochs)")
    behaviour_clone(model.policy, demos, epochs=args.epochs, seed=args.seed)
    tables = []
    for name in ("frontier", "shortest-path"):
        tables.append(evaluate(env, expert(name, env), test).assign(policy=name))
    tables.append(evaluate(env, policy_of(model), test).assign(policy="bc"))
    stage(f"fine-tuning with MaskablePPO for {args.steps} steps")
    model.learn(args.steps)
    tables.append(evaluate(env, policy_of(model), test).assign(policy="ppo"))
    if args.from_scratch:
        stage(f"MaskablePPO from a random start for {args.steps} steps")
        scratch = ppo()
        scratch.learn(args.steps)
        tables.append(evaluate(env, policy_of(scratch), test).assign(policy="ppo-scratch"))
    table = pd.concat(tables, ignore_index=True)
    stage(f"held-out run seeds 0..{args.test_seeds - 1}, mean ± sd over the seeds:")
    print(summarise(table).to_string())
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        table.to_csv(args.out, index=False)
        print(f"per-seed rows: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
