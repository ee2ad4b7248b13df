"""The energy-model registry, calibrated model files, and ``--physics`` resolution.

``physics=`` (map key) and ``--physics`` take a registered id (``paper``, ``liu``),
a model file written by ``dronerange calibrate --out``, or such a file with
``+prior`` after it: its model, with the belief prior widened by the fit's spread
(:mod:`~dronerange.physics.fitprior`). Each registered entry
point is a factory ``f(drone=None) -> EnergyModel``.

Model file (JSON)::

    {"format": "dronerange-energy-model", "format_version": 1, "model": "liu",
     "constants": {"k1": ..., "k2": ..., "c2": ..., "c4": ..., "c5": ...},
     "drone": {...profile fields...}, "prior_k_j_per_m": ..., "made_by": "...",
     "covariance": {"names": [...], "matrix": [[...]]}, "standard_errors": {...},
     "prior_spread": ..., "heldout_mape": ..., "baseline_mape": ..., "vertical": {...}}

The file's constants are the ground truth; the belief prior's scale ``k`` is the
model's own calm-air joules per metre (recorded as ``prior_k_j_per_m``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from dronerange.errors import EnergyModelError
from dronerange.inputfiles import read_json
from dronerange.physics.base import EnergyModel
from dronerange.physics.drones import (
    DroneProfile,
    LiuCoefficients,
    profile_from_dict,
    resolve_drone,
)
from dronerange.physics.fitprior import SUFFIX as FIT_PRIOR_SUFFIX
from dronerange.physics.fitprior import fit_prior_from_file
from dronerange.physics.liu import LiuModel
from dronerange.physics.paper import DEFAULT, PaperModel
from dronerange.registry import Registry

MODEL_FILE_FORMAT = "dronerange-energy-model"


def paper_model(drone: DroneProfile | None = None) -> EnergyModel:
    """Eq. 3 with the default constants (the paper's drone; ``drone`` sets only the budget)."""
    return DEFAULT


def liu_model(drone: DroneProfile | None = None) -> EnergyModel:
    """Liu et al. 2017 with ``drone``'s coefficients (default ``m100``)."""
    return LiuModel(drone=drone) if drone is not None else LiuModel()


energy_models: Registry[EnergyModel] = Registry("energy model")
energy_models.plugin(paper_model, id=PaperModel.id, version=PaperModel.version,
                     summary="the paper's eq. 3 with building shelter (default)")
energy_models.plugin(liu_model, id=LiuModel.id, version=LiuModel.version,
                     summary="Liu et al. 2017 multirotor power x time at cruise airspeed")


def model_to_file_dict(model: EnergyModel, **extra: Any) -> dict[str, Any]:
    """The JSON form of a model (what ``calibrate --out`` writes)."""
    desc = model.describe()
    data: dict[str, Any] = {"format": MODEL_FILE_FORMAT, "format_version": 1,
                            "model": desc["model"], "constants": desc["constants"]}
    if "drone" in desc:
        data["drone"] = desc["drone"]
    data["prior_k_j_per_m"] = model.prior_k_j_per_m
    data.update(extra)
    return data


def model_from_file_dict(data: Any, *, source: str,
                         drone: DroneProfile | None = None) -> EnergyModel:
    """A model from its JSON form; ``drone`` overrides the file's profile (not its constants)."""
    if not isinstance(data, dict) or data.get("format") != MODEL_FILE_FORMAT:
        raise EnergyModelError(f"{source}: not a dronerange energy model file "
                               f"(expected \"format\": \"{MODEL_FILE_FORMAT}\")")
    constants = data.get("constants")
    if not isinstance(constants, dict):
        raise EnergyModelError(f"{source}: 'constants' must be an object")
    for key, value in constants.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                math.isfinite(value) and value >= 0):
            raise EnergyModelError(f"{source}: constant {key} must be a finite number >= 0, "
                                   f"got {value!r}")
    kind = data.get("model")
    try:
        if kind == "paper":
            return PaperModel(**{key: float(v) for key, v in constants.items()})
        if kind == "liu":
            profile = drone or (profile_from_dict(data["drone"], source=source)
                                if "drone" in data else None)
            coef = LiuCoefficients(**{key: float(v) for key, v in constants.items()})
            return LiuModel(drone=profile, coefficients=coef) if profile else LiuModel(
                coefficients=coef)
    except (TypeError, ValueError) as exc:
        raise EnergyModelError(f"{source}: bad constants ({exc})") from None
    raise EnergyModelError(f"{source}: unknown model {kind!r}; known: liu, paper")


def read_model_file(path: str | Path) -> Any:
    """A model file's JSON (bounded and strict: :func:`dronerange.inputfiles.read_json`)."""
    return read_json(path, what="energy model file", error=EnergyModelError)


def load_model_file(path: str | Path, *, drone: DroneProfile | None = None) -> EnergyModel:
    """Read a calibrated model file."""
    return model_from_file_dict(read_model_file(path), source=str(path), drone=drone)


def resolve_energy_model(physics: str | EnergyModel | None = None,
                         drone: str | DroneProfile | None = None) -> EnergyModel:
    """The model ``physics`` names (an id or a ``.json`` model file) for ``drone``."""
    if isinstance(physics, EnergyModel):
        return physics
    profile = resolve_drone(drone)
    if physics is None or physics == "paper":
        return DEFAULT
    if physics in energy_models:
        return energy_models.make(physics, drone=profile)
    if physics.lower().endswith(".json" + FIT_PRIOR_SUFFIX):
        path = physics[:-len(FIT_PRIOR_SUFFIX)]
        data = read_model_file(path)
        model = model_from_file_dict(data, source=path, drone=profile)
        return fit_prior_from_file(data, model, source=path)
    if Path(physics).suffix.lower() == ".json":
        return load_model_file(physics, drone=profile)
    raise EnergyModelError(f"unknown energy model {physics!r}; known: "
                           f"{', '.join(energy_models.ids())}, or a calibrated FILE.json")
