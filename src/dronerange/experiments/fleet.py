"""``dronerange reproduce fleet``: does a fleet learn a map faster than one drone, and why.

The paper's closing conjecture: N drones sharing one belief should explore about N times
faster. At a request rate that saturates every fleet a speed-up near N follows by
construction (every drone is busy all the time), so the study sweeps the rate from well
below one drone's capacity to well above it, as :data:`MULTIPLES` of that capacity
(:func:`capacity_per_h`, computed from the map and the drone), with N = 1, 2, 4, 8, 16
drones at one base, Frontier on the paper's belief (docs/fleet.md).

Every run is a sweep job (:mod:`dronerange.experiments.sweep`: store, keys, resume, Dask)
with its fleet settings in its key. A job's points give edge coverage and recall on the
run's panel, the simulated time at which they hold and the flights landed by then; the
hours and flights at which a measure first reaches :data:`TARGET` are interpolated
linearly between the two evaluations around the crossing (:func:`crossing`). Evaluations
are :data:`EVAL_SHARE` of the fewest requests a crossing is expected to take apart, and
the study reports the largest gap it saw as a share of each crossing time.

The speed-up in time factors exactly into two measured parts, run by run::

    T_1 / T_N = (landed flights per hour, N vs 1) x (flights to the target, 1 vs N)
              = throughput ratio                  x learning per flight

A throughput ratio near N with learning per flight near 1 says the fleet learns as one
drone does, only faster; learning per flight below 1 says its flights teach less
(stale beliefs: trips decided while others' measurements are still in the air). The naive
variant (Frontier without ``avoid_in_flight``) runs at the rates where no fleet is
saturated (multiples up to :attr:`FleetProfile.naive_up_to`), where coordination can matter.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from dronerange import constants as k
from dronerange.experiments.stats import by_family, first_crossing

if TYPE_CHECKING:
    import pandas as pd

    from dronerange.experiments.sweep import Executor, Job
    from dronerange.maps import World

TARGET = 0.9
MEASURES = {"edge_coverage": "edge coverage", "recall": "recall"}  # column -> its name
MULTIPLES = (0.25, 0.5, 1.0, 2.0, 4.0)
DRONES = (1, 2, 4, 8, 16)
EVAL_SHARE = 0.02  # evaluations at most this share of the time to the target apart
COORDINATED, NAIVE = "coordinated", "naive"
STRATEGIES = {COORDINATED: "frontier", NAIVE: "frontier:avoid_in_flight=false"}
POOLED = "pooled"


@dataclass(frozen=True)
class FleetProfile:
    """The size of the study: maps x seeds (the runs of a point), rates, fleets, horizon.

    A run has ``requests`` requests where its fleet keeps up with the arrivals and
    ``requests x multiple / N`` above (requests it cannot serve are dropped, and the
    target takes up to that many more arrivals); every run is evaluated every
    ``EVAL_SHARE x fastest`` requests, ``fastest`` being the fewest requests a run is
    expected to need to edge coverage :data:`TARGET`.
    """

    name: str
    maps: tuple[str, ...]
    seeds: tuple[int, ...]
    drones: tuple[int, ...] = DRONES
    multiples: tuple[float, ...] = MULTIPLES
    requests: int = 1500
    fastest: int = 300
    panel_size: int = 8
    max_wait_s: float = 600.0
    turnaround_s: float = k.FLEET_TURNAROUND_S
    naive_up_to: float = 1.0

    def load(self, multiple: float, drones: int) -> float:
        """How many times the fleet's capacity the arrivals are (at least 1)."""
        return max(1.0, multiple / drones)

    def requests_at(self, multiple: float, drones: int) -> int:
        """The requests of a run at ``multiple`` x capacity with ``drones`` drones."""
        return math.ceil(self.requests * self.load(multiple, drones))

    def eval_every_at(self, multiple: float, drones: int) -> int:
        """Requests between evaluations of such a run: the same at every rate and N.

        A saturated fleet drops requests, so its crossing takes more arrivals than the
        fastest run's, and the same cadence in requests resolves it at least as finely.
        """
        del multiple, drones  # one cadence for all: see above
        return max(1, math.floor(EVAL_SHARE * self.fastest))

    @property
    def runs(self) -> int:
        """Runs a point: maps x seeds."""
        return len(self.maps) * len(self.seeds)

    def describe(self) -> str:
        """One sentence: the size of the profile."""
        return (f"{len(self.maps)} map(s) x {len(self.seeds)} seed(s) = {self.runs} run(s) a "
                f"point; N = {', '.join(map(str, self.drones))}; rates "
                f"{', '.join(f'{m:g}' for m in self.multiples)} x one drone's capacity; "
                f"{self.requests} requests a run where the fleet keeps up")


PROFILES = {
    "smoke": FleetProfile("smoke", ("random:n=60,k=4,seed=1", "grid:n=8,seed=1"), (1,),
                          drones=(1, 4), multiples=(0.5, 4.0), requests=240, fastest=100,
                          panel_size=4),
    "medium": FleetProfile("medium", tuple(f"random:seed={s}" for s in range(1, 5))
                           + tuple(f"grid:n=15,seed={s}" for s in range(1, 5)), (1,)),
    "full": FleetProfile("full", tuple(f"random:seed={s}" for s in range(1, 11))
                         + tuple(f"grid:n=15,seed={s}" for s in range(1, 11)), (1,)),
}


def capacity_per_h(world: World, *, turnaround_s: float = k.FLEET_TURNAROUND_S,
                   airspeed_ms: float | None = None) -> float:
    """One drone's deliveries an hour if it flew every request, back to back.

    ``3600 / (mean round trip + turnaround)``: the round trip to a destination is the
    shortest path out and back (edge lengths) at the cruise airspeed in still air, averaged
    over the destinations requests are drawn from (uniformly). A rejected request costs
    no drone time, so one drone at this rate flies only its accepted share of the hour.
    """
    from scipy.sparse.csgraph import dijkstra

    from dronerange.sim.clock import airspeed_of

    g = world.graph
    lengths = g.csr()
    out = dijkstra(lengths, indices=g.base)
    back = dijkstra(lengths.T.tocsr(), indices=g.base)  # from every node to the base
    trips = (out + back)[g.destinations] / airspeed_of(world, airspeed_ms)
    trips = trips[np.isfinite(trips)]
    return 3600.0 / (float(trips.mean()) + turnaround_s)


class Planned(NamedTuple):
    """A job of the study with what the sweep does not know: its rate multiple and variant."""

    job: Job
    multiple: float
    variant: str
    capacity_per_h: float


def study_jobs(profile: FleetProfile, maps: Sequence[str] | None = None) -> list[Planned]:
    """Every run: maps x seeds x multiples x N, coordinated; naive where no fleet is saturated."""
    from dronerange.experiments.sweep import Job
    from dronerange.maps import load_world, normalise_spec
    from dronerange.sim import FleetSettings, SimulationSettings

    out = []
    for spec in (profile.maps if maps is None else maps):
        spec = normalise_spec(spec)
        capacity = capacity_per_h(load_world(spec), turnaround_s=profile.turnaround_s)
        for m in profile.multiples:
            for n in profile.drones:
                variants = [COORDINATED] + ([NAIVE] if n > 1 and m <= profile.naive_up_to
                                            else [])
                fleet = FleetSettings(drones=n, rate_per_h=m * capacity,
                                      max_wait_s=profile.max_wait_s,
                                      turnaround_s=profile.turnaround_s)
                for variant in variants:
                    settings = SimulationSettings(
                        strategy=STRATEGIES[variant], requests=profile.requests_at(m, n),
                        eval_every=profile.eval_every_at(m, n), panel_size=profile.panel_size)
                    out += [Planned(Job(spec, seed, settings, fleet), m, variant, capacity)
                            for seed in profile.seeds]
    return out


@dataclass
class StudyResult:
    """What :func:`run_study` returns: the jobs' points, the plan, one row per run, wall time."""

    points: pd.DataFrame
    planned: list[Planned]
    runs: pd.DataFrame
    wall_s: float


def run_study(profile: FleetProfile, out: str | Path, *, executor: Executor | None = None,
              progress: bool = False) -> StudyResult:
    """Run (or resume) the profile's jobs in ``out`` through the sweep engine.

    The wall time is that of the study's sweeps in ``out`` (resumed ones summed).
    """
    from dronerange.experiments.sweep import ResultStore, run_sweep

    planned = study_jobs(profile)
    result = run_sweep([p.job for p in planned], out, executor=executor, progress=progress,
                       description="fleet")
    wall = sum(float(e.get("wall_s", 0.0)) for e in ResultStore(out).history()
               if e.get("description") == "fleet" and e.get("ran"))
    return StudyResult(result.points, planned, run_measures(result.points, planned), wall)


def crossing(values: Sequence[float] | np.ndarray, target: float = TARGET) -> float:
    """The fractional position at which ``values`` first reach ``target``; NaN if never.

    Linear between the two points around the crossing; 0 when the first point already
    reaches it.

    >>> round(crossing([0.5, 0.8, 0.95, 0.85]), 6), crossing([0.95]), crossing([0.1, 0.2])
    (1.666667, 0.0, nan)
    """
    return first_crossing(np.arange(len(values)), values, target)


def at(position: float, series: Sequence[float] | np.ndarray) -> float:
    """``series`` at a fractional position (linear between its points); NaN at NaN."""
    if not math.isfinite(position):
        return math.nan
    return float(np.interp(position, np.arange(len(series)), np.asarray(series, dtype=float)))


def run_measures(points: pd.DataFrame, planned: Sequence[Planned]) -> pd.DataFrame:
    """One row per run: hours and landed flights to each measure's target, and the fleet's.

    ``*_evals`` counts the evaluations before the crossing (their mean spacing is the
    crossing's time over that count; 0: the first evaluation already reaches the target,
    whose time is then an upper bound), and ``*_gap`` is the largest simulated time between
    two evaluations up to the crossing, as a share of its time (Poisson arrivals spread
    the gaps of a cadence counted in requests).
    """
    import pandas as pd

    from dronerange.maps import parse_spec

    plan = {p.job.key: p for p in planned}
    out = []
    for key, run in points.groupby("job", sort=False):
        run = run.sort_values("requests_done")
        p = plan[str(key)]
        t = run["sim_time_s"].to_numpy(dtype=float)
        drones = p.job.fleet.drones if p.job.fleet is not None else 1
        row: dict[str, Any] = {
            "map": p.job.map_spec, "family": parse_spec(p.job.map_spec)[0], "seed": p.job.seed,
            "variant": p.variant, "multiple": p.multiple, "drones": drones,
            "capacity_per_h": p.capacity_per_h,
            "rate_per_h": float(run["rate_per_h"].iloc[0]), "requests": p.job.settings.requests,
            "eval_every": p.job.settings.eval_every,
            "utilisation": float(run["utilisation"].iloc[0]),
            "dropped": float(run["dropped"].iloc[-1]) / p.job.settings.requests,
            "in_flight": float(run["in_flight"].iloc[0]),
            "sim_time_h": float(t[-1]) / 3600.0, "flights": int(run["flights"].iloc[-1])}
        for column in MEASURES:
            pos = crossing(run[column].to_numpy(dtype=float))
            hours = at(pos, t) / 3600.0
            row[f"{column}_h"] = hours
            row[f"{column}_flights"] = at(pos, run["flights"].to_numpy(dtype=float))
            row[f"{column}_gap"] = _largest_gap(t, pos)
            row[f"{column}_evals"] = math.ceil(pos) if math.isfinite(pos) else math.nan
            row[f"{column}_final"] = float(run[column].iloc[-1])
        out.append(row)
    return pd.DataFrame(out)


def _largest_gap(times: np.ndarray, position: float) -> float:
    """The largest gap between evaluations (from time 0) up to ``position``, as its share."""
    crossed = at(position, times)
    if not (math.isfinite(crossed) and crossed > 0):
        return math.nan
    gaps = np.diff(np.concatenate([[0.0], times]))[: math.ceil(position) + 1]
    return float(gaps.max()) / crossed


def _effect(values: np.ndarray, group: pd.DataFrame) -> tuple[float, float, int]:
    """Mean, 95% half-width and count: families weighted equally, maps as clusters."""
    e = by_family(values, group["map"].to_numpy(), group["family"].to_numpy())[POOLED]
    return e.mean, e.half_width(), e.runs


def summary(runs: pd.DataFrame) -> pd.DataFrame:
    """Per (variant, multiple, N): means with intervals, and the speed-up's two factors.

    Ratios are per run against the same map, seed and rate's one-drone coordinated run,
    then averaged, so maps of different sizes weigh alike; means and intervals from
    :func:`~dronerange.experiments.stats.by_family` (Student t, maps as clusters, the
    families weighted equally).
    """
    import pandas as pd

    one = runs[(runs["variant"] == COORDINATED) & (runs["drones"] == 1)].set_index(
        ["map", "seed", "multiple"])
    out = []
    for (variant, multiple, drones), group in runs.groupby(["variant", "multiple", "drones"]):
        row: dict[str, Any] = {"variant": variant, "multiple": multiple, "drones": drones,
                               "runs": len(group),
                               "rate_per_h": float(group["rate_per_h"].mean())}
        ref = one.reindex(pd.MultiIndex.from_frame(group[["map", "seed", "multiple"]]))
        for column in MEASURES:
            t1, f1 = ref[f"{column}_h"].to_numpy(), ref[f"{column}_flights"].to_numpy()
            tn = group[f"{column}_h"].to_numpy()
            fn = group[f"{column}_flights"].to_numpy()
            with np.errstate(divide="ignore", invalid="ignore"):
                parts = {"h": tn, "flights": fn, "speedup": t1 / tn,
                         "throughput": (fn / tn) / (f1 / t1), "per_flight": f1 / fn}
            for name, values in parts.items():
                mean, half, _ = _effect(values, group)
                row[f"{column}_{name}"], row[f"{column}_{name}_ci"] = mean, half
            row[f"{column}_reached"] = int(np.isfinite(tn).sum())
            row[f"{column}_gap"] = float(group[f"{column}_gap"].max())
            row[f"{column}_evals"] = float(group[f"{column}_evals"].min())
            row[f"{column}_at_first"] = int((group[f"{column}_evals"] == 0).sum())
        for name in ("utilisation", "dropped", "in_flight"):
            row[name] = float(group[name].mean())
        out.append(row)
    return pd.DataFrame(out)


def naive_differences(runs: pd.DataFrame) -> pd.DataFrame:
    """Naive - coordinated, paired on (map, seed), per rate multiple and N: the same measures."""
    import pandas as pd

    keys = ["map", "seed", "multiple", "drones"]
    co = runs[runs["variant"] == COORDINATED].set_index(keys)
    out = []
    for (multiple, drones), group in runs[runs["variant"] == NAIVE].groupby(
            ["multiple", "drones"]):
        ref = co.reindex(pd.MultiIndex.from_frame(group[keys]))
        row: dict[str, Any] = {"multiple": multiple, "drones": drones, "runs": len(group)}
        for column in MEASURES:
            for name in ("h", "flights"):
                diff = group[f"{column}_{name}"].to_numpy() - ref[f"{column}_{name}"].to_numpy()
                mean, half, n = _effect(diff, group)
                row[f"{column}_{name}"], row[f"{column}_{name}_ci"] = mean, half
                row[f"{column}_{name}_n"] = n
        out.append(row)
    return pd.DataFrame(out)


def coverage_by_flights(points: pd.DataFrame, planned: Sequence[Planned], multiple: float,
                        grid: np.ndarray) -> dict[int, np.ndarray]:
    """Mean edge coverage of the coordinated runs at ``multiple`` against landed flights.

    Each run's coverage is read at ``grid`` flights (linear between its evaluations; NaN
    past its last), then averaged per N over the runs that got there.
    """
    plan = {p.job.key: p for p in planned
            if p.variant == COORDINATED and math.isclose(p.multiple, multiple)}
    curves: dict[int, list[np.ndarray]] = {}
    for key, run in points[points["job"].isin(list(plan))].groupby("job"):
        run = run.sort_values("requests_done")
        flights = run["flights"].to_numpy(dtype=float)
        cov = np.interp(grid, flights, run["edge_coverage"].to_numpy(dtype=float),
                        right=math.nan)
        fleet = plan[str(key)].job.fleet
        curves.setdefault(fleet.drones if fleet else 1, []).append(cov)
    with warnings.catch_warnings():  # a flight count no run got to: NaN, said once here
        warnings.simplefilter("ignore", RuntimeWarning)
        return {n: np.nanmean(np.vstack(c), axis=0) for n, c in sorted(curves.items())}


__all__ = ["COORDINATED", "DRONES", "EVAL_SHARE", "MEASURES", "MULTIPLES", "NAIVE", "PROFILES",
           "STRATEGIES", "TARGET", "FleetProfile", "Planned", "StudyResult", "at", "capacity_per_h",
           "coverage_by_flights", "crossing", "naive_differences",
           "run_measures", "run_study", "study_jobs", "summary"]
