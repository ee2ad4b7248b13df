"""One wording (issue 22.7): how messages name options, and one Student-t helper.

A command-line error names the option as the user typed it (``--max-wait-s``); a Python
error names the parameter (``max_wait_s``); both go through ``errors.option_message``:
``OPTION RULE, got VALUE``. The scan below reads every error message literal in the package.
"""

from __future__ import annotations

import ast
import math
import re
from pathlib import Path

import numpy as np
import pytest

import dronerange
from _helpers import cli
from dronerange.errors import ParameterError, ServiceError, as_typed, check_seed, option_message
from dronerange.experiments import aggregate, fleet
from dronerange.sim import FleetSettings

SRC = Path(dronerange.__file__).resolve().parent
COMMAND_MODULES = re.compile(r"^(cli[^/]*|fleet_cli|plugins|.*/commands|.*/study_commands)\.py$")


def messages() -> list[tuple[str, int, str]]:
    """(module, line, leading text) of every string an ``...Error(...)`` call starts with."""
    found = []
    for path in SRC.rglob("*.py"):
        rel = path.relative_to(SRC).as_posix()
        for node in ast.walk(ast.parse(path.read_text())):
            if not (isinstance(node, ast.Call) and node.args):
                continue
            name = getattr(node.func, "id", getattr(node.func, "attr", ""))
            if not name.endswith(("Error", "option_message")):
                continue
            first = node.args[0]
            if isinstance(first, ast.JoinedStr) and first.values:
                first = first.values[0]
            if isinstance(first, ast.Constant) and isinstance(first.value, str):
                found.append((rel, node.lineno, first.value))
    return found


def test_the_scan_sees_the_messages() -> None:
    found = messages()
    assert len(found) > 100 and any(text.startswith("--") for _, _, text in found)


def test_no_message_names_an_option_with_dashes_but_without_its_prefix() -> None:
    bad = [(m, line, text) for m, line, text in messages()
           if re.match(r"[a-z]+(-[a-z]+)+ (must|needs|is)\b", text)]
    assert bad == []


def test_python_errors_name_parameters_not_options() -> None:
    bad = sorted({m for m, _, text in messages()
                  if text.startswith("--") and not COMMAND_MODULES.match(m)})
    assert bad == []


def test_one_helper_composes_the_wording() -> None:
    assert option_message("--seed", "must be >= 0", -1) == "--seed must be >= 0, got -1"
    assert option_message("seed", "must be >= 0") == "seed must be >= 0"
    with pytest.raises(ParameterError, match=re.escape("--seed must be in [0, 2**63), got -1")):
        check_seed(-1, "--seed")
    with pytest.raises(ParameterError, match=re.escape("max_wait_s must be >= 0, got -1.0")):
        FleetSettings(max_wait_s=-1.0)
    assert check_seed(2**63 - 1) == 2**63 - 1


def test_a_command_names_the_parameters_as_typed() -> None:
    """``as_typed`` swaps a parameter for its option where it names it, nowhere else."""
    with pytest.raises(ServiceError) as caught, as_typed("base", "base_node", "port",
                                                         db_url="--db"):
        raise ServiceError("base and base_node need db_url; one base, port 5432 failed, "
                           "'base_node', /x/base_node, base_node.json, base_nodes")
    assert str(caught.value) == ("--base and --base-node need --db; one base, port 5432 "
                                 "failed, 'base_node', /x/base_node, base_node.json, "
                                 "base_nodes")
    with pytest.raises(ServiceError, match=r"^drones must be >= 1, got 0$"):  # Python: the name
        from dronerange.service.fleet_client import FleetPlan
        FleetPlan(requests=1, drones=0)
    with pytest.raises(KeyError, match=r"^'x'$"), as_typed("x"):  # not bad input: as raised
        raise KeyError("x")


@pytest.mark.parametrize(("args", "message"), [
    (("fly", "--server", "http://127.0.0.1:9", "--drones", "0"),
     "error: --drones must be >= 1, got 0"),
    (("fly", "--server", "http://127.0.0.1:9", "--drones", "3", "--requests", "2"),
     "error: --requests (2) must be at least --drones (3)"),
    (("serve", "--map", "grid:n=3", "--db", "/tmp"),
     "error: the log /tmp is not a regular file; choose another --db"),
    (("fly", "--server", "http://127.0.0.1:9", "--drones", "2", "--time-scale", "-1"),
     "error: --time-scale must be >= 0, got -1.0"),
    (("reproduce", "sweep", "--out", "o", "--maps", "nonsense"),
     "error: --maps 'nonsense': give paper"),
    (("reproduce", "sweep", "--out", "o", "--maps", "grid:n=3", "--seeds", "x"),
     "error: --seeds 'x': give a count"),
    (("reproduce", "sweep", "--out", "o", "--maps", "grid:n=3", "--dask-local", "0"),
     "error: --dask-local must be >= 1, got 0"),
    (("reproduce", "sweep", "--out", "o", "--maps", "grid:n=3", "--scheduler", "nowhere"),
     "error: --scheduler 'nowhere': give"),
    (("reproduce", "curves", "--early", "9"), "error: --early '9': give EVERY:UNTIL"),
    (("reproduce", "report", "--points", "missing.parquet"),
     "error: --points missing.parquet: no such file"),
    (("reproduce", "report", "--points", "."), "error: --points .: a folder, not a file"),
    (("calibrate", "--db", "postgresql://ann@127.0.0.1:5432/x"),
     "error: --db: calibrate reads a base's SQLite log only (sqlite:///PATH)"),
    (("calibrate", "--db", ""), "error: --db is empty"),
    (("calibrate", "--db", "."), "error: --db: . is a folder; give the log file in it"),
    (("reproduce", "sensitivity", "--settings", "nope"), "error: --settings: unknown nope"),
    (("serve", "--map", "grid:n=3", "--write-timeout", "0"),
     "error: --write-timeout must be a positive number of seconds, got 0.0"),
    (("serve", "--map", "grid:n=3", "--flight-grace", "-1"),
     "error: --flight-grace must be a number >= 0, got -1.0"),
    (("serve", "--map", "grid:n=3", "--base", "north"),
     "error: --base and --base-node need a shared log: --db postgresql://"),
    (("serve", "--map", "grid:n=3", "--host", ""), "error: --host must name an interface"),
    (("serve", "--map", "grid:n=3", "--token", " "), "error: --token must not be empty"),
    (("serve", "--map", "grid:n=4", "--db", "postgresql://nobody@127.0.0.1:9/x"),
     "error: cannot connect to the log postgresql://nobody@127.0.0.1:9/x (connection failed"),
])
def test_the_commands_name_the_options_as_typed(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
        tmp_path: Path, args: tuple[str, ...], message: str) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("DRONERANGE_STATE_DIR", str(tmp_path / "state"))
    code, out, err = cli(capsys, monkeypatch, *args)
    assert (code, out) == (2, "") and err.splitlines()[-1].startswith(message), err
    assert not (tmp_path / "state").exists()  # refused before any file is made


@pytest.mark.parametrize("values", [[0.7], [0.5, 0.9], [0.2, 0.4, 0.9, float("nan")]])
def test_one_student_t_interval(values: list[float]) -> None:
    """The fleet study's intervals (``stats``' cluster-robust t, maps as clusters) are
    ``mean_ci``'s with one run a map (NaN from one run).

    The explorers' levels and differences are ``stats``' (test_explorers_experiment.py).
    """
    import pandas as pd

    ci = aggregate.mean_ci(values)
    runs = pd.DataFrame({"map": [f"grid:n=5,seed={i}" for i in range(len(values))],
                         "family": "grid"})
    f_mean, f_half, f_n = fleet._effect(np.array(values), runs)
    assert (f_n, f_mean) == (ci.n, ci.mean)
    assert (math.isnan(f_half) and math.isnan(ci.half_width)) or f_half == pytest.approx(
        ci.half_width, rel=1e-12)  # the same t interval, summed in another order
    finite = np.array([v for v in values if math.isfinite(v)])
    if len(finite) > 1:  # by hand: t(0.975, n - 1) s / sqrt(n)
        t = {2: 12.706204736, 3: 4.302652730}[len(finite)]
        assert ci.half_width == pytest.approx(t * finite.std(ddof=1) / math.sqrt(len(finite)))
