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

Every run is a :class:`TheoremJob` of the sweep engine (store, keys, resume, Dask): one
file per finished run under the study's folder, so a 20,000-request search killed half
way resumes where it stopped, and a rerun with the same search recomputes nothing.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from dronerange import constants as k
from dronerange.configuration import Configuration, random_configurations
from dronerange.errors import DroneRangeError
from dronerange.experiments.sweep import Job, JobOutput, format_seconds
from dronerange.sim import SimulationSettings
from dronerange.strategies import StrategyParams

if TYPE_CHECKING:
    import pandas as pd

    from dronerange.experiments.sweep import Executor
    from dronerange.maps import World

GRID = "grid:n=15,seed=1"
RANDOM = "random:seed=1"
CITY = "city:sydney"
CITIES = (CITY, "city:berlin")  # Sydney's long edges are flagged; Berlin's are not
LONG_EDGE = 10.0  # an edge this many map medians long on a missed trip: degenerate
# The beliefs searched: label -> belief spec (c1 = 0: no generalisation, the proof's).
BELIEFS = {"paper": "paper", "paper-c1-0": "paper:c1=0.0"}
STRATEGIES = ("shortest-path", "frontier")
CONFIG_SEED = 14  # the generator the fixed configurations are drawn from


@dataclass(frozen=True)
class Search:
    """What is searched: maps x beliefs x configurations x seeds, requests per run."""

    maps: tuple[str, ...] = (GRID, RANDOM, *CITIES)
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
                f"drawn with seed {CONFIG_SEED} (payload, wind speed, direction uniform in "
                f"the box); request seeds {', '.join(map(str, self.seeds))}; "
                f"{self.requests} requests per run, all at the run's configuration, "
                f"destinations uniform; D^t at request 0 and every {self.every} requests; "
                f"a stall = ShortestPath's D^t unchanged over the last {self.plateau:.0%} of "
                f"the requests while missing part of D; phi {k.PHI}, beta {k.BETA}, alpha 0")

    def configs(self) -> list[Configuration]:
        """The fixed configurations, drawn from :data:`CONFIG_SEED`."""
        return random_configurations(np.random.default_rng(CONFIG_SEED), self.configurations)


@dataclass(frozen=True)
class TheoremJob(Job):
    """One run of the search: every request at one fixed configuration, ``D^t`` recorded.

    A sweep :class:`~dronerange.experiments.sweep.Job` (store, keys, resume, Dask): the
    configuration is part of its key, ``eval_every`` is the cadence of ``D^t``, and
    :meth:`run` runs :func:`learn` instead of the simulator's evaluated loop. Its points
    are one row per checkpoint (:data:`POINTS`).
    """

    payload_kg: float = 0.0
    wind_speed: float = 0.0
    wind_direction_deg: float = 0.0

    @property
    def config(self) -> Configuration:
        """The run's one configuration."""
        return Configuration(self.payload_kg, self.wind_speed, self.wind_direction_deg)

    def run(self, keep_rows: bool = False) -> JobOutput:
        """Learn at the configuration; ``D^t`` and ``D`` as node ids at every checkpoint."""
        import pandas as pd

        from dronerange.evaluation import truth_at
        from dronerange.maps import load_world

        world = load_world(self.map_spec)
        started = time.perf_counter()
        s = self.settings
        history = learn(world, s.strategy, s.belief, self.config, self.seed,
                        s.requests, s.eval_every, s.params)
        truth = truth_at(world, self.config).reachable
        missed = np.flatnonzero(truth & ~history[-1])
        ratio = long_edge_ratio(world, self.config, [int(v) for v in missed])
        wall = time.perf_counter() - started
        marks = checkpoints(s.requests, s.eval_every)
        points = pd.DataFrame({
            "job": self.key, "map": self.map_spec, "seed": self.seed,
            "strategy": s.strategy, "belief": s.belief, "requests": s.requests,
            "payload_kg": self.payload_kg, "wind_speed": self.wind_speed,
            "wind_direction_deg": self.wind_direction_deg, "requests_done": marks,
            "learned": [int(h.sum()) for h in history], "learned_nodes": [_ids_text(h)
                                                                           for h in history],
            "truth_nodes": _ids_text(truth), "n_nodes": world.graph.n_nodes,
            "long_edge_ratio": ratio, "run_time_s": wall})
        return JobOutput(points, None, wall, socket.gethostname())


POINTS = ("requests_done", "learned", "learned_nodes", "truth_nodes", "n_nodes",
          "long_edge_ratio", "run_time_s")


def _ids_text(mask: np.ndarray) -> str:
    """A node mask as its ids, space-separated (how a job's file stores a set)."""
    return " ".join(map(str, np.flatnonzero(mask)))


def _mask(text: str, n: int) -> np.ndarray:
    mask = np.zeros(n, dtype=bool)
    if text:
        mask[np.array(text.split(), dtype=np.int64)] = True
    return mask


def search_jobs(search: Search, maps: Sequence[str] | None = None) -> list[TheoremJob]:
    """Every run of ``search`` (``maps``: the ones that load; all by default)."""
    from dronerange.maps import normalise_spec

    return [TheoremJob(normalise_spec(spec), seed, SimulationSettings(
                           strategy=strategy, belief=BELIEFS[belief], requests=search.requests,
                           alpha=0.0, eval_every=search.every),
                       payload_kg=c.payload_kg, wind_speed=c.wind_speed,
                       wind_direction_deg=c.wind_direction_deg)
            for spec in (search.maps if maps is None else maps) for c in search.configs()
            for belief in search.beliefs for seed in search.seeds for strategy in STRATEGIES]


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


def learn(world: World, strategy_id: str, belief_id: str, config: Configuration, seed: int,
          requests: int, every: int, params: StrategyParams | None = None) -> list[np.ndarray]:
    """``D^t`` (node masks) at request 0, every ``every`` requests and after the last.

    The run is the simulator's flight step (:class:`~dronerange.sim.RunState`: its prior,
    strategy and noise streams from (map seed, ``seed``)), with every request at
    ``config`` and its destination uniform over the map's, from the run's request stream.
    ``belief_id`` is a belief spec (``paper:c1=0.0``).
    """
    from dronerange.evaluation import learned_reachable
    from dronerange.sim import RunState
    from dronerange.strategies import Request, make_strategy

    params = params or StrategyParams()
    state = RunState(world, belief=belief_id, seed=seed, strategy=make_strategy(strategy_id))
    ctx = state.context(params)
    destinations = world.graph.destinations
    picks = state.streams.requests.integers(0, len(destinations), size=requests)
    history = [learned_reachable(world, state.belief, config, params.phi)]
    for i, pick in enumerate(picks, start=1):
        decision = state.decide(Request(int(destinations[pick]), config), ctx)
        if decision.accepted and decision.trip is not None:
            state.learn(state.fly(config, decision.trip))
        if i % every == 0 or i == requests:
            history.append(learned_reachable(world, state.belief, config, params.phi))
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


def loadable(specs: Sequence[str]) -> tuple[list[str], list[str]]:
    """The specs whose map loads here (normalised), and a reason for each one that does not.

    A typo is an error; a missing data file or OSM support skips the map with its reason.
    """
    from dronerange.maps import load_world, normalise_spec

    found, skipped = [], []
    for spec in specs:
        normal = normalise_spec(spec)
        try:
            load_world(normal)
        except (DroneRangeError, ModuleNotFoundError) as exc:
            skipped.append(f"`{spec}` skipped: {exc}")
        else:
            found.append(normal)
    return found, skipped


def run_search(search: Search, out: str | Path, *, executor: Executor | None = None,
               progress: bool = True) -> tuple[list[Outcome], list[str], float]:
    """Every run pair of ``search`` through the sweep engine, stored (and resumed) in ``out``.

    Maps that cannot be loaded are skipped with a reason. Returns the outcomes, the
    skipped maps and the study's wall time (every theorem sweep in ``out`` that ran jobs,
    resumed runs summed).
    """
    from dronerange.experiments.sweep import ResultStore, run_sweep
    from dronerange.maps import normalise_spec

    maps, skipped = loadable(search.maps)
    jobs = search_jobs(search, maps)
    result = run_sweep(jobs, out, executor=executor, progress=progress,
                       description="theorem")
    wall = sum(float(e.get("wall_s", 0.0)) for e in ResultStore(out).history()
               if e.get("description") == "theorem" and e.get("ran"))
    names = {normalise_spec(spec): spec for spec in search.maps}
    return outcomes_of(result.points, search, names), skipped, wall


def estimate_search(search: Search, out: str | Path, *, workers: int = 1,
                    sample_requests: int = 300) -> str:
    """The expected cost of the runs not yet in ``out``, from one short sample per group.

    A group is a map, strategy and belief; its sample (``sample_requests`` requests at the
    first configuration, the same share of checkpoints) runs here, and its CPU seconds
    per request scale to the group's remaining requests.
    """
    from dronerange.experiments.sweep import ResultStore

    maps, skipped = loadable(search.maps)
    store = ResultStore(out)
    todo = [j for j in search_jobs(search, maps) if not store.done(j)]
    n = min(sample_requests, search.requests)
    every = max(1, n * search.every // search.requests)
    core = 0.0
    groups: dict[tuple[str, str, str], list[TheoremJob]] = {}
    for job in todo:
        groups.setdefault((job.map_spec, job.settings.strategy, job.settings.belief),
                          []).append(job)
    for members in groups.values():
        first = members[0]
        sample = replace(first, settings=replace(first.settings, requests=n,
                                                 eval_every=every))
        t0 = time.process_time()
        sample.run()
        core += (time.process_time() - t0) / n * sum(j.settings.requests for j in members)
    requests = sum(j.settings.requests for j in todo)
    note = "".join(f"; {s}" for s in skipped)
    return (f"{len(todo)} runs to do ({requests:,} requests): ~ {format_seconds(core)} of one "
            f"core, ~ {format_seconds(core / max(workers, 1))} on {workers} idle worker(s) "
            f"({len(groups)} samples of {n} requests){note}")


def outcomes_of(points: pd.DataFrame, search: Search,
                names: dict[str, str] | None = None) -> list[Outcome]:
    """The run pairs (ShortestPath, Frontier) of the stored points, in the search's order.

    ``names`` maps a stored (normalised) spec to the spec as the search gave it.
    """
    from dronerange.belief import BELIEF_REGISTRY

    labels = {BELIEF_REGISTRY.normalise(spec): label for label, spec in BELIEFS.items()}
    marks = checkpoints(search.requests, search.every)
    keys = ["map", "payload_kg", "wind_speed", "wind_direction_deg", "belief", "seed"]
    outcomes = []
    for key, pair in points.groupby(keys, sort=False):
        map_spec, belief = str(key[0]), str(key[4])
        payload, wind, direction, seed = (float(v) for v in (key[1], key[2], key[3], key[5]))  # type: ignore[arg-type]
        runs = {}
        for strategy, rows in pair.groupby("strategy"):
            rows = rows.sort_values("requests_done")
            n = int(rows["n_nodes"].iloc[0])
            truth = _mask(str(rows["truth_nodes"].iloc[0]), n)
            history = [_mask(str(t), n) for t in rows["learned_nodes"]]
            runs[strategy] = (summarise_run(history, marks, truth, search.plateau),
                              float(rows["long_edge_ratio"].iloc[0]), int(truth.sum()))
        (sp, sp_ratio, size), (fr, fr_ratio, _) = (runs[s] for s in STRATEGIES)
        label = (names or {}).get(str(map_spec), str(map_spec))
        outcomes.append(Outcome(map_spec=label, belief=labels.get(belief, belief),
                                config=Configuration(payload, wind, direction),
                                seed=int(seed), truly_reachable=size, sp=sp, fr=fr,
                                long_edge_ratio=max(sp_ratio, fr_ratio)))
    return outcomes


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


def _family(spec: str) -> str:
    return spec.split(":", 1)[0]


def families_md(outcomes: Sequence[Outcome]) -> list[str]:
    """Per map family and strategy: runs whose ``D^t`` equals ``D`` at the end, and when."""
    out = ["| family | strategy | runs | D^t = D at the end | runs not degenerate | "
           "D^t = D at the end, not degenerate |", "|---|---|---:|---|---:|---|"]
    for family in dict.fromkeys(_family(o.map_spec) for o in outcomes):
        mine = [o for o in outcomes if _family(o.map_spec) == family]
        sound = [o for o in mine if not o.degenerate]
        for name, pick in (("Frontier", "fr"), ("ShortestPath", "sp")):
            out.append(f"| {family} | {name} | {len(mine)} | {_counts(mine, pick)} | "
                       f"{len(sound)} | {_counts(sound, pick)} |")
    return out


def theorem_md(search: Search, outcomes: Sequence[Outcome], skipped: Sequence[str], *,
               wall_s: float, command: str = "", where: str = "") -> str:
    """The result as a Markdown section: the theorem as stated, its remark, every run.

    ``where`` says how it ran (machine, workers, load), printed after the wall time.
    """
    sound = [o for o in outcomes if not o.degenerate]
    degenerate = [o for o in outcomes if o.degenerate]
    found = [o for o in outcomes if o.found]
    out = [THEOREM_TITLE, "",
           f"Generated by `{command or 'dronerange reproduce theorem'}` on "
           f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; do not edit by hand. "
           f"Wall time {format_seconds(wall_s)} (the study's sweeps, resumed runs summed)"
           + (f" {where}" if where else "") + ".",
           "", f"Search: {search.describe()}.", ""]
    out += [f"* {s}" for s in skipped] + ([""] if skipped else [])
    out += ["**Theorem 1 as stated** (Frontier's learned set eventually *equals* D, both "
            f"inclusions): over {len(outcomes)} run pairs, {len(degenerate)} flagged "
            "degenerate (below), the learned set equals D at the end in", "",
            "| strategy | all runs | runs not degenerate |", "|---|---|---|",
            f"| Frontier | {_counts(outcomes, 'fr')} | {_counts(sound, 'fr')} |",
            f"| ShortestPath | {_counts(outcomes, 'sp')} | {_counts(sound, 'sp')} |", "",
            "Per map family:", "", *families_md(outcomes), ""]
    never = [o for o in outcomes if not o.fr.equal]
    if never:
        out += [f"Frontier runs that never reach D within {search.requests} requests, with "
                "what they miss (D - D^t) and have too many (D^t - D), node ids:", ""]
        out += [f"* `{o.map_spec}`, {o.belief}, seed {o.seed}, configuration "
                f"{_config(o.config)}: missing {_ids(o.fr.missing) or 'none'}; extra "
                f"{_ids(o.fr.extra) or 'none'}"
                + (f" (degenerate: {'; '.join(o.degenerate)})" if o.degenerate else "")
                for o in never]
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


def write_theorem(target: Path, search: Search, folder: Path, *,
                  executor: Executor | None = None, progress: bool = True,
                  command: str = "") -> list[Outcome]:
    """Run (or resume) the search in ``folder`` and write its Markdown result to ``target``.

    Returns the outcomes.
    """
    from dronerange.experiments.sweep import Executor, ResultStore, machine

    executor = executor or Executor(workers=1)
    outcomes, skipped, wall = run_search(search, folder, executor=executor,
                                         progress=progress)
    loads = [float(e["load_avg"]) for e in ResultStore(folder).history()
             if e.get("description") == "theorem" and e.get("ran") and "load_avg" in e]
    where = (f"on {machine()}, {executor.kind}"
             + (f", load average {min(loads):.1f}-{max(loads):.1f} when the sweeps ended"
                if loads else ""))
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(theorem_md(search, outcomes, skipped, wall_s=wall, command=command,
                                 where=where))
    return outcomes


__all__ = ["BELIEFS", "CITIES", "CITY", "GRID", "LONG_EDGE", "RANDOM", "STRATEGIES",
           "THEOREM_TITLE", "Learned", "Outcome", "Search", "TheoremJob", "checkpoints",
           "estimate_search",
           "families_md", "learn", "loadable", "long_edge_ratio", "outcomes_of", "run_search",
           "search_jobs", "stalled_from", "summarise_run", "theorem_md", "write_theorem"]
