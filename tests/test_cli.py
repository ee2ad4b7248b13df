"""The ``dronerange`` command end to end: simulate, reachable, --help, bad input."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import typer

from _helpers import cli, ref_dijkstra
from dronerange import SimulationSettings, load_belief, load_world, simulate
from dronerange import constants as k
from dronerange.cli import app
from dronerange.sim import ROW_COLUMNS

MAP = "grid:n=5,seed=2"
EXE = Path(sys.executable).parent / "dronerange"
SUMMARY_KEYS = ("recall", "precision", "edge_coverage", "acceptance_rate", "success_rate",
                "delivery_rate", "run_time_s")


@pytest.fixture
def run_cli(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch):  # type: ignore
    return lambda *args: cli(capsys, monkeypatch, *args)


def test_simulate_json_matches_the_library(run_cli) -> None:  # type: ignore[no-untyped-def]
    args = ("simulate", "--map", MAP, "--strategy", "frontier", "--requests", "60",
            "--seed", "3", "--json")
    code, out, err = run_cli(*args)
    assert code == 0, err
    summary = json.loads(out)
    for key in SUMMARY_KEYS:
        assert isinstance(summary[key], float), key
    for key in SUMMARY_KEYS[:-1]:
        assert 0.0 <= summary[key] <= 1.0
    expected = simulate(load_world(MAP), SimulationSettings(strategy="frontier", requests=60,
                                                            seed=3)).summary
    mine = {key: value for key, value in summary.items() if key != "run_time_s"}
    assert mine == {key: value for key, value in expected.items() if key != "run_time_s"}
    # The same seed gives the same output.
    again = json.loads(run_cli(*args)[1])
    del again["run_time_s"], summary["run_time_s"]
    assert again == summary


def test_simulate_writes_rows_plot_and_belief(run_cli, tmp_path: Path  # type: ignore
                                              ) -> None:
    csv, parquet = tmp_path / "out" / "rows.csv", tmp_path / "rows.parquet"
    png, npz = tmp_path / "run.png", tmp_path / "belief.npz"
    code, out, err = run_cli("simulate", "--map", MAP, "--strategy", "shortest-path",
                             "--requests", "40", "--seed", "1", "--belief", "residual",
                             "--eval-every", "10", "--out", str(csv), "--plot", str(png),
                             "--save-belief", str(npz))
    assert code == 0, err
    assert "acceptance_rate" in out and f"wrote {csv}" in out
    result = simulate(load_world(MAP), SimulationSettings(
        strategy="shortest-path", requests=40, seed=1, belief="residual", eval_every=10))
    rows = pd.read_csv(csv)
    from dronerange.experiments.provenance import PROVENANCE_COLUMNS

    assert list(rows.columns) == [*PROVENANCE_COLUMNS, *ROW_COLUMNS] and len(rows) == 40
    np.testing.assert_allclose(rows["predicted_energy_j"], result.rows["predicted_energy_j"])
    assert rows["accepted"].tolist() == result.rows["accepted"].tolist()
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    world = load_world(MAP)
    belief = load_belief(npz, world.graph, map_fingerprint=world.fingerprint)
    assert belief.name == "residual"
    for bucket in (0, 42, 99):
        for a, b in zip(belief.moments(bucket), result.belief.moments(bucket), strict=True):
            np.testing.assert_allclose(a, b)
    code, _, err = run_cli("simulate", "--map", MAP, "--requests", "40", "--seed", "1",
                           "--strategy", "shortest-path", "--belief", "residual",
                           "--eval-every", "10", "--out", str(parquet), "--json")
    assert code == 0, err
    pd.testing.assert_frame_equal(pd.read_parquet(parquet)[list(ROW_COLUMNS)], result.rows,
                                  check_dtype=False)


def test_reachable_json_checks_out_with_independent_code(run_cli) -> None:  # type: ignore
    code, out, err = run_cli("reachable", "--map", "random:n=60,seed=4", "--payload-kg",
                             "0.7", "--wind-speed", "6", "--wind-dir-deg", "250", "--json")
    assert code == 0, err
    data = json.loads(out)
    assert (data["payload_kg"], data["wind_speed"], data["wind_direction_deg"]) == (
        0.7, 6.0, 250.0)
    nodes, edges = data["nodes"], data["edges"]
    assert [n["id"] for n in nodes] == list(range(len(nodes)))
    assert {"id", "x", "y"} <= set(nodes[0])
    assert {"id", "u", "v", "length_m", "energy_loaded_j", "energy_empty_j"} <= set(edges[0])
    assert [e["id"] for e in edges] == list(range(len(edges)))
    # Re-verify the set from the JSON alone with a heapq Dijkstra both ways.
    u = [e["u"] for e in edges]
    v = [e["v"] for e in edges]
    out_d = ref_dijkstra(len(nodes), u, v, [e["energy_loaded_j"] for e in edges], data["base"])
    back_d = ref_dijkstra(len(nodes), u, v, [e["energy_empty_j"] for e in edges],
                          data["base"], reverse=True)
    mine = [i for i in range(len(nodes))
            if i != data["base"] and out_d[i] + back_d[i] <= data["budget_j"]]
    assert data["reachable"] == mine
    assert 0 < len(mine) < len(nodes) - 1
    for e in edges:
        assert e["length_m"] == pytest.approx(math.dist(
            (nodes[e["u"]]["x"], nodes[e["u"]]["y"]), (nodes[e["v"]]["x"], nodes[e["v"]]["y"])))
        assert e["energy_loaded_j"] > e["energy_empty_j"] > 0


def test_reachable_calm_air_energies_by_hand(run_cli) -> None:  # type: ignore
    code, out, _ = run_cli("reachable", "--map", "grid:n=4", "--payload-kg", "0.5", "--json")
    assert code == 0
    data = json.loads(out)
    for e in data["edges"]:  # calm air: 0.0148 (1.5 + l) 450 L, shelter plays no part
        assert e["energy_loaded_j"] == pytest.approx(k.AD_C * 2.0 * 450 * e["length_m"])
        assert e["energy_empty_j"] == pytest.approx(k.AD_C * 1.5 * 450 * e["length_m"])
    calm = json.loads(run_cli("reachable", "--map", "grid:n=4", "--json")[1])
    code, text, _ = run_cli("reachable", "--map", "grid:n=4")
    assert code == 0
    assert "budget" in text
    assert f"truly reachable at payload 0.0 kg, wind 0.0 m/s from 0.0 deg: " \
           f"{len(calm['reachable'])} of 15 destinations" in text


def test_every_command_has_help(run_cli) -> None:  # type: ignore[no-untyped-def]
    group = typer.main.get_command(app)
    names = sorted(group.commands)  # type: ignore[attr-defined]
    assert {"simulate", "reachable"} <= set(names)
    for name in [*names, None]:
        code, out, err = run_cli(*([name] if name else []), "--help")
        assert code == 0, (name, err)
        assert "Usage" in out


BAD_INPUT = [
    (("simulate", "--map", "hexagon:n=3"), "unknown map kind 'hexagon'"),
    (("simulate", "--map", "grid:m=3"), "unknown key 'm'"),
    (("simulate", "--map", "random:k=abc"), "k='abc' is not a valid int"),
    (("simulate", "--strategy", "psychic"), "unknown strategy 'psychic'"),
    (("simulate", "--belief", "oracle"), "unknown belief 'oracle'"),
    (("simulate", "--phi", "1.5"), "phi must be in [0, 1]"),
    (("simulate", "--phi", "nan"), "phi must be a finite number"),
    (("simulate", "--alpha", "-0.1"), "alpha must be >= 0"),
    (("simulate", "--beta", "2"), "beta must be in [0, 1]"),
    (("simulate", "--requests", "0"), "requests must be >= 1"),
    (("simulate", "--eval-every", "-3"), "eval_every must be >= 0"),
    (("reachable", "--payload-kg", "2"), "payload_kg must be in [0, 1.0]"),
    (("reachable", "--payload-kg", "-1"), "payload_kg must be in"),
    (("reachable", "--payload-kg", "nan"), "payload_kg must be a finite number"),
    (("reachable", "--wind-speed", "11"), "wind_speed must be in [0, 10.0]"),
    (("reachable", "--wind-speed", "nan"), "wind_speed must be a finite number"),
    (("reachable", "--wind-dir-deg", "nan"), "wind_direction_deg must be a finite number"),
    (("reachable", "--map", "grid:n=0"), "n must be positive"),
    (("reachable", "--phi", "2"), "--phi must be in [0, 1], got 2.0"),
    (("map", "--bases-at", "1"), "add --plot FILE.png"),
]


@pytest.mark.parametrize(("args", "message"), BAD_INPUT, ids=[" ".join(a) for a, _ in BAD_INPUT])
def test_bad_input_is_one_line_and_exit_code_2(run_cli, args: tuple[str, ...],  # type: ignore
                                               message: str) -> None:
    code, out, err = run_cli(*args, "--map", MAP) if "--map" not in args else run_cli(*args)
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("error: ")
    assert message in err
    assert "Traceback" not in err


def test_bad_output_path_writes_nothing(run_cli, tmp_path: Path) -> None:  # type: ignore
    target = tmp_path / "rows.txt"
    code, _, err = run_cli("simulate", "--map", MAP, "--requests", "5", "--out", str(target))
    assert code == 2 and "--out must end in .csv or .parquet" in err
    assert not target.exists()


def test_console_script_end_to_end(tmp_path: Path) -> None:
    """The installed ``dronerange`` executable: a real process, JSON out, one-line errors."""
    exe = str(EXE) if EXE.exists() else "dronerange"
    done = subprocess.run([exe, "simulate", "--map", MAP, "--requests", "20", "--json"],
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert set(SUMMARY_KEYS) <= set(json.loads(done.stdout))
    bad = subprocess.run([exe, "reachable", "--map", MAP, "--wind-speed", "12"],
                         capture_output=True, text=True, timeout=120, check=False)
    assert bad.returncode == 2
    assert bad.stdout == ""
    assert bad.stderr.strip().count("\n") == 0
    assert bad.stderr.startswith("error: wind_speed must be in")


USAGE_ERRORS = [
    ((), "missing command, one of: "),
    (("nosuchcommand",), "No such command 'nosuchcommand'"),
    (("--frobnicate",), "No such option"),
    (("simulate", "--frobnicate"), "simulate: No such option"),
    (("simulate", "--requests", "abc"), "simulate: Invalid value for '--requests'"),
    (("simulate", "--phi", "x"), "simulate: Invalid value for '--phi'"),
    (("simulate", "--phi"), "Option '--phi' requires an argument"),
    (("serve",), "serve: Missing option '--map'"),
    (("fly", "--map", MAP), "fly: Missing option '--server'"),
    (("reproduce", "nosuchthing"), "reproduce: No such command 'nosuchthing'"),
]


@pytest.mark.parametrize(("args", "message"), USAGE_ERRORS,
                         ids=[" ".join(a) or "bare" for a, _ in USAGE_ERRORS])
def test_usage_errors_are_one_line_and_exit_code_2(run_cli, args: tuple[str, ...],  # type: ignore
                                                  message: str) -> None:
    code, out, err = run_cli(*args)
    assert (code, out) == (2, "")
    assert err.count("\n") == 1 and err.startswith("error: "), err
    assert message in err


def test_bare_command_lists_the_commands(run_cli) -> None:  # type: ignore[no-untyped-def]
    group = typer.main.get_command(app)
    err = run_cli()[2]
    assert all(name in err for name in group.commands)  # type: ignore[attr-defined]


def test_usage_errors_of_another_click_are_recognised_by_shape(  # type: ignore
        run_cli, monkeypatch: pytest.MonkeyPatch) -> None:
    """typer >= 0.26 raises its own copy of click's classes: same API, other module."""
    import dronerange.cli as cli_module

    class ClickException(Exception):
        exit_code = 2

        def format_message(self) -> str:
            return "No such option:\n  --bogus"

    class Ctx:
        command_path = "dronerange simulate"

    class NoSuchOption(ClickException):
        ctx = Ctx()

    def raising(*_args: object, **_kwargs: object) -> None:
        raise NoSuchOption()

    monkeypatch.setattr(cli_module, "app", raising)
    assert run_cli("simulate", "--bogus") == (2, "", "error: simulate: No such option: --bogus\n")

    def broken(*_args: object, **_kwargs: object) -> None:
        raise KeyError("oops")

    monkeypatch.setattr(cli_module, "app", broken)
    code, out, err = run_cli("simulate")
    assert (code, out) == (1, "")
    assert err.startswith("error: internal error (KeyError: 'oops')") and err.count("\n") == 1


def test_version_is_the_installed_distributions() -> None:
    from importlib.metadata import version

    import dronerange
    from dronerange.engines import describe

    assert dronerange.__version__ == version("dronerange")
    exe = str(EXE) if EXE.exists() else "dronerange"
    done = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=120,
                          check=False)
    assert (done.returncode, done.stdout, done.stderr) == (
        0, f"dronerange {dronerange.__version__} ({describe()})\n", "")


def _blocked_paths(tmp_path: Path) -> dict[str, Path]:
    """A file in the way, a folder at the path, a file where a folder must be."""
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir.png").mkdir()
    (tmp_path / "adir.csv").mkdir()
    return {"folder": tmp_path / "adir", "file_as_folder": tmp_path / "afile" / "sub" / "x"}


@pytest.mark.parametrize("option", ["--out", "--plot", "--save-belief"])
def test_unusable_output_paths_are_refused_before_the_run(  # type: ignore[no-untyped-def]
        run_cli, tmp_path: Path, option: str) -> None:
    _blocked_paths(tmp_path)
    suffix = {"--out": ".csv", "--plot": ".png", "--save-belief": ".npz"}[option]
    folder = tmp_path / f"adir{suffix}"
    folder.mkdir(exist_ok=True)
    cases = {folder: "is a folder",
             tmp_path / "afile" / "sub" / f"x{suffix}": "is a file, not a folder",
             tmp_path / "afile" / f"x{suffix}": "is a file, not a folder"}
    before = sorted(p.name for p in tmp_path.rglob("*"))
    for path, message in cases.items():
        code, out, err = run_cli("simulate", "--map", MAP, "--requests", "5", option, str(path))
        assert (code, out) == (2, ""), err
        assert err.startswith(f"error: {option} ") and message in err and err.count("\n") == 1
    assert sorted(p.name for p in tmp_path.rglob("*")) == before  # nothing was created


def test_save_belief_is_an_npz_and_says_the_file_it_wrote(run_cli, tmp_path: Path  # type: ignore
                                                         ) -> None:
    target = tmp_path / "new" / "belief"
    code, out, err = run_cli("simulate", "--map", MAP, "--requests", "5", "--save-belief",
                             str(target))
    assert code == 0, err
    written = target.with_name("belief.npz")
    assert f"wrote {written}\n" in out and written.exists() and not target.exists()
    code, out, err = run_cli("simulate", "--map", MAP, "--requests", "5", "--save-belief",
                             str(tmp_path / "belief.txt"))
    assert (code, out) == (2, "") and "--save-belief must end in .npz" in err
    (tmp_path / "adir").mkdir()
    code, _, err = run_cli("simulate", "--map", MAP, "--requests", "5", "--save-belief",
                           str(tmp_path / "adir"))
    assert code == 2 and f"e.g. {tmp_path / 'adir' / 'out.npz'}" in err


def test_plot_without_suffix_says_the_file_it_wrote(run_cli, tmp_path: Path  # type: ignore
                                                    ) -> None:
    target = tmp_path / "new" / "adir"
    code, out, err = run_cli("simulate", "--map", MAP, "--requests", "5", "--plot", str(target))
    assert code == 0, err
    written = target.with_name("adir.png")
    assert f"wrote {written}\n" in out
    assert written.read_bytes()[:4] == b"\x89PNG" and not target.exists()


def test_read_only_folder_is_refused(run_cli, tmp_path: Path,  # type: ignore
                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """A folder the user cannot write (as root, permission bits do not stop writes, so
    the kernel's answer is stood in for by ``os.access``)."""
    import os

    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    if os.geteuid() == 0:
        real = os.access
        monkeypatch.setattr(os, "access", lambda p, mode, **kw: (
            False if Path(p) == locked and mode & os.W_OK else real(p, mode, **kw)))
    for args in (("--out", str(locked / "r.csv")), ("--plot", str(locked / "sub" / "p.png"))):
        code, _, err = run_cli("simulate", "--map", MAP, "--requests", "5", *args)
        assert code == 2 and "is not writable" in err and err.count("\n") == 1, err
    assert list(locked.iterdir()) == []


BAD_SIZES = [
    (("simulate", "--seed", "-1"), "--seed must be in [0, 2**63), got -1"),
    (("simulate", "--map", "random:n=10000000000"), "above the limit of 250000"),
    (("reachable", "--map", "grid:n=100000"), "above the limit of 250000"),
    (("simulate", "--requests", "99999999999999999999"), "--requests must be at most"),
    (("simulate", "--map", "random:n=50,seed=-3"), "seed must be in [0, 2**63)"),
]


@pytest.mark.parametrize(("args", "message"), BAD_SIZES, ids=[" ".join(a) for a, _ in BAD_SIZES])
def test_sizes_and_seeds_out_of_range(run_cli, args: tuple[str, ...],  # type: ignore
                                      message: str) -> None:
    code, out, err = run_cli(*args)
    assert (code, out) == (2, "") and message in err and err.count("\n") == 1, err


def test_unreadable_osm_file_is_one_line(run_cli, tmp_path: Path) -> None:  # type: ignore
    folder = tmp_path / "dir.osm"
    folder.mkdir()
    for spec in (f"osm:{tmp_path / 'missing.osm'}", f"osm:{folder}"):
        code, out, err = run_cli("reachable", "--map", spec)
        assert (code, out) == (2, "") and err.startswith("error: ") and err.count("\n") == 1, err


def test_reproduce_output_paths_are_checked_before_any_job(  # type: ignore[no-untyped-def]
        run_cli, tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir.md").mkdir()
    cases = [
        (("reproduce", "sweep", "--maps", MAP, "--out", str(tmp_path / "afile"), "--seeds",
          "1", "--requests", "5"), "--out", "is a file, not a folder"),
        (("reproduce", "figure", "--out", str(tmp_path / "afile" / "sub")), "--out",
         f"--out {tmp_path / 'afile' / 'sub'}: {tmp_path / 'afile'} is a file, not a folder"),
        (("reproduce", "report", "--out", str(tmp_path / "new"), "--assets",
          str(tmp_path / "afile")), "--assets", "is a file, not a folder"),
        (("reproduce", "report", "--out", str(tmp_path / "new"), "--report-path",
          str(tmp_path / "adir.md")), "--report-path", "is a folder"),
    ]
    for args, option, message in cases:
        code, out, err = run_cli(*args)
        assert (code, out) == (2, "") and err.startswith(f"error: {option} "), err
        assert message in err and err.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir.md", "afile"]
