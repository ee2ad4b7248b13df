"""Flight logs in the layout of the CMU DJI Matrice 100 delivery dataset, read and checked.

Rodrigues et al., "In-flight positional and energy use data set of a DJI Matrice 100
quadcopter for small package delivery", Scientific Data 8:155 (2021); data
doi 10.1184/R1/12683453 (CC BY 4.0). ``DIR/parameters.csv`` has one row per flight
(``flight, speed, payload, altitude, date, local_time, route``; payload in grams,
speed the programmed cruise ground speed) and ``DIR/flights/<flight>.csv`` the
samples (``time`` s since take-off, ``wind_speed``/``wind_angle`` from the onboard
anemometer, ``battery_voltage``/``battery_current``, ``position_*``, ``velocity_*``
ground velocity, ...).

**Wind.** The anemometer measures the air relative to the drone. Take ``wind_angle``
as the direction that apparent wind comes *from* (degrees clockwise from north,
meteorological, like ``wind_direction_deg``) and write both winds as "from" vectors
(east, north). The air's velocity over the ground is ``w = v_g - s_a u`` (``u`` the
unit vector toward where the apparent wind comes from; the drone's airspeed vector
is ``v_g - w = s_a u``), so the wind's "from" vector is ``-w = s_a u - v_g``: **the
wind over the ground is the airspeed vector minus the ground velocity** (both as
"from" vectors). A drone flying north at 10 m/s in still air reads 10 m/s from 0°,
and ``s_a u - v_g = 0``. ``velocity_x/_y`` are east and north (ENU, as the DJI ROS
SDK publishes them).

**Phases** (:mod:`~dronerange.calibration.phases`): from current, vertical speed and
altitude together, with median ground references before take-off and after landing.

**The dataset's quirks.** Negative current rows (sensor noise around zero, and
regeneration) are kept and integrated as signed; each flight counts its own.
``altitude`` may list several levels (route R7 writes ``25-50-100``). ``payload`` is in
grams; a value in (0, 5] looks like kilograms and is read as kilograms with a warning
naming the flight. Every flight of ``parameters.csv`` is either read or **skipped with
its reason**: ground tests (routes ``A1``-``A3``: Liu's model has no idle term) and
flights that never leave the ground. A log that starts or ends in the air is read with a
stated assumption and a warning naming it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from dronerange.calibration.phases import CLIMB, CRUISE, DESCENT, GROUND, detect_phases
from dronerange.errors import FlightLogError
from dronerange.graph import FloatArray

FLIGHT_COLUMNS = ("time", "wind_speed", "wind_angle", "battery_voltage", "battery_current",
                  "position_x", "position_y", "position_z", "velocity_x", "velocity_y",
                  "velocity_z")
PARAMETER_COLUMNS = ("flight", "speed", "payload", "altitude", "route")
SEGMENT_S = 20.0
GROUND_TEST_PREFIX = "A"
KG_LOOKING_MAX = 5.0  # a payload "in grams" in (0, 5] is surely kilograms
__all__ = ["CLIMB", "CRUISE", "DESCENT", "GROUND", "Flight", "FlightLogs", "read_logs"]


@dataclass(frozen=True)
class Flight:
    """One flight's samples and its parameters (SI units; payload in kg)."""

    id: str
    route: str
    payload_kg: float
    speed: float
    altitudes: tuple[float, ...]
    time: FloatArray
    power_w: FloatArray
    airspeed: FloatArray
    v_z: FloatArray
    wind_from: FloatArray  # (n, 2): east, north "from" vector of the wind over the ground
    ground_v: FloatArray  # (n, 2): east, north ground velocity
    phase: np.ndarray
    negative_current_rows: int = 0
    notes: tuple[str, ...] = ()

    @property
    def dt(self) -> FloatArray:
        """Interval lengths (s) between consecutive samples."""
        return np.diff(self.time)

    def interval_energy(self, power: FloatArray) -> FloatArray:
        """Trapezoid energy (J) of each interval for a power series at the samples."""
        return 0.5 * (power[1:] + power[:-1]) * self.dt

    def airborne(self) -> np.ndarray:
        """Intervals airborne at both ends (the touch-down interval is the motors' spin-down)."""
        return (self.phase[:-1] != GROUND) & (self.phase[1:] != GROUND)

    def segments(self) -> list[tuple[int, np.ndarray]]:
        """``(phase, interval indices)`` runs of one phase, cruise cut into <= 20 s pieces.

        An interval takes the phase of its first sample; those not airborne at both ends
        belong to no segment.
        """
        out: list[tuple[int, np.ndarray]] = []
        phase = np.where(self.airborne(), self.phase[:-1], GROUND)
        starts = np.flatnonzero(np.r_[True, phase[1:] != phase[:-1]])
        ends = np.r_[starts[1:], len(phase)]
        for a, b in zip(starts, ends, strict=True):
            if phase[a] == GROUND:
                continue
            idx = np.arange(a, b)
            if phase[a] == CRUISE:
                pieces = np.floor((self.time[idx] - self.time[a]) / SEGMENT_S).astype(int)
                out += [(CRUISE, idx[pieces == p]) for p in np.unique(pieces)]
            else:
                out.append((int(phase[a]), idx))
        return out


def _fail(path: Path, row: int | None, message: str) -> FlightLogError:
    where = f"{path}" if row is None else f"{path} row {row}"
    return FlightLogError(f"{where}: {message}")


def _read_csv(path: Path, columns: tuple[str, ...], *, only: bool = False) -> pd.DataFrame:
    """The table, checked for ``columns``; ``only`` reads just those (a flight's samples)."""
    try:
        header = pd.read_csv(path, nrows=0).columns
        missing = [c for c in columns if c not in header]
        frame = None if missing else pd.read_csv(path, usecols=list(columns) if only else None)
    except FileNotFoundError:
        raise _fail(path, None, "no such file") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError,
            ValueError) as exc:
        raise _fail(path, None, f"not a CSV table ({str(exc).splitlines()[0]})") from None
    if frame is None:
        raise _fail(path, None, f"missing column {', '.join(missing)}")
    return frame


def _numeric(path: Path, frame: pd.DataFrame, columns: tuple[str, ...]) -> pd.DataFrame:
    """The columns as floats; a non-number or NaN names its row (1 = first data row)."""
    values = frame[list(columns)]
    if not all(pd.api.types.is_numeric_dtype(values[c]) for c in columns):
        values = values.apply(pd.to_numeric, errors="coerce")
    bad = values.isna().to_numpy()
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raw = frame[columns[col]].iloc[row]
        raise _fail(path, int(row) + 1, f"{columns[col]} is not a number ({raw!r})")
    return values.astype(np.float64)


def read_flight(path: Path, *, flight: str, route: str, payload_kg: float, speed: float,
                altitudes: tuple[float, ...]) -> Flight:
    """One ``flights/<id>.csv``, checked: numbers everywhere, time increasing, volts > 0."""
    values = _numeric(path, _read_csv(path, FLIGHT_COLUMNS, only=True), FLIGHT_COLUMNS)
    if len(values) < 2:
        raise _fail(path, None, "fewer than two samples")
    t = values["time"].to_numpy()
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        r = int(back[0]) + 1
        raise _fail(path, r + 1, f"time goes backwards or repeats ({t[r]} s after {t[r - 1]} s)")
    for column in ("battery_voltage", "wind_speed"):
        negative = np.flatnonzero(values[column].to_numpy() < 0)
        if negative.size:
            r = int(negative[0])
            raise _fail(path, r + 1, f"negative {column} ({values[column].iloc[r]})")
    volts = values["battery_voltage"].to_numpy()
    amps = values["battery_current"].to_numpy()
    airspeed = values["wind_speed"].to_numpy()
    angle = np.radians(values["wind_angle"].to_numpy())
    ground_v = values[["velocity_x", "velocity_y"]].to_numpy()
    apparent_from = np.column_stack([airspeed * np.sin(angle), airspeed * np.cos(angle)])
    v_z = values["velocity_z"].to_numpy()
    power = volts * amps
    phases = detect_phases(t, power, values["position_z"].to_numpy(), v_z)
    return Flight(id=flight, route=route, payload_kg=payload_kg, speed=speed,
                  altitudes=altitudes, time=t, power_w=power, airspeed=airspeed,
                  v_z=v_z, wind_from=apparent_from - ground_v, ground_v=ground_v,
                  phase=phases.phase, negative_current_rows=int(np.sum(amps < 0)),
                  notes=phases.notes)


@dataclass
class FlightLogs:
    """The flights read, the flights skipped (with their reasons) and the warnings."""

    flights: list[Flight]
    skipped: list[dict[str, str]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


def parse_altitudes(text: str) -> tuple[float, ...]:
    """``"50"`` or a multi-level ``"25-50-100"`` (route R7) as metres; ``()`` if not numbers.

    >>> parse_altitudes("25-50-100"), parse_altitudes("50.0"), parse_altitudes("25-x")
    ((25.0, 50.0, 100.0), (50.0,), ())
    """
    try:
        levels = tuple(float(part) for part in text.strip().split("-"))
    except ValueError:
        return ()
    return levels if all(np.isfinite(levels)) and min(levels) >= 0 else ()


def read_logs(directory: str | Path) -> FlightLogs:
    """Every flight of ``parameters.csv``, read (sorted by id) or skipped with its reason."""
    root = Path(directory)
    if not root.is_dir():
        raise FlightLogError(f"{root}: no such directory (expected parameters.csv and flights/)")
    params_path = root / "parameters.csv"
    params = _read_csv(params_path, PARAMETER_COLUMNS)
    numbers = _numeric(params_path, params, ("speed", "payload"))
    out = FlightLogs(flights=[])
    seen: set[str] = set()
    for i, row in enumerate(params.itertuples(index=False)):
        flight, route = str(row.flight).strip(), str(row.route).strip()
        path = root / "flights" / f"{flight}.csv"
        if flight in seen:
            raise _fail(params_path, i + 1, f"flight {flight} is listed twice")
        seen.add(flight)
        if not path.is_file():
            raise _fail(params_path, i + 1, f"unknown flight id {flight} (no {path})")
        if route.upper().startswith(GROUND_TEST_PREFIX):
            out.skipped.append({"flight": flight, "reason": f"ground test (route {route}): "
                                "no airborne samples, and Liu's model has no idle term"})
            continue
        altitudes = parse_altitudes(str(row.altitude))
        if not altitudes:
            raise _fail(params_path, i + 1, f"altitude is not a number or a list of levels "
                        f"like 25-50-100 ({row.altitude!r})")
        payload = float(numbers["payload"].iloc[i])
        if payload < 0:
            raise _fail(params_path, i + 1, f"negative payload ({payload} g)")
        payload_kg = payload / 1000.0
        if 0 < payload <= KG_LOOKING_MAX:
            out.warnings.append(f"flight {flight}: payload {payload:g} looks like kilograms "
                                f"where grams are expected; read as {payload:g} kg")
            payload_kg = payload
        read = read_flight(path, flight=flight, route=route, payload_kg=payload_kg,
                           speed=float(numbers["speed"].iloc[i]), altitudes=altitudes)
        out.warnings += [f"flight {flight}: {note}" for note in read.notes
                         if not note.startswith("power never")]
        if not read.airborne().any():
            reason = next((n for n in read.notes if n.startswith("power never")),
                          "never airborne (no sample at flying power above the ground)")
            out.skipped.append({"flight": flight, "reason": reason})
            continue
        out.flights.append(read)
    if not out.flights:
        reasons = "; ".join(f"{s['flight']}: {s['reason']}" for s in out.skipped[:3])
        raise _fail(params_path, None, f"no flights to calibrate from ({reasons})")
    out.flights.sort(key=lambda f: f.id)
    return out
