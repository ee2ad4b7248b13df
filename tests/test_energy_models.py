"""Energy models beside eq. 3: Liu et al. 2017, drone profiles, fixed trip costs, noise.

Checked against scalar re-derivations written here from the published formulas
(an independent root-finder for the rotor's angle of attack), hand-computed ground
speeds, and invariants.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from _helpers import edge, make_graph
from dronerange import constants as k
from dronerange.configuration import Configuration
from dronerange.errors import DroneProfileError, EnergyModelError, ParameterError
from dronerange.maps import fingerprint, load_world, normalise_spec
from dronerange.physics import (
    DRONES,
    LiuModel,
    PaperModel,
    edge_energy,
    energy_models,
    load_model_file,
    model_to_file_dict,
    resolve_drone,
    resolve_energy_model,
)
from dronerange.physics.drones import IRIS_PLUS_LIU, M100, M100_LIU
from dronerange.physics.noise import flight_factor, noise_stream

SQUARE = make_graph([(0.0, 0.0), (0.0, 100.0), (100.0, 100.0), (100.0, 0.0)],
                    [(0, 1), (1, 2), (2, 3), (3, 0)])
NORTH, EAST, SOUTH = edge(SQUARE, 0, 1), edge(SQUARE, 1, 2), edge(SQUARE, 2, 3)
NO_SHELTER = np.zeros(SQUARE.n_edges)
LIU = LiuModel()  # M100


def slow_cruise_power(model: LiuModel, payload: float) -> float:
    """Liu's level-flight power, with alpha from a bracketing root-finder."""
    c, d = model.coef, model.drone
    w = (d.mass_kg + payload) * 9.81
    va = d.cruise_airspeed

    def balance(alpha: float) -> float:  # tan(alpha) (W - c5 (Va cos a)^2) = c4 Va^2
        return math.tan(alpha) * (w - c.c5 * (va * math.cos(alpha)) ** 2) - c.c4 * va**2

    alpha = brentq(balance, 0.0, 1.2)
    t = math.hypot(w - c.c5 * (va * math.cos(alpha)) ** 2, c.c4 * va**2)
    return (c.k1 * t * math.sqrt(t / c.k2**2) + c.c2 * t**1.5
            + c.c3 * (va * math.cos(alpha)) ** 2 * math.sqrt(t) + c.c4 * va**3)


def test_published_coefficients() -> None:
    # Liu et al. Table IV lists c1 = 2.8037 beside k1/k2: the set is self-consistent.
    assert IRIS_PLUS_LIU.c1 == pytest.approx(2.8037, abs=5e-5)
    assert (M100_LIU.k1, M100_LIU.k2, M100_LIU.c2, M100_LIU.c4, M100_LIU.c5) == (
        0.99545857, 100.0, 2.06852797, 0.02745631, 0.01473469)
    assert M100.mass_kg == 3.71


@pytest.mark.parametrize("drone", ["m100", "iris"])
@pytest.mark.parametrize("payload", [0.0, 0.2, 0.4])
def test_cruise_power_matches_the_slow_formula(drone: str, payload: float) -> None:
    model = LiuModel(drone=DRONES[drone])
    assert model.cruise_power_w(payload) == pytest.approx(slow_cruise_power(model, payload),
                                                          rel=1e-9)


def test_edge_energy_is_power_times_time_at_the_ground_speed() -> None:
    p0, p1 = LIU.cruise_power_w(0.0), LIU.cruise_power_w(0.5)
    # Wind from the north at 10 m/s: heading north 12 - 10 = 2 m/s, south 22 m/s,
    # east crabs at sqrt(12^2 - 10^2) m/s.
    loaded, empty = LIU.edge_energies(SQUARE, NO_SHELTER, Configuration(0.5, 10.0, 0.0))
    assert loaded[NORTH] == pytest.approx(p1 * 100 / 2.0)
    assert loaded[SOUTH] == pytest.approx(p1 * 100 / 22.0)
    assert loaded[EAST] == pytest.approx(p1 * 100 / math.sqrt(44.0))
    assert empty[NORTH] == pytest.approx(p0 * 100 / 2.0)
    calm = LIU.edge_energy(SQUARE, NO_SHELTER, Configuration(0.0, 0.0, 0.0))
    np.testing.assert_allclose(calm, p0 * 100 / 12.0)


@pytest.mark.parametrize("model", [PaperModel(), LiuModel(), LiuModel(drone=DRONES["iris"])])
def test_shelter_scales_the_felt_wind_under_every_model(model: object) -> None:
    assert hasattr(model, "edge_energy")
    sheltered = model.edge_energy(SQUARE, np.full(SQUARE.n_edges, 0.5),  # type: ignore[attr-defined]
                                  Configuration(0.2, 8.0, 30.0))
    half = model.edge_energy(SQUARE, NO_SHELTER,  # type: ignore[attr-defined]
                             Configuration(0.2, 4.0, 30.0))
    np.testing.assert_allclose(sheltered, half, rtol=1e-12)


@settings(max_examples=40, deadline=None)
@given(kg=st.floats(0, 1), s=st.floats(0, k.WIND_SPEED_MAX), d=st.floats(0, 360),
       h=st.floats(0, k.SHELTER_CAP))
def test_liu_vectorised_equals_a_per_edge_loop(kg: float, s: float, d: float, h: float
                                               ) -> None:
    config = Configuration(kg, s, d)
    loaded, empty = LIU.edge_energies(SQUARE, np.full(SQUARE.n_edges, h), config)
    toward = math.radians(d + 180.0)
    for e in range(SQUARE.n_edges):
        heading = math.radians(SQUARE.heading_deg[e])
        felt = s * (1 - h)
        along = felt * math.cos(toward - heading)
        cross = felt * math.sin(toward - heading)
        ground = along + math.sqrt(12.0**2 - cross**2)
        seconds = SQUARE.length_m[e] / ground
        assert loaded[e] == pytest.approx(LIU.cruise_power_w(kg) * seconds, rel=1e-9)
        assert empty[e] == pytest.approx(LIU.cruise_power_w(0.0) * seconds, rel=1e-9)
    assert np.all(loaded >= empty) and np.all(empty > 0)


def test_take_off_and_landing_by_hand() -> None:
    c = M100_LIU
    t = (3.71 + 0.5) * 9.81
    # The m100's 2.8 m/s up and 1.3 m/s down (issue 19: the CMU traces' 2.5-3.1 and 1.0-1.6).
    up = c.k1 * t * (1.4 + math.sqrt(1.4**2 + t / c.k2**2)) + c.c2 * t**1.5
    down = c.k1 * t * (-0.65 + math.sqrt(0.65**2 + t / c.k2**2)) + c.c2 * t**1.5
    leg = up * 50 / 2.8 + down * 50 / 1.3
    assert LIU.leg_fixed_j(0.5) == pytest.approx(leg)
    config = Configuration(0.5, 7.0, 10.0)
    assert LIU.trip_fixed_j(config) == pytest.approx(leg + LIU.leg_fixed_j(0.0))
    assert PaperModel().trip_fixed_j(config) == 0.0


def test_drone_budget_and_payload_box() -> None:
    assert M100.budget_j == pytest.approx(129.96 * 3600 * 0.8)
    assert pytest.approx(467_856.0) == 129.96 * 3600
    with pytest.raises(DroneProfileError, match=r"above drone iris.s maximum payload 0\.4 kg"):
        LiuModel(drone=DRONES["iris"]).edge_energy(SQUARE, NO_SHELTER,
                                                   Configuration(0.6, 0.0, 0.0))
    world = load_world("random:n=40,size=8000,seed=2,physics=liu,drone=iris")
    assert world.payload_max_kg == 0.4 and world.budget_j == DRONES["iris"].budget_j


def test_the_drones_payload_box_holds_under_the_paper_model_too() -> None:
    """``physics=paper,drone=iris``: eq. 3's energies, but the drone still lifts 0.4 kg."""
    world = load_world("grid:n=4,seed=1,drone=iris")
    assert world.payload_max_kg == 0.4
    plain = load_world("grid:n=4,seed=1")
    at_max = Configuration(0.4, 3.0, 90.0)
    assert np.array_equal(world.true_energy(at_max), plain.true_energy(at_max))
    for call in (world.true_energy, world.true_energies):
        with pytest.raises(DroneProfileError, match=r"0\.5 kg is above drone iris"):
            call(Configuration(0.5, 0.0, 0.0))


@pytest.mark.parametrize(("patch", "message"), [
    ({"cruise_airspeed": 9.0}, "cannot hold a track against the largest wind"),
    ({"max_payload_kg": 1.5}, "max_payload_kg must be in"),
    ({"reserve": 1.0}, "reserve must be in"),
    ({"battery_wh": "lots"}, "battery_wh must be a finite number"),
    ({"battery_wh": float("nan")}, r"mine\.json: drone mine: battery_wh must be a finite number"),
    ({"colour": "red"}, "unknown drone profile keys colour"),
])
def test_a_profile_that_cannot_fly_is_one_line(tmp_path: Path, patch: dict[str, object],
                                               message: str) -> None:
    path = tmp_path / "mine.json"
    path.write_text(json.dumps({**M100.to_dict(), "id": "mine", **patch}))
    with pytest.raises(DroneProfileError, match=message) as info:
        resolve_drone(str(path))
    assert "\n" not in str(info.value)


def test_a_battery_too_small_for_take_off_cannot_fly(tmp_path: Path) -> None:
    path = tmp_path / "tiny.json"
    path.write_text(json.dumps({"id": "tiny", "battery_wh": 5.0}))
    with pytest.raises(DroneProfileError, match="drone tiny cannot fly: take-off and landing"):
        load_world(f"grid:n=4,physics=liu,drone={path}")


def test_profile_file_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "m100copy.json"
    path.write_text(json.dumps(M100.to_dict()))
    assert resolve_drone(str(path)) == M100


def test_model_file_round_trip_gives_the_same_energies(tmp_path: Path) -> None:
    config = Configuration(0.3, 6.0, 200.0)
    for model in (LiuModel(drone=DRONES["iris"]), PaperModel(ad=0.02, c=200.0)):
        path = tmp_path / f"{model.id}.json"
        path.write_text(json.dumps(model_to_file_dict(model, made_by="test")))
        again = load_model_file(path)
        np.testing.assert_array_equal(again.edge_energy(SQUARE, NO_SHELTER, config),
                                      model.edge_energy(SQUARE, NO_SHELTER, config))
        assert again.prior_k_j_per_m == model.prior_k_j_per_m


def test_bad_model_files(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(EnergyModelError, match="not JSON"):
        resolve_energy_model(str(bad))
    bad.write_text(json.dumps({"format": "other"}))
    with pytest.raises(EnergyModelError, match="not a dronerange energy model file"):
        resolve_energy_model(str(bad))
    with pytest.raises(EnergyModelError, match="unknown energy model 'bogus'; known: liu, paper"):
        resolve_energy_model("bogus")


def test_registry_and_defaults() -> None:
    assert {"paper", "liu"} <= set(energy_models.ids())
    assert resolve_energy_model("paper") is resolve_energy_model(None)
    assert energy_models.spec("liu").version == LiuModel.version
    # The module-level function is the default model's.
    config = Configuration(0.4, 5.0, 90.0)
    np.testing.assert_array_equal(edge_energy(SQUARE, NO_SHELTER, config),
                                  PaperModel().edge_energy(SQUARE, NO_SHELTER, config))


def test_default_keys_leave_the_spec_and_its_world_unchanged() -> None:
    plain = "random:n=60,seed=4"
    explicit = "random:n=60,seed=4,physics=paper,noise=0.0"
    assert normalise_spec(explicit) == normalise_spec(plain)
    assert fingerprint(explicit) == fingerprint(plain)
    assert "physics=liu" in normalise_spec("random:n=60,seed=4,physics=liu")
    with pytest.raises(ParameterError, match="noise must be in"):
        load_world("grid:n=4,noise=1.5")


def test_noise_factor_is_seeded_unbiased_and_off_by_default() -> None:
    assert flight_factor(np.random.default_rng(0), 0.0) == 1.0
    draws = np.array([flight_factor(noise_stream(3, 1), 0.1)] * 2)
    assert draws[0] == draws[1]
    rng = noise_stream(3, 1)
    many = np.array([flight_factor(rng, 0.1) for _ in range(20_000)])
    assert many.mean() == pytest.approx(1.0, abs=0.003)
    assert many.std() == pytest.approx(0.1, rel=0.05)
    assert many.min() > 0



def test_a_liu_run_charges_take_off_and_landing_and_noise_per_flight() -> None:
    from dronerange.sim import SimulationSettings, simulate

    spec = "random:n=80,size=12000,seed=5,physics=liu,drone=m100"
    world = load_world(spec)
    settings_ = SimulationSettings(strategy="optimal", requests=40, seed=1, eval_every=20)
    rows = simulate(world, settings_).rows
    flown = rows[rows.accepted]
    assert len(flown) > 5
    # Optimal accepts exactly the truly reachable: edges + fixed cost within the budget.
    assert flown.success.all()
    assert (flown.true_energy_j <= world.budget_j).all()
    noisy = simulate(load_world(spec + ",noise=0.1"), settings_).rows
    ratio = (noisy.true_energy_j / rows.true_energy_j)[rows.accepted & noisy.accepted]
    assert ratio.std() > 0.01  # a different factor per flight
    assert ratio.between(0.6, 1.6).all()
    for _, row in flown.head(3).iterrows():
        config = Configuration(row.payload_kg, row.wind_speed, row.wind_direction_deg)
        assert world.budget_for(config) == pytest.approx(world.budget_j
                                                         - world.trip_fixed_j(config))
        assert world.trip_fixed_j(config) > 0


def test_physics_and_drone_options(capsys: pytest.CaptureFixture[str],
                                   monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    from dronerange.cli import main
    from dronerange.physics.options import spec_with_physics

    assert spec_with_physics("grid:n=4,drone=iris", "liu", "m100") == (
        "grid:n=4,physics=liu,drone=m100")

    def run(*args: str) -> tuple[int, str, str]:
        monkeypatch.setattr(sys, "argv", ["dronerange", *args])
        try:
            main()
            code = 0
        except SystemExit as exc:
            code = int(exc.code or 0)
        out, err = capsys.readouterr()
        return code, out, err

    spec = "random:n=60,size=9000,seed=3"
    code, out, err = run("reachable", "--map", spec, "--physics", "liu", "--drone", "iris",
                         "--json")
    assert code == 0, err
    assert json.loads(out)["budget_j"] == DRONES["iris"].budget_j
    code, out, err = run("reachable", "--map", spec, "--physics", "liu", "--drone", "iris",
                         "--payload-kg", "0.6")
    assert code == 2 and err == ("error: payload 0.6 kg is above drone iris's maximum payload "
                                 "0.4 kg\n")
    # map and reachable count the same truly reachable set (take-off and landing included).
    code, out, err = run("reachable", "--map", spec, "--physics", "liu", "--drone", "m100",
                         "--payload-kg", "0.5", "--json")
    reach = len(json.loads(out)["reachable"])
    code, out, err = run("map", "--map", spec, "--physics", "liu", "--drone", "m100",
                         "--payload-kg", "0.5", "--json")
    assert code == 0, err
    assert json.loads(out)["truly_reachable"] == reach
    code, out, err = run("simulate", "--map", spec, "--physics", "nope", "--requests", "5")
    assert code == 2 and "unknown energy model 'nope'" in err


@settings(max_examples=50, deadline=None)
@given(kg=st.floats(0, 0.9), s=st.floats(0, 9.5), d=st.floats(0, 360),
       h=st.floats(0, k.SHELTER_CAP))
def test_liu_grows_with_payload_wind_against_and_less_shelter(kg: float, s: float, d: float,
                                                              h: float) -> None:
    shelter = np.full(SQUARE.n_edges, h)
    base = LIU.edge_energy(SQUARE, shelter, Configuration(kg, s, d))
    heavier = LIU.edge_energy(SQUARE, shelter, Configuration(kg + 0.1, s, d))
    assert np.all(heavier > base)
    # Heading north with the wind from the northern half (cos d >= 0), a stronger wind
    # slows the drone: g = -s' cos d + sqrt(Va^2 - s'^2 sin^2 d) falls as s' grows.
    stronger = LIU.edge_energy(SQUARE, shelter, Configuration(kg, s + 0.5, d))
    if math.cos(math.radians(d)) >= 0:
        assert stronger[NORTH] >= base[NORTH]
    assert LIU.trip_fixed_j(Configuration(kg + 0.1, s, d)) > LIU.trip_fixed_j(
        Configuration(kg, s, d))
