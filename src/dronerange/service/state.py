"""The service's state: the belief replayed from the log, decisions, reports, coverage.

Concurrency. Decisions and reports are serialised by ``write_lock``: a decision
reads the belief and commits the delivery; a report validates, commits, then
updates the belief. Every use of the belief holds ``belief_lock``, but only for
the belief call itself: a report for the in-memory update (never during the
SQLite commit), a decision for each moments call its strategy makes (through
:class:`LockedBelief`; its Dijkstra runs outside), a coverage read to fetch two
bucket moment vectors (immutable arrays, cached per belief version). A belief's
lazy caches are not thread-safe, hence the lock even for reads. Coverage runs
its shortest-path trees outside the lock on their own per-thread
:class:`~dronerange.planning.TreeKernel` (a kernel overwrites its CSR data on
every call, so it is never shared between threads). So a read never waits for
a commit or a decision, and never sees a half-applied report.

Determinism. The belief's prior draws from ``SeedSequence([seed, 0])`` and the
decision for delivery ``i`` (ids count from 1) from ``SeedSequence([seed, i])``.
Reports are replayed in the order they were applied (``telemetry.seq``), so a
restarted service holds a bit-identical belief and makes the same decisions.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import secrets
import threading
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, cast

import numpy as np

from dronerange import constants as k
from dronerange.belief import Belief, bucket_of, make_belief
from dronerange.configuration import Configuration
from dronerange.errors import DroneRangeError, ParameterError
from dronerange.evaluation import frontier_set
from dronerange.graph import Graph
from dronerange.maps import World, fingerprint, load_world, parse_spec
from dronerange.planning import TreeKernel, probabilistic_reachable, success_probability
from dronerange.service import ConflictError, NotFoundError, ServiceError
from dronerange.service.store import DeliveryRow, Measurement, Store
from dronerange.strategies import (
    PlanningContext,
    Request,
    StrategyParams,
    make_strategy,
)

LEGS = ("outbound", "return")
ENERGY_RTOL = 1e-6
TOKEN_ENV = "DRONERANGE_TOKEN"
STATE_DIR_ENV = "DRONERANGE_STATE_DIR"
COVERAGE_CACHE_SIZE = 256


def prior_rng(seed: int) -> np.random.Generator:
    """The belief prior's stream; delivery ids start at 1, so it never collides."""
    return np.random.default_rng(np.random.SeedSequence([seed, 0]))


def delivery_rng(seed: int, delivery_id: int) -> np.random.Generator:
    """Every random choice of one delivery's decision."""
    return np.random.default_rng(np.random.SeedSequence([seed, delivery_id]))


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


@dataclass(frozen=True)
class ServiceSettings:
    """Everything ``dronerange serve`` is started with."""

    map_spec: str
    db_path: Path | None = None
    strategy: str = "frontier"
    belief: str = "paper"
    phi: float = k.PHI
    alpha: float = k.ALPHA
    beta: float = k.BETA
    seed: int = 0
    budget_j: float | None = None
    private_reads: bool = False
    max_body_bytes: int = 1 << 20

    def __post_init__(self) -> None:
        StrategyParams(phi=self.phi, alpha=self.alpha, beta=self.beta)
        if self.budget_j is not None and not (math.isfinite(self.budget_j)
                                              and self.budget_j > 0):
            raise ParameterError(f"--budget-j must be a positive number, got {self.budget_j}")
        if self.max_body_bytes < 1024:
            raise ParameterError("the body size limit must be at least 1024 bytes")

    def resolved_db(self) -> Path:
        """The log's path: ``--db``, else ``$DRONERANGE_STATE_DIR`` or ``./state``."""
        if self.db_path is not None:
            return self.db_path
        folder = Path(os.environ.get(STATE_DIR_ENV, "state"))
        return folder / f"service-{fingerprint(self.map_spec)}.sqlite3"


@dataclass(frozen=True)
class TelemetryReport:
    """One flight's telemetry, as validated by the API layer."""

    measurements: tuple[Measurement, ...]
    delivered: bool
    energy_used_j: float

    def sha256(self) -> str:
        body = [[[m.leg, m.index, m.edge, m.energy_j] for m in self.measurements],
                self.delivered, self.energy_used_j]
        return hashlib.sha256(json.dumps(body).encode()).hexdigest()


def check_db_location(db: Path, spec: str) -> None:
    """Refuse a log inside the folder of a map file the spec reads (read-only data)."""
    kind, params = parse_spec(spec)
    target = db.resolve().parent
    folders = [Path(v).resolve().parent for v in params.values()
               if isinstance(v, str) and v and Path(v).is_file()]
    if kind == "city":
        try:
            from dronerange.osm import resolve_data_dir

            folders.append(resolve_data_dir(params.get("data_dir") or None))
        except (ImportError, DroneRangeError):
            pass
    for data_dir in folders:
        if target == data_dir or data_dir in target.parents:
            raise ServiceError(
                f"the log {db} would be written inside the map data folder {data_dir}; "
                "choose a --db outside it (the default is ./state/)")


def resolve_token(explicit: str | None, db: Path) -> tuple[str, str]:
    """The bearer token and where it came from: ``--token``, the environment, or a file.

    A token generated on first start is stored next to the log (mode 0600) and
    reused on later starts; the caller prints it once, when ``source`` is
    ``"generated"``.
    """
    if explicit:
        return explicit, "option"
    env = os.environ.get(TOKEN_ENV)
    if env:
        return env, "environment"
    path = db.parent / "token"
    if path.exists():
        if path.stat().st_mode & 0o077:
            raise ServiceError(f"{path} is readable by other users; chmod 600 it (or delete "
                               "it to generate a new token)")
        token = path.read_text().strip()
        if not token:
            raise ServiceError(f"{path} is empty; delete it to generate a new token")
        return token, "file"
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    token = secrets.token_urlsafe(32)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as fh:
        fh.write(token + "\n")
    return token, "generated"


def graph_digest(graph: Graph) -> str:
    """SHA-256 of the graph's arrays: a log's edge ids mean something only on this graph.

    The spec's fingerprint names a world, but a ``city:`` or ``osm:`` graph also depends
    on its data file and on the loader; this catches a graph that changed under a log.
    """
    h = hashlib.sha256()
    for arr in (graph.x, graph.y, graph.tail, graph.head, graph.length_m,
                np.array([graph.base])):
        h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()[:16]


def belief_digest(belief: Belief) -> str:
    """SHA-256 over every array of a belief's state: equal digests, equal beliefs."""
    h = hashlib.sha256(belief.name.encode())
    for key, value in sorted(belief.state().items()):
        arr = np.ascontiguousarray(value)
        h.update(f"{key}:{arr.dtype.str}:{arr.shape}".encode())
        h.update(arr.tobytes())
    return h.hexdigest()


def apply_report(belief: Belief, config: Configuration, outbound: list[Measurement],
                 back: list[Measurement]) -> None:
    """Learn from one flight: the outbound leg loaded, the return leg empty."""
    belief.update(config, [m.edge for m in outbound], [m.energy_j for m in outbound])
    belief.update(config.empty(), [m.edge for m in back], [m.energy_j for m in back])


class LockedBelief:
    """A view of a belief whose every method call holds ``lock``.

    A belief's lazy caches (bucket moments, the regression fit, folded features) are
    filled on first use and are not safe to fill from two threads at once; a decision
    (writer thread) and a coverage read (reader thread) both ask for moments. The
    strategy sees this view, so only its belief calls are serialised with readers,
    not its shortest-path trees.
    """

    def __init__(self, belief: Belief, lock: threading.Lock) -> None:
        self._belief = belief
        self._lock = lock

    def __getattr__(self, name: str) -> Any:
        value = getattr(self._belief, name)
        if not callable(value):
            return value
        lock = self._lock

        def locked(*args: Any, **kwargs: Any) -> Any:
            with lock:
                return value(*args, **kwargs)

        return locked


@dataclass
class _Counters:
    deliveries: int = 0
    accepted: int = 0
    reported: int = 0
    successes: int = 0
    delivered: int = 0
    measurements: int = 0


@dataclass
class ServiceState:
    """The live service: world, log, belief, strategy and the locks between them."""

    settings: ServiceSettings
    world: World = field(init=False)
    store: Store = field(init=False)
    belief: Belief = field(init=False)

    def __post_init__(self) -> None:
        s = self.settings
        strategy = make_strategy(s.strategy)
        if strategy.needs_truth:
            raise ParameterError(
                f"strategy {s.strategy!r} needs the true energies, which a real base does not "
                "have; choose shortest-path, frontier or random")
        self.strategy = strategy
        self.world = load_world(s.map_spec)
        self.graph = self.world.graph
        self.budget_j = float(s.budget_j) if s.budget_j is not None else self.world.budget_j
        self.budget_source = "option" if s.budget_j is not None else "demo"
        self.params = StrategyParams(phi=s.phi, alpha=s.alpha, beta=s.beta)
        self.db_path = s.resolved_db()
        check_db_location(self.db_path, s.map_spec)
        self.store = Store(self.db_path)
        try:
            self._open()
        except BaseException:
            self.store.close()
            raise

    def _open(self) -> None:
        s = self.settings
        self.store.ensure_meta({
            "map": self.world.spec, "fingerprint": self.world.fingerprint,
            "seed": str(s.seed), "strategy": s.strategy, "belief": s.belief,
            "phi": repr(s.phi), "alpha": repr(s.alpha), "beta": repr(s.beta),
            "budget_j": repr(self.budget_j), "graph": graph_digest(self.graph),
        })
        self.belief = make_belief(s.belief, self.graph, prior_rng(s.seed))
        self.write_lock = threading.Lock()
        self.belief_lock = threading.Lock()
        self._kernel = TreeKernel(self.graph)  # the writer's own kernel
        self._local = threading.local()
        self._coverage_cache: dict[tuple[int, int, float], tuple[int, dict[str, Any]]] = {}
        view = cast(Belief, LockedBelief(self.belief, self.belief_lock))
        self.ctx = PlanningContext(self.graph, self._kernel, view, self.budget_j, self.params)
        for _, config, outbound, back in self.store.replay():
            apply_report(self.belief, Configuration(*config), outbound, back)
        c = self.store.counts()
        self._last_id = c.last_delivery_id
        self._counters = _Counters(c.deliveries, c.accepted, c.reported, c.successes,
                                   c.delivered, c.measurements)
        self.replayed_reports = c.reported
        self._publish()

    def close(self) -> None:
        self.store.close()

    # --- decisions ---------------------------------------------------------------

    def check_destination(self, destination: int) -> None:
        n = self.graph.n_nodes
        if not 0 <= destination < n:
            raise ServiceError(f"destination {destination} is not a node of this map "
                               f"(node ids are 0..{n - 1})")
        if destination == self.graph.base:
            raise ServiceError(f"destination {destination} is the base; choose another node")

    def request_delivery(self, destination: int, config: Configuration) -> dict[str, Any]:
        """Decide a request, commit the delivery (and its trip), return the answer."""
        self.check_destination(destination)
        with self.write_lock:
            delivery_id = self._last_id + 1
            decision = self.strategy.decide(Request(destination, config), self.ctx,
                                            delivery_rng(self.settings.seed, delivery_id))
            trip = decision.trip
            answer: dict[str, Any] = {
                "id": delivery_id, "destination": destination,
                "payload_kg": config.payload_kg, "wind_speed": config.wind_speed,
                "wind_direction_deg": config.wind_direction_deg,
                "accepted": decision.accepted,
                "reason": decision.reason or None,
                "trip_kind": decision.trip_kind,
                "trip": None if trip is None else {
                    "outbound_nodes": list(trip.outbound_nodes),
                    "return_nodes": list(trip.return_nodes),
                    "outbound_edges": list(trip.outbound_edges),
                    "return_edges": list(trip.return_edges),
                },
                "predicted_energy_j": _finite_or_none(decision.predicted_energy_j),
                "decision_probability": float(decision.decision_probability),
                "success_probability": float(decision.success_probability),
                "budget_j": self.budget_j,
            }
            row = DeliveryRow(delivery_id, destination, config.payload_kg, config.wind_speed,
                              config.wind_direction_deg, decision.accepted,
                              () if trip is None else trip.outbound_edges,
                              () if trip is None else trip.return_edges, answer)
            self.store.insert_delivery(row, _now())
            self._last_id = delivery_id
            self._counters.deliveries += 1
            self._counters.accepted += int(decision.accepted)
            self._publish()
        return answer

    # --- telemetry -------------------------------------------------------------------

    def _validate(self, delivery: DeliveryRow, report: TelemetryReport
                  ) -> tuple[list[Measurement], list[Measurement]]:
        expected = ([("outbound", i, e) for i, e in enumerate(delivery.outbound_edges)]
                    + [("return", i, e) for i, e in enumerate(delivery.return_edges)])
        ms = report.measurements
        if len(ms) != len(expected):
            raise ServiceError(
                f"telemetry has {len(ms)} measurements but delivery {delivery.id}'s trip has "
                f"{len(delivery.outbound_edges)} outbound and {len(delivery.return_edges)} "
                "return edges; send one measurement per edge flown, in trip order")
        n_edges = self.graph.n_edges
        for i, (m, (leg, index, edge)) in enumerate(zip(ms, expected, strict=True)):
            if m.leg not in LEGS:
                raise ServiceError(f"measurements[{i}].leg must be 'outbound' or 'return', "
                                   f"got {m.leg!r}")
            if not 0 <= m.edge < n_edges:
                raise ServiceError(f"measurements[{i}].edge {m.edge} is not an edge of this "
                                   f"map (edge ids are 0..{n_edges - 1})")
            if not (math.isfinite(m.energy_j) and m.energy_j >= 0):
                raise ServiceError(f"measurements[{i}].energy_j must be a finite number >= 0,"
                                   f" got {m.energy_j}")
            if (m.leg, m.index, m.edge) != (leg, index, edge):
                raise ServiceError(
                    f"measurements[{i}] is (leg={m.leg}, index={m.index}, edge={m.edge}) but "
                    f"the trip's edge number {i} is (leg={leg}, index={index}, edge={edge}); "
                    "send one measurement per edge of the trip, in trip order")
        total = math.fsum(m.energy_j for m in ms)
        used = report.energy_used_j
        if not (math.isfinite(used) and used >= 0):
            raise ServiceError(f"energy_used_j must be a finite number >= 0, got {used}")
        if not math.isclose(used, total, rel_tol=ENERGY_RTOL, abs_tol=1e-9):
            raise ServiceError(f"energy_used_j = {used} J is not the sum of the measurements "
                               f"({total} J, to {ENERGY_RTOL} relative)")
        return [m for m in ms if m.leg == "outbound"], [m for m in ms if m.leg == "return"]

    def report(self, delivery_id: int, report: TelemetryReport) -> dict[str, Any]:
        """Validate, commit, then learn from one flight; idempotent per delivery."""
        with self.write_lock:
            delivery = self.store.delivery(delivery_id, writer=True)
            if delivery is None:
                raise NotFoundError(f"no delivery {delivery_id}")
            if not delivery.accepted:
                raise ConflictError(f"delivery {delivery_id} was rejected; it has no trip and "
                                    "takes no telemetry")
            digest = report.sha256()
            existing = self.store.telemetry(delivery_id, writer=True)
            if existing is not None:
                if existing.body_sha256 == digest:
                    return existing.answer
                raise ConflictError(f"delivery {delivery_id} already has a different "
                                    "telemetry report; a report is final")
            outbound, back = self._validate(delivery, report)
            success = report.energy_used_j <= self.budget_j
            answer = {
                "delivery_id": delivery_id, "success": success, "delivered": report.delivered,
                "energy_used_j": report.energy_used_j, "budget_j": self.budget_j,
                "predicted_energy_j": delivery.answer.get("predicted_energy_j"),
                "measurements": len(report.measurements),
            }
            self.store.insert_telemetry(delivery_id, _now(), digest, report.delivered,
                                        report.energy_used_j, success, answer,
                                        list(report.measurements))
            with self.belief_lock:
                apply_report(self.belief, Configuration(delivery.payload_kg, delivery.wind_speed,
                                                        delivery.wind_direction_deg),
                             outbound, back)
            c = self._counters
            c.reported += 1
            c.successes += int(success)
            c.delivered += int(report.delivered)
            c.measurements += len(report.measurements)
            self._publish()
        return answer

    # --- reads ----------------------------------------------------------------------

    def _publish(self) -> None:
        c = self._counters
        acceptance = c.accepted / c.deliveries if c.deliveries else 0.0
        success = c.successes / c.reported if c.reported else 0.0
        self._stats: dict[str, Any] = {
            "deliveries": c.deliveries, "accepted": c.accepted, "reported": c.reported,
            "measurements": c.measurements, "acceptance_rate": acceptance,
            "success_rate": success, "delivery_rate": acceptance * success,
            "parcels_delivered": c.delivered,
        }

    def stats(self) -> dict[str, Any]:
        return self._stats  # replaced, never mutated, under the write lock

    def delivery(self, delivery_id: int) -> dict[str, Any]:
        row = self.store.delivery(delivery_id)
        if row is None:
            raise NotFoundError(f"no delivery {delivery_id}")
        tel = self.store.telemetry(delivery_id)
        return {**row.answer, "telemetry": None if tel is None else tel.answer}

    def recent(self, limit: int) -> list[dict[str, Any]]:
        return [{**d.answer, "telemetry": None if t is None else t.answer}
                for d, t in self.store.recent(limit)]

    def reader_kernel(self) -> TreeKernel:
        kernel: TreeKernel | None = getattr(self._local, "kernel", None)
        if kernel is None:
            kernel = self._local.kernel = TreeKernel(self.graph)
        return kernel

    def coverage(self, config: Configuration, phi: float | None = None) -> dict[str, Any]:
        """Each node's success probability (alpha = 0), ``D^t`` and its frontier set."""
        phi = self.params.phi if phi is None else phi
        StrategyParams(phi=phi)
        # Moments depend on the configuration only through its two buckets, so the
        # answer is cached per (buckets, phi, belief version).
        key = (bucket_of(config), bucket_of(config.empty()), phi)
        with self.belief_lock:
            version = self.belief.version
            cached = self._coverage_cache.get(key)
            if cached is None or cached[0] != version:
                cached = None
                lm, lv = self.belief.moments_for(config)
                em, ev = self.belief.moments_for(config.empty())
            n_measurements = self.belief.n_measurements
        if cached is None:
            kernel = self.reader_kernel()
            out = kernel.tree(lm, lv, outbound=True)
            back = kernel.tree(em, ev, outbound=False)
            p = success_probability(out.dist + back.dist, out.variance + back.variance,
                                    self.budget_j)
            learned = probabilistic_reachable(out, back, self.budget_j, phi)
            frontier = frontier_set(self.world, learned)
            part = {
                "probability": [float(v) for v in p],
                "expected_energy_j": [float(v) for v in out.dist + back.dist],
                "reachable": [int(v) for v in np.flatnonzero(learned)],
                "frontier": [int(v) for v in np.flatnonzero(frontier)],
            }
            if len(self._coverage_cache) >= COVERAGE_CACHE_SIZE:
                self._coverage_cache.clear()
            self._coverage_cache[key] = cached = (version, part)
        return {
            "payload_kg": config.payload_kg, "wind_speed": config.wind_speed,
            "wind_direction_deg": config.wind_direction_deg, "phi": phi,
            "budget_j": self.budget_j, "base": self.graph.base,
            "measurements": n_measurements, **cached[1],
        }

    def digest(self) -> dict[str, Any]:
        with self.belief_lock:
            return {"belief": self.belief.name, "measurements": self.belief.n_measurements,
                    "digest": belief_digest(self.belief)}
