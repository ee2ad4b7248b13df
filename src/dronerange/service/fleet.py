"""The service's fleet: which deliveries are in flight, on which drones (``GET /fleet``).

A delivery is *in flight* from the moment it is accepted until its telemetry is
committed. A request may name the drone that will fly it (``drone_id``); a drone
flies one delivery at a time, so a second request for a drone still in the air
is a 409. Reports from different drones may arrive in any order; the log's
commit order (``telemetry.seq``) is the order the belief learned them in, and a
restart replays exactly that order. Strategies see the deliveries in flight as
``ctx.in_flight`` (Frontier then does not spend an expansion on an unknown edge
another drone is flying). The board is rebuilt from the log on start: accepted
deliveries without telemetry (docs/fleet.md).

Every flight ends. An accepted delivery carries its ``deadline``: its planned duration
(each edge flown against the strongest headwind, no shelter assumed) times
``1 + --flight-margin``, plus ``--flight-grace`` seconds. After it the flight is
``overdue`` on ``/fleet`` and the page; a valid report or ``POST
/deliveries/{id}/abort`` ends it and frees the drone.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import TYPE_CHECKING, Annotated, Any

from fastapi import APIRouter, Security
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from starlette.requests import Request

from dronerange.configuration import Configuration
from dronerange.errors import ConflictError
from dronerange.service.answers import Fleet, typed
from dronerange.strategies import InFlightTrip

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable

    from dronerange.maps import World
    from dronerange.service.store import DeliveryRow

router = APIRouter()
Auth = Annotated[HTTPAuthorizationCredentials | None,
                 Security(HTTPBearer(auto_error=False, description="the service token"))]


def planned_seconds(world: World, config: Configuration, edges: Sequence[int]) -> float:
    """The longest the trip's edges can take: each against the strongest headwind felt."""
    from dronerange.sim.clock import airspeed_of

    ground = airspeed_of(world) - config.wind_speed  # > 0: airspeed_of exceeds any wind
    return float(world.graph.length_m[list(edges)].sum() / ground)


@dataclass(frozen=True)
class Flight:
    """One delivery in flight."""

    delivery_id: int
    drone_id: int | None
    destination: int
    config: Configuration
    trip_kind: str | None
    outbound_edges: tuple[int, ...]
    return_edges: tuple[int, ...]
    deadline: str | None = None

    @classmethod
    def of(cls, row: DeliveryRow) -> Flight:
        """The flight of an accepted delivery row (its answer carries the drone)."""
        drone = row.answer.get("drone_id")
        return cls(row.id, None if drone is None else int(drone), row.destination,
                   Configuration(row.payload_kg, row.wind_speed, row.wind_direction_deg),
                   row.answer.get("trip_kind"), tuple(row.outbound_edges),
                   tuple(row.return_edges), row.answer.get("deadline"))

    def overdue(self, now_s: float) -> bool:
        """Whether the flight is past its deadline at ``now_s`` (seconds since the epoch)."""
        return (self.deadline is not None
                and datetime.fromisoformat(self.deadline).timestamp() < now_s)

    def as_dict(self, now_s: float) -> dict[str, Any]:
        """The flight as the JSON ``GET /fleet`` answers at ``now_s``."""
        return {"delivery_id": self.delivery_id, "drone_id": self.drone_id,
                "deadline": self.deadline, "overdue": self.overdue(now_s),
                "destination": self.destination, "payload_kg": self.config.payload_kg,
                "wind_speed": self.config.wind_speed,
                "wind_direction_deg": self.config.wind_direction_deg,
                "trip_kind": self.trip_kind, "outbound_edges": list(self.outbound_edges),
                "return_edges": list(self.return_edges)}


class FleetBoard:
    """The deliveries in flight, by id; every method is safe from any thread."""

    def __init__(self, base: int, flights: list[Flight] | None = None, *,
                 clock: Callable[[], float] = time.time) -> None:
        self.base = base
        self.clock = clock
        self._lock = threading.Lock()
        self._flights = {f.delivery_id: f for f in flights or []}

    def check_free(self, drone_id: int | None) -> None:
        """Raise a 409 when ``drone_id`` is still flying a delivery."""
        if drone_id is None:
            return
        with self._lock:
            busy = next((f for f in self._flights.values() if f.drone_id == drone_id), None)
        if busy is not None:
            raise ConflictError(f"drone {drone_id} is flying delivery {busy.delivery_id}; "
                                "post its telemetry, or end the flight with POST "
                                f"/deliveries/{busy.delivery_id}/abort, before asking for "
                                "another delivery")

    def depart(self, flight: Flight) -> None:
        """Put ``flight`` on the board (an accepted delivery)."""
        with self._lock:
            self._flights[flight.delivery_id] = flight

    def land(self, delivery_id: int) -> None:
        """Take delivery ``delivery_id`` off the board (its telemetry arrived)."""
        with self._lock:
            self._flights.pop(delivery_id, None)

    def trips(self) -> tuple[InFlightTrip, ...]:
        """The flights as a strategy sees them (no clock in the service: times are NaN)."""
        with self._lock:
            flights = sorted(self._flights.values(), key=lambda f: f.delivery_id)
        return tuple(InFlightTrip(drone=-1 if f.drone_id is None else f.drone_id,
                                  base=self.base, config=f.config,
                                  outbound_edges=f.outbound_edges,
                                  return_edges=f.return_edges, depart_s=math.nan,
                                  land_s=math.nan)
                     for f in flights)

    def snapshot(self) -> dict[str, Any]:
        """The flights in the air and the drones flying them, as ``GET /fleet`` answers."""
        with self._lock:
            flights = sorted(self._flights.values(), key=lambda f: f.delivery_id)
        drones = sorted({f.drone_id for f in flights if f.drone_id is not None})
        now = self.clock()
        docs = [f.as_dict(now) for f in flights]
        return {"in_flight": len(flights), "drones_in_flight": drones,
                "overdue": sum(d["overdue"] for d in docs), "flights": docs}


def board_from_log(base: int, in_flight: Iterable[DeliveryRow],
                   clock: Callable[[], float]) -> FleetBoard:
    """The board of a service just started, from the log's deliveries in flight.

    ``in_flight`` are the accepted deliveries without a report (``store.in_flight()``);
    ``clock`` is the service's (what "overdue" is measured against).
    """
    return FleetBoard(base, [Flight.of(row) for row in in_flight], clock=clock)


@router.get("/fleet", **typed(Fleet))
def fleet(request: Request, _auth: Auth = None) -> dict[str, Any]:
    """Which deliveries are in flight, on which drones, with their trips."""
    board: FleetBoard = request.app.state.service.fleet
    return board.snapshot()
