"""The simulator: the one flight step and its drivers, the per-request loop and the fleet.

:mod:`dronerange.sim.step` is the flight step (:class:`RunState`: decide, fly, measure,
learn, evaluate), written once; every driver calls it. :mod:`dronerange.sim.loop` flies
one drone, request after request, with no clock (the paper's experiments);
:mod:`dronerange.sim.fleet` flies N drones from one or more bases in simulated time,
sharing one belief (docs/fleet.md). Every name of the old ``dronerange.sim`` module is importable
from here.
"""

from dronerange.sim.bases import place_bases, serving_base
from dronerange.sim.fleet import FLEET_COLUMNS, FleetSettings, InFlight, simulate_fleet
from dronerange.sim.loop import ROW_COLUMNS, SimulationResult, SimulationSettings, simulate
from dronerange.sim.step import (
    Flight,
    RequestTruth,
    RunState,
    RunStreams,
    draw_requests,
    evaluation_panel,
    run_streams,
)

__all__ = [
    "FLEET_COLUMNS", "ROW_COLUMNS", "FleetSettings", "Flight", "InFlight", "RequestTruth",
    "RunState", "RunStreams", "SimulationResult", "SimulationSettings", "draw_requests",
    "evaluation_panel", "place_bases", "run_streams", "serving_base", "simulate",
    "simulate_fleet",
]
