"""``calibrate``: the fit on every flight, its k-fold held-out error, and what it is worth.

* **Folds** over flights (flights sorted by id, fold = index mod k): each fold's fit
  sees only the other folds' flights and predicts its own; ``heldout_mape`` is the mean
  ``|p - m| / m`` of the flights' airborne (liu) or cruise (paper) energies.
* **Baseline**: the same error of the starting constants (the drone's published liu
  coefficients; eq. 3's defaults for paper), which nothing was fitted to.
  ``beat_baseline`` says whether the fit beat them.
* **Per phase**: the same error of each flight's climb, cruise and descent energies.
* **Vertical**: climb and descent rates (median vertical speed) and powers (energy over
  time) measured over every flight, written to the fitted profile.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from dronerange.calibration.design import Design, build_design
from dronerange.calibration.fit import (
    Fit,
    fit_liu,
    fit_paper,
    liu_segment_energy,
    paper_features,
)
from dronerange.calibration.logs import Flight, FlightLogs
from dronerange.calibration.phases import CLIMB, CRUISE, DESCENT, PHASE_NAMES
from dronerange.errors import FlightLogError
from dronerange.graph import FloatArray
from dronerange.physics.base import EnergyModel
from dronerange.physics.drones import DroneProfile
from dronerange.physics.fitprior import predictive_spread
from dronerange.physics.liu import LiuModel
from dronerange.physics.paper import DEFAULT as PAPER_DEFAULT
from dronerange.physics.paper import PaperModel

MIN_VERTICAL_SAMPLES = 10  # fewer climb (descent) samples than this: the profile's rate stays


@dataclass
class Calibration:
    """A fitted model, its constants and their spread, and its errors held out and at start."""

    model: EnergyModel
    constants: dict[str, float]
    heldout_mape: float
    flights: list[dict[str, Any]] = field(default_factory=list)
    baseline_mape: float | None = None
    skipped: list[dict[str, str]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    covariance: dict[str, Any] | None = None
    standard_errors: dict[str, float] = field(default_factory=dict)
    prior_spread: float | None = None
    phases: dict[str, float] = field(default_factory=dict)
    vertical: dict[str, float] = field(default_factory=dict)
    negative_current_rows: int = 0

    @property
    def beat_baseline(self) -> bool | None:
        """Whether the held-out error is below the starting constants' (None: no baseline)."""
        return None if self.baseline_mape is None else self.heldout_mape < self.baseline_mape

    def to_json(self) -> dict[str, Any]:
        """The ``calibrate --json`` object."""
        return {"model": self.model.id, "constants": self.constants,
                "standard_errors": self.standard_errors, "covariance": self.covariance,
                "prior_spread": self.prior_spread, "heldout_mape": self.heldout_mape,
                "baseline_mape": self.baseline_mape, "beat_baseline": self.beat_baseline,
                "phase_mape": self.phases, "vertical": self.vertical,
                "fitted_flights": len(self.flights), "flights": self.flights,
                "skipped": self.skipped, "warnings": self.warnings,
                "negative_current_rows": self.negative_current_rows}

    def file_extra(self) -> dict[str, Any]:
        """What a model file written from this calibration carries beside its constants."""
        return {"heldout_mape": self.heldout_mape, "baseline_mape": self.baseline_mape,
                "flights": len(self.flights), "covariance": self.covariance,
                "standard_errors": self.standard_errors, "prior_spread": self.prior_spread,
                "vertical": self.vertical}


def fold_masks(n: int, k: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(train, test)`` boolean masks over ``n`` flights: fold ``f`` tests index mod k == f."""
    fold = np.arange(n) % k
    return [(fold != f, fold == f) for f in range(k)]


def _mape(predicted: FloatArray, measured: FloatArray) -> float:
    used = measured > 0
    return float(np.mean(np.abs(predicted[used] - measured[used]) / measured[used]))


def _vertical(flights: list[Flight], design: Design) -> dict[str, float]:
    """Median climb and descent rates (m/s) and their mean measured powers (W)."""
    out: dict[str, float] = {}
    for phase, name, sign in ((CLIMB, "climb", 1.0), (DESCENT, "descent", -1.0)):
        speeds = np.concatenate([sign * f.v_z[f.phase == phase] for f in flights])
        rows = design.phase_of == phase
        if len(speeds) >= MIN_VERTICAL_SAMPLES and design.seconds[rows].sum() > 0:
            out[f"{name}_speed_ms"] = float(np.median(speeds))
            out[f"{name}_power_w"] = float(design.measured_j[rows].sum()
                                           / design.seconds[rows].sum())
    return out


def _per_flight(measured: FloatArray, predicted: FloatArray, baseline: FloatArray,
                owner: np.ndarray, phase_of: np.ndarray, n: int
                ) -> tuple[dict[str, FloatArray], dict[int, dict[str, FloatArray]]]:
    """Per-flight sums of the segment energies, overall and per phase."""
    def per(values: FloatArray, rows: np.ndarray) -> FloatArray:
        return np.asarray(np.bincount(owner[rows], weights=values[rows], minlength=n),
                          dtype=np.float64)

    every = np.ones(len(measured), dtype=bool)
    total = {"m": per(measured, every), "p": per(predicted, every), "b": per(baseline, every)}
    phases = {int(ph): {"m": per(measured, phase_of == ph), "p": per(predicted, phase_of == ph)}
              for ph in np.unique(phase_of)}
    return total, phases


class _LiuProblem:
    """Liu's fit on the segments of every flight."""

    def __init__(self, flights: list[Flight], drone: DroneProfile) -> None:
        self.drone, self.flights = drone, flights
        self.design = build_design(flights, drone.mass_kg)
        self.measured, self.owner = self.design.measured_j, self.design.flight_of
        self.phase_of = self.design.phase_of

    def fit(self, train: np.ndarray) -> Fit:
        return fit_liu(self.design.restrict(train), self.drone)

    def predict(self, fit: Fit, test: np.ndarray) -> FloatArray:
        assert isinstance(fit.model, LiuModel)
        return liu_segment_energy(fit.model.coef, self.design.restrict(test))

    def baseline(self) -> FloatArray:
        return liu_segment_energy(self.drone.liu, self.design)

    def finish(self, model: EnergyModel) -> tuple[EnergyModel, dict[str, float]]:
        """The fitted model flying the measured vertical rates, and those measurements."""
        vertical = _vertical(self.flights, self.design)
        assert isinstance(model, LiuModel)
        rates = {key: vertical[f"{name}_speed_ms"] for key, name in
                 (("climb_speed", "climb"), ("descent_speed", "descent"))
                 if f"{name}_speed_ms" in vertical}
        profile = replace(model.drone, **rates)  # type: ignore[arg-type]
        return LiuModel(drone=profile, coefficients=model.coefficients), vertical


class _PaperProblem:
    """Eq. 3's fit on the usable cruise segments (flights without one are skipped)."""

    def __init__(self, flights: list[Flight], drone: DroneProfile,
                 skipped: list[dict[str, str]]) -> None:
        self.drone = drone
        features, measured, owner = paper_features(flights, drone)
        keep = sorted(set(owner.tolist()))
        skipped += [{"flight": f.id, "reason": "no usable cruise segment for eq. 3 (hover, "
                     "or the wind cancels the airspeed)"}
                    for i, f in enumerate(flights) if i not in keep]
        self.flights = [flights[i] for i in keep]
        remap = np.full(len(flights), -1)
        remap[keep] = np.arange(len(keep))
        self.features, self.measured, self.owner = features, measured, remap[owner]
        self.phase_of = np.full(len(measured), CRUISE)

    def fit(self, train: np.ndarray) -> Fit:
        rows = train[self.owner]
        return fit_paper(self.features[rows], self.measured[rows], self.owner[rows],
                         self.drone)

    def predict(self, fit: Fit, test: np.ndarray) -> FloatArray:
        m = fit.model
        assert isinstance(m, PaperModel)
        return np.asarray(self.features[test[self.owner]] @ np.array([m.ad * m.b, m.ad * m.c]))

    def baseline(self) -> FloatArray:
        scale = PAPER_DEFAULT.ad * np.array([PAPER_DEFAULT.b, PAPER_DEFAULT.c])
        return np.asarray(self.features @ scale)

    def finish(self, model: EnergyModel) -> tuple[EnergyModel, dict[str, float]]:
        return model, {}


def _usable(logs: FlightLogs) -> tuple[list[Flight], list[dict[str, str]]]:
    """Flights with positive airborne energy; the others skipped with the reason."""
    skipped, flights = list(logs.skipped), []
    for flight in logs.flights:
        airborne = flight.interval_energy(flight.power_w)[flight.airborne()].sum()
        if airborne > 0:
            flights.append(flight)
        else:
            skipped.append({"flight": flight.id, "reason": f"airborne energy {airborne:.0f} J "
                            "is not positive (current sign?)"})
    return flights, skipped


def calibrate(logs: FlightLogs | list[Flight], *, model: str, drone: DroneProfile,
              folds: int = 5) -> Calibration:
    """Fit ``model`` on every usable flight; held-out error from ``folds``-fold over flights."""
    if model not in ("liu", "paper"):
        raise FlightLogError(f"unknown model {model!r} to calibrate; known: liu, paper")
    if isinstance(logs, list):
        logs = FlightLogs(flights=logs)
    flights, skipped = _usable(logs)
    problem: _LiuProblem | _PaperProblem = (
        _LiuProblem(flights, drone) if model == "liu" else _PaperProblem(flights, drone, skipped))
    flights = problem.flights
    if len(flights) < 2:
        raise FlightLogError(f"at least 2 usable flights are needed for a held-out error, "
                             f"got {len(flights)}")
    k = max(2, min(folds, len(flights)))
    predicted = np.zeros(len(problem.measured))
    for train, test in fold_masks(len(flights), k):
        predicted[test[problem.owner]] = problem.predict(problem.fit(train), test)
    final = problem.fit(np.ones(len(flights), dtype=bool))
    total, phases = _per_flight(problem.measured, predicted, problem.baseline(), problem.owner,
                                problem.phase_of, len(flights))
    rows = []
    for i, flight in enumerate(flights):
        m, p = float(total["m"][i]), float(total["p"][i])
        rows.append({"flight": flight.id, "measured_j": m, "predicted_j": p,
                     "baseline_j": float(total["b"][i]), "error": (p - m) / m,
                     "phases": {PHASE_NAMES[ph]: {"measured_j": float(v["m"][i]),
                                                  "predicted_j": float(v["p"][i])}
                                for ph, v in phases.items()},
                     "negative_current_rows": flight.negative_current_rows})
    fitted, vertical = problem.finish(final.model)
    errors = np.sqrt(np.maximum(np.diag(final.covariance), 0.0))
    constants = {key: float(v) for key, v in fitted.describe()["constants"].items()}
    return Calibration(
        model=fitted, constants=constants, heldout_mape=_mape(total["p"], total["m"]),
        flights=rows, baseline_mape=_mape(total["b"], total["m"]), skipped=skipped,
        warnings=list(logs.warnings),
        covariance={"names": list(final.names), "matrix": final.covariance.tolist()},
        standard_errors=dict(zip(final.names, errors.tolist(), strict=True)),
        prior_spread=predictive_spread(fitted, final.names, final.covariance),
        phases={PHASE_NAMES[ph]: _mape(v["p"], v["m"]) for ph, v in phases.items()},
        vertical=vertical,
        negative_current_rows=sum(f.negative_current_rows for f in flights))
