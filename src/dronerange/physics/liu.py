"""Liu et al. (2017) multirotor power model: induced + profile + parasitic power.

Liu, Sengupta, Kurzhanskiy, "A power consumption model for multi-rotor small
unmanned aircraft systems", ICUAS 2017 (doi 10.1109/ICUAS.2017.7991310). With
``W = (m + l) g``, airspeed ``Va`` and rotor angle of attack ``alpha``:

* thrust ``T = sqrt((W - c5 (Va cos alpha)^2)^2 + (c4 Va^2)^2)``;
* induced ``P_i = k1 T (v_z / 2 + sqrt((v_z / 2)^2 + T / k2^2))`` (``v_z`` vertical speed);
* profile ``P_p = c2 T^1.5 + c3 (Va cos alpha)^2 T^0.5``;
* parasitic ``P_par = c4 Va^3``.

In level cruise ``v_z = 0`` and the disc tilts into the airflow until the thrust
balances weight and drag: ``tan alpha = c4 Va^2 / (W - c5 (Va cos alpha)^2)`` (a
fixed point, a few scalar iterations). The drone holds its cruise **airspeed** and
crabs to stay on the edge, so the ground speed along an edge is
``g = w_along + sqrt(Va^2 - w_cross^2)`` with the felt (sheltered) wind, and the edge
costs ``P (L / g)``: head- and tail-wind and payload enter physically. Where the wind
leaves no positive ground speed the edge costs ``inf`` (:func:`edge_seconds`). Take-off and
landing climb and descend the profile's cruise altitude at its vertical speeds
(``Va = 0``, ``T = W``), once per leg: loaded at the base and the destination, empty
at the destination and the base.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from dronerange import constants as k
from dronerange.configuration import Configuration
from dronerange.graph import FloatArray, Graph
from dronerange.physics.base import EnergyModel, wind_components
from dronerange.physics.drones import M100, DroneProfile, LiuCoefficients

G = 9.81  # m/s^2, as in the CMU refit
UNFLYABLE_GROUND_FRACTION = 1e-9  # ground speed below this share of the airspeed: no progress
_ALPHA_ITERATIONS = 60


def liu_power_w(coef: LiuCoefficients, mass_kg: FloatArray | float,
                airspeed: FloatArray | float, v_z: FloatArray | float,
                iterations: int = 30) -> FloatArray:
    """Liu's total power (W), vectorised over samples: any airspeed, any vertical speed.

    The rotor's angle of attack solves the level-flight balance
    ``tan alpha = c4 Va^2 / (W - c5 (Va cos alpha)^2)`` by ``iterations`` fixed-point
    steps (a contraction; 30 reach machine precision for both published sets).
    """
    weight = np.asarray(mass_kg, dtype=np.float64) * G
    va2 = np.square(np.asarray(airspeed, dtype=np.float64))
    drag = coef.c4 * va2
    cos2 = np.ones(np.broadcast(weight, va2).shape)
    for _ in range(iterations):
        tan_a = drag / (weight - coef.c5 * va2 * cos2)
        cos2 = 1.0 / (1.0 + tan_a * tan_a)
    lift = weight - coef.c5 * va2 * cos2
    thrust = np.sqrt(lift * lift + drag * drag)
    half = np.asarray(v_z, dtype=np.float64) / 2.0
    induced = coef.k1 * thrust * (half + np.sqrt(half * half + thrust / coef.k2**2))
    profile = coef.c2 * thrust**1.5 + coef.c3 * va2 * cos2 * np.sqrt(thrust)
    return np.asarray(induced + profile + coef.c4 * va2 * np.sqrt(va2))


def edge_seconds(length_m: FloatArray, airspeed: float, along: FloatArray,
                 cross2: FloatArray) -> FloatArray:
    """Seconds to fly each edge holding ``airspeed`` (m/s); ``inf`` where it cannot be flown.

    ``along`` is the felt wind along the heading (+ = tailwind) and ``cross2`` its
    square across (both overwritten). The ground speed is ``along + sqrt(Va^2 -
    cross2)``; where the cross wind reaches the airspeed, or the ground speed is not
    positive (up to rounding: ``UNFLYABLE_GROUND_FRACTION`` of the airspeed), the drone
    makes no progress and the edge costs ``inf`` -- never a negative or NaN time.
    """
    np.subtract(airspeed * airspeed, cross2, out=cross2)
    stalled = ~(cross2 > 0.0)  # NaN-safe: a cross wind >= the airspeed
    np.sqrt(cross2, out=cross2, where=~stalled)
    cross2 += along
    stalled |= ~(cross2 > UNFLYABLE_GROUND_FRACTION * airspeed)
    seconds = np.divide(length_m, cross2, out=cross2, where=~stalled)
    seconds[stalled] = np.inf
    return seconds


@dataclass(frozen=True)
class LiuModel(EnergyModel):
    """Liu's power model flown at ``drone``'s cruise airspeed.

    ``coefficients`` default to the drone's own (``drone.liu``).
    """

    id = "liu"
    version = "2"  # 2: m100 descends at 1.3 m/s (was 2.0); unflyable edges cost inf

    drone: DroneProfile = M100
    coefficients: LiuCoefficients | None = None

    @property
    def coef(self) -> LiuCoefficients:
        """The coefficients in use."""
        return self.coefficients or self.drone.liu

    def cruise_power_w(self, payload_kg: float) -> float:
        """Level-flight electrical power (W) at the cruise airspeed with ``payload_kg``."""
        c = self.coef
        weight = (self.drone.mass_kg + payload_kg) * G
        va = self.drone.cruise_airspeed
        drag = c.c4 * va * va
        cos2, previous = 1.0, -1.0
        for _ in range(_ALPHA_ITERATIONS):  # a contraction: converges in a few steps
            if abs(cos2 - previous) < 1e-15:
                break
            tan_a = drag / (weight - c.c5 * va * va * cos2)
            previous, cos2 = cos2, 1.0 / (1.0 + tan_a * tan_a)
        lift = weight - c.c5 * va * va * cos2
        thrust = math.sqrt(lift * lift + drag * drag)
        induced = c.k1 * thrust * math.sqrt(thrust) / c.k2
        profile = c.c2 * thrust**1.5 + c.c3 * va * va * cos2 * math.sqrt(thrust)
        return induced + profile + c.c4 * va**3

    def vertical_power_w(self, payload_kg: float, v_z: float) -> float:
        """Power (W) climbing (``v_z > 0``) or descending (``v_z < 0``) with no airspeed."""
        c = self.coef
        thrust = (self.drone.mass_kg + payload_kg) * G
        half = v_z / 2.0
        induced = c.k1 * thrust * (half + math.sqrt(half * half + thrust / c.k2**2))
        return induced + c.c2 * thrust**1.5

    def leg_fixed_j(self, payload_kg: float) -> float:
        """One take-off and one landing with ``payload_kg`` (J)."""
        d = self.drone
        up = self.vertical_power_w(payload_kg, d.climb_speed) * d.cruise_altitude_m / d.climb_speed
        down = (self.vertical_power_w(payload_kg, -d.descent_speed) * d.cruise_altitude_m
                / d.descent_speed)
        return up + down

    def trip_fixed_j(self, config: Configuration) -> float:
        """Take-off and landing of both legs: loaded out, empty back."""
        return self.leg_fixed_j(config.payload_kg) + self.leg_fixed_j(0.0)

    def seconds_per_edge(self, graph: Graph, shelter: FloatArray, config: Configuration
                         ) -> FloatArray:
        """Flight time of every edge (s): length over the ground speed the wind leaves."""
        along, cross2 = wind_components(graph, shelter, config)
        return edge_seconds(graph.length_m, self.drone.cruise_airspeed, along, cross2)

    def edge_energies(self, graph: Graph, shelter: FloatArray, config: Configuration
                      ) -> tuple[FloatArray, FloatArray]:
        """Cruise power times flight time, loaded and empty (the time is shared)."""
        self.check(config)
        seconds = self.seconds_per_edge(graph, shelter, config)
        return (seconds * self.cruise_power_w(config.payload_kg),
                seconds * self.cruise_power_w(0.0))

    def edge_energy(self, graph: Graph, shelter: FloatArray, config: Configuration
                    ) -> FloatArray:
        """Cruise power times flight time under ``config``."""
        self.check(config)
        seconds = self.seconds_per_edge(graph, shelter, config)
        seconds *= self.cruise_power_w(config.payload_kg)
        return seconds

    def check(self, config: Configuration) -> None:
        """The payload must be within the drone's maximum."""
        self.drone.check_payload(config.payload_kg)

    @property
    def payload_max_kg(self) -> float:
        """The drone's maximum payload."""
        return self.drone.max_payload_kg

    @property
    def prior_k_j_per_m(self) -> float:
        """Calm-air joules per metre at half the drone's maximum payload."""
        return self.cruise_power_w(self.drone.max_payload_kg / 2) / self.drone.cruise_airspeed

    def describe(self) -> dict[str, Any]:
        """Id, version, coefficients and the drone profile."""
        return {"model": self.id, "version": self.version, "constants": asdict(self.coef),
                "drone": self.drone.to_dict(), "gravity": G,
                "payload_box_kg": [0.0, min(self.drone.max_payload_kg, k.PAYLOAD_MAX_KG)]}
