"""``dronerange calibrate``: logs in the CMU M100 layout, fits, held-out error, bad logs."""

from __future__ import annotations

import json
import re
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from _flightlogs import write_logs
from _helpers import cli, drive
from dronerange.calibration import calibrate, read_logs
from dronerange.calibration.logs import CLIMB, CRUISE, DESCENT, GROUND
from dronerange.calibration.servicelog import calibrate_from_db
from dronerange.configuration import Configuration, random_configurations
from dronerange.maps import load_world
from dronerange.physics import LiuModel, load_model_file, model_to_file_dict
from dronerange.physics.drones import M100

TINY = Path(__file__).parent / "fixtures" / "calibration_tiny"
TRUTH = replace(M100.liu, k1=M100.liu.k1 * 1.08, c2=M100.liu.c2 * 0.95,
                c4=M100.liu.c4 * 1.1, c5=M100.liu.c5 * 0.9)


@pytest.fixture(scope="module")
def clean_logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_logs(tmp_path_factory.mktemp("clean"), TRUTH, M100, flights=10, seed=1)


def test_the_tiny_fixture_by_hand() -> None:
    flights = read_logs(TINY)
    assert [f.id for f in flights] == ["1", "2"]  # A1 (a ground test) is skipped
    one = flights[0]
    assert one.payload_kg == 0.25
    assert list(one.phase) == [GROUND, CLIMB, CRUISE, CRUISE, DESCENT, GROUND]
    # 200 W for the four airborne one-second intervals.
    assert one.interval_energy(one.power_w)[one.airborne()].sum() == 800.0
    # Flying north at 10 m/s reading 10 m/s from north: no wind over the ground.
    np.testing.assert_allclose(one.wind_from[2], [0.0, 0.0], atol=1e-12)
    # Hovering and reading 10 m/s from the east: the wind blows from the east.
    np.testing.assert_allclose(one.wind_from[3], [10.0, 0.0], atol=1e-12)


def test_the_tiny_fixture_through_the_command(capsys: pytest.CaptureFixture[str],
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    code, out, err = cli(capsys, monkeypatch, "calibrate", "--logs", str(TINY), "--model",
                         "liu", "--json")
    assert code == 0, err
    data = json.loads(out)
    assert set(data) == {"model", "constants", "heldout_mape", "flights"}
    assert data["model"] == "liu"
    assert [f["measured_j"] for f in data["flights"]] == [800.0, 800.0]
    assert set(data["constants"]) >= {"k1", "k2", "c2", "c4", "c5"}
    assert 0 <= data["heldout_mape"] < 10


def test_liu_constants_recovered_without_noise(clean_logs: Path) -> None:
    result = calibrate(read_logs(clean_logs), model="liu", drone=M100)
    for name in ("k1", "c2", "c4", "c5"):
        assert result.constants[name] == pytest.approx(getattr(TRUTH, name), rel=0.02), name
    assert result.constants["k2"] == M100.liu.k2  # held at the drone's value (docs/physics.md)
    assert result.heldout_mape < 1e-3


def test_heldout_mape_matches_the_noise(tmp_path: Path) -> None:
    logs = write_logs(tmp_path, TRUTH, M100, flights=24, noise=0.1, seed=4)
    result = calibrate(read_logs(logs), model="liu", drone=M100)
    # A per-flight factor exp(0.1 z - 0.005) misses by E|f - 1| ~ 0.08 on average.
    assert 0.04 < result.heldout_mape < 0.13
    measured = np.array([f["measured_j"] for f in result.flights])
    predicted = np.array([f["predicted_j"] for f in result.flights])
    assert np.all(measured > 0) and np.all(predicted > 0)


def test_out_is_a_physics_file(clean_logs: Path, tmp_path: Path,
                               capsys: pytest.CaptureFixture[str],
                               monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "m100.json"
    code, text, err = cli(capsys, monkeypatch, "calibrate", "--logs", str(clean_logs),
                          "--model", "liu", "--drone", "m100", "--out", str(out))
    assert code == 0, err
    assert "held-out MAPE" in text and str(out) in text
    model = load_model_file(out)
    assert isinstance(model, LiuModel)
    assert model.coef.c2 == pytest.approx(TRUTH.c2, rel=0.02)
    assert "calibrate" in json.loads(out.read_text())["made_by"]
    world = load_world(f"random:n=60,size=8000,seed=3,physics={out},drone=m100")
    config = Configuration(0.4, 6.0, 120.0)
    np.testing.assert_array_equal(world.true_energy(config),
                                  model.edge_energy(world.graph, world.shelter, config))
    assert world.physics.prior_k_j_per_m == model.prior_k_j_per_m


def test_paper_fit_runs_on_the_same_logs(clean_logs: Path) -> None:
    result = calibrate(read_logs(clean_logs), model="paper", drone=M100)
    assert result.model.id == "paper"
    assert result.constants["mass_kg"] == M100.mass_kg
    assert 0 < result.heldout_mape < 1


def _break(root: Path, flight: str, edit: str) -> None:
    path = root / "flights" / f"{flight}.csv"
    frame = pd.read_csv(path)
    if edit == "missing":
        frame = frame.drop(columns=["battery_current"])
    elif edit == "nan":
        frame.loc[3, "battery_voltage"] = np.nan
    elif edit == "backwards":
        frame.loc[5, "time"] = frame.loc[3, "time"]
    elif edit == "negative":
        frame.loc[4, "battery_voltage"] = -1.0
    frame.to_csv(path, index=False)


@pytest.mark.parametrize(("edit", "message"), [
    ("missing", r"flights/1\.csv: missing column battery_current"),
    ("nan", r"flights/1\.csv row 4: battery_voltage is not a number"),
    ("backwards", r"flights/1\.csv row 6: time goes backwards"),
    ("negative", r"flights/1\.csv row 5: negative battery_voltage"),
    ("unknown", r"parameters\.csv row 4: unknown flight id 99"),
])
def test_bad_logs_are_one_line_naming_file_and_row(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
        edit: str, message: str) -> None:
    root = tmp_path / "logs"
    shutil.copytree(TINY, root)
    if edit == "unknown":
        with (root / "parameters.csv").open("a") as fh:
            fh.write("99,4,0,4,2019-04-07,12:00,R3\n")
    else:
        _break(root, "1", edit)
    code, out, err = cli(capsys, monkeypatch, "calibrate", "--logs", str(root), "--json")
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("error: ")
    assert re.search(message, err), err


def test_calibrate_from_a_base_flown_with_liu_truth(tmp_path: Path) -> None:
    from dronerange.service.state import ServiceSettings, ServiceState

    (tmp_path / "model").mkdir()
    (tmp_path / "state").mkdir()
    truth = tmp_path / "model" / "truth.json"
    truth.write_text(json.dumps(model_to_file_dict(LiuModel(coefficients=TRUTH))))
    spec = f"random:n=40,size=6000,seed=2,physics={truth},drone=m100"
    db = tmp_path / "state" / "base.db"
    state = ServiceState(ServiceSettings(map_spec=spec, db_path=db, seed=7))
    reported = sum("ack" in answer for answer in drive(state, np.random.default_rng(0), 60))
    state.close()
    assert reported >= 5
    result = calibrate_from_db(db, model="liu", drone=M100)
    assert result.heldout_mape < 1e-3
    world = load_world(spec)
    for config in random_configurations(np.random.default_rng(1), 5):
        np.testing.assert_allclose(
            result.model.edge_energy(world.graph, world.shelter, config),
            world.true_energy(config), rtol=1e-3)


def test_paper_constants_from_a_base_flown_with_paper_truth(tmp_path: Path) -> None:
    from dronerange.physics import resolve_drone
    from dronerange.physics.paper import PaperModel
    from dronerange.service.state import ServiceSettings, ServiceState

    # A profile with the paper drone's mass and airspeed: eq. 3's scales come back exactly.
    (tmp_path / "state").mkdir()
    (tmp_path / "drone").mkdir()
    profile = tmp_path / "drone" / "paper-drone.json"
    profile.write_text(json.dumps({"id": "paper-drone", "mass_kg": 1.5,
                                   "cruise_airspeed": 15.0}))
    db = tmp_path / "state" / "base.db"
    state = ServiceState(ServiceSettings(map_spec="grid:n=6,seed=4", db_path=db, seed=3))
    drive(state, np.random.default_rng(2), 40)
    state.close()
    drone = resolve_drone(str(profile))
    assert drone is not None
    result = calibrate_from_db(db, model="paper", drone=drone)
    truth = PaperModel()
    assert result.constants["ad"] * result.constants["b"] == pytest.approx(truth.ad * truth.b,
                                                                         rel=1e-6)
    assert result.constants["ad"] * result.constants["c"] == pytest.approx(truth.ad * truth.c,
                                                                         rel=1e-6)
    assert result.heldout_mape < 1e-6
