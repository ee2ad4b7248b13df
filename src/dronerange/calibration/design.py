"""Flight segments as weights over distinct samples: what every fit and prediction sums.

Each flight's airborne part is cut into segments (a climb, a descent, or <= 20 s of
cruise). A segment's energy is the trapezoid ``sum 0.5 (P_i + P_{i+1}) dt_i`` over its
intervals, i.e. ``sum_i w_i P_i`` with half of every interval's length on each end.
Liu's power depends on a sample only through ``(mass, airspeed, v_z)``; samples with
the same mass and the same airspeed and vertical speed to ``SPEED_STEP_MS`` (1 cm/s,
finer than the anemometer and the GPS resolve) are priced once, so a fit over 200
flights at 10 Hz evaluates the model on the distinct points only and sums them with
one sparse product.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from dronerange.calibration.logs import Flight
from dronerange.graph import FloatArray, IntArray

SPEED_STEP_MS = 0.01
_VZ_OFFSET = 100_000  # vertical-speed steps are shifted to be non-negative in the key
_VA_RANGE = 1_000_000


@dataclass(frozen=True)
class Design:
    """``measured ~ weights @ P(points)`` per segment, with each segment's flight and phase."""

    weights: sparse.csr_matrix  # (segments, points): seconds of each point in each segment
    mass_kg: FloatArray  # per point
    airspeed: FloatArray
    v_z: FloatArray
    measured_j: FloatArray  # per segment
    flight_of: IntArray  # flight index of each segment
    phase_of: IntArray
    seconds: FloatArray  # per segment

    @property
    def n_segments(self) -> int:
        """Number of segments."""
        return len(self.measured_j)

    def restrict(self, flights: np.ndarray) -> Design:
        """The segments of the flights in the boolean mask ``flights``, on their own points."""
        rows = np.flatnonzero(flights[self.flight_of])
        w = self.weights[rows]
        cols = np.unique(w.indices)
        w = w[:, cols]
        return Design(weights=w.tocsr(), mass_kg=self.mass_kg[cols],
                      airspeed=self.airspeed[cols], v_z=self.v_z[cols],
                      measured_j=self.measured_j[rows], flight_of=self.flight_of[rows],
                      phase_of=self.phase_of[rows], seconds=self.seconds[rows])


def build_design(flights: list[Flight], drone_mass_kg: float) -> Design:
    """Every segment of ``flights`` (flight ``i`` of the list is flight index ``i``)."""
    keys, rows, cols_from, vals = [], [], [], []
    measured, owner, phases, seconds = [], [], [], []
    offset = n_seg = 0
    masses = sorted({f.payload_kg for f in flights})
    for f_index, flight in enumerate(flights):
        va_step = np.rint(flight.airspeed / SPEED_STEP_MS).astype(np.int64)
        vz_step = np.rint(flight.v_z / SPEED_STEP_MS).astype(np.int64) + _VZ_OFFSET
        mass_index = masses.index(flight.payload_kg)
        keys.append((mass_index * 2 * _VZ_OFFSET + vz_step) * _VA_RANGE + va_step)
        seg = np.full(len(flight.time) - 1, -1)
        energy = flight.interval_energy(flight.power_w)
        dt = flight.dt
        for phase, idx in flight.segments():
            seg[idx] = n_seg
            measured.append(energy[idx].sum())
            seconds.append(dt[idx].sum())
            owner.append(f_index)
            phases.append(phase)
            n_seg += 1
        used = np.flatnonzero(seg >= 0)
        rows.append(np.concatenate([seg[used], seg[used]]))
        cols_from.append(np.concatenate([offset + used, offset + used + 1]))
        vals.append(np.concatenate([0.5 * dt[used], 0.5 * dt[used]]))
        offset += len(flight.time)
    key = np.concatenate(keys)
    unique, inverse = np.unique(key, return_inverse=True)
    cols = inverse[np.concatenate(cols_from)]
    weights = sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), cols)),
                                shape=(n_seg, len(unique)))
    va = (unique % _VA_RANGE) * SPEED_STEP_MS
    rest = unique // _VA_RANGE
    vz = (rest % (2 * _VZ_OFFSET) - _VZ_OFFSET) * SPEED_STEP_MS
    mass = drone_mass_kg + np.asarray(masses)[rest // (2 * _VZ_OFFSET)]
    return Design(weights=weights, mass_kg=mass, airspeed=va.astype(np.float64),
                  v_z=vz.astype(np.float64), measured_j=np.asarray(measured, dtype=np.float64),
                  flight_of=np.asarray(owner, dtype=np.int64),
                  phase_of=np.asarray(phases, dtype=np.int64),
                  seconds=np.asarray(seconds, dtype=np.float64))
