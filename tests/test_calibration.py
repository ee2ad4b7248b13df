"""``dronerange calibrate``: logs in the CMU M100 layout, robust fits, held-out error, quirks."""

from __future__ import annotations

import json
import math
import re
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _flightlogs import CLIMB_MS, DESCENT_MS, write_logs
from _helpers import cli, drive
from dronerange.calibration import calibrate, read_logs
from dronerange.calibration import heldout as heldout_module
from dronerange.calibration.commands import summary_lines
from dronerange.calibration.logs import CLIMB, CRUISE, DESCENT, GROUND, FlightLogs
from dronerange.calibration.servicelog import calibrate_from_db
from dronerange.configuration import Configuration, random_configurations
from dronerange.errors import FlightLogError
from dronerange.maps import load_world
from dronerange.physics import LiuModel, load_model_file, model_to_file_dict
from dronerange.physics.drones import M100
from dronerange.physics.liu import liu_power_w

TINY = Path(__file__).parent / "fixtures" / "calibration_tiny"
TRUTH = replace(M100.liu, k1=M100.liu.k1 * 1.08, c2=M100.liu.c2 * 0.95,
                c4=M100.liu.c4 * 1.1, c5=M100.liu.c5 * 0.9)
# Two of 22 flights land 1.5 and 2 m high (barometric drift), one starts and one ends in
# the air, one has its payload written in kilograms: the cases of issue 19.
QUIRKS = {2: {"drift_m": 1.5}, 7: {"drift_m": 2.0}, 9: {"start_in_air": True},
          11: {"end_in_air": True}, 5: {"payload_g": 500, "payload_as_kg": True}}


@pytest.fixture(scope="module")
def clean_logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_logs(tmp_path_factory.mktemp("clean"), TRUTH, M100, flights=10, seed=1)


@pytest.fixture(scope="module")
def quirky_logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_logs(tmp_path_factory.mktemp("quirky"), TRUTH, M100, flights=22,
                      noise=0.05, seed=3, quirks=QUIRKS)


def _airborne_j(flight: object) -> float:
    return float(flight.interval_energy(flight.power_w)[flight.airborne()].sum())  # type: ignore[attr-defined]


def test_the_tiny_fixture_by_hand() -> None:
    logs = read_logs(TINY)
    assert [f.id for f in logs.flights] == ["1", "2"]
    assert logs.skipped == [{"flight": "3", "reason": "ground test (route A1): no airborne "
                             "samples, and Liu's model has no idle term"}]
    one = logs.flights[0]
    assert one.payload_kg == 0.25 and one.altitudes == (4.0,)
    # Constant 200 W (no motors-off sample): the ground windows agree at 200 m.
    assert list(one.phase) == [GROUND, CLIMB, CRUISE, CRUISE, DESCENT, GROUND]
    # 200 W for the three one-second intervals airborne at both ends (take-off and
    # touch-down intervals are the motors' spin-up and spin-down).
    assert _airborne_j(one) == 600.0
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
    assert {"model", "constants", "heldout_mape", "baseline_mape", "beat_baseline",
            "covariance", "standard_errors", "flights", "skipped", "phase_mape"} <= set(data)
    assert data["model"] == "liu"
    assert [f["measured_j"] for f in data["flights"]] == [600.0, 600.0]
    assert data["skipped"][0]["flight"] == "3"
    assert set(data["constants"]) >= {"k1", "k2", "c2", "c4", "c5"}
    assert 0 <= data["heldout_mape"] < 10


def test_liu_constants_recovered_without_noise(clean_logs: Path) -> None:
    result = calibrate(read_logs(clean_logs), model="liu", drone=M100)
    for name in ("k1", "c2", "c4", "c5"):
        assert result.constants[name] == pytest.approx(getattr(TRUTH, name), rel=0.02), name
    assert result.constants["k2"] == M100.liu.k2  # held at the drone's value (docs/physics.md)
    assert result.heldout_mape < 1e-3
    assert result.beat_baseline  # the truth is 5-10% off the published constants


def test_heldout_mape_matches_the_noise(tmp_path: Path) -> None:
    logs = write_logs(tmp_path, TRUTH, M100, flights=24, noise=0.1, seed=4)
    result = calibrate(read_logs(logs), model="liu", drone=M100)
    # A per-flight factor exp(0.1 z - 0.005) misses by E|f - 1| ~ 0.08 on average.
    assert 0.04 < result.heldout_mape < 0.13
    measured = np.array([f["measured_j"] for f in result.flights])
    predicted = np.array([f["predicted_j"] for f in result.flights])
    assert np.all(measured > 0) and np.all(predicted > 0)


def test_drifting_quirky_logs_fit_within_the_noise(quirky_logs: Path) -> None:
    logs = read_logs(quirky_logs)
    result = calibrate(logs, model="liu", drone=M100)
    assert result.heldout_mape <= 1.5 * 0.05  # the injected per-flight noise
    assert result.beat_baseline and result.baseline_mape is not None
    assert result.heldout_mape < result.baseline_mape
    # A drifting flight lands at its own reference: its ground samples stay ground, and
    # its airborne energy is every motors-on interval's.
    drifting = next(f for f in logs.flights if f.id == "3")
    frame = pd.read_csv(quirky_logs / "flights" / "3.csv")
    assert frame["position_z"].iloc[-1] - frame["position_z"].iloc[0] > 1.4  # lands high
    assert drifting.phase[-1] == GROUND and drifting.phase[0] == GROUND
    power = frame["battery_voltage"] * frame["battery_current"]
    motors = (power > 50).to_numpy()
    energy = drifting.interval_energy(drifting.power_w)
    both = motors[:-1] & motors[1:]
    assert _airborne_j(drifting) == pytest.approx(energy[both].sum(), rel=1e-3)


def test_logs_starting_or_ending_in_the_air_are_warned_and_fitted(quirky_logs: Path) -> None:
    logs = read_logs(quirky_logs)
    starts = [w for w in logs.warnings if w.startswith("flight 10:")]
    ends = [w for w in logs.warnings if w.startswith("flight 12:")]
    assert len(starts) == 1 and "starts in the air" in starts[0]
    assert len(ends) == 1 and "ends in the air" in ends[0]
    ids = {f.id: f for f in logs.flights}
    assert ids["10"].phase[0] != GROUND and ids["12"].phase[-1] != GROUND
    # Both are fitted: their held-out errors are as small as the others'.
    result = calibrate(logs, model="liu", drone=M100)
    rows = {row["flight"]: row for row in result.flights}
    assert abs(rows["10"]["error"]) < 0.2 and abs(rows["12"]["error"]) < 0.2


def test_a_log_in_the_air_throughout_has_no_ground(tmp_path: Path) -> None:
    root = write_logs(tmp_path, TRUTH, M100, flights=3, seed=2,
                      quirks={0: {"start_in_air": True, "end_in_air": True}})
    logs = read_logs(root)
    (warning,) = [w for w in logs.warnings if w.startswith("flight 1:")]
    assert "starts and ends in the air" in warning
    flight = next(f for f in logs.flights if f.id == "1")
    assert np.all(flight.phase != GROUND)


def test_kilograms_where_grams_are_expected_is_one_warning(quirky_logs: Path,
                                                           capsys: pytest.CaptureFixture[str],
                                                           monkeypatch: pytest.MonkeyPatch
                                                           ) -> None:
    logs = read_logs(quirky_logs)
    (warning,) = [w for w in logs.warnings if "kilograms" in w]
    assert warning == ("flight 6: payload 0.5 looks like kilograms where grams are expected; "
                       "read as 0.5 kg")
    assert next(f for f in logs.flights if f.id == "6").payload_kg == 0.5
    code, out, err = cli(capsys, monkeypatch, "calibrate", "--logs", str(quirky_logs),
                         "--json")
    assert code == 0
    assert f"warning: {warning}\n" in err
    assert json.loads(out)["warnings"] == logs.warnings


def test_negative_current_rows_are_counted_and_integrated_signed(quirky_logs: Path) -> None:
    logs = read_logs(quirky_logs)
    result = calibrate(logs, model="liu", drone=M100)
    counted = 0
    for row in result.flights:
        amps = pd.read_csv(quirky_logs / "flights" / f"{row['flight']}.csv")["battery_current"]
        assert row["negative_current_rows"] == int((amps < 0).sum())
        counted += row["negative_current_rows"]
    assert counted > 0 and result.negative_current_rows == counted
    # Signed: the trapezoid of V I over the airborne intervals, negative rows included.
    flight = logs.flights[0]
    frame = pd.read_csv(quirky_logs / "flights" / f"{flight.id}.csv")
    power = (frame["battery_voltage"] * frame["battery_current"]).to_numpy()
    np.testing.assert_array_equal(flight.power_w, power)


def test_r7_altitude_levels_are_parsed(quirky_logs: Path) -> None:
    params = pd.read_csv(quirky_logs / "parameters.csv", dtype=str)
    assert "25-50-100" in set(params["altitude"])
    logs = read_logs(quirky_logs)
    r7 = [f for f in logs.flights if f.route == "R7"]
    assert r7 and all(f.altitudes == (25.0, 50.0, 100.0) for f in r7)
    # Three climbs: one per level.
    climbs = [p for p, _ in r7[0].segments() if p == CLIMB]
    assert len(climbs) == 3


def test_low_hovers_count(tmp_path: Path) -> None:
    root = write_logs(tmp_path, TRUTH, M100, flights=4, seed=5, hover_m=1.5)
    logs = read_logs(root)
    hover = next(f for f in logs.flights if f.route == "H")
    frame = pd.read_csv(root / "flights" / f"{hover.id}.csv")
    motors = (frame["battery_voltage"] * frame["battery_current"] > 50).to_numpy()
    # Every motors-on interval at 1.5 m is airborne (the old 1 m rule dropped most of it).
    np.testing.assert_array_equal(hover.airborne(), motors[:-1] & motors[1:])
    assert hover.phase[motors].tolist().count(CRUISE) > 50


def test_every_flight_is_fitted_or_skipped_with_its_reason(
        quirky_logs: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    root = tmp_path / "logs"
    shutil.copytree(quirky_logs, root)
    # Flight 4 never leaves the ground: motors off throughout.
    frame = pd.read_csv(root / "flights" / "4.csv")
    frame["battery_current"] = 0.1
    frame["position_z"] = 200.0
    frame["velocity_z"] = 0.0
    frame.to_csv(root / "flights" / "4.csv", index=False)
    code, out, err = cli(capsys, monkeypatch, "calibrate", "--logs", str(root), "--json")
    assert code == 0, err
    data = json.loads(out)
    listed = set(pd.read_csv(root / "parameters.csv", dtype=str)["flight"])
    fitted = {f["flight"] for f in data["flights"]}
    skipped = {s["flight"]: s["reason"] for s in data["skipped"]}
    assert fitted | set(skipped) == listed and not fitted & set(skipped)
    assert data["fitted_flights"] == len(fitted) == len(listed) - 2
    assert skipped["24"].startswith("ground test (route A1)")
    assert skipped["4"].startswith("power never reaches flying power")
    code, out, err = cli(capsys, monkeypatch, "calibrate", "--logs", str(root))
    assert code == 0
    assert f"liu fitted on {len(fitted)} flights (m100)" in out
    assert "skipped 2 flights:\n  4: power never" in out and "\n  24: ground test" in out


def test_one_bad_flight_cannot_drag_the_constants(tmp_path: Path) -> None:
    root = write_logs(tmp_path, TRUTH, M100, flights=14, seed=6, quirks={3: {"factor": 2.5}})
    result = calibrate(read_logs(root), model="liu", drone=M100)
    errors = {row["flight"]: row["error"] for row in result.flights}
    # The bad flight (current x2.5) stands out; every other flight stays close.
    assert errors.pop("4") < -0.5
    assert max(abs(e) for e in errors.values()) < 0.03
    for name in ("k1", "c2"):
        assert result.constants[name] == pytest.approx(getattr(TRUTH, name), rel=0.05), name


def test_the_fit_is_never_silently_worse_than_the_baseline(tmp_path: Path) -> None:
    # Logs from the published constants themselves, with currents 30% high on the flights
    # of one fold and 30% low on the other's: each fold learns the wrong one, the
    # published constants miss by 30% and the fit by far more. The table must say so.
    quirks = {i: {"factor": 1.3 if i % 2 == 0 else 0.7} for i in range(4)}
    root = write_logs(tmp_path, M100.liu, M100, flights=3, seed=7, quirks=quirks)
    result = calibrate(read_logs(root), model="liu", drone=M100, folds=2)
    assert result.baseline_mape is not None
    assert result.heldout_mape > result.baseline_mape and result.beat_baseline is False
    text = "\n".join(summary_lines(result, drone="m100", folds=2))
    assert "the fit did NOT beat it" in text
    assert f"{result.baseline_mape:.1%}" in text and f"{result.heldout_mape:.1%}" in text


def test_baseline_mape_is_the_published_constants_error(quirky_logs: Path) -> None:
    logs = read_logs(quirky_logs)
    result = calibrate(logs, model="liu", drone=M100)
    errors = []
    for flight in logs.flights:
        power = liu_power_w(M100.liu, M100.mass_kg + flight.payload_kg, flight.airspeed,
                            flight.v_z)
        used = flight.airborne()
        predicted = flight.interval_energy(power)[used].sum()
        measured = flight.interval_energy(flight.power_w)[used].sum()
        errors.append(abs(predicted - measured) / measured)
    assert result.baseline_mape == pytest.approx(float(np.mean(errors)), rel=1e-3)


def test_each_fold_trains_without_its_test_flights(quirky_logs: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    logs = read_logs(quirky_logs)
    seen: list[set[int]] = []
    real = heldout_module.fit_liu

    def spy(design: object, drone: object) -> object:
        seen.append(set(np.unique(design.flight_of).tolist()))  # type: ignore[attr-defined]
        return real(design, drone)  # type: ignore[arg-type]

    monkeypatch.setattr(heldout_module, "fit_liu", spy)
    calibrate(logs, model="liu", drone=M100, folds=5)
    n = len(logs.flights)
    assert len(seen) == 6  # five folds, then the final fit on everything
    for f, train in enumerate(seen[:5]):
        test = {i for i in range(n) if i % 5 == f}
        assert train == set(range(n)) - test
    assert seen[5] == set(range(n))


def test_heldout_mape_is_the_mean_error_of_the_heldout_flights(quirky_logs: Path) -> None:
    logs = read_logs(quirky_logs)
    result = calibrate(logs, model="liu", drone=M100, folds=4)
    flights = logs.flights
    errors = []
    for f in range(4):
        train = FlightLogs([fl for i, fl in enumerate(flights) if i % 4 != f])
        fitted = calibrate(train, model="liu", drone=M100, folds=2).model
        assert isinstance(fitted, LiuModel)
        for i in range(f, len(flights), 4):
            flight = flights[i]
            # Independently: Liu's power at every sample, the trapezoid over airborne intervals.
            power = liu_power_w(fitted.coef, M100.mass_kg + flight.payload_kg,
                                flight.airspeed, flight.v_z)
            predicted = flight.interval_energy(power)[flight.airborne()].sum()
            measured = _airborne_j(flight)
            row = result.flights[i]
            assert row["flight"] == flight.id
            assert row["predicted_j"] == pytest.approx(predicted, rel=1e-3)
            errors.append(abs(predicted - measured) / measured)
    assert result.heldout_mape == pytest.approx(float(np.mean(errors)), rel=1e-3)
    assert result.heldout_mape == pytest.approx(np.mean([abs(r["error"])
                                                         for r in result.flights]))


def test_covariance_and_standard_errors(tmp_path: Path, quirky_logs: Path) -> None:
    many = calibrate(read_logs(quirky_logs), model="liu", drone=M100)
    few = calibrate(read_logs(write_logs(tmp_path, TRUTH, M100, flights=5, noise=0.05,
                                         seed=4)), model="liu", drone=M100)
    for result in (many, few):
        assert result.covariance is not None
        cov = np.array(result.covariance["matrix"])
        assert result.covariance["names"] == ["k1", "c2", "c4", "c5"]
        np.testing.assert_allclose(cov, cov.T, rtol=1e-6, atol=1e-12)
        assert np.linalg.eigvalsh(cov).min() > -1e-12
        np.testing.assert_allclose([result.standard_errors[n] for n in ("k1", "c2", "c4", "c5")],
                                   np.sqrt(np.diag(cov)))
    # More flights, a smaller spread of the prior's J/m; and it covers the truth's k.
    assert many.prior_spread is not None and few.prior_spread is not None
    assert 0 < many.prior_spread < few.prior_spread
    truth_k = LiuModel(coefficients=TRUTH).prior_k_j_per_m
    for result in (many, few):
        assert result.prior_spread is not None
        miss = abs(result.model.prior_k_j_per_m / truth_k - 1)
        assert miss < 3 * result.prior_spread


def test_climb_and_descent_measured_and_written_to_the_profile(
        quirky_logs: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "fit.json"
    code, text, err = cli(capsys, monkeypatch, "calibrate", "--logs", str(quirky_logs),
                          "--out", str(out))
    assert code == 0, err
    data = json.loads(out.read_text())
    vertical = data["vertical"]
    assert vertical["climb_speed_ms"] == pytest.approx(CLIMB_MS)
    assert vertical["descent_speed_ms"] == pytest.approx(DESCENT_MS)
    assert data["drone"]["climb_speed"] == pytest.approx(CLIMB_MS)
    assert data["drone"]["descent_speed"] == pytest.approx(DESCENT_MS)
    # The measured powers are the truth's at those speeds, within the 5% flight noise.
    truth = LiuModel(coefficients=TRUTH)
    mean_payload = 0.25
    assert vertical["climb_power_w"] == pytest.approx(
        truth.vertical_power_w(mean_payload, CLIMB_MS), rel=0.08)
    assert vertical["descent_power_w"] == pytest.approx(
        truth.vertical_power_w(mean_payload, -DESCENT_MS), rel=0.08)
    assert "measured climb 2.80 m/s" in text and "descent 1.30 m/s" in text
    assert {"covariance", "standard_errors", "prior_spread", "baseline_mape"} <= set(data)


def test_out_is_a_physics_file(clean_logs: Path, tmp_path: Path,
                               capsys: pytest.CaptureFixture[str],
                               monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "m100.json"
    code, text, err = cli(capsys, monkeypatch, "calibrate", "--logs", str(clean_logs),
                          "--model", "liu", "--drone", "m100", "--out", str(out))
    assert code == 0, err
    assert "held-out MAPE" in text and str(out) in text and "beat it by" in text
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
    assert result.baseline_mape is not None and result.covariance is not None
    # The hover flight has no cruise distance for eq. 3: skipped with its reason.
    assert any("no usable cruise segment" in s["reason"] for s in result.skipped)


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
    ("altitude", r"parameters\.csv row 1: altitude is not a number or a list of levels"),
])
def test_bad_logs_are_one_line_naming_file_and_row(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
        edit: str, message: str) -> None:
    root = tmp_path / "logs"
    shutil.copytree(TINY, root)
    if edit == "unknown":
        with (root / "parameters.csv").open("a") as fh:
            fh.write("99,4,0,4,2019-04-07,12:00,R3\n")
    elif edit == "altitude":
        params = pd.read_csv(root / "parameters.csv", dtype=str)
        params.loc[0, "altitude"] = "25-x"
        params.to_csv(root / "parameters.csv", index=False)
    else:
        _break(root, "1", edit)
    code, out, err = cli(capsys, monkeypatch, "calibrate", "--logs", str(root), "--json")
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("error: ")
    assert re.search(message, err), err


def test_too_few_flights_is_a_clear_error(tmp_path: Path) -> None:
    root = write_logs(tmp_path, TRUTH, M100, flights=0, seed=1)  # one hover, one ground test
    with pytest.raises(FlightLogError, match="at least 2 usable flights"):
        calibrate(read_logs(root), model="liu", drone=M100)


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
    # The published constants miss the perturbed truth; the fit does not.
    assert result.baseline_mape is not None and result.baseline_mape > 0.01
    assert result.beat_baseline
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
    assert math.isfinite(result.heldout_mape)


def test_a_fit_file_carries_its_spread_into_the_prior(quirky_logs: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str],
                                                      monkeypatch: pytest.MonkeyPatch
                                                      ) -> None:
    from dronerange.belief import make_belief
    from dronerange.errors import EnergyModelError
    from dronerange.physics.fitprior import FitPrior
    from dronerange.physics.models import resolve_energy_model
    from dronerange.physics.noise import prior_scale

    out = tmp_path / "fit.json"
    code, _, err = cli(capsys, monkeypatch, "calibrate", "--logs", str(quirky_logs),
                       "--out", str(out))
    assert code == 0, err
    data = json.loads(out.read_text())
    plain = load_world(f"grid:n=5,spacing=400,seed=1,physics={out},drone=m100")
    wide = load_world(f"grid:n=5,spacing=400,seed=1,physics={out}+prior,drone=m100")
    assert isinstance(wide.physics, FitPrior)
    spread = data["prior_spread"]
    assert wide.physics.spread == pytest.approx(spread)
    assert wide.physics.prior_sigma_scale == pytest.approx(math.sqrt(1 + 12 * spread**2))
    # The truth is the file's model either way; only the prior's sigma widens.
    config = Configuration(0.3, 4.0, 70.0)
    np.testing.assert_array_equal(wide.true_energy(config), plain.true_energy(config))
    assert "sigma_scale" not in prior_scale(plain)
    a = make_belief("paper", plain.graph, np.random.default_rng(0), **prior_scale(plain))
    b = make_belief("paper", wide.graph, np.random.default_rng(0), **prior_scale(wide))
    np.testing.assert_allclose(b.prior_sigma, a.prior_sigma * wide.physics.prior_sigma_scale)
    # sigma' = sqrt(sigma^2 + (spread k L)^2) by hand on one edge.
    k_l = plain.physics.prior_k_j_per_m * plain.graph.length_m[0]
    assert b.prior_sigma[0] == pytest.approx(math.hypot(k_l / math.sqrt(12), spread * k_l))
    # A model file without a covariance has no spread to carry: a clear error.
    bare = tmp_path / "bare.json"
    bare.write_text(json.dumps(model_to_file_dict(LiuModel())))
    with pytest.raises(EnergyModelError, match="has no covariance"):
        resolve_energy_model(f"{bare}+prior")


def test_prior_success_falls_for_long_trips_when_the_fit_is_uncertain(
        quirky_logs: Path, tmp_path: Path) -> None:
    import matplotlib.image

    from dronerange.calibration.uncertainty import plot_prior_spread, prior_success

    fit = calibrate(read_logs(quirky_logs), model="liu", drone=M100)
    # An uncertain fit: the same model with a 30% predictive spread.
    extra = {**fit.file_extra(), "covariance": {"names": ["c2"], "matrix": [[0.0]]}}
    path = tmp_path / "fit.json"
    path.write_text(json.dumps(model_to_file_dict(fit.model, **extra)))
    spec = f"random:n=60,size=10000,seed=2,drone=m100,physics={path}"
    plain = load_world(spec)
    # Hand the wrapper its spread directly (the file's zero covariance gives 0).
    from dronerange.physics.fitprior import FitPrior
    assert load_world(spec + "+prior").physics.prior_sigma_scale == 1.0
    widened = replace(plain, physics=FitPrior(plain.physics, 0.3))
    config = Configuration(0.5, 5.0, 90.0)
    mean, p_plain = prior_success(plain, config, seed=1)
    mean_w, p_wide = prior_success(widened, config, seed=1)
    np.testing.assert_array_equal(mean, mean_w)  # the same prior means
    ratio = mean / plain.budget_for(config)
    inside, outside = ratio < 1 - 1e-9, ratio > 1 + 1e-9
    assert inside.sum() > 5 and outside.sum() > 5
    # A wider sigma pulls every P toward 1/2: down inside the budget, up beyond it.
    assert np.all(p_wide[inside] <= p_plain[inside] + 1e-12)
    assert np.all(p_wide[outside] >= p_plain[outside] - 1e-12)
    out = tmp_path / "prior.png"
    numbers = plot_prior_spread(plain, widened, config, out, seed=1, spread=0.3)
    assert numbers["long_trips"] > 0
    assert numbers["mean_p_long_widened"] < numbers["mean_p_long_plain"]
    assert matplotlib.image.imread(out).shape[2] in (3, 4)


def test_simulate_with_the_prior_from_a_fit(quirky_logs: Path, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str],
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    fit = tmp_path / "fit.json"
    code, _, err = cli(capsys, monkeypatch, "calibrate", "--logs", str(quirky_logs),
                       "--out", str(fit))
    assert code == 0, err
    spec = "random:n=40,size=5000,seed=1"
    common = ("simulate", "--map", spec, "--drone", "m100", "--physics", str(fit),
              "--requests", "30", "--json")
    code, plain, err = cli(capsys, monkeypatch, *common)
    assert code == 0, err
    code, wide, err = cli(capsys, monkeypatch, *common, "--prior-from-fit")
    assert code == 0, err
    # The world names the widened prior (and so does every sweep key made from it).
    assert f"physics={fit}+prior" in json.loads(wide)["map"]
    assert "+prior" not in json.loads(plain)["map"]
    code, out, err = cli(capsys, monkeypatch, "simulate", "--map", spec, "--physics", "liu",
                         "--prior-from-fit")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "--prior-from-fit needs --physics FIT.json" in err


def test_a_large_drift_is_a_warning_and_still_fitted(tmp_path: Path) -> None:
    root = write_logs(tmp_path, TRUTH, M100, flights=4, seed=8, quirks={1: {"drift_m": 8.0}})
    logs = read_logs(root)
    (warning,) = [w for w in logs.warnings if w.startswith("flight 2:")]
    assert "lands +8.0 m from where it took off" in warning
    result = calibrate(logs, model="liu", drone=M100, folds=2)
    assert abs(next(r for r in result.flights if r["flight"] == "2")["error"]) < 0.01


@settings(max_examples=25, deadline=None)
@given(drift=st.floats(-4.0, 4.0), hover=st.floats(1.0, 3.0), level=st.sampled_from([25.0, 60.0]),
       hz=st.sampled_from([5.0, 10.0]), seed=st.integers(0, 2**16))
def test_airborne_is_exactly_the_motors_on_span(drift: float, hover: float, level: float,
                                                hz: float, seed: int) -> None:
    """Whatever the drift (a few metres) and however low the hover, airborne == motors on."""
    from _flightlogs import flight_frame
    from dronerange.calibration.phases import detect_phases

    rng = np.random.default_rng(seed)
    for hover_m in (hover, None):
        frame = flight_frame(TRUTH, M100, payload_kg=0.25, speed=6.0, levels=[level],
                             wind_from=(1.0, -2.0), headings_deg=[30.0], leg_s=20.0,
                             factor=1.0, rng=rng, hz=hz, hover_m=hover_m, drift_m=drift)
        power = (frame["battery_voltage"] * frame["battery_current"]).to_numpy()
        phases = detect_phases(frame["time"].to_numpy(), power,
                               frame["position_z"].to_numpy(), frame["velocity_z"].to_numpy())
        motors = power > 50
        np.testing.assert_array_equal(phases.phase != GROUND, motors)
        assert phases.notes == ()
