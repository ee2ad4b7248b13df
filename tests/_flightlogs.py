"""Synthetic flight logs in the CMU M100 dataset's layout, written from a known Liu model.

Each flight: 3 s on the ground (motors off: the current is sensor noise around 0, so
some rows are negative), a climb at ``CLIMB_MS``, cruise legs at the programmed ground
speed in a steady wind (a multi-level flight climbs between its levels), a descent at
``DESCENT_MS``, 3 s on the ground; ``hz`` samples per second. A hover flight (route H)
climbs to ``hover_m`` at 1 m/s and holds it. The battery current is the model's power
over the voltage, times one per-flight factor ``exp(noise z - noise^2 / 2)`` when
``noise > 0``. Quirks per flight (``quirks={index: {...}}``): ``drift_m`` (the barometer
drifts linearly to read that much higher at the end), ``start_in_air`` / ``end_in_air``
(the log starts in cruise / stops in cruise), ``payload_g``, ``payload_as_kg``
(parameters.csv holds the payload in kilograms), ``factor`` (a fixed current factor).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from dronerange.physics.drones import DroneProfile, LiuCoefficients
from dronerange.physics.liu import liu_power_w

HZ = 5.0
CLIMB_MS = 2.8
DESCENT_MS = 1.3
GROUND_AMPS_SD = 0.3


def flight_frame(coef: LiuCoefficients, drone: DroneProfile, *, payload_kg: float,
                 speed: float, levels: list[float], wind_from: tuple[float, float],
                 headings_deg: list[float], leg_s: float, factor: float,
                 rng: np.random.Generator, hz: float = HZ, hover_m: float | None = None,
                 drift_m: float = 0.0, start_in_air: bool = False,
                 end_in_air: bool = False) -> pd.DataFrame:
    """One flight's samples (the CMU columns)."""
    dt = 1.0 / hz
    parts: list[tuple[float, float, float, float, bool]] = []  # (s, v_e, v_n, v_z, motors)
    parts.append((3.0, 0.0, 0.0, 0.0, False))
    if hover_m is not None:
        parts += [(hover_m / 1.0, 0.0, 0.0, 1.0, True), (leg_s, 0.0, 0.0, 0.0, True),
                  (hover_m / 1.0, 0.0, 0.0, -1.0, True)]
    else:
        height = 0.0
        for level, h in zip(levels, headings_deg, strict=False):
            parts.append(((level - height) / CLIMB_MS, 0.0, 0.0, CLIMB_MS, True))
            r = math.radians(h)
            parts.append((leg_s, speed * math.sin(r), speed * math.cos(r), 0.0, True))
            height = level
        parts.append((height / DESCENT_MS, 0.0, 0.0, -DESCENT_MS, True))
    parts.append((3.0, 0.0, 0.0, 0.0, False))
    rows = []
    for seconds, ve, vn, vz, motors in parts:
        rows += [(ve, vn, vz, motors)] * max(1, round(seconds * hz))
    v = np.array(rows, dtype=float)
    motors = v[:, 3] > 0
    n = len(v)
    t = np.arange(n) * dt
    z = 200.0 + np.concatenate([[0.0], np.cumsum(v[:-1, 2] * dt)])
    apparent = np.array(wind_from) + v[:, :2]  # airspeed ("from") = wind + ground velocity
    apparent[~motors] = wind_from  # on the ground the anemometer feels the wind alone
    airspeed = np.hypot(apparent[:, 0], apparent[:, 1])
    angle = np.degrees(np.arctan2(apparent[:, 0], apparent[:, 1])) % 360.0
    power = liu_power_w(coef, drone.mass_kg + payload_kg, airspeed, v[:, 2])
    volts = 25.0 - 0.002 * t
    amps = np.where(motors, power * factor / volts, rng.normal(0.0, GROUND_AMPS_SD, n))
    east = np.concatenate([[0.0], np.cumsum(v[:-1, 0] * dt)])
    north = np.concatenate([[0.0], np.cumsum(v[:-1, 1] * dt)])
    z_read = z + drift_m * t / t[-1]
    zeros = np.zeros(n)
    frame = pd.DataFrame({
        "time": t, "wind_speed": airspeed, "wind_angle": angle, "battery_voltage": volts,
        "battery_current": amps,
        "position_x": -79.78 + east / 85_000.0, "position_y": 40.46 + north / 111_000.0,
        "position_z": z_read, "orientation_x": zeros, "orientation_y": zeros,
        "orientation_z": zeros, "orientation_w": zeros + 1.0, "velocity_x": v[:, 0],
        "velocity_y": v[:, 1], "velocity_z": v[:, 2], "angular_x": zeros,
        "angular_y": zeros, "angular_z": zeros, "linear_acceleration_x": zeros,
        "linear_acceleration_y": zeros, "linear_acceleration_z": zeros + 9.81})
    cruise = np.flatnonzero(motors & (v[:, 2] == 0))
    first = int(cruise[0]) if start_in_air else 0
    last = int(cruise[-1]) + 1 if end_in_air else n
    frame = frame.iloc[first:last].reset_index(drop=True)
    frame["time"] -= frame["time"].iloc[0]
    return frame


def write_logs(root: Path, coef: LiuCoefficients, drone: DroneProfile, *,
               flights: int = 12, noise: float = 0.0, seed: int = 0, hz: float = HZ,
               hover_m: float = 10.0, leg_s: float = 60.0,
               quirks: dict[int, dict[str, Any]] | None = None) -> Path:
    """``flights`` random R-route flights (R7 flies three levels), one hover (H), one A1."""
    rng = np.random.default_rng(seed)
    quirks = quirks or {}
    (root / "flights").mkdir(parents=True, exist_ok=True)
    params = []
    for i in range(flights + 2):
        route = "A1" if i == flights + 1 else "H" if i == flights else f"R{1 + i % 7}"
        payload_g = float(rng.choice([0, 250, 500]))
        speed = 0.0 if route == "H" else float(rng.choice([4, 6, 8, 10, 12]))
        levels = ([25.0, 50.0, 100.0] if route == "R7"
                  else [float(rng.choice([25, 50, 75, 100]))])
        wind = tuple(rng.uniform(-4, 4, 2))
        factor = math.exp(noise * rng.standard_normal() - noise**2 / 2) if noise else 1.0
        headings = list(rng.uniform(0, 360, 3))
        quirk = dict(quirks.get(i, {}))
        payload_g = float(quirk.pop("payload_g", payload_g))
        as_kg = quirk.pop("payload_as_kg", False)
        factor = quirk.pop("factor", factor)
        frame = flight_frame(coef, drone, payload_kg=payload_g / 1000, speed=speed,
                             levels=levels, wind_from=(float(wind[0]), float(wind[1])),
                             headings_deg=headings, leg_s=leg_s, factor=factor, rng=rng,
                             hz=hz, hover_m=hover_m if route == "H" else None, **quirk)
        if route == "A1":
            frame["position_z"] = 200.0
            frame[["velocity_x", "velocity_y", "velocity_z"]] = 0.0
        flight = str(i + 1)
        frame.to_csv(root / "flights" / f"{flight}.csv", index=False)
        params.append({"flight": flight, "speed": speed,
                       "payload": payload_g / 1000 if as_kg else payload_g,
                       "altitude": "-".join(f"{a:g}" for a in levels), "date": "2019-04-07",
                       "local_time": "10:00", "route": route})
    pd.DataFrame(params).to_csv(root / "parameters.csv", index=False)
    return root
