"""Map specs (``kind:key=value,...``), the built-in generators, and the World.

A spec names one world: its ``seed`` fixes geometry, buildings (shelter) and
the configuration panel that calibrates the budget. Other modules add kinds
with :func:`register_map_kind` (the OSM loaders do), so the core never imports
them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import threading
import warnings
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING, Any, TypedDict, Unpack

import numpy as np

from dronerange import constants as k
from dronerange.configuration import Configuration, random_configurations
from dronerange.errors import BudgetError, MapSpecError, UnreachableBudgetWarning
from dronerange.graph import FloatArray, Graph
from dronerange.physics import EnergyModel, place_shelter
from dronerange.physics.drones import DroneProfile, resolve_drone
from dronerange.physics.models import resolve_energy_model
from dronerange.physics.noise import check_can_fly, check_noise
from dronerange.physics.paper import DEFAULT as PAPER_MODEL
from dronerange.physics.paper import PaperModel
from dronerange.physics.structures import with_structures
from dronerange.planning import TreeKernel
from dronerange.registry import Registry

if TYPE_CHECKING:
    pass


@dataclass(frozen=True)
class MapKind:
    """How to build one kind of map: typed defaults and a builder.

    ``build(params, rng)`` returns a Graph; ``rng`` is the geometry stream.
    ``shorthand`` names the key that ``kind:VALUE`` (no ``=``) sets.
    Calling a MapKind builds: it is the entry point of its registry spec.
    """

    defaults: dict[str, Any]
    build: Callable[[dict[str, Any], np.random.Generator], Graph]
    shorthand: str | None = None
    help: str = ""

    def __call__(self, params: dict[str, Any], rng: np.random.Generator) -> Graph:
        """Build the graph (``self.build(params, rng)``)."""
        return self.build(params, rng)


MAP_KINDS: Registry[Graph] = Registry("map kind")
"""Map kinds by name; each spec's entry point is its :class:`MapKind`."""


def register_map_kind(name: str, kind: MapKind, *, version: str = "1",
                      replace: bool = False) -> None:
    """Add a map kind (``name:key=value,...`` specs); a duplicate name raises.

    Parameters
    ----------
    name
        The kind's name, the part of a spec before ``:``.
    kind
        Its defaults and builder.
    version
        Bump when the graphs it builds change.
    replace
        Replace an existing kind instead of raising ``DuplicateNameError``.
    """
    MAP_KINDS.plugin(kind, id=name, version=version, summary=kind.help, replace=replace)


def map_kinds() -> dict[str, MapKind]:
    """Every registered map kind by name (the optional OSM kinds included when installed)."""
    _load_plugins()
    return {name: _kind(name) for name in MAP_KINDS.ids()}


def _kind(name: str) -> MapKind:
    kind = MAP_KINDS.spec(name).load()
    assert isinstance(kind, MapKind)
    return kind


def _load_plugins() -> None:
    """Import optional map kinds (OSM, cities) if their module is present."""
    import importlib

    for module in ("dronerange.osm",):
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name != module:
                raise


def _convert(kind: str, key: str, raw: str, default: Any) -> Any:
    try:
        if isinstance(default, bool):
            if raw.lower() in ("1", "true", "yes"):
                return True
            if raw.lower() in ("0", "false", "no"):
                return False
            raise ValueError(raw)
        if isinstance(default, int):
            return int(raw)
        if isinstance(default, float):
            value = float(raw)
            if not np.isfinite(value):
                raise ValueError(raw)
            return value
    except ValueError:
        raise MapSpecError(
            f"map spec {kind}: {key}={raw!r} is not a valid {type(default).__name__}"
        ) from None
    return raw


# Keys every kind accepts (the energy model, DESIGN §2); left out of the normalised
# spec when they hold their default, so the fingerprints of older specs do not change.
# ``budget_j`` 0.0 stands for "calibrated" (or the drone's battery); a given budget_j is
# checked by check_budget_j, so it is always > 0.
COMMON_KEYS: dict[str, Any] = {"physics": "paper", "drone": "", "noise": 0.0, "budget_j": 0.0,
                               "structure_j": 0.0}  # E_c at buildings (physics/structures.py)


def parse_spec(spec: str) -> tuple[str, dict[str, Any]]:
    """Split a spec into its kind and typed parameters, defaults filled in.

    Parameters
    ----------
    spec
        ``kind:key=value,...`` (or ``kind:VALUE`` for a kind's shorthand key).

    Returns
    -------
    tuple of (str, dict)
        The kind and every one of its keys, typed like the defaults.

    Raises
    ------
    MapSpecError
        An unknown kind or key, or a value of the wrong type.

    Examples
    --------
    >>> parse_spec("grid:n=4")
    ('grid', {'n': 4, 'spacing': 100.0, 'seed': 0})
    """
    kinds = map_kinds()
    kind, _, rest = spec.strip().partition(":")
    if kind not in kinds:
        raise MapSpecError(
            f"unknown map kind {kind!r} in {spec!r}; known kinds: {', '.join(sorted(kinds))}"
        )
    mk = kinds[kind]
    params = dict(mk.defaults)
    rest = rest.strip()
    if rest and "=" not in rest.split(",")[0] and mk.shorthand:
        first, _, rest = rest.partition(",")
        params[mk.shorthand] = first
    for item in filter(None, (p.strip() for p in rest.split(","))):
        key, eq, raw = item.partition("=")
        key = key.strip()
        if not eq:
            raise MapSpecError(f"map spec {spec!r}: expected key=value, got {item!r}")
        if key == "budget_j" and key not in mk.defaults:
            params[key] = check_budget_j(raw.strip(), name="budget_j")
            continue
        if key in COMMON_KEYS and key not in mk.defaults:
            params[key] = _convert(kind, key, raw.strip(), COMMON_KEYS[key])
            continue
        if key not in mk.defaults:
            raise MapSpecError(
                f"unknown key {key!r} for map kind {kind!r}; known keys: "
                f"{', '.join(sorted(mk.defaults))}"
            )
        params[key] = _convert(kind, key, raw.strip(), mk.defaults[key])
    return kind, params


def check_budget_j(value: object, *, name: str = "--budget-j") -> float:
    """A battery budget in joules as a float; anything but a positive finite number raises.

    Raises
    ------
    BudgetError
        ``value`` is not a number, or is <= 0, NaN or infinite (``name`` says which option).

    Examples
    --------
    >>> check_budget_j("60000")
    60000.0
    """
    try:
        budget = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise BudgetError(f"{name} must be a positive number of joules, got {value!r}"
                          ) from None
    if not math.isfinite(budget) or budget <= 0.0:
        raise BudgetError(f"{name} must be a positive, finite number of joules, got {value!r}")
    return budget


def spec_with_budget(spec: str, budget_j: float | str | None) -> str:
    """``spec`` with its ``budget_j`` key set (a physical battery budget in joules).

    ``None`` leaves the spec unchanged: the budget stays the default, calibrated so that
    about 60% of destinations are truly reachable (DESIGN §4), or the drone's battery.

    Examples
    --------
    >>> spec_with_budget("grid:n=4", 5e4)
    'grid:budget_j=50000.0,n=4,seed=0,spacing=100.0'
    """
    if budget_j is None:
        return spec
    budget = check_budget_j(budget_j)
    kind, params = parse_spec(spec)
    params["budget_j"] = budget
    return kind + ":" + ",".join(f"{key}={params[key]}" for key in sorted(params)
                                 if COMMON_KEYS.get(key, object()) != params[key])


def normalise_spec(spec: str) -> str:
    """The canonical form: kind, keys sorted, defaults filled in.

    Examples
    --------
    >>> normalise_spec("grid:seed=2,n=4")
    'grid:n=4,seed=2,spacing=100.0'
    """
    kind, params = parse_spec(spec)
    return kind + ":" + ",".join(f"{key}={params[key]}" for key in sorted(params)
                                 if COMMON_KEYS.get(key, object()) != params[key])


def fingerprint(spec: str) -> str:
    """A hash of the spec's normalised form (DESIGN §3)."""
    return hashlib.sha256(normalise_spec(spec).encode()).hexdigest()[:16]


# --- generators -------------------------------------------------------------------


# Generated maps are held in memory with a shortest-path tree per request: above this many
# nodes a map needs gigabytes and hours, so its spec is refused up front (docs/maps.md).
MAX_GENERATED_NODES = 250_000


def _not_too_large(kind: str, nodes: int) -> None:
    if nodes > MAX_GENERATED_NODES:
        raise MapSpecError(f"map spec {kind}: {nodes} nodes is above the limit of "
                           f"{MAX_GENERATED_NODES} for a generated map; choose a smaller n")


def _positive(kind: str, params: dict[str, Any], *keys: str) -> None:
    for key in keys:
        if params[key] <= 0:
            raise MapSpecError(f"map spec {kind}: {key} must be positive, got {params[key]}")


def build_random(params: dict[str, Any], rng: np.random.Generator) -> Graph:
    """``n`` uniform points in a ``size`` square, each joined both ways to its ``k`` nearest."""
    from scipy.spatial import cKDTree
    _positive("random", params, "n", "k", "size")
    n, nearest, size = params["n"], params["k"], params["size"]
    _not_too_large("random", n)
    if nearest >= n:
        raise MapSpecError(f"map spec random: k={nearest} must be below n={n}")
    pts = rng.uniform(0.0, size, (n, 2))
    _, idx = cKDTree(pts).query(pts, k=nearest + 1)
    a = np.repeat(np.arange(n), nearest)
    b = idx[:, 1:].ravel()
    # Joining both ways makes mutual neighbours appear twice: keep one copy.
    pairs = np.unique(np.column_stack([np.concatenate([a, b]), np.concatenate([b, a])]), axis=0)
    return Graph.from_edges(pts[:, 0], pts[:, 1], pairs[:, 0], pairs[:, 1],
                            source="random map")


def build_grid(params: dict[str, Any], rng: np.random.Generator) -> Graph:
    """An ``n`` x ``n`` lattice with ``spacing`` metre edges in both directions."""
    _positive("grid", params, "n", "spacing")
    n, spacing = params["n"], params["spacing"]
    _not_too_large("grid", n * n)
    ij = np.arange(n * n)
    x = (ij % n) * spacing
    y = (ij // n) * spacing
    right = ij[(ij % n) < n - 1]
    up = ij[ij < n * (n - 1)]
    a = np.concatenate([right, up])
    b = np.concatenate([right + 1, up + n])
    return Graph.from_edges(x.astype(float), y.astype(float), np.concatenate([a, b]),
                            np.concatenate([b, a]), source="grid map")


register_map_kind("random", MapKind({"n": 200, "k": 5, "size": 1000.0, "seed": 0},
                                    build_random, help="random geometric graph"))
register_map_kind("grid", MapKind({"n": 15, "spacing": 100.0, "seed": 0}, build_grid,
                                  help="square lattice"))


# --- the world ------------------------------------------------------------------------


@dataclass(frozen=True, eq=False, kw_only=True)
class World:
    """One map: its graph, hidden shelter, budget and the kernel shared by all planning.

    Build one with :func:`load_world`; the strategies and the learner see the graph and the
    budget, never the shelter or the physics.

    Attributes
    ----------
    spec
        The normalised map spec it was built from.
    seed
        The map seed (geometry, buildings and the budget panel).
    graph
        The flight graph.
    shelter
        Per-edge shelter ``h_e`` in ``[0, SHELTER_CAP]`` (hidden ground truth).
    budget_j
        The battery budget ``B`` in joules.
    kernel
        The shortest-path-tree kernel every planner and metric on this map shares.
    physics
        The energy model of the ground truth (paper eq. 3 by default).
    drone
        The drone profile when the spec names one (its battery is the budget).
    noise
        The relative sd of the per-flight multiplicative energy noise (0: none).
    """

    spec: str
    seed: int
    graph: Graph
    shelter: FloatArray
    budget_j: float
    kernel: TreeKernel = field(repr=False)
    physics: EnergyModel = field(default=PAPER_MODEL, repr=False)
    drone: DroneProfile | None = None
    noise: float = 0.0

    @property
    def fingerprint(self) -> str:
        """16 hex digits of SHA-256 of the spec, stored in belief files and service logs."""
        return hashlib.sha256(self.spec.encode()).hexdigest()[:16]

    def true_energy(self, config: Configuration) -> FloatArray:
        """Ground-truth joules per edge under ``config`` (hidden from learners)."""
        if self.drone is not None:  # the drone's payload box under every model, paper too
            self.drone.check_payload(config.payload_kg)
        return self.physics.edge_energy(self.graph, self.shelter, config)

    def true_energies(self, config: Configuration) -> tuple[FloatArray, FloatArray]:
        """Ground truth under ``config`` and ``config.empty()`` (the two legs), together."""
        if self.drone is not None:
            self.drone.check_payload(config.payload_kg)
        if self.kernel.native is not None and type(self.physics) is PaperModel:
            return self.physics.native_energies(self.graph, self.shelter, config)
        return self.physics.edge_energies(self.graph, self.shelter, config)

    def trip_fixed_j(self, config: Configuration) -> float:
        """Joules every trip under ``config`` spends besides its edges (take-off, landing)."""
        return self.physics.trip_fixed_j(config)

    def budget_for(self, config: Configuration) -> float:
        """The budget left for a trip's edges: ``budget_j - trip_fixed_j(config)``."""
        return self.budget_j - self.physics.trip_fixed_j(config)

    @property
    def engine(self) -> str:
        """The engine its kernel runs on (:mod:`dronerange.engines`): ``python`` or ``native``."""
        return self.kernel.engine

    def with_engine(self, engine: str | None) -> World:
        """The same world on ``engine`` (None: the default): itself when it runs there already.

        Otherwise a copy with a kernel of its own on that engine (an empty tree cache).
        """
        from dronerange.engines import resolve_engine

        chosen = resolve_engine(engine)
        if chosen == self.engine:
            return self
        return dataclasses.replace(self, kernel=TreeKernel(self.graph, engine=chosen))

    @property
    def payload_max_kg(self) -> float:
        """The largest payload requests carry: the drone's, else the configuration box's."""
        if self.drone is not None:
            return self.drone.max_payload_kg
        return self.physics.payload_max_kg or k.PAYLOAD_MAX_KG


def map_streams(seed: int) -> tuple[np.random.Generator, np.random.Generator,
                                     np.random.Generator]:
    """The geometry, buildings and budget-panel streams of a map seed."""
    if not 0 <= seed < 2**63:
        raise MapSpecError(f"map spec: seed must be in [0, 2**63), got {seed}")
    geometry, buildings, panel = np.random.SeedSequence([seed, 0xD20]).spawn(3)
    return (np.random.default_rng(geometry), np.random.default_rng(buildings),
            np.random.default_rng(panel))


def calibrate_budget(graph: Graph, kernel: TreeKernel, shelter: FloatArray,
                     rng: np.random.Generator, *, physics: EnergyModel = PAPER_MODEL
                     ) -> float:
    """``B`` making ``BUDGET_REACHABLE_SHARE`` of destinations truly reachable on average.

    Over a panel of configurations the mean reachable share at ``B`` is the
    share of pooled (configuration, destination) trip costs ``<= B``, so ``B``
    is that pooled quantile. A trip's cost includes the model's take-off and landing.
    """
    costs = []
    dest = graph.destinations
    scale = (physics.payload_max_kg or k.PAYLOAD_MAX_KG) / k.PAYLOAD_MAX_KG
    for config in random_configurations(rng, k.BUDGET_PANEL_SIZE):
        if scale != 1.0:
            config = Configuration(config.payload_kg * scale, config.wind_speed,
                                   config.wind_direction_deg)
        loaded, empty = physics.edge_energies(graph, shelter, config)
        out, _ = kernel.distances(loaded, outbound=True)
        back, _ = kernel.distances(empty, outbound=False)
        fixed = physics.trip_fixed_j(config)
        costs.append((out + back)[dest] + fixed if fixed else (out + back)[dest])
    pooled = np.sort(np.concatenate(costs))
    index = int(np.ceil(k.BUDGET_REACHABLE_SHARE * len(pooled))) - 1
    return float(pooled[max(index, 0)])


class WorldOptions(TypedDict, total=False):
    """The optional parts of a world (:func:`world_from_graph`), all keyword-only.

    Attributes
    ----------
    physics
        The energy model of the ground truth (default: the paper's eq. 3).
    drone
        A drone profile: its battery is the budget unless ``budget_j`` is given.
    noise
        The relative sd of the per-flight energy noise (default 0).
    budget_j
        A physical battery in joules (default: calibrated on the panel).
    engine
        The engine of the world's kernel (:mod:`dronerange.engines`; None: the default).
    """

    physics: EnergyModel
    drone: DroneProfile | None
    noise: float
    budget_j: float | None
    engine: str | None


def world_from_graph(spec: str, seed: int, graph: Graph, buildings: np.random.Generator,
                     panel: np.random.Generator, **options: Unpack[WorldOptions]) -> World:
    """The world of ``graph``: shelter from ``buildings``, a budget from the drone or the panel.

    The budget is ``budget_j`` when given (a physical battery: warns when it reaches
    nothing), else the drone's battery when a ``drone`` is given, else calibrated on the
    ``panel`` so that about 60% of destinations are truly reachable (DESIGN §4).
    ``options`` are those of :class:`WorldOptions`; another key raises ``TypeError``.
    """
    unknown = sorted(set(options) - set(WorldOptions.__annotations__))
    if unknown:
        raise TypeError(f"world_from_graph got unknown options: {', '.join(unknown)}")
    physics = options.get("physics", PAPER_MODEL)
    drone = options.get("drone")
    noise = options.get("noise", 0.0)
    budget_j = options.get("budget_j")
    check_noise(noise)
    kernel = TreeKernel(graph, engine=options.get("engine"))
    shelter = place_shelter(graph, buildings)
    if budget_j is not None:  # a physical battery, given (spec key budget_j, --budget-j)
        budget = check_budget_j(budget_j, name="budget_j")
        if drone is not None:
            check_can_fly(physics, drone)
    elif drone is not None:
        budget = drone.budget_j
        check_can_fly(physics, drone)
    else:
        budget = calibrate_budget(graph, kernel, shelter, panel, physics=physics)
    world = World(spec=spec, seed=seed, graph=graph, shelter=shelter, budget_j=budget,
                  kernel=kernel, physics=physics, drone=drone, noise=noise)
    if budget_j is not None:
        warn_if_unreachable(world)
    return world


def warn_if_unreachable(world: World) -> bool:
    """Warn when no destination is truly reachable in calm air without payload.

    Those are the cheapest conditions. Warns :class:`UnreachableBudgetWarning` and returns
    whether it warned. The metrics stay defined then: recall is 1 when ``D`` is empty
    (DESIGN §6).
    """
    calm = Configuration(0.0, 0.0, 0.0)
    loaded, empty = world.true_energies(calm)
    out, _ = world.kernel.distances(loaded, outbound=True)
    back, _ = world.kernel.distances(empty, outbound=False)
    trip = out + back
    trip[world.graph.base] = math.inf
    cheapest = float(trip.min())
    if cheapest <= world.budget_for(calm):
        return False
    warnings.warn(UnreachableBudgetWarning(
        f"budget_j={world.budget_j:g} J reaches no destination of {world.spec}: the "
        f"cheapest round trip costs {cheapest + world.trip_fixed_j(calm):.0f} J even in calm "
        "air without payload; every request will be rejected"), stacklevel=2)
    return True


@lru_cache(maxsize=16)
def _load(normal: str, engine: str) -> World:
    kind, params = parse_spec(normal)
    geometry, buildings, panel = map_streams(params["seed"])
    graph = map_kinds()[kind].build(params, geometry)
    drone = resolve_drone(params.get("drone") or None)
    physics = resolve_energy_model(params.get("physics", "paper"), drone)
    physics = with_structures(physics, params.get("structure_j", 0.0))
    return world_from_graph(normal, params["seed"], graph, buildings, panel,
                            physics=physics, drone=drone, noise=params.get("noise", 0.0),
                            budget_j=params.get("budget_j") or None, engine=engine)


_PER_THREAD = threading.local()
_CLAIMED: set[int] = set()  # ids of built worlds whose own kernel a thread has taken
_CLAIM = threading.Lock()
PER_THREAD_WORLDS = 16


def _thread_world(normal: str, engine: str) -> World:
    """The calling thread's world: the built one, or a copy with a kernel of its own.

    A :class:`~dronerange.planning.TreeKernel` overwrites its buffers on every solve and is
    not thread-safe, so no two threads share one: the first thread to ask takes the built
    world, every other thread a copy sharing its graph, shelter and budget (all read-only)
    with a fresh kernel. Each thread keeps its last ``PER_THREAD_WORLDS`` worlds.
    """
    cache: OrderedDict[tuple[str, str], World] = _PER_THREAD.__dict__.setdefault(
        "worlds", OrderedDict())
    world = cache.get((normal, engine))
    if world is None:
        built = _load(normal, engine)
        with _CLAIM:
            first = id(built) not in _CLAIMED
            _CLAIMED.add(id(built))
        world = built if first else dataclasses.replace(
            built, kernel=TreeKernel(built.graph, engine=engine))
        cache[normal, engine] = world
        if len(cache) > PER_THREAD_WORLDS:
            cache.popitem(last=False)
    else:
        cache.move_to_end((normal, engine))
    return world


def load_world(spec: str, *, budget_j: float | str | None = None, engine: str | None = None
               ) -> World:
    """Build (or reuse, within a thread) the world a spec names.

    Parameters
    ----------
    spec
        A map spec such as ``random:n=200,k=5,seed=3`` or ``grid:n=15``.
    budget_j
        A physical battery budget in joules (the same as the spec's ``budget_j=`` key);
        None keeps the spec's budget (by default calibrated to reach about 60% of
        destinations, DESIGN §4).
    engine
        The engine of its kernel, ``python`` or ``native`` (None: the default,
        :func:`dronerange.engines.default_engine`). Both give the same results.

    Returns
    -------
    World
        The same object for the same normalised spec and engine within a thread; another
        thread gets a world with the same graph, shelter and budget and a kernel of its own.

    Examples
    --------
    >>> world = load_world("grid:n=4,seed=1")
    >>> world.graph.n_nodes, world.budget_j > 0
    (16, True)
    """
    from dronerange.engines import resolve_engine

    return _thread_world(normalise_spec(spec_with_budget(spec, budget_j)),
                         resolve_engine(engine))
