"""Ground-truth energy (paper eq. 3) with shelter, checked against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _helpers import edge, make_graph
from dronerange import constants as k
from dronerange.configuration import Configuration
from dronerange.errors import ConfigurationError
from dronerange.physics import edge_energy, place_shelter

# A 100 m square: edges heading north, east, south, west (both ways).
SQUARE = make_graph([(0.0, 0.0), (0.0, 100.0), (100.0, 100.0), (100.0, 0.0)],
                    [(0, 1), (1, 2), (2, 3), (3, 0)])
NORTH = edge(SQUARE, 0, 1)
EAST = edge(SQUARE, 1, 2)
SOUTH = edge(SQUARE, 2, 3)


def energy(config: Configuration, shelter: float = 0.0) -> np.ndarray:
    return edge_energy(SQUARE, np.full(SQUARE.n_edges, shelter), config)


def test_calm_air_by_hand() -> None:
    # 0.0148 * (1.5 + l) * (15^2 + 225) * 100 m: about 1 kJ per 100 m.
    np.testing.assert_allclose(energy(Configuration(0.0, 0.0, 0.0)), 0.0148 * 1.5 * 450 * 100)
    np.testing.assert_allclose(energy(Configuration(0.0, 0.0, 0.0)), 999.0)
    np.testing.assert_allclose(energy(Configuration(1.0, 0.0, 123.0)), 1665.0)


def test_head_tail_and_cross_wind_by_hand() -> None:
    # Wind FROM the north (0 deg) blows toward the south.
    e = energy(Configuration(0.0, 10.0, 0.0))
    c = 0.0148 * 1.5 * 100
    assert e[NORTH] == pytest.approx(c * ((15 + 10) ** 2 + 225))  # headwind: 1887 J
    assert e[SOUTH] == pytest.approx(c * ((15 - 10) ** 2 + 225))  # tailwind: 555 J
    va2 = 10.0**2 + 15.0**2  # crosswind: va^2 = s^2 + V^2, cos(beta) = V / va
    assert e[EAST] == pytest.approx(c * (va2 + 225) / (15 / math.sqrt(va2)))
    assert e[NORTH] == pytest.approx(1887.0)
    assert e[SOUTH] == pytest.approx(555.0)


def test_meteorological_direction() -> None:
    # Wind from the east (90 deg) is a headwind for an edge heading east.
    e = energy(Configuration(0.0, 10.0, 90.0))
    assert e[EAST] == pytest.approx(1887.0)
    assert e[edge(SQUARE, 3, 0)] == pytest.approx(555.0)  # heading west: tailwind


def test_shelter_scales_the_wind_the_edge_feels() -> None:
    full = energy(Configuration(0.5, 10.0, 0.0), shelter=0.0)
    half = energy(Configuration(0.5, 5.0, 0.0), shelter=0.0)
    sheltered = energy(Configuration(0.5, 10.0, 0.0), shelter=0.5)
    calm = energy(Configuration(0.5, 0.0, 0.0))
    np.testing.assert_allclose(sheltered, half)
    # Fully sheltered (h -> 1) is calm air.
    nearly = edge_energy(SQUARE, np.full(SQUARE.n_edges, 1.0), Configuration(0.5, 10.0, 0.0))
    np.testing.assert_allclose(nearly, calm)
    assert full[NORTH] > sheltered[NORTH] > calm[NORTH]


@settings(max_examples=60, deadline=None)
@given(kg=st.floats(0, k.PAYLOAD_MAX_KG), s=st.floats(0, k.WIND_SPEED_MAX),
       d=st.floats(0, 360), h=st.floats(0, k.SHELTER_CAP))
def test_energy_is_positive_and_grows_with_payload(kg: float, s: float, d: float, h: float
                                                   ) -> None:
    e = energy(Configuration(kg, s, d), shelter=h)
    heavier = energy(Configuration(min(kg + 0.1, 1.0), s, d), shelter=h)
    assert np.all(e > 0)
    assert np.all(np.isfinite(e))
    assert np.all(heavier >= e)


def test_place_shelter_is_seeded_and_bounded() -> None:
    from dronerange.maps import load_world

    g = load_world("grid:n=8,seed=4").graph
    a = place_shelter(g, np.random.default_rng(5))
    b = place_shelter(g, np.random.default_rng(5))
    np.testing.assert_array_equal(a, b)
    assert a.min() >= 0 and a.max() <= k.SHELTER_CAP
    # Shelter is shared by an edge and its reverse (same midpoint).
    rev = g.edge_ids(g.head, g.tail)
    np.testing.assert_allclose(a, a[rev])


@pytest.mark.parametrize(("payload", "speed", "message"), [
    (float("nan"), 0.0, "payload_kg must be a finite number"),
    (-0.1, 0.0, "payload_kg must be in"),
    (1.5, 0.0, "payload_kg must be in"),
    (0.5, 10.5, "wind_speed must be in"),
    (0.5, -1.0, "wind_speed must be in"),
    (0.5, float("inf"), "wind_speed must be a finite number"),
])
def test_configuration_outside_the_box(payload: float, speed: float, message: str) -> None:
    with pytest.raises(ConfigurationError, match=message):
        Configuration(payload, speed, 0.0)


@given(payload=st.floats(0.0, k.PAYLOAD_MAX_KG), speed=st.floats(0.0, k.WIND_SPEED_MAX),
       direction=st.floats(-720.0, 720.0))
def test_empty_equals_a_validated_configuration(payload: float, speed: float,
                                                direction: float) -> None:
    """``empty()`` skips validation; it must still be the configuration the constructor
    builds (same fields, types, equality and hash, so trees and caches key alike)."""
    c = Configuration(payload, speed, direction)
    built = Configuration(0.0, c.wind_speed, c.wind_direction_deg)
    assert c.empty() == built and hash(c.empty()) == hash(built)
    assert [type(v) for v in (c.empty().payload_kg, c.empty().wind_speed,
                              c.empty().wind_direction_deg)] == [float, float, float]
    assert c.empty().empty() == built
    assert 0.0 <= c.wind_direction_deg < 360.0


def test_configuration_direction_normalised_and_empty() -> None:
    c = Configuration(0.7, 4.0, -90.0)
    assert c.wind_direction_deg == 270.0
    assert Configuration(0.7, 4.0, -1e-17).wind_direction_deg == 0.0  # not 360.0
    assert c.empty() == Configuration(0.0, 4.0, 270.0)
    with pytest.raises(ConfigurationError, match="wind_direction_deg"):
        Configuration(0.5, 1.0, float("nan"))


def _unchecked(payload_kg: float, wind_speed: float, direction_deg: float) -> Configuration:
    """A configuration outside the box (a wind above s_max), built as ``empty()`` builds one."""
    config = object.__new__(Configuration)
    object.__setattr__(config, "payload_kg", payload_kg)
    object.__setattr__(config, "wind_speed", wind_speed)
    object.__setattr__(config, "wind_direction_deg", direction_deg)
    return config


@pytest.mark.parametrize("ratio", [0.5, 0.999, 1.0, 1.001, 1.5, 3.0])
def test_liu_over_the_full_circle_of_headings(ratio: float) -> None:
    """Wind at ``ratio`` x the airspeed, from every whole degree: inf or a positive energy."""
    from dronerange.physics.liu import LiuModel, edge_seconds

    model = LiuModel()
    va = model.drone.cruise_airspeed
    wind = ratio * va
    headings = np.arange(360.0)
    theta = np.radians(headings)
    # Wind from the north blows toward the south (180 deg): d = 180 - heading.
    cos_d = np.cos(np.pi - theta)
    along = wind * cos_d
    cross2 = wind**2 * (1 - cos_d**2)
    seconds = edge_seconds(np.full(360, 100.0), va, along.copy(), cross2.copy())
    assert not np.any(np.isnan(seconds)) and np.all(seconds > 0)
    # By hand: flyable iff a positive ground speed remains, along + sqrt(va^2 - cross^2).
    rem = va * va - cross2
    ground = along + np.sqrt(np.maximum(rem, 0.0))
    flyable = (rem > 0) & (ground > 1e-6)
    np.testing.assert_array_equal(np.isfinite(seconds), flyable)
    np.testing.assert_allclose(seconds[flyable], 100.0 / ground[flyable])
    if ratio < 1:
        assert flyable.all()
    else:  # a head wind (heading north, into the wind from the north) cannot be flown
        assert not flyable[0] and flyable[180]
    # The same through the model on a 360-spoke star of 100 m edges.
    points = [(0.0, 0.0)] + [(100 * math.sin(t), 100 * math.cos(t)) for t in theta]
    star = make_graph(points, [(0, i + 1) for i in range(360)])
    energy = model.edge_energy(star, np.zeros(star.n_edges), _unchecked(0.3, wind, 0.0))
    assert not np.any(np.isnan(energy)) and np.all(energy > 0)
    out = np.flatnonzero(star.tail == 0)
    spoke_heading = np.round(star.heading_deg[out]).astype(int) % 360
    np.testing.assert_array_equal(np.isfinite(energy[out]), flyable[spoke_heading])


def test_liu_within_the_box_is_unchanged_by_the_guard() -> None:
    """Every wind in the box leaves a positive ground speed: no edge becomes inf."""
    from dronerange.physics.liu import LiuModel

    model = LiuModel()
    for direction in range(0, 360, 15):
        e = model.edge_energy(SQUARE, np.zeros(SQUARE.n_edges),
                              Configuration(1.0, k.WIND_SPEED_MAX, float(direction)))
        assert np.all(np.isfinite(e)) and np.all(e > 0)


def test_m100_batteries_and_the_alias() -> None:
    from dronerange.physics.drones import DRONES, M100, resolve_drone

    tb47d, tb48d = resolve_drone("m100-tb47d"), resolve_drone("m100-tb48d")
    assert tb47d is not None and tb48d is not None
    assert tb47d.battery_wh == pytest.approx(4.5 * 22.2)  # 4,500 mAh at 22.2 V
    assert tb48d.battery_wh == pytest.approx(5.7 * 22.8)  # 5,700 mAh at 22.8 V
    assert DRONES["m100"] is M100
    from dataclasses import replace
    assert replace(M100, id="m100-tb48d") == tb48d  # the alias: the TB48D's numbers
    assert tb47d.budget_j == pytest.approx(99.9 * 3600 * 0.8)
    assert (M100.climb_speed, M100.descent_speed) == (2.8, 1.3)
