"""Per-flight measurement noise, and the checks a drone must pass before it flies.

Real models miss single flights by 9-13% (the Liu-model refit on the CMU M100
flights reports a 12.7% test MAPE), so a world may carry ``noise``: every flight's
true energy is the model's times ``f = exp(noise z - noise^2 / 2)``, ``z ~ N(0, 1)``
drawn once per flight (one factor for all the edges of its trip), so ``E[f] = 1``,
``sd(f) ~ noise`` and ``f > 0``. The draws come from the run's own seed sequence
(a fifth child beside its four streams), so runs without noise are unchanged.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dronerange import constants as k
from dronerange.configuration import Configuration
from dronerange.errors import DroneProfileError, ParameterError
from dronerange.physics.base import EnergyModel
from dronerange.physics.drones import DroneProfile

RUN_STREAM_TAG = 0x51  # the run's SeedSequence tag in sim.run_streams
NOISE_CHILD = 4  # children 0-3 are the requests, prior, strategy and panel streams


def check_noise(noise: float) -> None:
    """``noise`` must be a finite fraction in [0, 1)."""
    if not (isinstance(noise, (int, float)) and math.isfinite(noise) and 0 <= noise < 1):
        raise ParameterError(f"noise must be in [0, 1) (0.1 = 10% per flight), got {noise!r}")


def check_can_fly(physics: EnergyModel, drone: DroneProfile) -> None:
    """Raise a one-line :class:`DroneProfileError` if take-off and landing exceed the budget.

    Checked at the maximum payload, the dearest take-off and landing.
    """
    heaviest = Configuration(min(drone.max_payload_kg, k.PAYLOAD_MAX_KG), 0.0, 0.0)
    fixed = physics.trip_fixed_j(heaviest)
    if fixed >= drone.budget_j:
        raise DroneProfileError(
            f"drone {drone.id} cannot fly: take-off and landing with its maximum payload cost "
            f"{fixed:.0f} J, more than its budget {drone.budget_j:.0f} J")


def noise_stream(map_seed: int, run_seed: int) -> np.random.Generator:
    """The run's flight-noise stream: child 4 of the run's seed sequence."""
    seq = np.random.SeedSequence([map_seed, run_seed, RUN_STREAM_TAG])
    return np.random.default_rng(seq.spawn(NOISE_CHILD + 1)[NOISE_CHILD])


def flight_factor(rng: np.random.Generator, noise: float) -> float:
    """One flight's multiplicative factor (mean 1); exactly 1.0 when ``noise == 0``."""
    if noise == 0:
        return 1.0
    return math.exp(noise * float(rng.standard_normal()) - noise * noise / 2.0)


def prior_scale(world: Any) -> dict[str, float]:
    """The ``make_belief`` keywords a world's model sets: its prior ``k`` and sigma factor.

    ``prior_k_j_per_m`` when the model is not the paper's, ``sigma_scale`` when it
    carries a calibrated fit's spread (``physics=FIT.json+prior``); empty under the
    default, so beliefs see exactly today's call.
    """
    k_j_per_m = world.physics.prior_k_j_per_m
    out = {} if k_j_per_m == k.PRIOR_K_J_PER_M else {"prior_k_j_per_m": k_j_per_m}
    if world.physics.prior_sigma_scale != 1.0:
        out["sigma_scale"] = world.physics.prior_sigma_scale
    return out
