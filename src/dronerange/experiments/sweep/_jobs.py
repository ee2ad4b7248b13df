"""Jobs: one simulated run each (one drone or a fleet), its key, its grid, its points."""

from __future__ import annotations

import functools
import hashlib
import importlib
import itertools
import json
import math
import socket
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Self, TypedDict, Unpack

import numpy as np

from dronerange import constants as k
from dronerange.belief import BELIEF_REGISTRY
from dronerange.errors import DroneRangeError, ParameterError
from dronerange.experiments.provenance import package_version
from dronerange.maps import World, load_world, normalise_spec, parse_spec
from dronerange.registry import Registry
from dronerange.sim import FleetSettings, SimulationResult, SimulationSettings, simulate
from dronerange.sim import simulate_fleet as simulate_fleet_run
from dronerange.strategies import STRATEGY_REGISTRY, make_strategy

if TYPE_CHECKING:
    import pandas as pd

JOB_COLUMNS = ("job", "map", "map_seed", "seed", "strategy", "belief", "alpha", "beta", "phi",
               "requests", "eval_every", "panel_size", "dronerange_version", "engine")
POINT_COLUMNS = ("requests_done", "recall", "precision", "edge_coverage", "accepted",
                 "delivered", "budget_j", "run_time_s", "cpu_time_s")
TIMING_COLUMNS = ("run_time_s", "cpu_time_s")  # the only columns that differ between reruns
# A fleet job's settings (after JOB_COLUMNS) and measurements (after POINT_COLUMNS).
FLEET_JOB_COLUMNS = ("drones", "bases", "rate_per_h", "turnaround_s", "max_wait_s",
                     "live_telemetry", "airspeed_ms", "bases_at")
FLEET_POINT_COLUMNS = ("sim_time_s", "flights", "dropped", "utilisation", "wait_p95_s",
                       "in_flight")


# The settings of a job built without any: a sweep evaluates on a panel.
DEFAULT_SETTINGS = SimulationSettings(eval_every=100)


@dataclass(frozen=True)
class Job:
    """One simulated run (a run = map x seed): the map, the seed, the settings, the fleet.

    ``settings`` is the run's :class:`~dronerange.sim.SimulationSettings`; its
    ``strategy`` and ``belief`` are spec strings with their options in the map specs'
    syntax (``safe-gp:beta=2``), made canonical here, and its ``seed`` is set to
    ``seed``. ``fleet`` is the :class:`~dronerange.sim.FleetSettings` of a fleet run
    (:func:`~dronerange.sim.simulate_fleet`), ``None`` for one drone
    (:func:`~dronerange.sim.simulate`). All of it is part of :attr:`key`.

    >>> job = Job("grid:n=5", 3, SimulationSettings(strategy="safe-gp:beta=2",
    ...                                           requests=50, eval_every=25))
    >>> job.settings.seed, job.settings.strategy
    (3, 'safe-gp:beta=2.0')
    """

    map_spec: str
    seed: int
    settings: SimulationSettings = DEFAULT_SETTINGS
    fleet: FleetSettings | None = None

    def __post_init__(self) -> None:
        s = self.settings
        if s.eval_every < 1:
            raise ParameterError(f"a sweep evaluates on a panel: eval_every must be >= 1, "
                                 f"got {s.eval_every}")
        # Round floats so 0.1 * 3 and 0.3 name the same job; options canonical: the key.
        settings = replace(s, seed=int(self.seed),
                           strategy=STRATEGY_REGISTRY.normalise(s.strategy),
                           belief=BELIEF_REGISTRY.normalise(s.belief),
                           alpha=_rounded(s.alpha), beta=_rounded(s.beta), phi=_rounded(s.phi))
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "settings", settings)
        if self.fleet is not None:
            f = self.fleet
            object.__setattr__(self, "fleet", replace(
                f, rate_per_h=None if f.rate_per_h is None else _rounded(f.rate_per_h),
                turnaround_s=_rounded(f.turnaround_s), max_wait_s=_rounded(f.max_wait_s),
                airspeed_ms=None if f.airspeed_ms is None else _rounded(f.airspeed_ms)))
        make_strategy(settings.strategy)  # validates the strategy and its options

    @classmethod
    def of(cls, map_spec: str, seed: int, *, fleet: FleetSettings | None = None,
           **settings: Any) -> Self:
        """The job of ``SimulationSettings(**settings)``, from :data:`DEFAULT_SETTINGS`.

        >>> Job.of("grid:n=5", 1, alpha=0.3).settings.alpha
        0.3
        """
        return cls(map_spec, seed, replace(DEFAULT_SETTINGS, **settings), fleet)

    def params(self) -> dict[str, Any]:
        """The parameters :attr:`key` hashes: the map, every setting, and the fleet's.

        Also every field a subclass adds (the theorem's configuration). A one-drone
        job's are the map spec and the settings' fields alone (seed included), so its key
        is the key it had before jobs held settings and a fleet: stores written then
        resume.
        """
        out: dict[str, Any] = {f.name: getattr(self, f.name) for f in fields(self)
                               if f.name not in ("settings", "fleet")}  # a subclass's too
        out.update(asdict(self.settings))
        if self.fleet is not None:
            out["fleet"] = asdict(self.fleet)
        return out

    @property
    def key(self) -> str:
        """The job's file name: a hash of its parameters and of the code that runs them.

        Besides :meth:`params`, the hash covers :meth:`versions`: the versions of the
        plug-ins the job uses (strategy, belief, map kind, energy model) and of the
        ``dronerange`` package, so changing a plug-in (and bumping its version) or
        upgrading the package never serves stale stored results.
        """
        text = json.dumps({"params": self.params(), "versions": self.versions()},
                          sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:20]

    def versions(self) -> dict[str, str]:
        """The code and data versions this job's results depend on (part of :attr:`key`).

        The package version; the registered version of the strategy, the belief, the map
        kind and the energy model (the spec's ``physics=``, ``paper`` when it names none);
        and ``data``, a content hash of every file the spec reads (an OSM extract, a
        city's file in the data folder, a physics or drone JSON file), so a changed
        extract or preset file is never served from old results.
        """
        kind, params = parse_spec(self.map_spec)
        registries = plugin_registries()
        found = {"dronerange": package_version()}
        wanted = {"strategy": self.settings.strategy.partition(":")[0],
                  "belief": self.settings.belief.partition(":")[0], "map kind": kind,
                  "energy model": params.get("physics") or "paper"}
        for name, id in wanted.items():
            registry = registries.get(name)
            if registry is None:
                continue
            found[name] = (registry.spec(str(id)).version if str(id) in registry
                           else "unregistered")
        files = data_files(kind, params)
        if files:
            found["data"] = ",".join(file_digest(f) for f in files)
        return found

    def run(self, keep_rows: bool = False) -> JobOutput:
        """Run this job: :func:`simulate_job`.

        A study whose runs are not a plain simulate (the theorem's fixed configuration)
        subclasses :class:`Job` and overrides this.
        """
        return simulate_job(self, keep_rows)

    def evaluated(self) -> list[int]:
        """The request counts after which this job evaluates (``requests_done``)."""
        every, n = self.settings.eval_every, self.settings.requests
        marks = list(range(every, n + 1, every))
        if not marks or marks[-1] != n:
            marks.append(n)
        return marks

    def describe(self) -> str:
        """One line naming the job (for errors): strategy, map, seed, fleet."""
        fleet = "" if self.fleet is None else (f", {self.fleet.drones} drone(s) x "
                                               f"{self.fleet.bases} base(s)")
        return f"{self.settings.strategy} on {self.map_spec} seed {self.seed}{fleet}"


def _rounded(value: float) -> float:
    return round(float(value), 12)


# Modules whose Registry objects name the plug-ins a job can use (looked up by the
# registry's kind, so a registry that moves or is renamed inside them is still found).
PLUGIN_MODULES = ("dronerange.strategies", "dronerange.belief", "dronerange.maps",
                  "dronerange.physics")


def plugin_registries() -> dict[str, Registry[Any]]:
    """Every plug-in :class:`~dronerange.registry.Registry` of the package, by kind."""
    found: dict[str, Registry[Any]] = {}
    for name in PLUGIN_MODULES:
        try:
            module = importlib.import_module(name)
        except ImportError:
            continue
        for value in vars(module).values():
            if isinstance(value, Registry):
                found.setdefault(value.kind, value)
    return found


def data_files(kind: str, params: dict[str, Any]) -> list[Path]:
    """The existing files a map spec reads (extract, city file, physics/drone JSON)."""
    files: list[Path] = []
    try:
        if kind == "city" and params.get("name"):
            from dronerange.osm import city_file

            files.append(city_file(str(params["name"]).strip().lower(),
                                   params.get("data_dir") or None))
        elif kind == "osm" and params.get("path"):
            from dronerange.osm._kinds import _resolve_path

            files.append(_resolve_path(str(params["path"])))
    except DroneRangeError:  # a missing file: loading the map reports it
        pass
    for key in ("physics", "drone"):
        value = str(params.get(key) or "")
        if value.endswith(".json") and Path(value).expanduser().is_file():
            files.append(Path(value).expanduser())
    return files


def file_digest(path: Path) -> str:
    """The first 16 hex digits of the file's SHA-256 (cached by path, size and mtime)."""
    stat = path.stat()
    return _digest(str(path.resolve()), stat.st_size, stat.st_mtime_ns)


@functools.lru_cache(maxsize=256)
def _digest(path: str, size: int, mtime_ns: int) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()[:16]


class GridOptions(TypedDict, total=False):
    """The optional axes and settings of :func:`job_grid` (defaults in brackets).

    ``beliefs`` [``("paper",)``], ``alphas``, ``betas``, ``phis`` [the paper's values],
    ``requests`` [1000], ``eval_every`` [100], ``panel_size`` [the default panel].
    """

    beliefs: Sequence[str]
    alphas: Sequence[float]
    betas: Sequence[float]
    phis: Sequence[float]
    requests: int
    eval_every: int
    panel_size: int


def job_grid(*, maps: Sequence[str], seeds: Iterable[int], strategies: Sequence[str],
             fleets: Sequence[FleetSettings | None] = (None,),
             **options: Unpack[GridOptions]) -> list[Job]:
    """The cross product of every listed value: one :class:`Job` each.

    ``fleets`` lists fleet settings (``None``: one drone, the default).

    >>> jobs = job_grid(maps=["grid:n=5"], seeds=[1, 2], strategies=["frontier"],
    ...                 alphas=[0.0, 0.1], requests=50, eval_every=25)
    >>> len(jobs), jobs[0].map_spec
    (4, 'grid:n=5,seed=0,spacing=100.0')
    """
    unknown = sorted(set(options) - set(GridOptions.__annotations__))
    if unknown:
        raise ParameterError(f"job_grid: unknown option(s) {', '.join(unknown)}")
    specs = [normalise_spec(m) for m in maps]
    seeds = list(seeds)
    if not specs or not seeds or not strategies or not fleets:
        raise ParameterError("a sweep needs at least one map, one seed and one strategy")
    axes = (specs, strategies, options.get("beliefs", ("paper",)),
            options.get("alphas", (k.ALPHA,)), options.get("betas", (k.BETA,)),
            options.get("phis", (k.PHI,)), fleets, seeds)
    fixed = {"requests": options.get("requests", 1000),
             "eval_every": options.get("eval_every", 100),
             "panel_size": options.get("panel_size", k.EVAL_PANEL_SIZE)}
    return [Job.of(m, s, strategy=st, belief=b, alpha=a, beta=be, phi=p, fleet=f, **fixed)
            for m, st, b, a, be, p, f, s in itertools.product(*axes)]


@dataclass
class JobOutput:
    """What a worker sends back: the job's points (and its rows, if asked)."""

    points: pd.DataFrame
    rows: pd.DataFrame | None
    run_time_s: float
    host: str


def points_of(job: Job, rows: pd.DataFrame, budget_j: float, run_time_s: float,
              cpu_time_s: float = float("nan"), engine: str = "python") -> pd.DataFrame:
    """The evaluated requests of one run with cumulative counts, plus the job's columns."""
    import pandas as pd
    accepted = rows["accepted"].astype("int64").cumsum()
    delivered = rows["success"].fillna(False).astype(bool).astype("int64").cumsum()
    ev = rows["recall"].notna().to_numpy()
    n = int(ev.sum())
    points = pd.DataFrame({
        "requests_done": (rows["request"].to_numpy()[ev] + 1).astype("int64"),
        "recall": rows["recall"].to_numpy()[ev].astype("float64"),
        "precision": rows["precision"].to_numpy()[ev].astype("float64"),
        "edge_coverage": rows["edge_coverage"].to_numpy()[ev].astype("float64"),
        "accepted": accepted.to_numpy()[ev].astype("int64"),
        "delivered": delivered.to_numpy()[ev].astype("int64"),
        "budget_j": np.full(n, budget_j, dtype="float64"),
        "run_time_s": np.full(n, run_time_s, dtype="float64"),
        "cpu_time_s": np.full(n, cpu_time_s, dtype="float64"),
    })
    return with_job_columns(job, points, engine=engine)


def with_job_columns(job: Job, frame: pd.DataFrame, budget_j: float | None = None, *,
                     engine: str) -> pd.DataFrame:
    """``frame`` after the job's columns (a fleet job's: and :data:`FLEET_JOB_COLUMNS`)."""
    import pandas as pd

    _, params = parse_spec(job.map_spec)
    s = job.settings
    values: dict[str, Any] = {
        "job": job.key, "map": job.map_spec, "map_seed": int(params["seed"]), "seed": job.seed,
        "strategy": s.strategy, "belief": s.belief, "alpha": s.alpha, "beta": s.beta,
        "phi": s.phi, "requests": s.requests, "eval_every": s.eval_every,
        "panel_size": s.panel_size, "dronerange_version": job.versions()["dronerange"],
        "engine": engine,  # how it ran, not what: not part of the job's key
    }
    names: tuple[str, ...] = JOB_COLUMNS
    if job.fleet is not None:
        f = job.fleet
        values.update(drones=f.drones, bases=f.bases,
                      rate_per_h=math.nan if f.rate_per_h is None else f.rate_per_h,
                      turnaround_s=f.turnaround_s, max_wait_s=f.max_wait_s,
                      live_telemetry=f.live_telemetry,
                      airspeed_ms=math.nan if f.airspeed_ms is None else f.airspeed_ms,
                      bases_at="" if f.bases_at is None else ",".join(map(str, f.bases_at)))
        names = (*JOB_COLUMNS, *FLEET_JOB_COLUMNS)
    front = pd.DataFrame({name: [values[name]] * len(frame) for name in names})
    for name in ("map_seed", "seed", "requests", "eval_every", "panel_size", "drones",
                 "bases"):
        if name in front:
            front[name] = front[name].astype("int64")
    for name in ("alpha", "beta", "phi", "rate_per_h", "turnaround_s", "max_wait_s",
                 "airspeed_ms"):
        if name in front:
            front[name] = front[name].astype("float64")
    if "live_telemetry" in front:
        front["live_telemetry"] = front["live_telemetry"].astype(bool)
    if budget_j is not None and "budget_j" not in frame:
        front["budget_j"] = float(budget_j)
    return pd.concat([front, frame.reset_index(drop=True)], axis=1)


def fleet_points(points: pd.DataFrame, rows: pd.DataFrame,
                 summary: dict[str, Any]) -> pd.DataFrame:
    """A fleet run's points with :data:`FLEET_POINT_COLUMNS`.

    Row ``i``'s metrics describe the belief at the next decision (the last row's, after
    every landing: the run's end), so ``sim_time_s`` is that time and ``flights`` the
    trips landed by then; ``dropped`` counts requests dropped up to row ``i``. The run's
    ``utilisation``, ``wait_p95_s`` and ``in_flight`` (the mean number of other trips in
    the air when a trip was decided: the belief's lag) repeat on every point.
    """
    when = np.append(rows["time_s"].to_numpy(dtype=float)[1:],
                     float(summary["sim_time_h"]) * 3600.0)
    ev = rows["recall"].notna().to_numpy()
    landed = np.sort(rows["land_s"].to_numpy(dtype=float))
    landed = landed[np.isfinite(landed)]
    out = points.copy()
    out["sim_time_s"] = when[ev]
    out["flights"] = np.searchsorted(landed, when[ev], side="right").astype("int64")
    out["dropped"] = rows["dropped"].to_numpy(dtype="int64").cumsum()[ev]
    out["utilisation"] = float(summary["utilisation"])
    out["wait_p95_s"] = float(summary["wait_p95_s"])
    out["in_flight"] = in_flight_at_decisions(rows)
    return out


def in_flight_at_decisions(rows: pd.DataFrame) -> float:
    """Mean number of other trips in the air when a trip was decided (the belief's lag)."""
    flights = rows[rows["accepted"].to_numpy(dtype=bool)]
    dep = flights["depart_s"].to_numpy(dtype=float)
    land = flights["land_s"].to_numpy(dtype=float)
    if not len(dep):
        return 0.0
    order = np.sort(land)
    landed = np.searchsorted(order, dep, side="right")
    started = np.arange(len(dep))  # departures are in time order
    return float(np.mean(started - landed))


def run_simulation(job: Job, world: World | None = None,
                   progress: Callable[[int], None] | None = None) -> SimulationResult:
    """The job's run: :func:`~dronerange.sim.simulate`, or the fleet's event engine."""
    world = world if world is not None else load_world(job.map_spec)
    if job.fleet is None:
        return simulate(world, job.settings, progress=progress)
    return simulate_fleet_run(world, job.settings, job.fleet, progress=progress)


def run_job(job: Job, keep_rows: bool = False) -> JobOutput:
    """Run one job: :meth:`Job.run` (a top-level function, so pools and Dask can ship it)."""
    return job.run(keep_rows)


def simulate_job(job: Job, keep_rows: bool = False) -> JobOutput:
    """Simulate one job (what :meth:`Job.run` does unless a subclass says otherwise).

    On the default engine (:func:`dronerange.engines.default_engine`: a worker inherits
    ``DRONERANGE_ENGINE`` from the process that started it); the points record it. A
    fleet job's points add :data:`FLEET_POINT_COLUMNS` (:func:`fleet_points`).
    """
    world = load_world(job.map_spec)
    started, cpu_started = time.perf_counter(), time.process_time()
    result = run_simulation(job, world)
    run_time = time.perf_counter() - started
    cpu_time = time.process_time() - cpu_started
    points = points_of(job, result.rows, world.budget_j, run_time, cpu_time, world.engine)
    if job.fleet is not None:
        points = fleet_points(points, result.rows, result.summary)
    rows = (with_job_columns(job, result.rows, world.budget_j, engine=world.engine)
            if keep_rows else None)
    return JobOutput(points, rows, run_time, socket.gethostname())


def unique_jobs(jobs: Iterable[Job]) -> list[Job]:
    seen: dict[str, Job] = {}
    for job in jobs:
        seen.setdefault(job.key, job)
    return list(seen.values())


__all__ = ["DEFAULT_SETTINGS", "FLEET_JOB_COLUMNS", "FLEET_POINT_COLUMNS", "JOB_COLUMNS",
           "POINT_COLUMNS", "TIMING_COLUMNS", "GridOptions", "Job", "JobOutput",
           "fleet_points", "job_grid", "points_of", "run_job", "run_simulation", "simulate_job",
           "unique_jobs"]
