"""``fly --drones N``: N concurrent clients (one per drone) against one service.

Drone ``i`` asks for its share of the requests with ``drone_id = i``, flies each
accepted trip with the map's true physics and posts its telemetry, on its own
connection and thread, so deliveries and reports of different drones
interleave at the server. Each drone draws destinations and configurations
from its own stream (``SeedSequence([seed, 0xF1, i])``). ``time_scale`` makes a
drone wait ``time_scale`` wall seconds per second of flight (the fleet clock's
flight time, docs/fleet.md) before reporting; 0 reports at once.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from dronerange.configuration import Configuration, random_configurations
from dronerange.errors import ServiceError
from dronerange.maps import World
from dronerange.service.client import (
    _check,
    check_map,
    connect,
    post_report,
    settle_lost,
    telemetry_for,
)


def drone_stream(seed: int, drone: int) -> np.random.Generator:
    """Drone ``drone``'s stream of destinations and configurations."""
    return np.random.default_rng(np.random.SeedSequence([seed, 0xF1, drone]))


def shares(requests: int, drones: int) -> list[int]:
    """``requests`` split over ``drones`` as evenly as possible, the first ones one more."""
    return [requests // drones + (i < requests % drones) for i in range(drones)]


def _flight_seconds(world: World, answer: dict[str, Any]) -> float:
    from dronerange.sim.clock import airspeed_of, edge_seconds

    config = Configuration(answer["payload_kg"], answer["wind_speed"],
                           answer["wind_direction_deg"])
    trip = answer["trip"]
    secs = edge_seconds(world, config, airspeed_of(world))
    return float(secs[trip["outbound_edges"] + trip["return_edges"]].sum())


@dataclass(frozen=True)
class FleetPlan:
    """What ``fly --drones`` flies: requests over drones, the seed, retries and time scale."""

    requests: int
    drones: int
    seed: int = 0
    retries: int = 0
    backoff_s: float = 0.5
    time_scale: float = 0.0

    def __post_init__(self) -> None:
        if self.drones < 1:
            raise ServiceError(f"drones must be >= 1, got {self.drones}")
        if self.requests < self.drones:
            raise ServiceError(f"requests ({self.requests}) must be at least drones "
                               f"({self.drones}): every drone flies")
        if not self.time_scale >= 0:
            raise ServiceError(f"time_scale must be >= 0, got {self.time_scale}")


def fly_fleet(server: str, token: str | None, spec: str | None, plan: FleetPlan, *,
              on_delivery: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Fly ``plan.requests`` deliveries with ``plan.drones`` concurrent clients; a summary.

    ``spec`` None flies the server's own map (as :func:`~dronerange.service.client.fly`).
    """
    with connect(server, token) as client:
        world = check_map(client, spec)
        settled = settle_lost(client, world, set(range(plan.drones)))
    lock = threading.Lock()

    def report(record: dict[str, Any]) -> None:
        if on_delivery is not None:
            with lock:
                on_delivery(record)

    def drone(i: int, count: int) -> tuple[int, int]:
        rng = drone_stream(plan.seed, i)
        accepted = successes = 0
        with connect(server, token) as client:
            for _ in range(count):
                destination = int(rng.choice(world.graph.destinations))
                (config,) = random_configurations(rng, 1)
                body = {"destination": destination, "payload_kg": config.payload_kg,
                        "wind_speed": config.wind_speed,
                        "wind_direction_deg": config.wind_direction_deg, "drone_id": i}
                answer = _check(client.post("/deliveries", json=body), "POST /deliveries")
                record: dict[str, Any] = {"id": answer["id"], "drone_id": i,
                                          "destination": destination,
                                          "accepted": answer["accepted"]}
                if answer["accepted"]:
                    accepted += 1
                    if plan.time_scale > 0:
                        time.sleep(_flight_seconds(world, answer) * plan.time_scale)
                    ack = post_report(client, answer["id"], telemetry_for(world, answer),
                                      retries=plan.retries, backoff_s=plan.backoff_s)
                    successes += int(ack["success"])
                    record.update(acknowledged=True, measurements=ack["measurements"],
                                  success=ack["success"], energy_used_j=ack["energy_used_j"])
                report(record)
        return accepted, successes

    with ThreadPoolExecutor(plan.drones) as pool:
        results = list(pool.map(drone, range(plan.drones), shares(plan.requests, plan.drones)))
    accepted = sum(a for a, _ in results)
    successes = sum(s for _, s in results)
    n = plan.requests
    return {"map": world.spec, "requests": n, "drones": plan.drones, "accepted": accepted,
            "successes": successes, "acceptance_rate": accepted / n,
            "success_rate": successes / accepted if accepted else 0.0,
            "delivery_rate": successes / n, "settled": settled}
