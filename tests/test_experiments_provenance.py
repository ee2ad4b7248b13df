"""Results that say how they were made: versioned job keys, provenance columns and metadata."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from dronerange.errors import ParameterError
from dronerange.experiments.sweep import Executor, Job, ResultStore, _jobs, run_sweep
from dronerange.strategies import STRATEGY_REGISTRY

TINY = "grid:n=5,seed=3"


@contextmanager
def strategy_version(name: str, version: str) -> Iterator[None]:
    """Re-register ``name`` under another version for the duration of the block."""
    spec = STRATEGY_REGISTRY.spec(name)
    STRATEGY_REGISTRY.register(name, spec.entry_point, kwargs=spec.kwargs, version=version,
                               summary=spec.summary, replace=True)
    try:
        yield
    finally:
        STRATEGY_REGISTRY.register(name, spec.entry_point, kwargs=spec.kwargs,
                                   version=spec.version, summary=spec.summary, replace=True)


def test_job_key_covers_the_plugin_and_package_versions(monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    job = Job.of(TINY, 1, strategy="frontier")
    other = Job.of(TINY, 1, strategy="shortest-path")
    before, other_before = job.key, other.key
    versions = job.versions()
    assert versions["strategy"] == STRATEGY_REGISTRY.spec("frontier").version
    assert versions["map kind"] and versions["dronerange"] == _jobs.package_version()
    with strategy_version("frontier", "999"):
        assert job.versions()["strategy"] == "999"
        assert job.key != before
        assert other.key == other_before  # another strategy's results stay valid
    assert job.key == before  # the old version gives the old key back
    monkeypatch.setattr(_jobs, "package_version", lambda: "0.0.0-test")
    assert job.key != before and job.versions()["dronerange"] == "0.0.0-test"


def test_a_resumed_sweep_reruns_a_job_whose_strategy_changed_version(tmp_path: Path) -> None:
    jobs = [Job.of(TINY, 1, strategy="frontier", requests=20, eval_every=10,
                panel_size=2)]
    first = run_sweep(jobs, tmp_path, executor=Executor(workers=1), progress=False)
    assert (first.ran, first.skipped) == (1, 0)
    again = run_sweep(jobs, tmp_path, executor=Executor(workers=1), progress=False)
    assert (again.ran, again.skipped) == (0, 1)  # same code: reused
    with strategy_version("frontier", "999"):
        bumped = run_sweep(jobs, tmp_path, executor=Executor(workers=1), progress=False)
        assert (bumped.ran, bumped.skipped) == (1, 0)  # new version: never the stale rows
        manifest = ResultStore(tmp_path).manifest()["jobs"]
        assert manifest[jobs[0].key]["versions"]["strategy"] == "999"
    assert len(list(ResultStore(tmp_path).jobs_dir.glob("*.parquet"))) == 2


# --- row files carry their provenance (issue 9 item 7) ---------------------------------------


def simulate_out(path: Path, *args: str) -> None:
    from typer.testing import CliRunner

    from dronerange.cli import app

    result = CliRunner().invoke(app, ["simulate", "--map", TINY, "--requests", "30",
                                      "--out", str(path), *args])
    assert result.exit_code == 0, result.output


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_simulate_out_rows_carry_their_settings_and_stay_apart_when_concatenated(
        tmp_path: Path, suffix: str) -> None:
    import pandas as pd

    from dronerange.experiments.provenance import PROVENANCE_COLUMNS, package_version
    from dronerange.maps import load_world

    a, b = tmp_path / f"a{suffix}", tmp_path / f"b{suffix}"
    simulate_out(a, "--strategy", "frontier", "--seed", "1", "--alpha", "0.1")
    simulate_out(b, "--strategy", "shortest-path", "--seed", "2", "--beta", "0.2",
                 "--phi", "0.9")
    read = pd.read_csv if suffix == ".csv" else pd.read_parquet
    rows_a, rows_b = read(a), read(b)
    assert list(rows_a.columns[:len(PROVENANCE_COLUMNS)]) == list(PROVENANCE_COLUMNS)
    world = load_world(TINY)
    first = rows_a.iloc[0]
    assert (first["map"], first["strategy"], first["belief"], first["seed"]) == (
        world.spec, "frontier", "paper", 1)
    assert (first["alpha"], first["beta"], first["phi"]) == (0.1, 0.05, 0.95)
    assert first["budget_j"] == pytest.approx(world.budget_j)
    assert str(first["dronerange_version"]) == package_version()
    both = pd.concat([rows_a, rows_b], ignore_index=True)
    groups = both.groupby(["strategy", "seed", "alpha", "beta", "phi"]).size()
    assert groups.to_dict() == {("frontier", 1, 0.1, 0.05, 0.95): 30,
                                ("shortest-path", 2, 0.0, 0.2, 0.9): 30}


def test_parquet_row_files_carry_key_value_metadata(tmp_path: Path) -> None:
    from dronerange.experiments.provenance import read_metadata

    path = tmp_path / "rows.parquet"
    simulate_out(path, "--strategy", "random", "--seed", "4")
    meta = read_metadata(path)
    assert meta["strategy"] == "random" and meta["seed"] == 4 and meta["requests"] == 30
    assert meta["map"].startswith("grid:") and meta["map_fingerprint"]


def test_sweep_files_carry_versions_as_columns_and_metadata(tmp_path: Path) -> None:
    import pandas as pd

    from dronerange.experiments.provenance import read_metadata

    job = Job.of(TINY, 3, strategy="frontier", requests=20, eval_every=10,
              panel_size=2, alpha=0.2)
    result = run_sweep([job], tmp_path, executor=Executor(workers=1), keep_rows=True,
                       progress=False)
    store = ResultStore(tmp_path)
    meta = read_metadata(store.path(job))
    assert meta["job"] == job.key and meta["versions"] == job.versions()
    assert meta["params"]["alpha"] == 0.2
    assert (result.points["dronerange_version"] == job.versions()["dronerange"]).all()
    rows = pd.read_parquet(store.rows_dir / f"{job.key}.parquet")
    for name in ("map", "strategy", "belief", "seed", "alpha", "phi", "beta", "budget_j",
                 "dronerange_version"):
        assert name in rows.columns, name
    assert rows["budget_j"].nunique() == 1 and rows["alpha"].eq(0.2).all()
    assert read_metadata(store.rows_dir / f"{job.key}.parquet")["job"] == job.key


def test_job_key_covers_the_content_of_the_files_a_spec_reads(tmp_path: Path) -> None:
    pytest.importorskip("osmnx")
    town = Path(__file__).parent / "fixtures" / "osm" / "town.osm"
    copy = tmp_path / "town.osm"
    copy.write_bytes(town.read_bytes())
    job = Job.of(f"osm:path={copy}", 1)
    first = job.versions()
    assert first["map kind"] == "2" and len(first["data"]) == 16
    before = job.key
    copy.write_text(copy.read_text().replace("residential", "tertiary", 1))
    assert job.versions()["data"] != first["data"] and job.key != before
    assert "data" not in Job.of(TINY, 1).versions()  # generated maps read no file


# --- the Job holds settings and a fleet: what its key covers --------------------------------


def test_a_one_drone_jobs_key_is_the_key_of_before_settings_and_fleets() -> None:
    """The key hashed the flat fields before Job held a SimulationSettings: stores resume."""
    import hashlib
    import json

    job = Job.of(TINY, 4, strategy="safe-gp:beta=2", belief="paper", requests=30, alpha=0.1,
                 beta=0.1, phi=0.95, eval_every=10, panel_size=2)
    flat = {"map_spec": TINY, "seed": 4, "strategy": "safe-gp:beta=2.0", "belief": "paper",
            "requests": 30, "alpha": 0.1, "beta": 0.1, "phi": 0.95, "eval_every": 10,
            "panel_size": 2}
    text = json.dumps({"params": flat, "versions": job.versions()}, sort_keys=True)
    assert job.key == hashlib.sha256(text.encode()).hexdigest()[:20]
    assert job.settings.seed == 4  # the job's seed is its settings' seed


def test_every_setting_option_and_fleet_setting_changes_the_key() -> None:
    from dataclasses import replace

    from dronerange.sim import FleetSettings, SimulationSettings

    base = Job(TINY, 1, SimulationSettings(requests=20, eval_every=10))
    fleet = replace(base, fleet=FleetSettings(drones=2, rate_per_h=30.0))
    keys = {base.key, fleet.key,
            replace(base, fleet=FleetSettings(drones=3, rate_per_h=30.0)).key,
            replace(base, fleet=FleetSettings(drones=2, rate_per_h=31.0)).key,
            replace(base, fleet=FleetSettings(drones=2, rate_per_h=30.0,
                                              live_telemetry=True)).key,
            replace(base, fleet=FleetSettings(drones=2, rate_per_h=30.0, bases=2)).key,
            replace(base, settings=replace(base.settings, strategy="frontier:"
                                           "avoid_in_flight=false")).key,
            replace(base, settings=replace(base.settings, belief="paper:sigma_scale=0.5")).key,
            replace(base, settings=replace(base.settings, panel_size=3)).key}
    assert len(keys) == 9
    # The same options in another order, or a rate that differs in the 14th digit: one job.
    assert (Job.of(TINY, 1, strategy="safe-gp:beta=2").key
            == Job.of(TINY, 1, strategy=" safe-gp:beta=2.0").key)
    assert (replace(base, fleet=FleetSettings(drones=2, rate_per_h=30.0 + 1e-14)).key
            == fleet.key)
    with pytest.raises(ParameterError, match="avoid"):
        Job.of(TINY, 1, strategy="frontier:avoid=1")


def test_a_fleet_job_runs_through_the_store_and_resumes(tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    from dronerange.sim import FleetSettings

    fleet = FleetSettings(drones=2, rate_per_h=40.0)
    jobs = [Job.of(TINY, s, requests=20, eval_every=5, panel_size=2, fleet=fleet)
            for s in (1, 2)]
    first = run_sweep(jobs, tmp_path, executor=Executor(workers=1), progress=False)
    assert (first.ran, first.skipped) == (2, 0)
    pts = first.points
    assert (pts["drones"] == 2).all() and (pts["rate_per_h"] == 40.0).all()
    assert pts.groupby("seed")["requests_done"].apply(list).tolist() == [[5, 10, 15, 20]] * 2
    for _, run in pts.groupby("seed"):  # simulated time and landed flights never go back
        assert (run["sim_time_s"].diff().dropna() >= 0).all()
        assert (run["flights"].diff().dropna() >= 0).all()
        assert (run["flights"] <= run["accepted"]).all()
    manifest = ResultStore(tmp_path).manifest()["jobs"][jobs[0].key]
    assert manifest["fleet"]["drones"] == 2 and manifest["seed"] == 1

    def boom(*_a: object, **_k: object) -> None:
        raise AssertionError("a finished job was recomputed")

    monkeypatch.setattr(_jobs, "simulate_fleet_run", boom)
    again = run_sweep(jobs, tmp_path, executor=Executor(workers=1), progress=False)
    assert (again.ran, again.skipped) == (0, 2)
    assert again.points.drop(columns=["run_time_s", "cpu_time_s"]).equals(
        pts.drop(columns=["run_time_s", "cpu_time_s"]))
