"""The service's state: the belief replayed from the log, decisions, reports, coverage.

Concurrency. Decisions and reports are serialised by ``write_lock``: a decision
reads the belief and commits the delivery; a report validates, commits, then
updates the belief. Every use of the belief holds ``belief_lock``, but only for
the belief call itself: a report for the in-memory update (never during the
SQLite commit), a decision for each moments call its strategy makes (through
:class:`LockedBelief`; its Dijkstra runs outside), a coverage read to fetch two
bucket moment vectors (immutable arrays, cached per belief version). A belief's
lazy caches are not thread-safe, hence the lock even for reads. Coverage
(:mod:`dronerange.service.coverage`) runs its shortest-path trees outside the
lock on per-thread kernels. So a read never waits for a commit or a decision,
and never sees a half-applied report. The settings and the checks made before
any file is written are in :mod:`~dronerange.service.settings`, the log's lock
and the belief view in :mod:`~dronerange.service.locking`.

Determinism. The belief's prior draws from ``SeedSequence([seed, 0])`` and the
decision for delivery ``i`` (ids count from 1) from ``SeedSequence([seed, i])``.
Reports are replayed in the order they were applied (``telemetry.seq``), so a
restarted service holds a bit-identical belief and makes the same decisions.
"""

from __future__ import annotations

import hashlib
import json
import math
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any, cast

import numpy as np

from dronerange.belief import Belief, make_belief
from dronerange.configuration import Configuration
from dronerange.errors import (
    ConflictError,
    NotFoundError,
    ParameterError,
    ServiceError,
    StorageError,
)
from dronerange.graph import Graph
from dronerange.maps import World, load_world
from dronerange.planning import TreeKernel, within_budget
from dronerange.service.coverage import COVERAGE_CACHE_SIZE, CoverageReader
from dronerange.service.fleet import FleetBoard, Flight, board_from_log, planned_seconds
from dronerange.service.locking import LockedBelief
from dronerange.service.quarantine import (
    ACTIONS,
    QuarantineBoard,
    apply_report,
    edge_bounds,
    replay,
    residual_z,
)
from dronerange.service.replication import Follower
from dronerange.service.settings import (
    STATE_DIR_ENV,
    TOKEN_ENV,
    ServiceSettings,
    check_db_location,
    check_log_path,
    resolve_token,
)
from dronerange.service.store import (
    ABORTED,
    DEFAULT_BASE,
    Action,
    Counts,
    DeliveryRow,
    LoggedReport,
    LogStore,
    LogUrl,
    Measurement,
    log_url,
    open_store,
)
from dronerange.strategies import PlanningContext, Request, StrategyParams, make_strategy

__all__ = [  # the settings, locking and coverage names stay importable from here
    "COVERAGE_CACHE_SIZE", "ENERGY_RTOL", "LEGS", "STATE_DIR_ENV", "TOKEN_ENV",
    "LockedBelief", "ServiceSettings", "ServiceState", "TelemetryReport", "apply_report",
    "belief_digest", "check_db_location", "delivery_rng", "graph_digest", "prior_rng",
    "resolve_token",
]

LEGS = ("outbound", "return")
ENERGY_RTOL = 1e-6


def prior_rng(seed: int) -> np.random.Generator:
    """The belief prior's stream; delivery ids start at 1, so it never collides."""
    return np.random.default_rng(np.random.SeedSequence([seed, 0]))


def delivery_rng(seed: int, delivery_id: int) -> np.random.Generator:
    """Every random choice of one delivery's decision."""
    return np.random.default_rng(np.random.SeedSequence([seed, delivery_id]))


def rooted(world: World, node: int) -> World:
    """``world`` seen from a base at ``node`` (the world itself at the map's own base)."""
    if node == world.graph.base:
        return world
    from dronerange.sim.bases import base_world  # the fleet engine's imports only when needed

    return base_world(world, node)


def _prior_kwargs(world: World) -> dict[str, float]:
    """The belief's prior scale for the world's energy model, as the simulator sets it."""
    from dronerange.physics.noise import prior_scale

    return prior_scale(world)


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def _iso(epoch_s: float) -> str:
    return datetime.fromtimestamp(epoch_s, UTC).isoformat(timespec="milliseconds")


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


@dataclass(frozen=True)
class TelemetryReport:
    """One flight's telemetry, as validated by the API layer."""

    measurements: tuple[Measurement, ...]
    delivered: bool
    energy_used_j: float

    def sha256(self) -> str:
        """The hash of everything the report says, to tell a resent body from another."""
        body = [[[m.leg, m.index, m.edge, m.energy_j] for m in self.measurements],
                self.delivered, self.energy_used_j]
        return hashlib.sha256(json.dumps(body).encode()).hexdigest()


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


@dataclass
class _Counters:
    deliveries: int = 0
    accepted: int = 0
    reported: int = 0
    successes: int = 0
    delivered: int = 0
    measurements: int = 0
    aborted: int = 0


@dataclass
class ServiceState:
    """The live service: world, log, belief, strategy and the locks between them."""

    settings: ServiceSettings
    world: World = field(init=False)
    store: LogStore = field(init=False)
    belief: Belief = field(init=False)

    def __post_init__(self) -> None:
        s = self.settings
        strategy = make_strategy(s.strategy)
        if strategy.needs_truth:
            raise ParameterError(
                f"strategy {s.strategy!r} needs the true energies, which a real base does not "
                "have; choose shortest-path, frontier or random")
        self.strategy = strategy
        self.map_world = load_world(s.map_spec, engine=s.engine)  # rooted at the map's base
        node = self.map_world.graph.base if s.base_node is None else s.base_node
        if not 0 <= node < self.map_world.graph.n_nodes:
            raise ParameterError(f"base_node {node} is not a node of {self.map_world.spec} "
                                 f"(node ids are 0..{self.map_world.graph.n_nodes - 1})")
        self.world = rooted(self.map_world, node)  # this base's trips start at node
        self.graph = self.world.graph
        self.base_name = s.base or DEFAULT_BASE
        self.budget_j = float(s.budget_j) if s.budget_j is not None else self.world.budget_j
        self.budget_source = "option" if s.budget_j is not None else "demo"
        self.params = StrategyParams(phi=s.phi, alpha=s.alpha, beta=s.beta)
        if s.db_url is None:
            self.db_path = s.resolved_db()
            check_db_location(self.db_path, s.map_spec)
            check_log_path(self.db_path)
            log = LogUrl("sqlite", path=self.db_path)
        else:
            log = log_url(s.db_url)
        self.prior_kwargs = _prior_kwargs(self.world)
        # The least and the most energy a flight can plausibly use on each edge; a report
        # outside is refused (issue 8: 1e300 J poisoned the belief; issue 24: 0 J did).
        self.min_edge_energy_j, self.max_edge_energy_j = edge_bounds(self.world,
                                                                     s.max_energy_factor)
        self.clock = time.time  # seconds since the epoch; tests replace it
        self.store = open_store(log, base=self.base_name)
        self.db_path = s.log_anchor()  # SQLite: the log; the token goes beside it
        self.follower: Follower | None = None
        try:
            self._open()
        except BaseException:
            self.close()
            raise

    def _open(self) -> None:
        s = self.settings
        self.store.ensure_meta({
            "map": self.world.spec, "fingerprint": self.world.fingerprint,
            "seed": str(s.seed), "strategy": s.strategy, "belief": s.belief,
            "phi": repr(s.phi), "alpha": repr(s.alpha), "beta": repr(s.beta),
            "budget_j": repr(self.budget_j), "graph": graph_digest(self.map_world.graph),
        })
        self.store.register_base(self.base_name, self.graph.base)
        self.belief = make_belief(s.belief, self.graph, prior_rng(s.seed), **self.prior_kwargs)
        self.write_lock = threading.Lock()
        self.belief_lock = threading.Lock()
        self._kernel = TreeKernel(self.graph, engine=self.world.engine)  # the writer's own kernel
        self._coverage = CoverageReader(self.world, self.belief, self.belief_lock,
                                        self.budget_j)
        view = cast(Belief, LockedBelief(self.belief, self.belief_lock))
        self.ctx = PlanningContext(self.graph, self._kernel, view, self.budget_j, self.params)
        self.quarantine = QuarantineBoard()
        self.applied_seq = 0  # the last report applied (commit order, telemetry.seq)
        self.applied_actions = 0  # the quarantine actions applied
        self._apply(list(self.store.reports_after(0)), self.store.actions_after(0))
        self._quarantine_doc = self.quarantine.snapshot()
        c = self.store.counts()
        self._counters = _Counters(c.deliveries, c.accepted, c.reported, c.successes,
                                   c.delivered, c.measurements, c.aborted)
        self.replayed_reports = c.reported
        self._readers: dict[int, CoverageReader] = {self.graph.base: self._coverage}
        # deliveries in flight (docs/fleet.md)
        self.fleet = board_from_log(self.graph.base, self.store.in_flight(),
                                    clock=lambda: self.clock())
        self._publish()
        self.store.heartbeat(self.applied_seq)
        if self.store.shared:  # other bases commit too: follow them (replication.py)
            self.follower = Follower(self)
            self.follower.start()

    def close(self) -> None:
        """Stop following the log, then close it."""
        if self.follower is not None:
            self.follower.stop()
        self.store.close()

    # --- the reports of every base, in commit order (replication.py) ---------------------

    def _apply(self, reports: list[LoggedReport], actions: list[Action]) -> None:
        """Apply committed reports and actions in commit order (under the write lock).

        Each report is judged as the base that took it judged it (same belief, same
        board, same order: :func:`~dronerange.service.quarantine.replay`); an aborted
        flight's empty report only lands its drone.
        """
        if not reports and not actions:
            return
        flown = [r for r in reports if r.outbound or r.back]
        with self.belief_lock:
            for _ in replay(self.belief, self.quarantine, flown, actions):
                pass
            if reports:
                self.applied_seq = reports[-1].seq
            self.applied_actions += len(actions)
        self._quarantine_doc = self.quarantine.snapshot()
        fleet: FleetBoard | None = getattr(self, "fleet", None)  # none yet on start
        if fleet is not None:
            for r in reports:
                fleet.land(r.delivery_id)

    def _apply_committed(self) -> None:
        """Apply what other processes committed since (reports first, then actions)."""
        if not self.store.shared:
            return  # this process is the log's only writer: nothing is ever missed
        reports = list(self.store.reports_after(self.applied_seq))
        self._apply(reports, self.store.actions_after(self.applied_actions))

    def catch_up(self) -> int:
        """Apply every report committed so far; return the last ``seq`` applied."""
        with self.writing():
            self._apply_committed()
            return self.applied_seq

    @contextmanager
    def writing(self) -> Iterator[None]:
        """Hold the writer lock, or answer 503 when it is not free within the write timeout.

        A write stuck on a stalled disk holds the lock; the others give up after
        ``--write-timeout`` seconds instead of taking every worker thread.
        """
        timeout = self.settings.write_timeout_s
        if not self.write_lock.acquire(timeout=timeout):
            raise StorageError(f"the log has not accepted a write for {timeout:g} s (a stalled "
                               "disk?); nothing was recorded, retry later")
        try:
            yield
        finally:
            self.write_lock.release()

    # --- decisions ---------------------------------------------------------------

    def check_destination(self, destination: int) -> None:
        """Raise :class:`ServiceError` unless ``destination`` is a node other than the base."""
        n = self.graph.n_nodes
        if not 0 <= destination < n:
            raise ServiceError(f"destination {destination} is not a node of this map "
                               f"(node ids are 0..{n - 1})")
        if destination == self.graph.base:
            raise ServiceError(f"destination {destination} is the base; choose another node")

    def request_delivery(self, destination: int, config: Configuration,
                         drone_id: int | None = None) -> dict[str, Any]:
        """Decide a request, commit the delivery (and its trip), return the answer.

        ``drone_id`` names the drone that flies it (a fleet): one delivery in flight
        per drone, and the strategy sees the other deliveries in flight.
        """
        self.check_destination(destination)
        if self.world.drone is not None:  # DroneProfileError: 422, nothing stored
            self.world.drone.check_payload(config.payload_kg)
        if drone_id is not None and drone_id < 0:
            raise ServiceError(f"drone_id must be >= 0, got {drone_id}")
        with self.writing():
            self._apply_committed()  # a decision uses every report committed before it
            self.fleet.check_free(drone_id)
            self.ctx.in_flight = self.fleet.trips()
            # The budget left for the edges after take-off and landing (0 J under paper).
            self.ctx.budget_j = self.budget_j - self.world.trip_fixed_j(config)
            delivery_id = self.store.allocate_delivery_id()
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
            if drone_id is not None:
                answer["drone_id"] = drone_id
            if trip is not None and decision.accepted:
                planned = planned_seconds(self.world, config,
                                          (*trip.outbound_edges, *trip.return_edges))
                allowed = planned * (1 + self.settings.flight_margin) + self.settings.flight_grace_s
                answer["planned_duration_s"] = planned
                answer["deadline"] = _iso(self.clock() + allowed)
            row = DeliveryRow(delivery_id, destination, config.payload_kg, config.wind_speed,
                              config.wind_direction_deg, decision.accepted,
                              () if trip is None else trip.outbound_edges,
                              () if trip is None else trip.return_edges, answer)
            self.store.insert_delivery(row, _now())
            if decision.accepted:
                self.fleet.depart(Flight.of(row))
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
        if len(ms) != len(expected):  # 409: the report conflicts with the stored trip
            raise ConflictError(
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
                raise ConflictError(
                    f"measurements[{i}] is (leg={m.leg}, index={m.index}, edge={m.edge}) but "
                    f"the trip's edge number {i} is (leg={leg}, index={index}, edge={edge}); "
                    "send one measurement per edge of the trip, in trip order")
            bound = float(self.max_edge_energy_j[m.edge])
            floor = float(self.min_edge_energy_j[m.edge])
            if m.energy_j < floor:
                raise ServiceError(
                    f"measurements[{i}].energy_j = {m.energy_j} J is less than edge {m.edge} "
                    f"can take: the physics' least energy for it (no payload, the most "
                    f"favourable wind) / {self.settings.max_energy_factor:g}, {floor:.6g} J")
            if m.energy_j > bound:
                raise ServiceError(
                    f"measurements[{i}].energy_j = {m.energy_j} J is more than edge {m.edge} "
                    f"can take: {self.settings.max_energy_factor:g} x the prior's upper "
                    f"bound, {bound:.6g} J; send joules per edge (or start the server with a "
                    "larger --max-energy-factor)")
        total = math.fsum(m.energy_j for m in ms)
        used = report.energy_used_j
        if not (math.isfinite(used) and used >= 0):
            raise ServiceError(f"energy_used_j must be a finite number >= 0, got {used}")
        if not math.isclose(used, total, rel_tol=ENERGY_RTOL, abs_tol=1e-9):
            raise ServiceError(f"energy_used_j = {used} J is not the sum of the measurements "
                               f"({total} J, to {ENERGY_RTOL} relative)")
        return [m for m in ms if m.leg == "outbound"], [m for m in ms if m.leg == "return"]

    def _open_delivery(self, delivery_id: int) -> DeliveryRow:
        delivery = self.store.delivery(delivery_id, writer=True)
        if delivery is None:
            raise NotFoundError(f"no delivery {delivery_id}")
        if not delivery.accepted:
            raise ConflictError(f"delivery {delivery_id} was rejected; it has no trip and "
                                "takes no telemetry")
        return delivery

    def report(self, delivery_id: int, report: TelemetryReport) -> dict[str, Any]:
        """Validate, commit, then learn from one flight (or hold it); idempotent per delivery."""
        with self.writing():
            delivery = self._open_delivery(delivery_id)
            digest = report.sha256()
            existing = self.store.telemetry(delivery_id, writer=True)
            if existing is not None:
                return self._resent(delivery_id, digest, existing.body_sha256, existing.answer)
            try:
                outbound, back = self._validate(delivery, report)
            except ServiceError as exc:  # the same status, with how to end the flight
                raise type(exc)(f"{exc}. The flight stays in the air until a valid report or "
                                f"POST /deliveries/{delivery_id}/abort ends it") from None
            config = Configuration(delivery.payload_kg, delivery.wind_speed,
                                   delivery.wind_direction_deg)
            drone = delivery.answer.get("drone_id")
            # The verdict depends on the belief: judged on every report before this one,
            # with no other base committing meanwhile (store.hold, replication.py).
            with self.store.hold():
                self._apply_committed()
                if self.store.shared:  # another base may have taken this report since
                    again = self.store.telemetry(delivery_id, writer=True)
                    if again is not None:
                        return self._resent(delivery_id, digest, again.body_sha256,
                                            again.answer)
                with self.belief_lock:
                    z = residual_z(self.belief, config, outbound, back)
                verdict = self.quarantine.judge(drone, z)
                fixed_j = self.world.trip_fixed_j(config)
                success = bool(within_budget(report.energy_used_j + fixed_j, self.budget_j))
                answer = {
                    "delivery_id": delivery_id, "success": success,
                    "delivered": report.delivered,
                    "energy_used_j": report.energy_used_j, "budget_j": self.budget_j,
                    "predicted_energy_j": delivery.answer.get("predicted_energy_j"),
                    "measurements": len(report.measurements),
                    "residual_z": _finite_or_none(z), "held": verdict.held,
                    "held_reason": verdict.reason,
                }
                seq = self.store.insert_telemetry(
                    delivery_id, received_at=_now(), body_sha256=digest,
                    delivered=report.delivered, energy_used_j=report.energy_used_j,
                    success=success, answer=answer, measurements=list(report.measurements))
            changed = self.quarantine.record(
                LoggedReport(seq, delivery_id, drone, config, outbound, back), verdict)
            if verdict.held or changed:
                self._quarantine_doc = self.quarantine.snapshot()
            with self.belief_lock:
                if not verdict.held:
                    apply_report(self.belief, config, outbound, back)
                self.applied_seq = seq
            self.fleet.land(delivery_id)
            c = self._counters
            c.reported += 1
            c.successes += int(success)
            c.delivered += int(report.delivered)
            c.measurements += len(report.measurements)
            self._publish()
        return answer

    @staticmethod
    def _resent(delivery_id: int, digest: str, logged: str, answer: dict[str, Any]
                ) -> dict[str, Any]:
        """The answer to a report for a delivery that has one: the same, or a 409."""
        if logged == digest:
            return answer
        if answer.get("aborted"):
            raise ConflictError(f"delivery {delivery_id} was aborted; its flight has "
                                "ended and takes no telemetry")
        raise ConflictError(f"delivery {delivery_id} already has a different "
                            "telemetry report; a report is final")

    def abort(self, delivery_id: int) -> dict[str, Any]:
        """End a flight without telemetry: the drone is free, the belief learns nothing.

        Committed like a report (an empty one), so a restart keeps the flight ended;
        aborting again gives the same answer.
        """
        with self.writing():
            delivery = self._open_delivery(delivery_id)
            existing = self.store.telemetry(delivery_id, writer=True)
            if existing is not None:
                if existing.answer.get("aborted"):
                    return existing.answer
                raise ConflictError(f"delivery {delivery_id} already has its telemetry; its "
                                    "flight has ended")
            answer = {"delivery_id": delivery_id, "aborted": True, "success": False,
                      "delivered": False, "energy_used_j": 0.0, "budget_j": self.budget_j,
                      "predicted_energy_j": delivery.answer.get("predicted_energy_j"),
                      "measurements": 0}
            with self.store.hold():  # its seq follows every report applied here
                self._apply_committed()
                seq = self.store.insert_telemetry(
                    delivery_id, received_at=_now(), body_sha256=ABORTED, delivered=False,
                    energy_used_j=0.0, success=False, answer=answer, measurements=[])
            with self.belief_lock:
                self.applied_seq = seq
            self.fleet.land(delivery_id)
            self._counters.aborted += 1
            self._publish()
        return answer

    def settle_quarantine(self, drone_id: int | None, action: str) -> dict[str, Any]:
        """Release (learn) or discard a drone's held reports and end its quarantine."""
        if action not in ACTIONS:
            raise ServiceError(f"action must be one of {', '.join(ACTIONS)}, got {action!r}")
        with self.writing():
            with self.store.hold() as head:  # taken after report `head`, on every base
                self._apply_committed()
                if not self.quarantine.has_held(drone_id):
                    raise NotFoundError(f"drone {drone_id} is not quarantined and holds no "
                                        "reports")
                self.store.insert_action(Action(head, drone_id, action), _now())
            held = self.quarantine.settle(drone_id, action)
            with self.belief_lock:
                for r in held:
                    apply_report(self.belief, r.config, r.outbound, r.back)
                self.applied_actions += 1
            self._quarantine_doc = self.quarantine.snapshot()
        return {"drone_id": drone_id, "action": action, "learned": len(held)}

    def quarantined(self) -> dict[str, Any]:
        """The drones quarantined or holding reports, as ``GET /quarantine`` answers."""
        return self._quarantine_doc  # replaced, never mutated, under the write lock

    # --- reads ----------------------------------------------------------------------

    def _publish(self) -> None:
        self._stats = self._stats_of(self._counters)

    @staticmethod
    def _stats_of(c: _Counters | Counts) -> dict[str, Any]:
        acceptance = c.accepted / c.deliveries if c.deliveries else 0.0
        success = c.successes / c.reported if c.reported else 0.0
        return {
            "deliveries": c.deliveries, "accepted": c.accepted, "reported": c.reported,
            "measurements": c.measurements, "acceptance_rate": acceptance,
            "success_rate": success, "delivery_rate": acceptance * success,
            "parcels_delivered": c.delivered, "aborted": c.aborted,
        }

    def stats(self) -> dict[str, Any]:
        """Counts of deliveries, acceptances and reports, as ``GET /stats`` answers.

        A shared log counts every base's deliveries, so it is read from the log.
        """
        if self.store.shared:
            return self._stats_of(self.store.counts())
        return self._stats  # replaced, never mutated, under the write lock

    def delivery(self, delivery_id: int) -> dict[str, Any]:
        """One delivery's answer; an unknown id raises :class:`NotFoundError`."""
        row = self.store.delivery(delivery_id)
        if row is None:
            raise NotFoundError(f"no delivery {delivery_id}")
        tel = self.store.telemetry(delivery_id)
        return {**row.answer, "telemetry": None if tel is None else tel.answer}

    def recent(self, limit: int) -> list[dict[str, Any]]:
        """The last ``limit`` deliveries with their telemetry answers, newest first."""
        return [{**d.answer, "telemetry": None if t is None else t.answer}
                for d, t in self.store.recent(limit)]

    def reader_kernel(self) -> TreeKernel:
        """The calling reader thread's own tree kernel."""
        return self._coverage.kernel()

    def coverage(self, config: Configuration, phi: float | None = None,
                 base: str | None = None) -> dict[str, Any]:
        """Each node's success probability (alpha = 0), ``D^t`` and its frontier set.

        ``base`` names another base of the log: its coverage on this base's belief
        (the same belief once both have applied the same reports).
        """
        reader = self._coverage if base in (None, self.base_name) else self._reader_for(base)
        doc = reader.coverage(config, self.params.phi if phi is None else phi)
        return doc if base is None else {**doc, "base_name": base}

    def _reader_for(self, name: str) -> CoverageReader:
        node = next((b.node for b in self.store.bases() if b.name == name), None)
        if node is None:
            raise NotFoundError(f"no base {name!r} serves this log; GET /bases lists them")
        with self.belief_lock:
            reader = self._readers.get(node)
            if reader is None:
                reader = CoverageReader(rooted(self.map_world, node), self.belief,
                                        self.belief_lock, self.budget_j)
                self._readers[node] = reader
        return reader

    def digest(self) -> dict[str, Any]:
        """The belief's name, measurement count, content digest and the last report applied.

        Bases (or restarts) that have applied the same reports, ``seq`` 1 to ``seq``,
        have equal digests.
        """
        with self.belief_lock:
            return {"belief": self.belief.name, "measurements": self.belief.n_measurements,
                    "digest": belief_digest(self.belief), "seq": self.applied_seq}
