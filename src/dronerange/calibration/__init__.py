"""Calibrate an energy model's constants from flight logs or the service's own telemetry.

:func:`~dronerange.calibration.logs.read_logs` reads the CMU M100 dataset layout
(phases in :mod:`~dronerange.calibration.phases`), :func:`~dronerange.calibration.heldout.calibrate`
fits ``liu`` or ``paper`` (:mod:`~dronerange.calibration.fit`) with a k-fold held-out
error and the baseline of the starting constants,
:func:`~dronerange.calibration.servicelog.calibrate_from_db` fits from a base's SQLite
log. ``dronerange calibrate`` is the command.
"""

from __future__ import annotations

from dronerange.calibration.heldout import Calibration, calibrate
from dronerange.calibration.logs import Flight, FlightLogs, read_logs

__all__ = ["Calibration", "Flight", "FlightLogs", "calibrate", "read_logs"]
