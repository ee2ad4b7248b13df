"""Telemetry the belief may trust: per-edge bounds, residuals per drone, and quarantine.

A faulty drone (or a forged one) must not poison the belief. Three lines of defence,
all deterministic so that a replay of the log rebuilds the same belief:

1. **Bounds per edge.** A measured edge energy must lie in ``[floor, ceiling]``. The
   ceiling is ``K`` times the prior's upper bound for the edge; the floor is the least
   energy the physics allows on the edge (no payload, the most favourable wind felt in
   full, over a sweep of speeds and directions) divided by ``K`` (``K`` is
   ``--max-energy-factor``, 4 by default). Outside them the report is refused (422).
2. **Residuals.** Every report in bounds is scored against the belief's prediction of
   its trip before it is learned, on a log scale (energies are positive and errors are
   relative): ``z = ln(E / M) / sqrt(ln(1 + V / M^2) + tau^2)``, where ``E`` is the
   trip's reported joules and ``M``, ``V`` the belief's summed means and variances of its
   edges (the outbound leg loaded, the return leg empty). ``tau`` =
   :data:`RELATIVE_SLACK` stands for what the belief cannot know (the spread of energies
   within a bucket, flight noise), so edges the belief knows exactly (variance 0) do not
   make honest noise look extreme. A report with ``|z| > Z_MAX`` is *extreme*: it is held
   out of the belief. (Measured on 200-node maps under the paper and liu physics:
   honest reports stay within ``|z| < 2``; every report at the floor or at the ceiling
   has ``|z| > 5``.)
3. **Quarantine.** A drone with :data:`QUARANTINE_AFTER` extreme reports among its last
   :data:`WINDOW` is quarantined: every later report of it is held too, extreme or not.
   Reports are still committed (acknowledged means durable); held ones are listed at
   ``GET /quarantine``. An authenticated ``POST /quarantine/release`` learns a drone's
   held reports (in log order) and ends its quarantine; ``POST /quarantine/discard``
   drops them for good and ends it. Both are logged, and a replay applies them at the
   same point of the log.

Requests without a ``drone_id`` count as one drone (``null``).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Annotated, Any, NamedTuple, Protocol

import numpy as np
from fastapi import APIRouter, Security
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from pydantic import BaseModel, ConfigDict
from starlette.requests import Request

from dronerange import constants as k
from dronerange.belief import Belief
from dronerange.configuration import Configuration
from dronerange.maps import World
from dronerange.service import answers
from dronerange.service.answers import typed
from dronerange.service.schemas import INVALID, NOT_HELD, UNAVAILABLE, StrictId, responses
from dronerange.service.store import Action, LoggedReport, Measurement


class QuarantineHost(Protocol):
    """What the endpoints ask of the service state (``ServiceState`` is one)."""

    def quarantined(self) -> dict[str, Any]:
        """The rule and the drones quarantined or holding reports."""

    def settle_quarantine(self, drone_id: int | None, action: str) -> dict[str, Any]:
        """Release (learn) or discard a drone's held reports and end its quarantine."""

Z_MAX = 4.0
RELATIVE_SLACK = 0.25
WINDOW = 10
QUARANTINE_AFTER = 3
FLOOR_SPEEDS = 9  # wind speeds swept from calm to the maximum for the floor
FLOOR_DIRECTIONS = 72  # every 5 degrees
ACTIONS = ("release", "discard")


def edge_bounds(world: World, factor: float) -> tuple[np.ndarray, np.ndarray]:
    """Per edge: the least and the most joules a report may claim (``factor`` = ``K``)."""
    k_j_per_m = float(world.physics.prior_k_j_per_m)
    length = np.asarray(world.graph.length_m, dtype=np.float64)
    ceiling = factor * k.PRIOR_RATIO_RANGE[1] * k_j_per_m * length
    floor = np.full(world.graph.n_edges, np.inf)
    calm = np.zeros(world.graph.n_edges)  # the felt wind in full: no shelter assumed
    for speed in np.linspace(0.0, k.WIND_SPEED_MAX, FLOOR_SPEEDS):
        directions = [0.0] if speed == 0 else np.arange(FLOOR_DIRECTIONS) * (
            360.0 / FLOOR_DIRECTIONS)
        for direction in directions:
            config = Configuration(0.0, float(speed), float(direction))
            np.minimum(floor, world.physics.edge_energy(world.graph, calm, config), out=floor)
    floor /= factor
    return np.minimum(floor, ceiling), ceiling


def residual_z(belief: Belief, config: Configuration, outbound: list[Measurement],
                back: list[Measurement]) -> float:
    """The report's standardised log residual against the belief's prediction (module doc)."""
    total = predicted = var = 0.0
    for legs, cfg in ((outbound, config), (back, config.empty())):
        if not legs:
            continue
        mu, v = belief.moments_for(cfg)
        edges = np.fromiter((m.edge for m in legs), dtype=np.int64, count=len(legs))
        total += math.fsum(m.energy_j for m in legs)
        predicted += float(mu[edges].sum())
        var += float(v[edges].sum())
    if predicted <= 0:
        return 0.0
    if total <= 0:
        return -math.inf
    scale = math.sqrt(math.log1p(var / predicted**2) + RELATIVE_SLACK**2)
    return math.log(total / predicted) / scale


def apply_report(belief: Belief, config: Configuration, outbound: list[Measurement],
                 back: list[Measurement]) -> None:
    """Learn from one flight: the outbound leg loaded, the return leg empty."""
    belief.update(config, [m.edge for m in outbound], [m.energy_j for m in outbound])
    belief.update(config.empty(), [m.edge for m in back], [m.energy_j for m in back])


@dataclass
class _Drone:
    recent: deque[bool] = field(default_factory=lambda: deque(maxlen=WINDOW))
    quarantined: bool = False
    since_seq: int | None = None
    held: list[tuple[LoggedReport, float, str]] = field(default_factory=list)
    reports: int = 0
    extreme: int = 0


class Verdict(NamedTuple):
    """What happens to one report: learned, or held and why."""

    z: float
    extreme: bool
    held: bool
    reason: str | None


class QuarantineBoard:
    """Each drone's recent residuals, its quarantine and its held reports.

    Not thread-safe: the service changes it under its writer lock.
    """

    def __init__(self) -> None:
        self._drones: dict[int | None, _Drone] = {}

    def _drone(self, drone_id: int | None) -> _Drone:
        return self._drones.setdefault(drone_id, _Drone())

    def judge(self, drone_id: int | None, z: float) -> Verdict:
        """The verdict on a report of ``drone_id`` with residual ``z`` (changes nothing)."""
        d = self._drones.get(drone_id) or _Drone()
        extreme = not math.isfinite(z) or abs(z) > Z_MAX
        if d.quarantined:
            return Verdict(z, extreme, True, "the drone is quarantined")
        if extreme:
            return Verdict(z, True, True, f"|z| = {abs(z):.3g} > {Z_MAX:g}: extreme against "
                                          "the belief's prediction")
        return Verdict(z, False, False, None)

    def record(self, report: LoggedReport, verdict: Verdict) -> bool:
        """Note a committed report's verdict; whether the drone has just been quarantined."""
        d = self._drone(report.drone_id)
        d.reports += 1
        d.extreme += int(verdict.extreme)
        d.recent.append(verdict.extreme)
        if verdict.held:
            d.held.append((report, verdict.z, str(verdict.reason)))
        if not d.quarantined and sum(d.recent) >= QUARANTINE_AFTER:
            d.quarantined = True
            d.since_seq = report.seq
            return True
        return False

    def settle(self, drone_id: int | None, action: str) -> list[LoggedReport]:
        """End a drone's quarantine; its held reports to learn (``release``) or none."""
        d = self._drones.get(drone_id)
        held = [] if d is None else [r for r, _, _ in d.held]
        if d is not None:
            self._drones[drone_id] = _Drone(reports=d.reports, extreme=d.extreme)
        return held if action == "release" else []

    def has_held(self, drone_id: int | None) -> bool:
        """Whether ``drone_id`` is quarantined or has reports held."""
        d = self._drones.get(drone_id)
        return d is not None and (d.quarantined or bool(d.held))

    def is_quarantined(self, drone_id: int | None) -> bool:
        """Whether ``drone_id`` is quarantined now."""
        d = self._drones.get(drone_id)
        return d is not None and d.quarantined

    def snapshot(self) -> dict[str, Any]:
        """The drones quarantined or holding reports, as ``GET /quarantine`` answers."""
        drones = []
        for drone_id, d in sorted(self._drones.items(),
                                  key=lambda item: -1 if item[0] is None else item[0]):
            if not (d.quarantined or d.held):
                continue
            drones.append({
                "drone_id": drone_id, "quarantined": d.quarantined,
                "since_seq": d.since_seq, "reports": d.reports, "extreme_reports": d.extreme,
                "recent_extreme": int(sum(d.recent)),
                "held": [{"delivery_id": r.delivery_id, "seq": r.seq,
                          "z": z if math.isfinite(z) else None, "reason": reason}
                         for r, z, reason in d.held],
            })
        return {"rule": {"z_max": Z_MAX, "relative_slack": RELATIVE_SLACK, "window": WINDOW,
                         "quarantine_after": QUARANTINE_AFTER},
                "drones": drones}


def replay(belief: Belief, board: QuarantineBoard, reports: Iterable[LoggedReport],
           actions: Iterable[Action], *,
           released: Callable[[LoggedReport], None] | None = None
           ) -> Iterator[tuple[LoggedReport, Verdict]]:
    """Rebuild the belief and the board from the log, report by report.

    Each operator action is applied after the report it followed (``after_seq``), as
    it was live; yields every report with its verdict once it is learned or held.
    ``released`` is called with each held report an operator's release learns.
    """
    pending = deque(sorted(actions, key=lambda a: a.after_seq))

    def act(upto: float) -> None:
        while pending and pending[0].after_seq < upto:
            a = pending.popleft()
            for held in board.settle(a.drone_id, a.action):
                apply_report(belief, held.config, held.outbound, held.back)
                if released is not None:
                    released(held)

    for report in reports:
        act(report.seq)
        verdict = board.judge(report.drone_id,
                              residual_z(belief, report.config, report.outbound, report.back))
        board.record(report, verdict)
        if not verdict.held:
            apply_report(belief, report.config, report.outbound, report.back)
        yield report, verdict
    act(math.inf)


router = APIRouter()
Auth = Annotated[HTTPAuthorizationCredentials | None,
                 Security(HTTPBearer(auto_error=False, description="the service token"))]


class DroneRef(BaseModel):
    """The drone whose held reports to settle (``null``: requests without a drone id)."""

    model_config = ConfigDict(extra="forbid")
    drone_id: StrictId | None


@router.get("/quarantine", **typed(answers.Quarantine))
def quarantine(request: Request, _auth: Auth = None) -> dict[str, Any]:
    """The rule, and the drones quarantined or holding reports out of the belief."""
    state: QuarantineHost = request.app.state.service
    return state.quarantined()


@router.post("/quarantine/release", responses=responses(NOT_HELD, INVALID, UNAVAILABLE),
             **typed(answers.Settled))
def release(request: Request, body: DroneRef, _auth: Auth = None) -> dict[str, Any]:
    """Learn a drone's held reports, in log order, and end its quarantine."""
    state: QuarantineHost = request.app.state.service
    return state.settle_quarantine(body.drone_id, "release")


@router.post("/quarantine/discard", responses=responses(NOT_HELD, INVALID, UNAVAILABLE),
             **typed(answers.Settled))
def discard(request: Request, body: DroneRef, _auth: Auth = None) -> dict[str, Any]:
    """Drop a drone's held reports for good and end its quarantine."""
    state: QuarantineHost = request.app.state.service
    return state.settle_quarantine(body.drone_id, "discard")
