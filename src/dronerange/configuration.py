"""A configuration (payload, wind speed, wind direction) and its validation."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dronerange.constants import PAYLOAD_MAX_KG, WIND_SPEED_MAX
from dronerange.errors import ConfigurationError


@dataclass(frozen=True, slots=True)
class Configuration:
    """Payload in kg, wind speed in m/s, and the direction the wind blows *from*.

    ``wind_direction_deg`` is meteorological: degrees clockwise from north the
    wind comes from. It is normalised to [0, 360).

    >>> Configuration(0.5, 3.0, 370.0).wind_direction_deg
    10.0
    """

    payload_kg: float
    wind_speed: float
    wind_direction_deg: float

    def __post_init__(self) -> None:
        for name in ("payload_kg", "wind_speed", "wind_direction_deg"):
            value = getattr(self, name)
            if not isinstance(value, (int, float, np.floating, np.integer)) or not math.isfinite(
                value
            ):
                raise ConfigurationError(f"{name} must be a finite number, got {value!r}")
        if not 0.0 <= self.payload_kg <= PAYLOAD_MAX_KG:
            raise ConfigurationError(
                f"payload_kg must be in [0, {PAYLOAD_MAX_KG}], got {self.payload_kg}"
            )
        if not 0.0 <= self.wind_speed <= WIND_SPEED_MAX:
            raise ConfigurationError(
                f"wind_speed must be in [0, {WIND_SPEED_MAX}] m/s, got {self.wind_speed}"
            )
        object.__setattr__(self, "payload_kg", float(self.payload_kg))
        object.__setattr__(self, "wind_speed", float(self.wind_speed))
        direction = float(self.wind_direction_deg) % 360.0  # -1e-17 % 360 rounds to 360
        object.__setattr__(self, "wind_direction_deg", 0.0 if direction == 360.0 else direction)

    def empty(self) -> Configuration:
        """The same wind with no payload: the configuration of a return leg.

        Built without re-validating: this configuration's wind already passed, and a
        simulated request asks for its return leg several times.
        """
        empty = object.__new__(Configuration)
        object.__setattr__(empty, "payload_kg", 0.0)
        object.__setattr__(empty, "wind_speed", self.wind_speed)
        object.__setattr__(empty, "wind_direction_deg", self.wind_direction_deg)
        return empty


def random_configurations(rng: np.random.Generator, count: int) -> list[Configuration]:
    """``count`` configurations drawn uniformly from the box."""
    payload = rng.uniform(0.0, PAYLOAD_MAX_KG, count)
    speed = rng.uniform(0.0, WIND_SPEED_MAX, count)
    direction = rng.uniform(0.0, 360.0, count)
    return [
        Configuration(float(p), float(s), float(d))
        for p, s, d in zip(payload, speed, direction, strict=True)
    ]
