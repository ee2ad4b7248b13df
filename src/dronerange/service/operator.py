"""The operator's map: what the page at ``/`` needs beyond ``/map`` and ``/coverage``.

``GET /view`` gives the page its header label (the spec as the operator typed it), the
legend's categories and colours (those of ``dronerange map`` pictures, colour-blind safe)
and whether nodes carry longitude/latitude. ``GET /history`` replays the log into a fresh
belief (the same prior the service starts from, the same quarantine rule) and returns a
snapshot of the learned area every ``every`` reports, for the page's time slider; the
last snapshot is the live belief's coverage, bit for bit.

A history never slows the fleet's writes: it reads the log from its own read snapshot
(SQLite WAL) without the writer's lock, answers are cached by the log's version (the
last report's seq and the number of operator actions), at most
:data:`HISTORY_WORKERS` are computed at once, and each client may start
:data:`HISTORY_BURST` computations, then one every :data:`HISTORY_REFILL_S` seconds
(429 with ``Retry-After`` beyond).
"""

from __future__ import annotations

import math
import threading
import time
from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, Query, Security
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from starlette.requests import Request

from dronerange.belief import bucket_of, make_belief
from dronerange.configuration import Configuration
from dronerange.errors import ParameterError, ThrottledError
from dronerange.evaluation import frontier_set
from dronerange.mapview import COLOURS
from dronerange.planning import TreeKernel, probabilistic_reachable, success_probability
from dronerange.service import answers
from dronerange.service.answers import typed
from dronerange.service.quarantine import QuarantineBoard, replay
from dronerange.service.schemas import (
    INVALID,
    THROTTLED,
    PayloadQuery,
    PhiQuery,
    WindDirectionQuery,
    WindSpeedQuery,
    responses,
)
from dronerange.service.state import ServiceState, prior_rng
from dronerange.strategies import StrategyParams

MAX_FRAMES = 200
DEFAULT_FRAMES = 50
CACHE_SIZE = 16
HISTORY_WORKERS = 1
HISTORY_BURST = 10
HISTORY_REFILL_S = 1.0

router = APIRouter()
Auth = Annotated[HTTPAuthorizationCredentials | None,
                 Security(HTTPBearer(auto_error=False, description="the service token"))]

LEGEND = (
    ("reachable", "learned reachable (P ≥ φ)", COLOURS["reachable"]),
    ("unreachable", "not (yet) reachable", COLOURS["unreachable"]),
    ("frontier", "frontier set", COLOURS["frontier"]),
    ("base", "base", COLOURS["base"]),
    ("street", "street", COLOURS["edge"]),
    ("reachable_street", "street inside the reachable area", COLOURS["reachable_edge"]),
    ("trip_ok", "recent trip (success)", COLOURS["base"]),
    ("trip_fail", "recent trip (over budget)", COLOURS["overreach"]),
)


def _state(request: Request) -> ServiceState:
    state: ServiceState = request.app.state.service
    return state


@router.get("/view", **typed(answers.View))
def view(request: Request, _auth: Auth = None) -> dict[str, Any]:
    """The page's label, legend (categories and colours) and coordinate frame."""
    state = _state(request)
    g = state.graph
    return {
        "label": state.settings.map_spec, "map": state.world.spec,
        "lonlat": g.crs is not None,
        "legend": [{"key": key, "label": label, "colour": colour}
                   for key, label, colour in LEGEND],
        "max_frames": MAX_FRAMES,
    }


class RateLimit:
    """A token bucket per client: ``burst`` tokens, one more every ``refill_s`` seconds."""

    def __init__(self, burst: int, refill_s: float, *, clients: int = 4096) -> None:
        self.burst, self.refill_s, self.clients = burst, refill_s, clients
        self._lock = threading.Lock()
        self._buckets: dict[str, tuple[float, float]] = {}

    def take(self, client: str, now: float) -> float:
        """Take a token for ``client``: 0 if granted, else the seconds until one is."""
        with self._lock:
            tokens, at = self._buckets.get(client, (float(self.burst), now))
            tokens = min(float(self.burst), tokens + (now - at) / self.refill_s)
            if tokens < 1:
                self._buckets[client] = (tokens, now)
                return (1 - tokens) * self.refill_s
            if len(self._buckets) >= self.clients and client not in self._buckets:
                self._buckets.clear()  # many clients at once: forget, never grow unbounded
            self._buckets[client] = (tokens - 1, now)
            return 0.0


def _limits(request: Request) -> tuple[RateLimit, threading.BoundedSemaphore]:
    app_state = request.app.state
    if not hasattr(app_state, "history_limits"):
        app_state.history_limits = (RateLimit(HISTORY_BURST, HISTORY_REFILL_S),
                                    threading.BoundedSemaphore(HISTORY_WORKERS))
    limits: tuple[RateLimit, threading.BoundedSemaphore] = app_state.history_limits
    return limits


def _throttled(retry_s: float, why: str) -> ThrottledError:
    seconds = max(1, math.ceil(retry_s))
    return ThrottledError(f"{why}; retry in {seconds} s", retry_after_s=seconds)


def _frame(state: ServiceState, kernel: TreeKernel, belief: Any, config: Configuration,
           phi: float, budget_j: float, reports: int, measurements: int) -> dict[str, Any]:
    lm, lv = belief.moments_for(config)
    em, ev = belief.moments_for(config.empty())
    out = kernel.tree(lm, lv, outbound=True)
    back = kernel.tree(em, ev, outbound=False)
    p = success_probability(out.dist + back.dist, out.variance + back.variance, budget_j)
    learned = probabilistic_reachable(out, back, budget_j, phi)
    return {"reports": reports, "measurements": measurements,
            "probability": [float(v) for v in p],
            "reachable": [int(v) for v in np.flatnonzero(learned)],
            "frontier": [int(v) for v in np.flatnonzero(frontier_set(state.world, learned))]}


@router.get("/history", responses=responses(INVALID, THROTTLED), **typed(answers.History))
def history(request: Request,
            payload_kg: PayloadQuery = 0.0,
            wind_speed: WindSpeedQuery = 0.0,
            wind_direction_deg: WindDirectionQuery = 0.0,
            phi: PhiQuery = None,
            every: Annotated[int | None, Query(ge=1, le=10**9)] = None,
            _auth: Auth = None) -> dict[str, Any]:
    """The learned area after 0, N, 2N, ... reports and now, replayed from the log.

    ``every`` defaults to a step giving about 50 snapshots; a step giving more than
    200 is refused (422) with the smallest step that fits.
    """
    state = _state(request)
    config = Configuration(payload_kg, wind_speed, wind_direction_deg)
    phi = state.params.phi if phi is None else phi
    StrategyParams(phi=phi)
    # The edges get the budget left after take-off and landing (all of it under paper),
    # as /coverage computes it, so the last snapshot is the live coverage.
    budget_j = state.budget_j - state.world.trip_fixed_j(config)
    place = (bucket_of(config), bucket_of(config.empty()), phi, budget_j, every)
    cache = _cache(request)
    doc = cache.get((state.store.log_version(), *place))
    if doc is None:
        limit, workers = _limits(request)
        wait = limit.take(request.client.host if request.client else "", time.monotonic())
        if wait > 0:
            raise _throttled(wait, "too many /history computations from this client")
        if not workers.acquire(blocking=False):
            raise _throttled(1.0, "another /history is being computed")
        try:
            version, reports, actions = state.store.read_log()
            doc = _snapshots(state, config, phi, budget_j, every, reports, actions)
        finally:
            workers.release()
        if len(cache) >= CACHE_SIZE:
            cache.clear()
        cache[(version, *place)] = doc  # the same log, buckets and step: the same snapshots
    return {**doc, "payload_kg": config.payload_kg, "wind_speed": config.wind_speed,
            "wind_direction_deg": config.wind_direction_deg}


def _snapshots(state: ServiceState, config: Configuration, phi: float,
               budget_j: float, every: int | None, reports: list[Any],
               actions: list[Any]) -> dict[str, Any]:
    """Replay ``reports`` (and the operator's ``actions``) into the service's own prior."""
    if every is None:
        every = max(1, math.ceil(len(reports) / DEFAULT_FRAMES))
    frames_wanted = 1 + math.ceil(len(reports) / every)
    if frames_wanted > MAX_FRAMES:
        smallest = math.ceil(len(reports) / (MAX_FRAMES - 1))
        raise ParameterError(f"every={every} gives {frames_wanted} snapshots of "
                             f"{len(reports)} reports; at most {MAX_FRAMES}: use every >= "
                             f"{smallest}")
    belief = make_belief(state.settings.belief, state.graph, prior_rng(state.settings.seed),
                         **state.prior_kwargs)
    kernel = TreeKernel(state.graph)  # this request's own: kernels are not thread-safe
    measurements = 0
    frames = [_frame(state, kernel, belief, config, phi, budget_j, 0, 0)]
    n = len(reports)
    for i, (report, _) in enumerate(replay(belief, QuarantineBoard(), reports, actions),
                                    start=1):
        measurements += len(report.outbound) + len(report.back)
        if i % every == 0 and i < n:
            frames.append(_frame(state, kernel, belief, config, phi, budget_j, i,
                                 measurements))
    if n:  # after the actions taken since the last report, as the live belief
        frames.append(_frame(state, kernel, belief, config, phi, budget_j, n, measurements))
    return {"phi": phi, "every": every, "reports": n, "base": state.graph.base,
            "frames": frames}


def _cache(request: Request) -> dict[tuple[Any, ...], dict[str, Any]]:
    """Snapshots already computed, per app (a report changes the key: no invalidation)."""
    app_state = request.app.state
    if not hasattr(app_state, "history_cache"):
        app_state.history_cache = {}
    cache: dict[tuple[Any, ...], dict[str, Any]] = app_state.history_cache
    return cache
