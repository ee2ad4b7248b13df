"""Calibrate an energy model's constants from flight logs or the service's own telemetry.

:func:`~dronerange.calibration.logs.read_logs` reads the CMU M100 dataset layout
(phases in :mod:`~dronerange.calibration.phases`), :func:`~dronerange.calibration.heldout.calibrate`
fits ``liu`` or ``paper`` (:mod:`~dronerange.calibration.fit`) with a k-fold held-out
error and the baseline of the starting constants,
:func:`~dronerange.calibration.servicelog.calibrate_from_db` fits from a base's SQLite
log. ``dronerange calibrate`` is the command.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from dronerange.calibration.heldout import Calibration, calibrate
    from dronerange.calibration.logs import Flight, FlightLogs, read_logs

# PEP 562: each name is imported on first use, so importing a sibling module (or the
# command line's --help) does not pay for this package's heavy modules.
_LAZY: dict[str, tuple[str, str]] = {
    "Calibration": ("dronerange.calibration.heldout", "Calibration"),
    "Flight": ("dronerange.calibration.logs", "Flight"),
    "FlightLogs": ("dronerange.calibration.logs", "FlightLogs"),
    "calibrate": ("dronerange.calibration.heldout", "calibrate"),
    "read_logs": ("dronerange.calibration.logs", "read_logs"),
}


def __getattr__(name: str) -> Any:
    """Import a public name's module on first use (PEP 562)."""
    if name not in _LAZY:
        raise AttributeError(f"module 'dronerange.calibration' has no attribute {name!r}")
    module, attr = _LAZY[name]
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value


__all__ = ["Calibration", "Flight", "FlightLogs", "calibrate", "read_logs"]
