"""Jobs: one simulated run each, its key, its grid, and the points it produces."""

from __future__ import annotations

import functools
import hashlib
import importlib
import itertools
import json
import socket
import time
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypedDict, Unpack

import numpy as np

from dronerange import constants as k
from dronerange.belief import BELIEF_REGISTRY
from dronerange.errors import DroneRangeError, ParameterError
from dronerange.experiments.provenance import package_version
from dronerange.maps import load_world, normalise_spec, parse_spec
from dronerange.registry import Registry
from dronerange.sim import SimulationSettings, simulate
from dronerange.strategies import STRATEGY_REGISTRY, make_strategy

if TYPE_CHECKING:
    import pandas as pd

JOB_COLUMNS = ("job", "map", "map_seed", "seed", "strategy", "belief", "alpha", "beta", "phi",
               "requests", "eval_every", "panel_size", "dronerange_version", "engine")
POINT_COLUMNS = ("requests_done", "recall", "precision", "edge_coverage", "accepted",
                 "delivered", "budget_j", "run_time_s", "cpu_time_s")
TIMING_COLUMNS = ("run_time_s", "cpu_time_s")  # the only columns that differ between reruns


@dataclass(frozen=True)
class Job:
    """One simulated run (a run = map x seed) with its settings; serialised with results."""

    map_spec: str
    seed: int
    strategy: str = "frontier"
    belief: str = "paper"
    requests: int = 1000
    alpha: float = k.ALPHA
    beta: float = k.BETA
    phi: float = k.PHI
    eval_every: int = 100
    panel_size: int = k.EVAL_PANEL_SIZE

    def __post_init__(self) -> None:
        # Round floats so 0.1 * 3 and 0.3 name the same job.
        for name in ("alpha", "beta", "phi"):
            object.__setattr__(self, name, round(float(getattr(self, name)), 12))
        object.__setattr__(self, "seed", int(self.seed))
        if self.eval_every < 1:
            raise ParameterError(f"a sweep evaluates on a panel: eval_every must be >= 1, "
                                 f"got {self.eval_every}")
        # Options in the map specs' syntax ("safe-gp:beta=2"), canonical: part of the key.
        object.__setattr__(self, "strategy", STRATEGY_REGISTRY.normalise(self.strategy))
        object.__setattr__(self, "belief", BELIEF_REGISTRY.normalise(self.belief))
        self.settings()  # validates the belief name and the ranges
        make_strategy(self.strategy)  # validates the strategy and its options

    def settings(self) -> SimulationSettings:
        return SimulationSettings(strategy=self.strategy, belief=self.belief,
                                  requests=self.requests, seed=self.seed, phi=self.phi,
                                  alpha=self.alpha, beta=self.beta, eval_every=self.eval_every,
                                  panel_size=self.panel_size)

    @property
    def key(self) -> str:
        """The job's file name: a hash of its parameters and of the code that runs them.

        Besides the parameters, the hash covers :meth:`versions`: the versions of the
        plug-ins the job uses (strategy, belief, map kind, energy model) and of the
        ``dronerange`` package, so changing a plug-in (and bumping its version) or
        upgrading the package never serves stale stored results.
        """
        text = json.dumps({"params": asdict(self), "versions": self.versions()},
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
        wanted = {"strategy": self.strategy.partition(":")[0],
                  "belief": self.belief.partition(":")[0], "map kind": kind,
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
        marks = list(range(self.eval_every, self.requests + 1, self.eval_every))
        if not marks or marks[-1] != self.requests:
            marks.append(self.requests)
        return marks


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


@functools.cache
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
             **options: Unpack[GridOptions]) -> list[Job]:
    """The cross product of every listed value: one :class:`Job` each.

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
    if not specs or not seeds or not strategies:
        raise ParameterError("a sweep needs at least one map, one seed and one strategy")
    axes = (specs, strategies, options.get("beliefs", ("paper",)),
            options.get("alphas", (k.ALPHA,)), options.get("betas", (k.BETA,)),
            options.get("phis", (k.PHI,)), seeds)
    fixed = {"requests": options.get("requests", 1000),
             "eval_every": options.get("eval_every", 100),
             "panel_size": options.get("panel_size", k.EVAL_PANEL_SIZE)}
    return [Job(map_spec=m, seed=s, strategy=st, belief=b, alpha=a, beta=be, phi=p, **fixed)
            for m, st, b, a, be, p, s in itertools.product(*axes)]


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
    return _with_job_columns(job, points, engine=engine)


def _with_job_columns(job: Job, frame: pd.DataFrame, budget_j: float | None = None, *,
                      engine: str) -> pd.DataFrame:
    import pandas as pd
    _, params = parse_spec(job.map_spec)
    values: dict[str, Any] = {
        "job": job.key, "map": job.map_spec, "map_seed": int(params["seed"]), "seed": job.seed,
        "strategy": job.strategy, "belief": job.belief, "alpha": job.alpha, "beta": job.beta,
        "phi": job.phi, "requests": job.requests, "eval_every": job.eval_every,
        "panel_size": job.panel_size, "dronerange_version": job.versions()["dronerange"],
        "engine": engine,  # how it ran, not what: not part of the job's key
    }
    front = pd.DataFrame({name: [values[name]] * len(frame) for name in JOB_COLUMNS})
    for name in ("map_seed", "seed", "requests", "eval_every", "panel_size"):
        front[name] = front[name].astype("int64")
    for name in ("alpha", "beta", "phi"):
        front[name] = front[name].astype("float64")
    if budget_j is not None and "budget_j" not in frame:
        front["budget_j"] = float(budget_j)
    return pd.concat([front, frame.reset_index(drop=True)], axis=1)


def run_job(job: Job, keep_rows: bool = False) -> JobOutput:
    """Run one job: :meth:`Job.run` (a top-level function, so pools and Dask can ship it)."""
    return job.run(keep_rows)


def simulate_job(job: Job, keep_rows: bool = False) -> JobOutput:
    """Simulate one job (what :meth:`Job.run` does unless a subclass says otherwise).

    On the default engine (:func:`dronerange.engines.default_engine`: a worker inherits
    ``DRONERANGE_ENGINE`` from the process that started it); the points record it.
    """
    world = load_world(job.map_spec)
    started, cpu_started = time.perf_counter(), time.process_time()
    result = simulate(world, job.settings())
    run_time = time.perf_counter() - started
    cpu_time = time.process_time() - cpu_started
    points = points_of(job, result.rows, world.budget_j, run_time, cpu_time, world.engine)
    rows = (_with_job_columns(job, result.rows, world.budget_j, engine=world.engine)
            if keep_rows else None)
    return JobOutput(points, rows, run_time, socket.gethostname())



def unique_jobs(jobs: Iterable[Job]) -> list[Job]:
    seen: dict[str, Job] = {}
    for job in jobs:
        seen.setdefault(job.key, job)
    return list(seen.values())

