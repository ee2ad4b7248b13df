"""The fleet's command-line options for ``dronerange simulate`` (docs/fleet.md).

A face on the event engine, imported by the CLI only (light: the engine loads
when a run starts). ``cli.simulate`` takes these parameters; :func:`fleet_settings` turns them into
:class:`~dronerange.sim.fleet.FleetSettings` (or ``None`` when none is given, so
the per-request loop runs exactly as before), and :func:`run_simulation` runs
whichever applies. Bad values raise a one-line
:class:`~dronerange.errors.ParameterError` before the map is built.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Annotated

import typer

from dronerange import constants as k
from dronerange.errors import ParameterError, option_message

if TYPE_CHECKING:
    from dronerange.maps import World
    from dronerange.sim import FleetSettings, SimulationResult, SimulationSettings
    from dronerange.strategies import Strategy

DEFAULT_TURNAROUND_S = k.FLEET_TURNAROUND_S
DEFAULT_MAX_WAIT_S = k.FLEET_MAX_WAIT_S

DronesOption = Annotated[int | None, typer.Option(
    "--drones", help="Drones per base (the fleet's event engine; ids 0..N-1 per base; "
                     "default: one drone, the per-request simulator).")]
RatePerHOption = Annotated[float | None, typer.Option(
    "--rate-per-h", help="Poisson arrival rate, requests per hour (default: back to back, "
                         "each as soon as a drone is free).")]
TurnaroundOption = Annotated[float | None, typer.Option(
    "--turnaround-s", help=f"Seconds from landing to the next departure (battery swap; "
                           f"default {DEFAULT_TURNAROUND_S:g}).")]
MaxWaitOption = Annotated[float | None, typer.Option(
    "--max-wait-s", help=f"A request waits this long for a free drone, then is dropped "
                         f"(default {DEFAULT_MAX_WAIT_S:g}).")]
LiveTelemetryOption = Annotated[bool, typer.Option(
    "--live-telemetry", help="Measurements reach the shared belief edge by edge in flight "
                             "(default: when the drone lands).")]
BasesOption = Annotated[int | None, typer.Option(
    "--bases", help="Number of bases: k-means centres of the nodes, snapped to nodes "
                    "(default 1: the map's base).")]
BasesAtOption = Annotated[str | None, typer.Option(
    "--bases-at", help="Base node ids, comma-separated (instead of --bases).")]


def parse_bases_at(text: str) -> tuple[int, ...]:
    """``"3,17,40"`` -> ``(3, 17, 40)``; anything else is a one-line error."""
    parts = [p.strip() for p in text.split(",")]
    try:
        ids = tuple(int(p) for p in parts)
    except ValueError:
        raise ParameterError(f"--bases-at takes node ids separated by commas, got {text!r}"
                             ) from None
    twice = [b for i, b in enumerate(ids) if b in ids[:i]]
    if twice:  # as typed, before place_bases checks its parameter ``at``
        raise ParameterError(f"base {twice[0]} is listed twice in --bases-at")
    return ids


def fleet_settings(*, drones: int | None = None, rate_per_h: float | None = None,
                   turnaround_s: float | None = None, max_wait_s: float | None = None,
                   live_telemetry: bool = False, bases: int | None = None,
                   bases_at: str | None = None) -> FleetSettings | None:
    """The fleet the options ask for, or ``None`` when no fleet option is given."""
    given = (drones, rate_per_h, turnaround_s, max_wait_s, bases, bases_at)
    if all(v is None for v in given) and not live_telemetry:
        return None
    if bases is not None and bases_at is not None:
        raise ParameterError("give --bases or --bases-at, not both")
    # The options as typed, before FleetSettings checks its parameters by their names.
    if rate_per_h is not None and not (math.isfinite(rate_per_h) and rate_per_h > 0):
        raise ParameterError(option_message("--rate-per-h", "must be a positive number",
                                            rate_per_h))
    for option, value in (("--turnaround-s", turnaround_s), ("--max-wait-s", max_wait_s)):
        if value is not None and not (value >= 0):  # NaN fails too
            raise ParameterError(option_message(option, "must be >= 0", value))
    from dronerange.sim import FleetSettings

    return FleetSettings(
        drones=1 if drones is None else drones, rate_per_h=rate_per_h,
        turnaround_s=DEFAULT_TURNAROUND_S if turnaround_s is None else turnaround_s,
        max_wait_s=DEFAULT_MAX_WAIT_S if max_wait_s is None else max_wait_s,
        live_telemetry=live_telemetry, bases=1 if bases is None else bases,
        bases_at=None if bases_at is None else parse_bases_at(bases_at))


def run_simulation(world: World, settings: SimulationSettings, fleet: FleetSettings | None,
                   *, strategy: Strategy | None = None,
                   progress: Callable[[int], None] | None = None) -> SimulationResult:
    """The per-request loop without a fleet, the event engine with one."""
    from dronerange.sim import simulate, simulate_fleet

    if fleet is None:
        return simulate(world, settings, strategy=strategy, progress=progress)

    return simulate_fleet(world, settings, fleet, strategy=strategy, progress=progress)
