"""Fit an energy model's constants to flight logs: robust least squares in joules.

Energy is ``integral V I dt`` (trapezoid, signed current). Each flight's airborne part
is cut into segments (:mod:`~dronerange.calibration.design`). The residual of a
segment is its **energy error in joules**, divided by one constant (the median segment
energy of the fit, for conditioning), so a segment weighs what it costs: a 1 J ground
sample counted airborne can no longer dominate, as it did when each segment's error was
divided by its own energy. The loss is scipy's ``soft_l1`` with ``f_scale = F_SCALE``:
errors beyond a tenth of a typical segment count linearly, not squared, so one bad
flight cannot drag the constants.

* ``liu``: ``k1, c2, c4, c5`` fitted (log-parametrised, so positive); ``k2`` and ``c3``
  stay at the drone's values (level flight sees ``k1 / k2`` and ``c2`` only as their
  sum; the M100 refit's ``k2 = 100`` sits where ``sqrt(T) / k2`` no longer matters).
* ``paper``: eq. 3's two scales ``A_c D_c B_c`` and ``A_c D_c C_c`` (``ad = 1``) on
  cruise segments, from each segment's ground distance, track and mean wind.

**Uncertainty.** The covariance of the fitted constants is the sandwich estimate at the
robust solution, clustered by flight: ``G/(G-1) (J'J)^-1 (sum_f g_f g_f') (J'J)^-1``
over ``G`` flights with ``g_f = sum_{i in f} J_i r_i`` (``J`` and ``r`` the loss-weighted
Jacobian and residuals), so samples of one flight, which share that flight's error, are not counted
as independent evidence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from dronerange.calibration.design import Design
from dronerange.calibration.logs import Flight
from dronerange.calibration.phases import CRUISE
from dronerange.errors import FlightLogError
from dronerange.graph import FloatArray
from dronerange.physics.base import EnergyModel
from dronerange.physics.drones import DroneProfile, LiuCoefficients
from dronerange.physics.liu import LiuModel, liu_power_w
from dronerange.physics.paper import PaperModel

LIU_FITTED = ("k1", "c2", "c4", "c5")
PAPER_FITTED = ("b", "c")
F_SCALE = 0.1
LOG_BOUND = 5.0
MIN_ALONG_MS = 0.5  # paper: segments whose airspeed budget the wind nearly cancels are skipped


@dataclass(frozen=True)
class Fit:
    """A fitted model, the names of its free constants and their covariance."""

    model: EnergyModel
    names: tuple[str, ...]
    covariance: FloatArray


def _robust(residuals: Any, x0: FloatArray, bounds: tuple[Any, Any], flight_of: np.ndarray
            ) -> tuple[FloatArray, FloatArray]:
    """``soft_l1`` least squares; the solution and its flight-clustered covariance."""
    fit = least_squares(residuals, x0, loss="soft_l1", f_scale=F_SCALE, bounds=bounds,
                        xtol=1e-12, ftol=1e-12, gtol=1e-12)
    z = (fit.fun / F_SCALE) ** 2
    r = fit.fun / np.sqrt(np.sqrt(1.0 + z))  # sqrt(rho'(z)) f, rho'(z) = (1 + z)^-1/2
    jac = np.asarray(fit.jac)
    bread = np.linalg.pinv(jac.T @ jac)
    scores = np.zeros((int(flight_of.max()) + 1, len(x0)))
    np.add.at(scores, flight_of, jac * r[:, None])
    clusters = len(np.unique(flight_of))
    meat = scores.T @ scores * (clusters / max(clusters - 1, 1))  # small-sample correction
    return np.asarray(fit.x), bread @ meat @ bread


def liu_segment_energy(coef: LiuCoefficients, design: Design) -> FloatArray:
    """Liu's energy of every segment of ``design`` (J)."""
    power = liu_power_w(coef, design.mass_kg, design.airspeed, design.v_z)
    return np.asarray(design.weights @ power)


def fit_liu(design: Design, drone: DroneProfile) -> Fit:
    """Robust least squares of ``k1, c2, c4, c5`` on segment energies, from the drone's."""
    if design.n_segments == 0:
        raise FlightLogError("no airborne flight segments to fit")
    prior = drone.liu
    start = np.array([getattr(prior, name) for name in LIU_FITTED])
    scale = float(np.median(np.abs(design.measured_j))) or 1.0

    def coef_of(x: FloatArray) -> LiuCoefficients:
        return replace(prior, **dict(zip(LIU_FITTED, (start * np.exp(x)).tolist(),
                                         strict=True)))

    def residuals(x: FloatArray) -> FloatArray:
        return (liu_segment_energy(coef_of(x), design) - design.measured_j) / scale

    x, cov_x = _robust(residuals, np.zeros(len(start)), (-LOG_BOUND, LOG_BOUND),
                       design.flight_of)
    values = start * np.exp(x)
    return Fit(LiuModel(drone=drone, coefficients=coef_of(x)), LIU_FITTED,
               cov_x * np.outer(values, values))


def paper_features(flights: list[Flight], drone: DroneProfile
                   ) -> tuple[FloatArray, FloatArray, np.ndarray]:
    """Per usable cruise segment: ``[f_B, f_C]`` with energy ~ ``ADB f_B + ADC f_C``."""
    rows, measured, owner = [], [], []
    for f_index, flight in enumerate(flights):
        energy = flight.interval_energy(flight.power_w)
        for phase, idx in flight.segments():
            if phase != CRUISE:
                continue
            dt = flight.dt[idx]
            vg = flight.ground_v[idx]
            length = float(np.sum(np.hypot(vg[:, 0], vg[:, 1]) * dt))
            if length <= 1.0:
                continue
            heading = math.atan2(float(vg[:, 0] @ dt), float(vg[:, 1] @ dt))
            wind = flight.wind_from[idx].T @ dt / dt.sum()
            speed = math.hypot(wind[0], wind[1])
            toward = math.atan2(-wind[0], -wind[1])
            along = drone.cruise_airspeed - speed * math.cos(toward - heading)
            if along < MIN_ALONG_MS:
                continue
            va2 = along**2 + (speed * math.sin(toward - heading)) ** 2
            per = (drone.mass_kg + flight.payload_kg) * length * math.sqrt(va2) / along
            rows.append((per * va2, per))
            measured.append(energy[idx].sum())
            owner.append(f_index)
    return (np.asarray(rows, dtype=np.float64).reshape(-1, 2),
            np.asarray(measured, dtype=np.float64), np.asarray(owner, dtype=np.int64))


def fit_paper(features: FloatArray, measured: FloatArray, owner: np.ndarray,
              drone: DroneProfile) -> Fit:
    """Robust least squares (joules, bounded >= 0) of eq. 3's two scales on cruise segments."""
    if len(measured) < 2:
        raise FlightLogError(f"only {len(measured)} usable cruise segments; the paper fit "
                             "needs at least 2")
    scale = float(np.median(np.abs(measured))) or 1.0
    x0, *_ = np.linalg.lstsq(features, measured, rcond=None)
    x0 = np.maximum(x0, 1e-9)

    def residuals(x: FloatArray) -> FloatArray:
        return np.asarray((features @ x - measured) / scale)

    x, cov = _robust(residuals, x0, (0.0, np.inf), owner)
    model = PaperModel(ad=1.0, b=float(x[0]), c=float(x[1]), e=0.0, mass_kg=drone.mass_kg,
                       airspeed=drone.cruise_airspeed)
    return Fit(model, PAPER_FITTED, cov)
