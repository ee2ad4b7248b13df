"""``reproduce theorem``: Theorem 1 searched for beyond the constructed line.

Theorem 1 of the paper: at one fixed configuration, ShortestPath's learned set ``D^t``
can stop growing short of the truly reachable set ``D``, while Frontier's reaches ``D``.
``tests/test_theorem.py`` shows it on a constructed line with a pessimistic prior. This
module searches for it on real maps (a grid and a city): for every (map, belief,
configuration, seed) of a stated search, it sends every request at that one
configuration and follows ``D^t`` of both strategies; an instance is **found** when
ShortestPath's ``D^t`` is the same set over the last ``plateau`` share of the requests
while it misses truly reachable destinations, and Frontier's final ``D^t`` contains all
of ``D``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dronerange import constants as k
from dronerange.configuration import Configuration, random_configurations
from dronerange.errors import DroneRangeError

GRID = "grid:n=15,seed=1"
CITY = "city:sydney"
BELIEFS = {"paper": {}, "paper-c1-0": {"c1": 0.0}}  # c1 = 0: no generalisation (the proof's)


@dataclass(frozen=True)
class Search:
    """What is searched: maps x beliefs x configurations x seeds, requests per run."""

    maps: tuple[str, ...] = (GRID, CITY)
    beliefs: tuple[str, ...] = tuple(BELIEFS)
    configurations: int = 4
    seeds: tuple[int, ...] = (1, 2)
    requests: int = 1000
    every: int = 50
    plateau: float = 0.4

    def describe(self) -> str:
        """One line saying what was searched."""
        return (f"maps {', '.join(self.maps)}; beliefs {', '.join(self.beliefs)} (c1 = 0: a "
                f"flight teaches only the edges flown); {self.configurations} configurations "
                f"drawn with seed 14 (payload, wind speed, direction uniform in the box); "
                f"request seeds {', '.join(map(str, self.seeds))}; {self.requests} requests "
                f"per run, all at the run's configuration; D^t every {self.every} requests; "
                f"a stall = ShortestPath's D^t unchanged over the last {self.plateau:.0%} of "
                f"the requests while missing part of D; phi {k.PHI}, beta {k.BETA}")


@dataclass(frozen=True)
class Outcome:
    """One run pair: ShortestPath and Frontier at one configuration."""

    map_spec: str
    belief: str
    config: Configuration
    seed: int
    truly_reachable: int
    sp_learned: int
    sp_missing: int
    sp_stalled_from: int | None  # the request count from which D^t did not change
    fr_learned: int
    fr_missing: int

    @property
    def found(self) -> bool:
        """ShortestPath stalled short of D while Frontier's D^t covers D."""
        return self.sp_stalled_from is not None and self.sp_missing > 0 \
            and self.fr_missing == 0


def learn(world: object, strategy_id: str, belief_id: str, config: Configuration, seed: int,
          requests: int, every: int) -> list[np.ndarray]:
    """``D^t`` (node masks) every ``every`` requests of one run at ``config``."""
    from dronerange.belief import make_belief
    from dronerange.evaluation import learned_reachable
    from dronerange.maps import World
    from dronerange.strategies import PlanningContext, Request, StrategyParams, make_strategy

    assert isinstance(world, World)
    g = world.graph
    belief = make_belief("paper", g, np.random.default_rng([seed, 0x7E0]), **BELIEFS[belief_id])
    strategy = make_strategy(strategy_id)
    ctx = PlanningContext(g, world.kernel, belief, world.budget_for(config), StrategyParams())
    rng = np.random.default_rng([seed, 0x7E1])
    loaded, empty = world.true_energies(config)
    history = []
    for i, dest in enumerate(rng.choice(g.destinations, size=requests), start=1):
        decision = strategy.decide(Request(int(dest), config), ctx, rng)
        if decision.accepted and decision.trip is not None:
            out = list(decision.trip.outbound_edges)
            back = list(decision.trip.return_edges)
            belief.update(config, out, loaded[out])
            belief.update(config.empty(), back, empty[back])
        if i % every == 0 or i == requests:
            history.append(learned_reachable(world, belief, config, k.PHI))
    return history


def stalled_from(history: Sequence[np.ndarray], every: int, plateau: float) -> int | None:
    """The request count from which ``D^t`` stayed the same set, if that spans ``plateau``.

    >>> a, b = np.array([1, 0], bool), np.array([1, 1], bool)
    >>> stalled_from([a, b, b, b, b], 10, 0.5), stalled_from([a, a, a, b], 10, 0.5)
    (20, None)
    """
    last = len(history) - 1
    first = last
    while first > 0 and np.array_equal(history[first - 1], history[last]):
        first -= 1
    if (last - first) < plateau * len(history):
        return None
    return (first + 1) * every


def _no_bar(_n: int) -> None:
    """The progress callback when no bar is shown."""


def run_search(search: Search, *, progress: bool = True) -> tuple[list[Outcome], list[str]]:
    """Every run pair of ``search``; maps that cannot be loaded are skipped with a reason."""
    from dronerange.evaluation import truth_at
    from dronerange.maps import load_world
    from dronerange.progress import progress_bar

    outcomes: list[Outcome] = []
    skipped: list[str] = []
    configs = random_configurations(np.random.default_rng(14), search.configurations)
    worlds = []
    for spec in search.maps:
        try:
            worlds.append((spec, load_world(spec)))
        except (DroneRangeError, ModuleNotFoundError) as exc:
            skipped.append(f"`{spec}` skipped: {exc}")
    total = len(worlds) * len(search.beliefs) * len(configs) * len(search.seeds)
    bar = progress_bar(total, "theorem search") if progress else nullcontext(_no_bar)
    with bar as advance:
        for spec, world in worlds:
            for config in configs:
                truth = truth_at(world, config).reachable
                for belief in search.beliefs:
                    for seed in search.seeds:
                        sp = learn(world, "shortest-path", belief, config, seed,
                                   search.requests, search.every)
                        fr = learn(world, "frontier", belief, config, seed, search.requests,
                                   search.every)
                        outcomes.append(Outcome(
                            map_spec=spec, belief=belief, config=config, seed=seed,
                            truly_reachable=int(truth.sum()), sp_learned=int(sp[-1].sum()),
                            sp_missing=int((truth & ~sp[-1]).sum()),
                            sp_stalled_from=stalled_from(sp, search.every, search.plateau),
                            fr_learned=int(fr[-1].sum()),
                            fr_missing=int((truth & ~fr[-1]).sum())))
                        advance(1)
    return outcomes, skipped


THEOREM_TITLE = "## Theorem 1 beyond the constructed line"


def theorem_md(search: Search, outcomes: Sequence[Outcome], skipped: Sequence[str], *,
               wall_s: float, command: str = "") -> str:
    """The result as a Markdown section: the search, every run pair, what was found."""
    found = [o for o in outcomes if o.found]
    out = [THEOREM_TITLE, "",
           f"Generated by `{command or 'dronerange reproduce theorem'}` on "
           f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} ({wall_s:.0f} s wall).",
           "", f"Search: {search.describe()}.", ""]
    out += [f"* {s}" for s in skipped] + ([""] if skipped else [])
    if found:
        out.append(f"**Found {len(found)} of {len(outcomes)} run pairs** where ShortestPath's "
                   "learned set stops growing short of the truly reachable set while "
                   "Frontier's covers it:")
    else:
        out.append(f"**None found** in this search ({len(outcomes)} run pairs): in no run "
                   "did ShortestPath's learned set stall short of the truly reachable set "
                   "while Frontier's covered it.")
    out += ["", "| map | belief | configuration (kg, m/s, deg) | seed | size of D | ShortestPath "
            "D^t (missing) | stalled from request | Frontier D^t (missing) | found |",
            "|---|---|---|---:|---:|---:|---:|---:|---|"]
    for o in outcomes:
        c = o.config
        out.append(f"| `{o.map_spec}` | {o.belief} | {c.payload_kg:.2f}, {c.wind_speed:.1f}, "
                   f"{c.wind_direction_deg:.0f} | {o.seed} | {o.truly_reachable} | "
                   f"{o.sp_learned} ({o.sp_missing}) | "
                   f"{o.sp_stalled_from if o.sp_stalled_from is not None else '—'} | "
                   f"{o.fr_learned} ({o.fr_missing}) | {'**yes**' if o.found else 'no'} |")
    out += ["", "D^t counts learned destinations (alpha 0, phi 0.95); missing = truly "
            "reachable destinations not in D^t. A stall is judged over the search's requests "
            "only; the theorem is about the limit."]
    return "\n".join(out) + "\n"


def write_theorem(target: Path, search: Search, *, progress: bool = True,
                  command: str = "") -> list[Outcome]:
    """Run the search and write its Markdown result to ``target``; the outcomes."""
    started = time.perf_counter()
    outcomes, skipped = run_search(search, progress=progress)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(theorem_md(search, outcomes, skipped,
                                 wall_s=time.perf_counter() - started, command=command))
    return outcomes


__all__ = ["THEOREM_TITLE", "Outcome", "Search", "learn", "run_search", "stalled_from",
           "theorem_md", "write_theorem"]
