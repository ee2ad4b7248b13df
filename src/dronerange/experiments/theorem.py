"""``reproduce theorem``: Theorem 1 as stated, and the remark after it, on real maps.

Theorem 1 of the paper: at one fixed configuration, Frontier's learned set ``D^t``
eventually **equals** the truly reachable set ``D``. For every (map, belief,
configuration, seed) of a stated search, every request is sent at that one configuration
and ``D^t`` of Frontier and of ShortestPath is followed from request 0; a run **reaches
D** when ``D^t == D`` (both inclusions), from the first checkpoint after which it stays
equal to the end. A run that never does is reported with what it misses (``D - D^t``) and
what it has too many (``D^t - D``).

The remark after the theorem (ShortestPath can stall short of ``D``; the constructed line
of ``tests/test_theorem.py``) is kept as such: a **stall** is ShortestPath's ``D^t`` the
same set over the last ``plateau`` share of the requests while it misses part of ``D``,
and the remark is **shown** by a run pair where ShortestPath stalls and Frontier reaches D.

Degenerate cases are flagged, not counted as evidence: a learned set that never changes
from request 0 (the prior's set decides the run), and missed destinations whose optimal
trip has an edge far longer than the map's median edge (:data:`LONG_EDGE` times or more).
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
RANDOM = "random:seed=1"
CITY = "city:sydney"
LONG_EDGE = 10.0  # an edge this many map medians long on a missed trip: degenerate
BELIEFS = {"paper": {}, "paper-c1-0": {"c1": 0.0}}  # c1 = 0: no generalisation (the proof's)


@dataclass(frozen=True)
class Search:
    """What is searched: maps x beliefs x configurations x seeds, requests per run."""

    maps: tuple[str, ...] = (GRID, RANDOM, CITY)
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
                f"per run, all at the run's configuration; D^t at request 0 and every "
                f"{self.every} requests; "
                f"a stall = ShortestPath's D^t unchanged over the last {self.plateau:.0%} of "
                f"the requests while missing part of D; phi {k.PHI}, beta {k.BETA}")


@dataclass(frozen=True)
class Learned:
    """What one strategy's run learned at the configuration, against ``D``."""

    learned: int  # |D^t| at the end
    missing: tuple[int, ...]  # D - D^t at the end (node ids)
    extra: tuple[int, ...]  # D^t - D at the end
    equal_from: int | None  # the request count from which D^t == D to the end
    first_equal: int | None  # the first checkpoint with D^t == D (it may have left again)
    never_changed: bool  # D^t the same set at every checkpoint, request 0 included
    stalled_from: int | None  # the request count from which D^t did not change (a plateau)

    @property
    def equal(self) -> bool:
        """``D^t == D`` at the end (and from ``equal_from`` on)."""
        return self.equal_from is not None


@dataclass(frozen=True)
class Outcome:
    """One run pair: ShortestPath and Frontier at one configuration."""

    map_spec: str
    belief: str
    config: Configuration
    seed: int
    truly_reachable: int
    sp: Learned
    fr: Learned
    long_edge_ratio: float  # the longest edge on a missed destination's optimal trip / median

    @property
    def found(self) -> bool:
        """The remark: ShortestPath stalled short of D while Frontier's D^t equals D."""
        return self.sp.stalled_from is not None and bool(self.sp.missing) and self.fr.equal

    @property
    def degenerate(self) -> list[str]:
        """Why this run pair is no evidence either way (empty when it is)."""
        out = [f"{name}'s D^t never changes from request 0" for name, r in
               (("ShortestPath", self.sp), ("Frontier", self.fr)) if r.never_changed]
        if self.long_edge_ratio >= LONG_EDGE:
            out.append(f"a missed destination's optimal trip has an edge "
                       f"{self.long_edge_ratio:.0f}x the map's median")
        return out


def learn(world: object, strategy_id: str, belief_id: str, config: Configuration, seed: int,
          requests: int, every: int) -> list[np.ndarray]:
    """``D^t`` (node masks) at request 0, every ``every`` requests and after the last."""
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
    history = [learned_reachable(world, belief, config, k.PHI)]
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


def checkpoints(requests: int, every: int) -> list[int]:
    """The request counts :func:`learn` records ``D^t`` at: 0, ``every``, ..., ``requests``.

    >>> checkpoints(25, 10)
    [0, 10, 20, 25]
    """
    marks = list(range(0, requests + 1, every))
    return marks if marks[-1] == requests else [*marks, requests]


def stalled_from(history: Sequence[np.ndarray], marks: Sequence[int], plateau: float
                 ) -> int | None:
    """The request count from which ``D^t`` stayed the same set, if that spans ``plateau``.

    ``history[i]`` is ``D^t`` after ``marks[i]`` requests; the plateau is the share of the
    run's requests (``marks[-1]``) over which the set did not change.

    >>> a, b = np.array([1, 0], bool), np.array([1, 1], bool)
    >>> stalled_from([a, a, b, b, b], [0, 10, 20, 30, 40], 0.5)
    20
    >>> stalled_from([a, a, a, b], [0, 10, 20, 30], 0.5) is None
    True
    """
    last = len(history) - 1
    first = last
    while first > 0 and np.array_equal(history[first - 1], history[last]):
        first -= 1
    if marks[last] - marks[first] < plateau * marks[last]:
        return None
    return int(marks[first])


def summarise_run(history: Sequence[np.ndarray], marks: Sequence[int], truth: np.ndarray,
                  plateau: float) -> Learned:
    """One run's ``D^t`` history against ``D``: equality (both inclusions), misses, stalls.

    >>> d = np.array([1, 1, 0], bool)
    >>> h = [np.array(m, bool) for m in ([1, 0, 0], [1, 1, 0], [1, 1, 1], [1, 1, 0])]
    >>> r = summarise_run(h, [0, 10, 20, 30], d, 0.5)
    >>> r.equal_from, r.first_equal, r.missing, r.extra
    (30, 10, (), ())
    >>> summarise_run(h[:3], [0, 10, 20], d, 0.5).extra  # D^t contains D: not equal
    (2,)
    """
    truth = np.asarray(truth, dtype=bool)
    same = [bool(np.array_equal(h, truth)) for h in history]
    first_equal = next((int(m) for m, e in zip(marks, same, strict=True) if e), None)
    equal_from = None
    if same[-1]:
        i = len(same) - 1
        while i > 0 and same[i - 1]:
            i -= 1
        equal_from = int(marks[i])
    end = history[-1]
    return Learned(learned=int(end.sum()),
                   missing=tuple(int(v) for v in np.flatnonzero(truth & ~end)),
                   extra=tuple(int(v) for v in np.flatnonzero(end & ~truth)),
                   equal_from=equal_from, first_equal=first_equal,
                   never_changed=all(np.array_equal(h, history[0]) for h in history),
                   stalled_from=stalled_from(history, marks, plateau))


def long_edge_ratio(world: object, config: Configuration, missed: Sequence[int]) -> float:
    """The longest edge on a missed destination's optimal trip, in map medians (the worst).

    The optimal trip is the true cheapest outbound walk (with the payload) and return walk
    (empty) at ``config``; 0 when nothing is missed.
    """
    from dronerange.maps import World
    from dronerange.planning import TreeJob

    assert isinstance(world, World)
    g = world.graph
    if not missed:
        return 0.0
    loaded, empty = world.true_energies(config)
    out, back = world.kernel.trees([TreeJob(loaded, None, True), TreeJob(empty, None, False)])
    median = float(np.median(g.length_m))
    worst = 0.0
    for v in missed:
        edges = out.edges_to(int(v)) + back.edges_to(int(v))
        if edges:
            worst = max(worst, float(g.length_m[edges].max()) / median)
    return worst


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
    marks = checkpoints(search.requests, search.every)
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
                        sp, fr = (summarise_run(
                            learn(world, strategy, belief, config, seed, search.requests,
                                  search.every), marks, truth, search.plateau)
                            for strategy in ("shortest-path", "frontier"))
                        outcomes.append(Outcome(
                            map_spec=spec, belief=belief, config=config, seed=seed,
                            truly_reachable=int(truth.sum()), sp=sp, fr=fr,
                            long_edge_ratio=long_edge_ratio(
                                world, config, sorted({*sp.missing, *fr.missing}))))
                        advance(1)
    return outcomes, skipped


THEOREM_TITLE = "## Theorem 1 on real maps: does D^t reach D?"


def _reach(r: Learned) -> str:
    if r.equal:
        return f"from {r.equal_from}"
    left = f"; was equal at {r.first_equal}" if r.first_equal is not None else ""
    return f"never ({len(r.missing)} missing, {len(r.extra)} extra{left})"


def _ids(nodes: Sequence[int], most: int = 8) -> str:
    shown = ", ".join(map(str, nodes[:most]))
    return shown + (f", ... ({len(nodes)})" if len(nodes) > most else "")


def _counts(outcomes: Sequence[Outcome], pick: str) -> str:
    runs = [getattr(o, pick) for o in outcomes]
    equal = [r for r in runs if r.equal]
    text = f"{len(equal)} of {len(runs)}"
    if equal:
        took = sorted(int(r.equal_from) for r in equal)
        text += f" (requests to equality: median {int(np.median(took))}, at most {took[-1]})"
    return text


def theorem_md(search: Search, outcomes: Sequence[Outcome], skipped: Sequence[str], *,
               wall_s: float, command: str = "") -> str:
    """The result as a Markdown section: the theorem as stated, its remark, every run."""
    sound = [o for o in outcomes if not o.degenerate]
    degenerate = [o for o in outcomes if o.degenerate]
    found = [o for o in outcomes if o.found]
    out = [THEOREM_TITLE, "",
           f"Generated by `{command or 'dronerange reproduce theorem'}` on "
           f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} ({wall_s:.0f} s wall).",
           "", f"Search: {search.describe()}.", ""]
    out += [f"* {s}" for s in skipped] + ([""] if skipped else [])
    out += ["**Theorem 1 as stated** (Frontier's learned set eventually *equals* D, both "
            f"inclusions): over {len(outcomes)} run pairs, {len(degenerate)} flagged "
            "degenerate (below), the learned set equals D at the end in", "",
            "| strategy | all runs | runs not degenerate |", "|---|---|---|",
            f"| Frontier | {_counts(outcomes, 'fr')} | {_counts(sound, 'fr')} |",
            f"| ShortestPath | {_counts(outcomes, 'sp')} | {_counts(sound, 'sp')} |", ""]
    never = [o for o in sound if not o.fr.equal]
    if never:
        out += [f"Frontier runs (not degenerate) that never reach D within {search.requests} "
                "requests, with what they miss (D - D^t) and have too many (D^t - D), "
                "node ids:", ""]
        out += [f"* `{o.map_spec}`, {o.belief}, seed {o.seed}, configuration "
                f"{_config(o.config)}: missing {_ids(o.fr.missing) or 'none'}; extra "
                f"{_ids(o.fr.extra) or 'none'}" for o in never]
        out.append("")
    out += [f"**The remark after it** (ShortestPath stalls short of D while Frontier's set "
            f"equals D): shown by {len(found)} of {len(outcomes)} run pairs"
            + (f", {sum(bool(o.degenerate) for o in found)} of them degenerate"
               if found else "") + ".", "",
            "| map | belief | configuration (kg, m/s, deg) | seed | size of D | Frontier D^t = D "
            "| ShortestPath D^t = D | ShortestPath stalled from | remark | degenerate |",
            "|---|---|---|---:|---:|---|---|---:|---|---|"]
    for o in outcomes:
        out.append(f"| `{o.map_spec}` | {o.belief} | {_config(o.config)} | {o.seed} | "
                   f"{o.truly_reachable} | {_reach(o.fr)} | {_reach(o.sp)} | "
                   f"{o.sp.stalled_from if o.sp.stalled_from is not None else '—'} | "
                   f"{'**shown**' if o.found else 'no'} | {'; '.join(o.degenerate) or 'no'} |")
    out += ["", "D^t is the learned set at alpha 0, phi 0.95, recorded at request 0 and "
            f"every {search.every} requests; \"from N\": equal to D from "
            "that checkpoint to the end; missing = D - D^t, extra = D^t - D at the end. "
            "Degenerate: the learned set never changes from request 0 (the prior decides), or "
            "a missed destination's optimal trip has an edge at least "
            f"{LONG_EDGE:.0f}x the map's median edge. The theorem is a limit: a run that has "
            "not reached D within the search's requests does not refute it."]
    return "\n".join(out) + "\n"


def _config(c: Configuration) -> str:
    return f"{c.payload_kg:.2f}, {c.wind_speed:.1f}, {c.wind_direction_deg:.0f}"


def write_theorem(target: Path, search: Search, *, progress: bool = True,
                  command: str = "") -> list[Outcome]:
    """Run the search and write its Markdown result to ``target``; the outcomes."""
    started = time.perf_counter()
    outcomes, skipped = run_search(search, progress=progress)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(theorem_md(search, outcomes, skipped,
                                 wall_s=time.perf_counter() - started, command=command))
    return outcomes


__all__ = ["LONG_EDGE", "RANDOM", "THEOREM_TITLE", "Learned", "Outcome", "Search",
           "checkpoints", "learn", "long_edge_ratio", "run_search", "stalled_from",
           "summarise_run", "theorem_md", "write_theorem"]
