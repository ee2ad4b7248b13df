"""``dronerange serve`` and ``dronerange fly`` (registered by the main CLI)."""

from __future__ import annotations

import json
import os
import sys
from typing import Annotated, Any

import typer

from dronerange import cli_options as opt
from dronerange import constants as k
from dronerange.errors import as_typed, check_seed
from dronerange.physics.options import spec_with_physics
from dronerange.service.settings import (
    DEFAULT_FLIGHT_GRACE_S,
    DEFAULT_FLIGHT_MARGIN,
    DEFAULT_MAX_ENERGY_FACTOR,
    DEFAULT_REQUEST_TIMEOUT_S,
    DEFAULT_WRITE_TIMEOUT_S,
)


def serve(
    map_spec: Annotated[str, typer.Option("--map", help="Map spec, e.g. random:n=200,seed=3.")],
    physics: opt.PhysicsOption = None,
    drone: opt.DroneOption = None,
    db: Annotated[str | None, typer.Option(
        help="Log database, sqlite:///PATH (relative) or sqlite:////PATH (absolute), or "
             "postgresql://USER@HOST:PORT/DB for a city's bases (docs/service.md). "
             "Default: ./state/service-<fingerprint>.sqlite3 ($DRONERANGE_STATE_DIR).")
                  ] = None,
    base: Annotated[str | None, typer.Option(
        help="This base's name among the bases sharing a postgresql:// log (one process "
             "per base).")] = None,
    base_node: Annotated[int | None, typer.Option(
        help="The node this base stands at (default: the map's base).")] = None,
    host: Annotated[str, typer.Option(help="Interface to listen on.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="TCP port.")] = 8000,
    token: Annotated[str | None, typer.Option(
        help="Bearer token for writes (else $DRONERANGE_TOKEN, else a token stored next to "
             "the log, generated and printed on first start).")] = None,
    budget_j: Annotated[float | None, typer.Option(
        help="The battery budget B in joules (default: the simulator's B for the map, a "
             "demo value).")] = None,
    strategy: Annotated[str, typer.Option(
        help="Strategy (optimal needs the truth, so a real base cannot use it). "
             + opt.STRATEGY_HELP.removeprefix("Strategy. "))] = "frontier",
    belief: opt.BeliefOption = "paper",
    data_dir: opt.DataDirOption = None,
    alpha: Annotated[float, typer.Option(help="Virtual budget increase (0.1 = +10%).")
                     ] = k.ALPHA,
    beta: Annotated[float, typer.Option(help="Frontier-expansion probability.")] = k.BETA,
    phi: Annotated[float, typer.Option(help="Success-probability threshold.")] = k.PHI,
    seed: Annotated[int, typer.Option(help="Seed of the prior and of every decision.")] = 0,
    private_reads: Annotated[bool, typer.Option(
        "--private-reads", help="Reads need the token too.")] = False,
    max_body_bytes: Annotated[int, typer.Option(help="Request body size limit.")] = 1 << 20,
    log_level: Annotated[str, typer.Option(
        help="uvicorn log level: critical, error, warning, info, debug or trace.")
                         ] = "warning",
    allowed_host: Annotated[list[str] | None, typer.Option(
        help="A Host header name to serve (repeatable; '*' for any). Default: the loopback "
             "names when bound to loopback, else any (against DNS rebinding).")] = None,
    max_energy_factor: Annotated[float, typer.Option(
        help="Refuse an edge energy above this many times the prior's upper bound for the "
             "edge (docs/service.md).")] = DEFAULT_MAX_ENERGY_FACTOR,
    request_timeout: Annotated[float, typer.Option(
        help="Seconds a client has to send a complete request before it is disconnected.")
                               ] = DEFAULT_REQUEST_TIMEOUT_S,
    write_timeout: Annotated[float, typer.Option(
        help="Seconds a write may wait for the log (a stalled disk) before answering 503.")
                             ] = DEFAULT_WRITE_TIMEOUT_S,
    flight_margin: Annotated[float, typer.Option(
        help="A flight is overdue after its planned duration times 1 + this margin ...")
                             ] = DEFAULT_FLIGHT_MARGIN,
    flight_grace: Annotated[float, typer.Option(
        help="... plus this many seconds (take-off, landing, queues).")
                            ] = DEFAULT_FLIGHT_GRACE_S,
    engine: opt.EngineOption = None,
) -> None:
    """Run the base-station service: HTTP API, durable log, live coverage map at /."""
    from dronerange.service.serving import serve as run_service
    from dronerange.service.settings import ServiceSettings
    from dronerange.service.store import log_url

    opt.apply_data_dir(data_dir)
    with as_typed("db", "budget_j", "seed", "max_energy_factor", "flight_margin", "base",
                  "base_node", db_url="--db", db_path="--db", write_timeout_s="--write-timeout",
                  flight_grace_s="--flight-grace"):
        log = None if db is None else log_url(db)
        settings = ServiceSettings(
            map_spec=spec_with_physics(map_spec, physics, drone),
            db_path=None if log is None else log.path, db_url=None if log is None else log.url,
            base=base, base_node=base_node,
            strategy=strategy, belief=belief, phi=phi, alpha=alpha, beta=beta, seed=seed,
            budget_j=budget_j, private_reads=private_reads, max_body_bytes=max_body_bytes,
            max_energy_factor=max_energy_factor, write_timeout_s=write_timeout,
            flight_margin=flight_margin, flight_grace_s=flight_grace,
            engine=opt.apply_engine(engine))
    # Options, paths and the port are checked before the log or the token is written.
    with as_typed("db", "host", "port", "token", "log_level", "base_node", db_url="--db",
                  db_path="--db", request_timeout_s="--request-timeout"):
        run_service(settings, host=host, port=port, token=token, log_level=log_level,
                    allowed_hosts=allowed_host, request_timeout_s=request_timeout,
                    echo=typer.echo)


def fly(
    server: Annotated[str, typer.Option(help="Service URL, e.g. http://127.0.0.1:8000.")],
    map_spec: Annotated[str | None, typer.Option(
        "--map", help="The map the server serves (default: the server's own); if given, "
                      "checked against the server's.")] = None,
    physics: opt.PhysicsOption = None,
    drone: opt.DroneOption = None,
    requests: Annotated[int, typer.Option(help="Number of delivery requests.")] = 100,
    token: Annotated[str | None, typer.Option(help="Bearer token (else $DRONERANGE_TOKEN).")
                     ] = None,
    seed: Annotated[int, typer.Option(help="Seed of destinations and configurations.")] = 0,
    data_dir: opt.DataDirOption = None,
    retries: Annotated[int, typer.Option(
        help="Retry a report whose answer was lost (safe: reports are idempotent).")] = 0,
    jsonl: Annotated[bool, typer.Option(
        "--jsonl", help="Print one JSON line per delivery once acknowledged.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")
                       ] = False,
    drones: Annotated[int, typer.Option(
        help="Concurrent drones, one client each (drone_id 0..N-1; docs/fleet.md).")] = 1,
    time_scale: Annotated[float, typer.Option(
        help="With --drones: wall seconds per second of flight before reporting (0: none).")
                          ] = 0.0,
) -> None:
    """Play the physical world: ask for deliveries, fly them with true physics, report."""
    import httpx

    from dronerange.progress import progress_bar
    from dronerange.service import ServiceError
    from dronerange.service.client import check_counts, connect
    from dronerange.service.client import fly as run

    secret = token or os.environ.get("DRONERANGE_TOKEN")
    with as_typed("requests", "retries", "drones", "time_scale"):
        check_counts(requests, retries)
        plan = None
        if drones != 1 or time_scale:
            from dronerange.service.fleet_client import FleetPlan

            plan = FleetPlan(requests=requests, drones=drones, seed=seed, retries=retries,
                             time_scale=time_scale)
    check_seed(seed, "--seed")
    opt.apply_data_dir(data_dir)
    spec = None if map_spec is None else spec_with_physics(map_spec, physics, drone)
    if spec is None and (physics is not None or drone is not None):
        raise ServiceError("--physics/--drone are keys of the server's map: give them with "
                           "--map SPEC (checked against the server's), or leave them out")
    if spec is not None:
        from dronerange.maps import load_world

        load_world(spec)  # a typo in --map, --physics or --drone: one line, no connection

    def echo(record: dict[str, Any]) -> None:
        tick(1)
        if jsonl:
            typer.echo(json.dumps(record))
            sys.stdout.flush()

    try:
        with progress_bar(requests, f"fly on {server}", unit="requests") as tick, \
                connect(server, secret) as client:
            if plan is not None:
                from dronerange.service.fleet_client import fly_fleet

                summary = fly_fleet(server, secret, spec, plan, on_delivery=echo)
            else:
                summary = run(client, spec, requests, seed, retries=retries, on_delivery=echo)
    except httpx.HTTPError as exc:
        raise ServiceError(f"cannot talk to {server}: {exc}") from None
    if as_json or jsonl:
        typer.echo(json.dumps(summary))
        return
    for key, value in summary.items():
        typer.echo(f"{key:16} {value:.4f}" if isinstance(value, float) else f"{key:16} {value}")


def register(app: typer.Typer) -> None:
    """Add ``dronerange serve`` and ``dronerange fly`` to the CLI."""
    app.command()(serve)
    app.command()(fly)

