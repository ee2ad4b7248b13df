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
from dronerange.errors import ParameterError, check_seed, option_message
from dronerange.experiments import aggregate, fleet
from dronerange.sim import FleetSettings

SRC = Path(dronerange.__file__).resolve().parent
COMMAND_MODULES = re.compile(r"^(cli[^/]*|fleet_cli|plugins|.*/commands|.*/study_commands)\.py$")
# Python modules whose messages still name command-line options; each leaves this list when
# its parameters are named as in Python (a new module may not join it).
PENDING = {"geo/_features.py", "sim/bases.py", "experiments/profiles.py",
           "experiments/sensitivity.py", "experiments/report/_points.py",
           "experiments/sweep/_executors.py", "service/settings.py", "service/serving.py",
           "service/store.py", "service/client.py", "service/fleet_client.py",
           "service/state.py", "service/store/sqlite.py"}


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
                  if text.startswith("--") and not COMMAND_MODULES.match(m)} - PENDING)
    assert bad == []


def test_one_helper_composes_the_wording() -> None:
    assert option_message("--seed", "must be >= 0", -1) == "--seed must be >= 0, got -1"
    assert option_message("seed", "must be >= 0") == "seed must be >= 0"
    with pytest.raises(ParameterError, match=re.escape("--seed must be in [0, 2**63), got -1")):
        check_seed(-1, "--seed")
    with pytest.raises(ParameterError, match=re.escape("max_wait_s must be >= 0, got -1.0")):
        FleetSettings(max_wait_s=-1.0)
    assert check_seed(2**63 - 1) == 2**63 - 1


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
