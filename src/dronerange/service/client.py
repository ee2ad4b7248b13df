"""The ``fly`` client: plays the physical world against a running service.

It checks that its map is the server's (the spec's fingerprint against ``/map``),
asks for deliveries to random destinations under random configurations, "flies"
each accepted trip with the map's ground-truth physics (outbound loaded, return
empty, DESIGN §4) and posts the telemetry. Every drone returns (a reserve
covers overruns), so every flight drops its parcel (``delivered`` is true) and
measures every edge it flew.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import httpx
import numpy as np

from dronerange.configuration import random_configurations
from dronerange.maps import World, fingerprint, load_world
from dronerange.service import ServiceError


def fly_stream(seed: int) -> np.random.Generator:
    """The client's own stream of destinations and configurations."""
    return np.random.default_rng(np.random.SeedSequence([seed, 0xF1]))


def _check(response: httpx.Response, what: str) -> Any:
    if response.status_code >= 400:
        try:
            detail = response.json().get("detail", response.text)
        except ValueError:
            detail = response.text
        raise ServiceError(f"server answered {response.status_code} to {what}: {detail}")
    return response.json()


def telemetry_for(world: World, answer: dict[str, Any]) -> dict[str, Any]:
    """The telemetry of flying an accepted delivery's trip with the true physics."""
    from dronerange.configuration import Configuration

    config = Configuration(answer["payload_kg"], answer["wind_speed"],
                           answer["wind_direction_deg"])
    trip = answer["trip"]
    loaded = world.true_energy(config)
    empty = world.true_energy(config.empty())
    measurements = (
        [{"leg": "outbound", "index": i, "edge": e, "energy_j": float(loaded[e])}
         for i, e in enumerate(trip["outbound_edges"])]
        + [{"leg": "return", "index": i, "edge": e, "energy_j": float(empty[e])}
           for i, e in enumerate(trip["return_edges"])])
    return {"measurements": measurements, "delivered": True,
            "energy_used_j": math.fsum(m["energy_j"] for m in measurements)}


def check_map(client: httpx.Client, spec: str | None) -> World:
    """The world of ``spec``, after checking the server serves the same map.

    Without ``spec``, the server's own map (its normalised spec) is loaded and checked.
    The world is rooted at the server's base (``/map``'s ``base``), so destinations
    never include the base that serves them.
    """
    served = _check(client.get("/map"), "GET /map")
    if spec is None:
        spec = str(served.get("map"))
    mine = fingerprint(spec)
    if served.get("fingerprint") != mine:
        raise ServiceError(
            f"the server serves map {served.get('map')} (fingerprint "
            f"{served.get('fingerprint')}), but --map {spec} has fingerprint {mine}")
    world = load_world(spec)
    from dronerange.service.state import graph_digest

    if served.get("graph_sha256") != graph_digest(world.graph):
        raise ServiceError(
            f"the server's graph for {spec} differs from this client's (another data file or "
            "loader version); edge ids would not match")
    base = served.get("base")
    if isinstance(base, int) and 0 <= base < world.graph.n_nodes and base != world.graph.base:
        from dronerange.sim.bases import base_world

        world = base_world(world, base)  # one base of several: its trips start there
    return world


def settle_lost(client: httpx.Client, world: World, drones: set[int | None]) -> int:
    """Report (or abort) the flights of ``drones`` the server still has in the air.

    After a restart (of this client or of the server) the board may hold flights whose
    client is gone. Each is flown again from its trip on the board with the true physics
    and reported (the body the lost client would have sent, so an arrived report answers
    the same); a report the server refuses (422) is aborted instead. Returns how many
    flights were settled.
    """
    board = _check(client.get("/fleet"), "GET /fleet")
    settled = 0
    for flight in board["flights"]:
        if flight["drone_id"] not in drones:
            continue
        answer = {**flight, "trip": {"outbound_edges": flight["outbound_edges"],
                                     "return_edges": flight["return_edges"]}}
        path = f"/deliveries/{flight['delivery_id']}"
        response = client.post(f"{path}/telemetry", json=telemetry_for(world, answer))
        if response.status_code == 422:
            _check(client.post(f"{path}/abort"), f"POST {path}/abort")
        elif response.status_code != 409:  # 409: ended meanwhile (reported or aborted)
            _check(response, f"POST {path}/telemetry")
        settled += 1
    return settled


def post_report(client: httpx.Client, delivery_id: int, report: dict[str, Any], *,
                retries: int = 0, backoff_s: float = 0.5) -> dict[str, Any]:
    """Post telemetry until acknowledged; a retry is safe because reports are idempotent.

    A lost answer (the connection dropped after the server committed) is retried with
    the same body and gets the same answer; HTTP errors are not retried.
    """
    what = f"POST /deliveries/{delivery_id}/telemetry"
    for attempt in range(retries + 1):
        try:
            return dict(_check(client.post(f"/deliveries/{delivery_id}/telemetry",
                                           json=report), what))
        except httpx.TransportError:
            if attempt == retries:
                raise
            time.sleep(backoff_s * (attempt + 1))
    raise AssertionError("unreachable")  # pragma: no cover


def check_counts(requests: int, retries: int) -> None:
    """At least one request, and no negative number of retries."""
    if requests < 1:
        raise ServiceError(f"requests must be >= 1, got {requests}")
    if retries < 0:
        raise ServiceError(f"retries must be >= 0, got {retries}")


def fly(client: httpx.Client, spec: str | None, requests: int, seed: int = 0, *,
        retries: int = 0, backoff_s: float = 0.5,
        on_delivery: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Ask for ``requests`` deliveries, fly the accepted ones, post their telemetry.

    ``client`` carries the base URL and the token. ``on_delivery`` sees one record
    per delivery, after its telemetry is acknowledged. ``retries`` retries a report
    whose answer was lost. Returns a summary.
    """
    check_counts(requests, retries)
    world = check_map(client, spec)
    settled = settle_lost(client, world, {None})
    rng = fly_stream(seed)
    accepted = successes = 0
    for _ in range(requests):
        destination = int(rng.choice(world.graph.destinations))
        (config,) = random_configurations(rng, 1)
        body = {"destination": destination, "payload_kg": config.payload_kg,
                "wind_speed": config.wind_speed,
                "wind_direction_deg": config.wind_direction_deg}
        answer = _check(client.post("/deliveries", json=body), "POST /deliveries")
        record: dict[str, Any] = {"id": answer["id"], "destination": destination,
                                  "accepted": answer["accepted"]}
        if answer["accepted"]:
            accepted += 1
            report = telemetry_for(world, answer)
            ack = post_report(client, answer["id"], report, retries=retries,
                              backoff_s=backoff_s)
            successes += int(ack["success"])
            record.update(acknowledged=True, measurements=ack["measurements"],
                          success=ack["success"], energy_used_j=ack["energy_used_j"])
        if on_delivery is not None:
            on_delivery(record)
    return {"map": world.spec, "requests": requests, "accepted": accepted,
            "successes": successes, "acceptance_rate": accepted / requests,
            "success_rate": successes / accepted if accepted else 0.0,
            "delivery_rate": successes / requests, "settled": settled}


def connect(server: str, token: str | None, *, timeout: float = 30.0) -> httpx.Client:
    """An HTTP client for ``server``, sending ``token`` as a bearer token when given."""
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    return httpx.Client(base_url=server, headers=headers, timeout=timeout)
