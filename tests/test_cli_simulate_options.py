"""``dronerange simulate`` takes its options as one object: every option still lands.

The command's 27 options are the fields of ``cli.SimulateOptions``. Each option is given
alone through typer's ``CliRunner``; the map load and the run are recorded (and replaced by
one small real run), so the test sees where each option went: the map spec, the run's
settings, the fleet's, the files and the output.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from dronerange import fleet_cli, maps
from dronerange.cli import app
from dronerange.engines import resolve_engine
from dronerange.sim import SimulationSettings

SMALL = "grid:n=4,seed=1"


@pytest.fixture(scope="module")
def small_run() -> tuple[Any, Any]:
    world = maps.load_world(SMALL)
    settings = SimulationSettings(strategy="frontier", requests=5, seed=0)
    return world, fleet_cli.run_simulation(world, settings, None)


@pytest.fixture
def simulate(small_run: tuple[Any, Any], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
             ) -> Any:
    """Run ``simulate ARGS``: (exit code, output, what the map load and the run were given)."""
    world, result = small_run
    seen: dict[str, Any] = {}

    def load_world(spec: str, *, engine: str | None = None) -> Any:
        seen.update(spec=spec, engine=engine)
        return world

    def run_simulation(w: Any, settings: SimulationSettings, fleet: Any, **kw: Any) -> Any:
        seen.update(settings=settings, fleet=fleet, strategy=kw["strategy"])
        return result

    monkeypatch.setattr(maps, "load_world", load_world)
    monkeypatch.setattr(fleet_cli, "run_simulation", run_simulation)
    monkeypatch.chdir(tmp_path)
    # --data-dir sets the variable for the process: monkeypatch puts the old value back.
    monkeypatch.setenv("DRONERANGE_DATA_DIR", str(tmp_path))

    def invoke(*args: str) -> tuple[int, str, dict[str, Any]]:
        seen.clear()
        monkeypatch.setenv("DRONERANGE_ENGINE", "python")  # no note about the native engine
        got = CliRunner().invoke(app, ["simulate", *args])
        refused = "" if got.exception is None else str(got.exception)  # main() prints it
        return got.exit_code, got.output + refused, dict(seen)

    return invoke


def settings_of(**fields: Any) -> Any:
    return lambda seen: all(getattr(seen["settings"], key) == v for key, v in fields.items())


def fleet_of(**fields: Any) -> Any:
    return lambda seen: all(getattr(seen["fleet"], key) == v for key, v in fields.items())


OPTIONS = [
    (["--map", "random:n=30,seed=4"], lambda s: s["spec"] == "random:n=30,seed=4"),
    (["--physics", "liu"], lambda s: s["spec"] == "random:seed=1,physics=liu"),
    (["--drone", "m100"], lambda s: s["spec"] == "random:seed=1,drone=m100"),
    (["--strategy", "random"], lambda s: s["strategy"].name == "random"
     and s["settings"].strategy == "random"),
    (["--belief", "residual"], settings_of(belief="residual")),
    (["--requests", "7"], settings_of(requests=7)),
    (["--seed", "5"], settings_of(seed=5)),
    (["--alpha", "0.25"], settings_of(alpha=0.25)),
    (["--beta", "0.5"], settings_of(beta=0.5)),
    (["--phi", "0.8"], settings_of(phi=0.8)),
    (["--eval-every", "3"], settings_of(eval_every=3)),
    (["--panel-size", "4"], settings_of(panel_size=4)),
    (["--budget-j", "5000"], lambda s: "budget_j=5000.0" in s["spec"]),
    (["--engine", "python"], lambda s: s["engine"] == "python"),
    (["--drones", "2"], fleet_of(drones=2)),
    (["--rate-per-h", "30"], fleet_of(rate_per_h=30.0)),
    (["--turnaround-s", "5"], fleet_of(turnaround_s=5.0)),
    (["--max-wait-s", "10"], fleet_of(max_wait_s=10.0)),
    (["--live-telemetry"], fleet_of(live_telemetry=True)),
    (["--bases", "2"], fleet_of(bases=2)),
    (["--bases-at", "0,3"], fleet_of(bases_at=(0, 3))),
    (["--physics", "fit.json", "--prior-from-fit"],
     lambda s: s["spec"] == "random:seed=1,physics=fit.json+prior"),
]


@pytest.mark.parametrize(("args", "landed"), OPTIONS, ids=[o[0][-1] for o in OPTIONS])
def test_each_option_lands_where_it_did(simulate: Any, args: list[str], landed: Any) -> None:
    code, output, seen = simulate(*args)
    assert code == 0, output
    assert landed(seen), seen


def test_no_option_is_the_defaults(simulate: Any) -> None:
    code, _, seen = simulate()
    assert code == 0
    assert (seen["spec"], seen["engine"], seen["fleet"]) == ("random:seed=1", resolve_engine(None),
                                                             None)
    assert seen["settings"] == SimulationSettings(strategy="frontier", belief="paper",
                                                  requests=1000, seed=0)


def test_the_files_the_data_dir_and_json(simulate: Any, tmp_path: Path) -> None:
    code, output, _ = simulate("--out", "rows.csv", "--plot", "curves", "--save-belief",
                               "final", "--data-dir", "cities", "--json")
    assert code == 0, output
    summary = json.loads(output.splitlines()[0])
    assert summary["requests"] == 5  # the recorded small run's summary, as JSON
    assert (tmp_path / "rows.csv").read_text().count("\n") == 6  # a header and 5 rows
    assert (tmp_path / "curves.png").stat().st_size > 0  # the default suffixes are added
    assert (tmp_path / "final.npz").stat().st_size > 0
    import os

    assert os.environ["DRONERANGE_DATA_DIR"] == "cities"
    code, output, _ = simulate("--out", "rows.csv")  # a table, then the files written
    assert code == 0 and "frontier / paper on random:seed=1" in output
    assert output.rstrip().endswith("wrote rows.csv")


@pytest.mark.parametrize(("args", "message"), [
    (["--physics", "liu", "--prior-from-fit"], "--prior-from-fit needs --physics FIT.json"),
    (["--seed", "-1"], "--seed must be in [0, 2**63), got -1"),
    (["--requests", "10000001"], "--requests must be at most 10,000,000"),
    (["--out", "rows.txt"], "--out"),
    (["--drones", "2", "--max-wait-s", "-1"], "--max-wait-s must be >= 0, got -1.0"),
])
def test_bad_options_are_refused_before_the_map(simulate: Any, args: list[str], message: str
                                                ) -> None:
    code, output, seen = simulate(*args)
    assert code != 0 and seen == {}  # neither the map nor the run was reached
    assert message in output, output
