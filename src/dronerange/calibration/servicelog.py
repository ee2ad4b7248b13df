"""Calibrate from a base's own SQLite log: energy per edge flown under a known configuration.

The service stores, per delivery, its configuration and, per edge flown, the
measured joules (outbound loaded, return empty). The map spec in the log's ``meta``
table names the world, whose geometry and felt wind (shelter) give each edge's
flight time (``liu``) or eq. 3's wind factor (``paper``). The telemetry carries no
per-edge wind or airspeed, so only what the edge energies see can be learned: for
``liu`` at one cruise airspeed that is the power as a function of payload, so the
fit is a ridge pull (weight 1e-3) toward the drone's coefficients plus the relative
least squares of the edge energies. Held-out error: k-fold over deliveries (each
delivery's trip energy); the baseline is the same error of the starting constants (the
drone's liu coefficients, or eq. 3's default scales at the drone's mass and airspeed).
"""

from __future__ import annotations

import sqlite3
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares, lsq_linear

from dronerange.calibration.fit import LIU_FITTED
from dronerange.calibration.heldout import Calibration
from dronerange.configuration import Configuration
from dronerange.errors import FlightLogError
from dronerange.graph import FloatArray
from dronerange.maps import World, load_world
from dronerange.physics.base import EnergyModel
from dronerange.physics.drones import DroneProfile, LiuCoefficients
from dronerange.physics.liu import LiuModel
from dronerange.physics.paper import DEFAULT as PAPER_DEFAULT
from dronerange.physics.paper import PaperModel

RIDGE = 1e-3
_QUERY = ("SELECT d.id, d.payload_kg, d.wind_speed, d.wind_direction_deg, m.leg, m.edge,"
          " m.energy_j FROM telemetry t JOIN deliveries d ON d.id = t.delivery_id"
          " JOIN measurements m ON m.delivery_id = t.delivery_id ORDER BY t.seq, m.leg, m.idx")


def read_db(path: Path) -> tuple[str, list[tuple[int, Configuration, np.ndarray, float]]]:
    """The log's map spec and ``(delivery, leg configuration, edges, joules)`` rows."""
    if not path.is_file():
        raise FlightLogError(f"{path}: no such database")
    try:
        # A URI with the path percent-encoded: '#', '?' and '%' in a name stay the name's.
        conn = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
        try:
            meta = dict(conn.execute("SELECT key, value FROM meta").fetchall())
            rows = conn.execute(_QUERY).fetchall()
        finally:
            conn.close()
    except sqlite3.Error as exc:
        raise FlightLogError(f"{path}: not a dronerange service log ({exc})") from None
    if "map" not in meta:
        raise FlightLogError(f"{path}: the log names no map (meta table has no 'map')")
    out = []
    for n, (delivery, payload, speed, direction, leg, edge, joules) in enumerate(rows):
        if not np.isfinite(joules) or joules <= 0:
            raise FlightLogError(f"{path}: measurement row {n + 1} (delivery {delivery}) has "
                                 f"energy {joules!r} J; must be positive")
        config = Configuration(payload if leg == "outbound" else 0.0, speed, direction)
        out.append((int(delivery), config, np.array([int(edge)]), float(joules)))
    if not out:
        raise FlightLogError(f"{path}: the log holds no telemetry yet")
    return str(meta["map"]), out


def _groups(rows: list[tuple[int, Configuration, np.ndarray, float]]
            ) -> dict[Configuration, tuple[list[int], list[int], list[float]]]:
    """Measurements grouped by leg configuration: (delivery ids, edges, joules)."""
    groups: dict[Configuration, tuple[list[int], list[int], list[float]]] = {}
    for delivery, config, edges, joules in rows:
        d, e, j = groups.setdefault(config, ([], [], []))
        d.append(delivery)
        e.append(int(edges[0]))
        j.append(joules)
    return groups


def _fit_db(world: World, rows: list[tuple[int, Configuration, np.ndarray, float]],
            model: str, drone: DroneProfile) -> EnergyModel:
    groups = _groups(rows)
    measured = np.concatenate([np.asarray(j) for _, _, j in groups.values()])
    if model == "liu":
        seconds = [(LiuModel(drone=drone).seconds_per_edge(world.graph, world.shelter, c)[e],
                    c.payload_kg) for c, (_, e, _) in groups.items()]
        prior = drone.liu
        start = np.array([getattr(prior, name) for name in LIU_FITTED])

        def coef_of(x: FloatArray) -> LiuCoefficients:
            return replace(prior, **dict(zip(LIU_FITTED, (start * np.exp(x)).tolist(),
                                             strict=True)))

        def residuals(x: FloatArray) -> FloatArray:
            fitted = LiuModel(drone=drone, coefficients=coef_of(x))
            pred = np.concatenate([s * fitted.cruise_power_w(p) for s, p in seconds])
            return np.concatenate([(pred - measured) / measured, RIDGE * x])

        fit = least_squares(residuals, np.zeros(len(start)), xtol=1e-12, ftol=1e-12,
                            bounds=(-5.0, 5.0))
        return LiuModel(drone=drone, coefficients=coef_of(fit.x))
    if model == "paper":
        unit = PaperModel(ad=1.0, b=1.0, c=0.0, mass_kg=drone.mass_kg,
                          airspeed=drone.cruise_airspeed)
        calm = PaperModel(ad=1.0, b=0.0, c=1.0, mass_kg=drone.mass_kg,
                          airspeed=drone.cruise_airspeed)
        features = np.column_stack([
            np.concatenate([unit.edge_energy(world.graph, world.shelter, c)[e]
                            for c, (_, e, _) in groups.items()]),
            np.concatenate([calm.edge_energy(world.graph, world.shelter, c)[e]
                            for c, (_, e, _) in groups.items()])])
        fit = lsq_linear(features / measured[:, None], np.ones(len(measured)),
                         bounds=(0.0, np.inf))
        return PaperModel(ad=1.0, b=float(fit.x[0]), c=float(fit.x[1]), mass_kg=drone.mass_kg,
                          airspeed=drone.cruise_airspeed)
    raise FlightLogError(f"unknown model {model!r} to calibrate; known: liu, paper")


def calibrate_from_db(path: Path, *, model: str, drone: DroneProfile, folds: int = 5,
                      trusted: set[int] | None = None) -> Calibration:
    """Fit ``model`` to the log's edge energies; held-out error by k-fold over deliveries.

    ``trusted``: fit only these deliveries' reports (those the base's belief learned;
    :func:`dronerange.service.trusted.learned_deliveries`), so that reports the service
    held out of its belief, a faulty drone's, stay out of the fit too.
    """
    spec, rows = read_db(path)
    left_out = 0
    if trusted is not None:
        reported = {r[0] for r in rows}
        rows = [r for r in rows if r[0] in trusted]
        left_out = len(reported) - len({r[0] for r in rows})
    world = load_world(spec)
    deliveries = np.array(sorted({r[0] for r in rows}))
    if len(deliveries) < 2:
        raise FlightLogError(f"{path}: at least 2 reported deliveries are needed" + (
            f" ({left_out} more were held out of the base's belief)" if left_out else ""))
    k = max(2, min(folds, len(deliveries)))
    fold_of = {int(d): i % k for i, d in enumerate(deliveries)}
    measured = {int(d): 0.0 for d in deliveries}
    predicted = dict(measured)
    for f in range(k):
        fitted = _fit_db(world, [r for r in rows if fold_of[r[0]] != f], model, drone)
        for delivery, config, edges, joules in (r for r in rows if fold_of[r[0]] == f):
            measured[delivery] += joules
            predicted[delivery] += float(
                fitted.edge_energy(world.graph, world.shelter, config)[edges].sum())
    final = _fit_db(world, rows, model, drone)
    start: EnergyModel = (LiuModel(drone=drone) if model == "liu" else PaperModel(
        ad=PAPER_DEFAULT.ad, b=PAPER_DEFAULT.b, c=PAPER_DEFAULT.c, mass_kg=drone.mass_kg,
        airspeed=drone.cruise_airspeed))
    baseline = dict.fromkeys(measured, 0.0)
    for delivery, config, edges, _ in rows:
        baseline[delivery] += float(start.edge_energy(world.graph, world.shelter,
                                                      config)[edges].sum())
    errors = [abs(predicted[d] - measured[d]) / measured[d] for d in measured]
    flights = [{"flight": str(d), "measured_j": measured[d], "predicted_j": predicted[d],
                "baseline_j": baseline[d], "error": (predicted[d] - measured[d]) / measured[d],
                "negative_current_rows": 0} for d in measured]
    constants = {key: float(v) for key, v in final.describe()["constants"].items()}
    warnings = ([f"{left_out} reported deliveries held out of the base's belief (a "
                 "quarantined drone's, or discarded) are left out of the fit"]
                if left_out else [])
    return Calibration(model=final, constants=constants, heldout_mape=float(np.mean(errors)),
                       flights=flights, baseline_mape=float(np.mean(
                           [abs(baseline[d] - measured[d]) / measured[d] for d in measured])),
                       warnings=warnings)
