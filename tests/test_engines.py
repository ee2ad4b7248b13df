"""Choosing the engine: names, the default, the fallback without the native module, the CLI.

Equality of the two engines' results is tests/test_native_engine.py; here: which engine runs,
that every row file records it, and that a Python-only install works and says so.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from _helpers import cli
from dronerange import engines
from dronerange.engines import ENV_VAR, EngineError, resolve_engine
from dronerange.maps import load_world

MAP = "grid:n=5,seed=2"
# A Python-only install: the compiled module cannot be imported (as without cargo).
WITHOUT_NATIVE = "import sys; sys.modules['dronerange_native'] = None; "


@pytest.fixture
def run_cli(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch):  # type: ignore
    monkeypatch.delenv(ENV_VAR, raising=False)  # restored after the test, whatever ran
    return lambda *args: cli(capsys, monkeypatch, *args)


def test_names_and_the_environment_variable(monkeypatch: pytest.MonkeyPatch) -> None:
    assert resolve_engine("python") == "python" == resolve_engine(" Python ")
    with pytest.raises(EngineError, match="unknown engine 'c'"):
        resolve_engine("c")
    monkeypatch.setenv(ENV_VAR, "python")
    assert resolve_engine(None) == "python"
    assert load_world(MAP).engine == "python"
    monkeypatch.setenv(ENV_VAR, "fortran")
    with pytest.raises(EngineError):
        resolve_engine(None)


def test_without_the_native_module_the_python_engine_runs(monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    monkeypatch.delenv(ENV_VAR, raising=False)
    monkeypatch.setattr(engines, "native_module", lambda: None)
    assert engines.default_engine() == "python"
    assert "python" in engines.describe()
    with pytest.raises(EngineError, match="not installed"):
        resolve_engine("native")


def test_a_python_only_install_simulates_and_says_so_in_one_line(tmp_path: Path) -> None:
    code = (WITHOUT_NATIVE + "from dronerange.cli import main; sys.argv = ['dronerange', "
            f"'simulate', '--map', '{MAP}', '--requests', '5', '--json', '--out', "
            f"'{tmp_path / 'rows.csv'}']; main()")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={"PATH": "/usr/bin:/bin"}, timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    notes = [line for line in done.stderr.splitlines() if "dronerange_native" in line]
    assert len(notes) == 1 and notes[0].startswith("note: ") and "Python engine" in notes[0]
    assert set(pd.read_csv(tmp_path / "rows.csv")["engine"]) == {"python"}
    version = subprocess.run(
        [sys.executable, "-c", WITHOUT_NATIVE + "from dronerange.cli import main; "
         "sys.argv = ['dronerange', '--version']; main()"],
        capture_output=True, text=True, timeout=120, check=False)
    assert "engine python (native not installed)" in version.stdout


def test_bad_engine_is_one_line_and_exit_2(run_cli) -> None:  # type: ignore[no-untyped-def]
    code, _, err = run_cli("simulate", "--map", MAP, "--requests", "3", "--engine", "rust")
    assert code == 2 and err.strip().count("\n") == 0 and "unknown engine 'rust'" in err


def test_version_names_the_engine(run_cli) -> None:  # type: ignore[no-untyped-def]
    code, out, _ = run_cli("--version")
    assert code == 0 and f"engine {engines.default_engine()}" in out


@pytest.mark.skipif(not engines.native_available(), reason="the native engine is not built")
def test_row_files_record_the_engine_and_agree(run_cli, tmp_path: Path  # type: ignore
                                               ) -> None:
    frames = {}
    for engine in ("python", "native"):
        path = tmp_path / f"{engine}.parquet"
        code, _, err = run_cli("simulate", "--map", MAP, "--requests", "30", "--seed", "4",
                               "--engine", engine, "--out", str(path))
        assert code == 0, err
        frames[engine] = pd.read_parquet(path)
        assert set(frames[engine]["engine"]) == {engine}
        from dronerange.experiments.provenance import read_metadata

        assert read_metadata(path)["engine"] == engine
    pd.testing.assert_frame_equal(frames["python"].drop(columns="engine"),
                                  frames["native"].drop(columns="engine"), check_exact=True)


@pytest.mark.skipif(not engines.native_available(), reason="the native engine is not built")
def test_a_sweep_records_its_engine(run_cli, tmp_path: Path) -> None:  # type: ignore
    points = {}
    for engine in ("python", "native"):
        out = tmp_path / engine
        code, _, err = run_cli("reproduce", "sweep", "--maps", MAP, "--out", str(out),
                               "--seeds", "1", "--strategy", "frontier", "--requests", "20",
                               "--eval-every", "10", "--workers", "1", "--no-progress",
                               "--engine", engine)
        assert code == 0, err
        points[engine] = pd.read_parquet(out / "points.parquet")
        assert set(points[engine]["engine"]) == {engine}
    timing = ["engine", "run_time_s", "cpu_time_s"]
    pd.testing.assert_frame_equal(points["python"].drop(columns=timing),
                                  points["native"].drop(columns=timing), check_exact=True)
