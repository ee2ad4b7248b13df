"""Drone profiles: airframe, battery, cruise and vertical speeds, and their budget.

A profile is what an operator knows about the aircraft: empty mass, maximum
payload, cruise airspeed, battery energy (Wh), the usable fraction of it and the
reserve held back for landing, plus the cruise altitude and the climb and descent
speeds of take-off and landing. ``budget_j = battery_wh * 3600 * usable_fraction *
(1 - reserve)``. Built-ins: ``m100-tb47d`` and ``m100-tb48d`` (DJI Matrice 100 as flown in the CMU
dataset, with either battery), ``m100`` (an alias of ``m100-tb48d``) and ``iris`` (3DR
IRIS+ as flown by Liu et al. 2017); ``FILE.json`` loads a custom one.
See docs/physics.md for every number's source.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

from dronerange import constants as k
from dronerange.errors import DroneProfileError
from dronerange.inputfiles import read_json

J_PER_WH = 3600.0


@dataclass(frozen=True)
class LiuCoefficients:
    """Liu et al. (2017) power-model coefficients of one airframe (SI units, thrust in N).

    ``k1``, ``k2`` induced power; ``c2`` (and ``c3``, 0 in both published sets)
    profile power; ``c4`` fuselage drag (parasitic power ``c4 Va^3``, drag force
    ``c4 Va^2``); ``c5`` the lift-like term in the thrust balance. ``c1 = k1 / k2`` is
    the hover induced-power coefficient (``P_i = c1 T^1.5`` at zero vertical speed).
    """

    k1: float
    k2: float
    c2: float
    c4: float
    c5: float
    c3: float = 0.0

    @property
    def c1(self) -> float:
        """``k1 / k2``."""
        return self.k1 / self.k2

    def __post_init__(self) -> None:
        """Every coefficient finite and non-negative, ``k1`` and ``k2`` positive."""
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise DroneProfileError(f"liu coefficient {f.name} must be finite, got {value!r}")
            if value < 0 or (f.name in ("k1", "k2") and value == 0):
                raise DroneProfileError(f"liu coefficient {f.name} must be positive, got {value}")


# Liu, Sengupta, Kurzhanskiy, "A power consumption model for multi-rotor small unmanned
# aircraft systems", ICUAS 2017, doi 10.1109/ICUAS.2017.7991310, Table IV (IRIS+):
# k1 0.8554, k2 0.3051, c1 2.8037 (= k1 / k2), c2 0.3177, c3 0, c4 0.0296, c5 0.0279.
# The paper itself was not reachable offline; the same five values (with c1 = k1 / k2 and
# c3 = c6 = 0) appear in an independent implementation citing that DOI,
# saychuwho/drone_trajectory, controllers/drone_controller/energy_model.py.
IRIS_PLUS_LIU = LiuCoefficients(k1=0.8554, k2=0.3051, c2=0.3177, c4=0.0296, c5=0.0279)

# DJI Matrice 100 refit (mass 3.71 kg) on the CMU delivery flights: Choudhry, Moon, Rodrigues,
# Wagner, Bergés, Samaras, "CVaR-based flight energy risk assessment for multirotor UAVs
# using a deep energy model", ICRA 2021; github.com/castacks/cvar-energy-risk-deep-model,
# liu_model.py, optimum_values(): [k1, k2, c2, c4, c5] =
# [0.99545857, 100., 2.06852797, 0.02745631, 0.01473469].
M100_LIU = LiuCoefficients(k1=0.99545857, k2=100.0, c2=2.06852797, c4=0.02745631,
                           c5=0.01473469)


@dataclass(frozen=True)
class DroneProfile:
    """One aircraft; every field in SI units except ``battery_wh``.

    ``reserve`` is the fraction of the usable energy a trip may not spend (landing
    reserve); ``cruise_altitude_m``, ``climb_speed`` and ``descent_speed`` (m/s) set
    take-off and landing; ``liu`` holds the airframe's power-model coefficients.
    """

    id: str
    mass_kg: float
    max_payload_kg: float
    cruise_airspeed: float
    battery_wh: float
    usable_fraction: float
    reserve: float
    cruise_altitude_m: float
    climb_speed: float
    descent_speed: float
    liu: LiuCoefficients

    def __post_init__(self) -> None:
        """One-line :class:`DroneProfileError` for a profile that cannot fly."""
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("id", "liu"):
                continue
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise DroneProfileError(f"drone {self.id}: {f.name} must be a finite number, "
                                        f"got {value!r}")
        checks = [
            (self.mass_kg > 0, f"mass_kg must be positive, got {self.mass_kg}"),
            (0 < self.max_payload_kg <= k.PAYLOAD_MAX_KG,
             (f"max_payload_kg must be in (0, {k.PAYLOAD_MAX_KG}] (the configuration box), "
              f"got {self.max_payload_kg}")),
            (self.cruise_airspeed > k.WIND_SPEED_MAX,
             (f"cruise_airspeed {self.cruise_airspeed} m/s cannot hold a track against the "
              f"largest wind {k.WIND_SPEED_MAX} m/s; it must be faster")),
            (self.battery_wh > 0, f"battery_wh must be positive, got {self.battery_wh}"),
            (0 < self.usable_fraction <= 1,
             f"usable_fraction must be in (0, 1], got {self.usable_fraction}"),
            (0 <= self.reserve < 1, f"reserve must be in [0, 1), got {self.reserve}"),
            (self.cruise_altitude_m >= 0,
             f"cruise_altitude_m must be >= 0, got {self.cruise_altitude_m}"),
            (self.climb_speed > 0, f"climb_speed must be positive, got {self.climb_speed}"),
            (self.descent_speed > 0,
             f"descent_speed must be positive, got {self.descent_speed}"),
        ]
        for ok, message in checks:
            if not ok:
                raise DroneProfileError(f"drone {self.id}: {message}")

    @property
    def budget_j(self) -> float:
        """Joules a trip may spend: the usable battery energy less the reserve."""
        return self.battery_wh * J_PER_WH * self.usable_fraction * (1.0 - self.reserve)

    def check_payload(self, payload_kg: float) -> None:
        """Raise :class:`DroneProfileError` for a payload above the maximum."""
        if payload_kg > self.max_payload_kg:
            raise DroneProfileError(
                f"payload {payload_kg} kg is above drone {self.id}'s maximum payload "
                f"{self.max_payload_kg} kg")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (the ``FILE.json`` format)."""
        return asdict(self)


# DJI Matrice 100 as flown in the CMU dataset (Rodrigues et al. 2021): 3.71 kg with its
# sensors; payloads flown 0-0.5 kg. Two batteries fit it (DJI's M100 specifications):
# TB47D 4,500 mAh at 22.2 V = 99.9 Wh, and TB48D 5,700 mAh at 22.8 V = 129.96 Wh.
# Cruise 12 m/s airspeed (the CMU flights' programmed ground speeds span 4-12 m/s; the
# model needs an airspeed above the 10 m/s largest wind). 20% landing reserve. Cruise
# altitude 50 m (CMU flew 25-100 m). Vertical speeds from the CMU power and altitude
# traces (issue 19): climbs run at 2.5-3.1 m/s, descents at 1.0-1.6 m/s; the defaults are
# the middles, 2.8 up and 1.3 down (until 2.0 m/s down was assumed, 22% too cheap a leg).
M100_TB48D = DroneProfile(id="m100-tb48d", mass_kg=3.71, max_payload_kg=1.0,
                          cruise_airspeed=12.0, battery_wh=129.96, usable_fraction=1.0,
                          reserve=0.2, cruise_altitude_m=50.0, climb_speed=2.8,
                          descent_speed=1.3, liu=M100_LIU)
M100_TB47D = replace(M100_TB48D, id="m100-tb47d", battery_wh=99.9)
# ``m100`` is the TB48D under its old name: the battery the profile always assumed, so a
# spec naming ``drone=m100`` keeps its budget.
M100 = replace(M100_TB48D, id="m100")

# 3DR IRIS+ (Liu et al.'s aircraft): 1.282 kg with battery, 0.4 kg payload, 5.1 Ah 3S
# (11.1 V) pack = 56.61 Wh (3DR spec sheet); cruise 12 m/s, the same reserve; no traces of
# its vertical speeds here, so it keeps the old 2.5 m/s up and 2.0 m/s down.
IRIS = DroneProfile(id="iris", mass_kg=1.282, max_payload_kg=0.4, cruise_airspeed=12.0,
                    battery_wh=56.61, usable_fraction=1.0, reserve=0.2,
                    cruise_altitude_m=50.0, climb_speed=2.5, descent_speed=2.0,
                    liu=IRIS_PLUS_LIU)

DRONES: dict[str, DroneProfile] = {"m100": M100, "m100-tb47d": M100_TB47D,
                                   "m100-tb48d": M100_TB48D, "iris": IRIS}


def profile_from_dict(data: Any, *, source: str) -> DroneProfile:
    """A profile from its JSON form; missing fields take the ``m100`` values."""
    if not isinstance(data, dict):
        raise DroneProfileError(f"{source}: a drone profile must be a JSON object")
    known = {f.name for f in fields(DroneProfile)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise DroneProfileError(f"{source}: unknown drone profile keys {', '.join(unknown)}; "
                                f"known: {', '.join(sorted(known))}")
    values = dict(data)
    if "id" in values and not (isinstance(values["id"], str) and 0 < len(values["id"]) <= 64):
        raise DroneProfileError(f"{source}: 'id' must be a name of 1-64 characters")
    liu = values.pop("liu", None)
    if liu is not None:
        if not isinstance(liu, dict):
            raise DroneProfileError(f"{source}: 'liu' must be an object of coefficients")
        try:
            values["liu"] = LiuCoefficients(**liu)
        except TypeError as exc:
            raise DroneProfileError(f"{source}: bad liu coefficients ({exc})") from None
    values.setdefault("id", Path(source).stem)
    try:
        return replace(M100, **values)
    except (TypeError, DroneProfileError) as exc:  # the profile's own checks: name the file
        raise DroneProfileError(f"{source}: {exc}") from None


def resolve_drone(name: str | DroneProfile | None) -> DroneProfile | None:
    """A built-in name (``DRONES``), a profile ``FILE.json``, a profile, or ``None``."""
    if name is None or isinstance(name, DroneProfile):
        return name
    if name in DRONES:
        return DRONES[name]
    path = Path(name)
    if path.suffix.lower() != ".json":
        raise DroneProfileError(f"unknown drone {name!r}; known drones: "
                                f"{', '.join(sorted(DRONES))}, or a profile FILE.json")
    data = read_json(path, what="drone profile", error=DroneProfileError)
    return profile_from_dict(data, source=name)
