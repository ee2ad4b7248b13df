"""``dronerange simulate`` with fleet options: the engine's summary, one-line bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from _helpers import cli
from dronerange import SimulationSettings, load_world
from dronerange.sim.fleet import FLEET_COLUMNS, FleetSettings, simulate_fleet

MAP = "grid:n=5,seed=2"


def test_fleet_options_run_the_event_engine(capsys: pytest.CaptureFixture[str],
                                            monkeypatch: pytest.MonkeyPatch,
                                            tmp_path: Path) -> None:
    out = tmp_path / "rows.csv"
    code, stdout, err = cli(capsys, monkeypatch, "simulate", "--map", MAP, "--requests", "40",
                            "--seed", "3", "--drones", "3", "--rate-per-h", "90",
                            "--turnaround-s", "60", "--max-wait-s", "300", "--live-telemetry",
                            "--bases", "2", "--json", "--out", str(out))
    assert code == 0, err
    summary = json.loads(stdout.strip().splitlines()[0])
    fleet = FleetSettings(drones=3, rate_per_h=90.0, turnaround_s=60.0, max_wait_s=300.0,
                          live_telemetry=True, bases=2)
    expected = simulate_fleet(load_world(MAP), SimulationSettings(requests=40, seed=3), fleet)
    for key in ("sim_time_h", "deliveries_per_h", "wait_p95_s", "dropped_rate", "utilisation",
                "acceptance_rate", "edge_coverage", "bases", "drones"):
        assert summary[key] == expected.summary[key], key
    rows = pd.read_csv(out)
    assert set(FLEET_COLUMNS) <= set(rows.columns)
    assert rows["base"].dropna().isin(expected.summary["bases"]).all()


def test_without_fleet_options_the_loop_runs(capsys: pytest.CaptureFixture[str],
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    code, stdout, _ = cli(capsys, monkeypatch, "simulate", "--map", MAP, "--requests", "10",
                          "--json")
    assert code == 0 and "sim_time_h" not in json.loads(stdout)
    code, stdout, _ = cli(capsys, monkeypatch, "simulate", "--map", MAP, "--requests", "10",
                          "--json", "--bases-at", "0,24")
    assert code == 0 and json.loads(stdout)["bases"] == [0, 24]


@pytest.mark.parametrize(("args", "message"), [
    (("--drones", "0"), "drones must be an integer >= 1"),
    (("--rate-per-h", "0"), "--rate-per-h must be a positive number"),
    (("--rate-per-h", "-1.5"), "--rate-per-h must be a positive number"),
    (("--bases", "25"), "bases = 25 needs more nodes than the map's 25"),
    (("--bases-at", "3,3"), "base 3 is listed twice"),
    (("--bases-at", "3,99"), "base 99 is not a node"),
    (("--bases-at", "3;4"), "--bases-at takes node ids separated by commas"),
    (("--turnaround-s", "-5"), "--turnaround-s must be >= 0"),
    (("--max-wait-s", "-1"), "--max-wait-s must be >= 0"),
    (("--bases", "2", "--bases-at", "1,2"), "give --bases or --bases-at, not both"),
])
def test_bad_fleet_input_is_one_line_and_exit_code_2(capsys: pytest.CaptureFixture[str],
                                                     monkeypatch: pytest.MonkeyPatch,
                                                     tmp_path: Path, args: tuple[str, ...],
                                                     message: str) -> None:
    out = tmp_path / "rows.csv"
    code, _, err = cli(capsys, monkeypatch, "simulate", "--map", MAP, "--requests", "5",
                       "--out", str(out), *args)
    assert code == 2 and err.startswith("error: ") and message in err
    assert err.count("\n") == 1 and not out.exists()
