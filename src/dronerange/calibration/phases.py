"""Ground, climb, cruise and descent of one flight log, from current, vertical speed and altitude.

A sample's phase is decided from three signals together:

1. **Motors.** Power above ``MOTORS_ON_FRACTION`` of the flight's 90th-percentile power
   is flying power; below it the motors are off or idling on the ground. A log whose
   power never drops that low (a constant test trace) leaves the decision to the other
   two signals.
2. **Take-off and landing.** The take-off is the start of the first climb
   (``velocity_z > VERTICAL_MS`` at flying power), the landing the end of the last
   descent. The samples before the take-off and after the landing are the ground
   windows; each one's **median** altitude is a ground reference (not the first sample:
   barometers drift and the first sample may be noisy). Between take-off and landing
   the reference moves linearly from one to the other, so a few metres of drift between
   take-off and landing are absorbed.
3. **Height.** Airborne runs from the first flying-power sample more than
   ``AIRBORNE_M`` above the reference (or climbing) to the last one (or descending), as
   one contiguous span: a hover test at 1-3 m counts.

A ground window is believed when its motors were off at some sample, or when its median
lies within ``DRIFT_TOLERANCE_M`` of the other window's. A log with no believable window
at its start **starts in the air**: its samples are airborne from the first one, and the
reference is the landing's. One that ends in the air is airborne to its last sample. One
that does both has no reference: every sample is counted airborne. Each case is a note
the reader turns into a warning naming the flight.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dronerange.graph import FloatArray

AIRBORNE_M = 0.5
VERTICAL_MS = 0.5
MOTORS_ON_FRACTION = 0.3
MIN_FLYING_POWER_W = 20.0  # a flight whose 90th-percentile power is below this never flew
DRIFT_TOLERANCE_M = 5.0
GROUND, CLIMB, CRUISE, DESCENT = 0, 1, 2, 3
PHASE_NAMES = {CLIMB: "climb", CRUISE: "cruise", DESCENT: "descent"}


@dataclass(frozen=True)
class Phases:
    """Every sample's phase, the ground references used and what had to be assumed."""

    phase: np.ndarray
    ground_before_m: float | None
    ground_after_m: float | None
    notes: tuple[str, ...]


def _ground_window(z: FloatArray, off: np.ndarray, other: FloatArray) -> float | None:
    """The window's median altitude if it is believable ground, else ``None``."""
    if len(z) == 0:
        return None
    median = float(np.median(z))
    if off.any():
        return median
    if len(other) and abs(median - float(np.median(other))) <= DRIFT_TOLERANCE_M:
        return median
    return None


def detect_phases(time: FloatArray, power_w: FloatArray, z: FloatArray, v_z: FloatArray
                  ) -> Phases:
    """Phases of one flight's samples (see the module docstring)."""
    n = len(time)
    p90 = float(np.percentile(power_w, 90))
    if not p90 > MIN_FLYING_POWER_W:
        return Phases(np.full(n, GROUND), None, None,
                      (f"power never reaches flying power (90th percentile {p90:.0f} W)",))
    on = power_w > MOTORS_ON_FRACTION * p90
    off = ~on
    lifting = np.flatnonzero(on & (v_z > VERTICAL_MS))
    sinking = np.flatnonzero(on & (v_z < -VERTICAL_MS))
    on_idx = np.flatnonzero(on)
    take_off = int(lifting[0]) if lifting.size else int(on_idx[0])
    landing = int(sinking[-1]) if sinking.size else int(on_idx[-1])
    if landing < take_off:  # no climb before the last descent: one of them is missing
        take_off, landing = int(on_idx[0]), int(on_idx[-1])
    before = slice(0, take_off)
    after = slice(landing + 1, n)
    ref_before = _ground_window(z[before], off[before], z[after])
    ref_after = _ground_window(z[after], off[after], z[before])
    notes: list[str] = []
    starts_in_air, ends_in_air = ref_before is None, ref_after is None
    if starts_in_air and ends_in_air:
        notes.append("starts and ends in the air: no ground reference, every sample counted "
                     "airborne")
        return Phases(np.where(v_z > VERTICAL_MS, CLIMB,
                               np.where(v_z < -VERTICAL_MS, DESCENT, CRUISE)),
                      None, None, tuple(notes))
    if starts_in_air:
        notes.append("starts in the air: counted airborne from its first sample, ground "
                     "reference from the samples after landing")
    if ends_in_air:
        notes.append("ends in the air: counted airborne to its last sample, ground "
                     "reference from the samples before take-off")
    if ref_before is not None and ref_after is not None and (
            abs(ref_after - ref_before) > DRIFT_TOLERANCE_M):
        notes.append(f"lands {ref_after - ref_before:+.1f} m from where it took off "
                     "(barometric drift?); the ground reference moves linearly between them")
    first = ref_before if ref_before is not None else ref_after
    last = ref_after if ref_after is not None else ref_before
    assert first is not None and last is not None
    reference = np.interp(time, [time[take_off], time[landing]], [first, last])
    height = z - reference
    up = on & ((height > AIRBORNE_M) | (v_z > VERTICAL_MS))
    down = on & ((height > AIRBORNE_M) | (v_z < -VERTICAL_MS))
    airborne = np.zeros(n, dtype=bool)
    if up.any() and down.any():
        a = 0 if starts_in_air else int(np.flatnonzero(up)[0])
        b = n - 1 if ends_in_air else int(np.flatnonzero(down)[-1])
        airborne[a:b + 1] = True
    phase = np.where(airborne, np.where(v_z > VERTICAL_MS, CLIMB,
                                        np.where(v_z < -VERTICAL_MS, DESCENT, CRUISE)),
                     GROUND)
    return Phases(phase, ref_before, ref_after, tuple(notes))
