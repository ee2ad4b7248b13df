"""Strategy and belief options as specs (issue 22.2): ``safe-gp:beta=2``, ``get_params()``.

A spec uses the map specs' syntax and is parsed by the plug-in's registry; its options are
typed like the constructor's defaults, settable from the command line, part of a sweep job's
key and sweepable in a list.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from _helpers import cli
from dronerange.belief import make_belief
from dronerange.errors import ParameterError, UnknownNameError
from dronerange.experiments.profiles import parse_specs
from dronerange.experiments.sweep import Job
from dronerange.maps import load_world
from dronerange.sim import SimulationSettings, simulate
from dronerange.strategies import STRATEGY_REGISTRY, make_strategy

SPEC = "grid:n=5,seed=1"


def test_a_spec_is_parsed_typed_by_the_constructor() -> None:
    assert STRATEGY_REGISTRY.parse("safe-gp:beta=2") == ("safe-gp", {"beta": 2.0})
    assert STRATEGY_REGISTRY.parse("risk-aware:iterations=3") == ("risk-aware",
                                                                 {"iterations": 3})
    assert STRATEGY_REGISTRY.parse("frontier:avoid_in_flight=false,beta=0.5") == (
        "frontier", {"avoid_in_flight": False, "beta": 0.5})
    assert STRATEGY_REGISTRY.normalise(" safe-gp:phi=0.9,beta=2 ") == "safe-gp:beta=2.0,phi=0.9"


@pytest.mark.parametrize(("spec", "error", "words"), [
    ("safe-gp:bogus=1", ParameterError, "unknown option 'bogus' for strategy 'safe-gp'"),
    ("risk-aware:iterations=two", ParameterError, "option 'iterations' must be a number"),
    ("safe-gp:beta", ParameterError, "expected key=value"),
    ("nosuch:x=1", UnknownNameError, "unknown strategy 'nosuch'"),
])
def test_a_bad_spec_says_what_to_fix(spec: str, error: type[Exception], words: str) -> None:
    with pytest.raises(error, match=words):
        make_strategy(spec)


def test_get_params_round_trips() -> None:
    for spec in ("safe-gp:beta=3", "random:low=0.2,high=0.9", "frontier:beta=0.4",
                 "risk-aware:iterations=2"):
        made = make_strategy(spec)
        again = make_strategy(spec.partition(":")[0], **made.get_params())
        assert again.get_params() == made.get_params()
    assert make_strategy("safe-gp:beta=3").get_params()["beta"] == 3.0
    assert make_strategy("safe-gp:beta=3").confidence == 3.0
    belief = make_belief("paper:sigma_scale=0.5,c1=0.5", load_world(SPEC).graph,
                         np.random.default_rng(0))
    assert belief.get_params()["sigma_scale"] == 0.5 and belief.get_params()["c1"] == 0.5


def test_a_spec_runs_as_its_object() -> None:
    world = load_world(SPEC)
    by_spec = simulate(world, SimulationSettings(strategy="safe-gp:beta=3", requests=25,
                                                 seed=2))
    by_object = simulate(world, SimulationSettings(strategy="safe-gp", requests=25, seed=2),
                         strategy=make_strategy("safe-gp", beta=3.0))
    pd.testing.assert_frame_equal(by_spec.rows, by_object.rows)
    default = simulate(world, SimulationSettings(strategy="safe-gp", requests=25, seed=2))
    assert not by_spec.rows.equals(default.rows)  # the option changes the run


def test_options_are_in_the_job_key() -> None:
    base = Job.of(SPEC, 1, strategy="safe-gp")
    two = Job.of(SPEC, 1, strategy="safe-gp:beta=2")
    assert Job.of(SPEC, 1, strategy="safe-gp:beta=2.0").key == two.key
    assert len({base.key, two.key, Job.of(SPEC, 1, strategy="safe-gp:beta=3").key,
                Job.of(SPEC, 1, belief="paper:sigma_scale=0.5").key}) == 4
    assert Job.of(SPEC, 1, strategy="frontier").key == Job.of(SPEC, 1).key  # old keys unchanged
    assert two.settings.strategy == "safe-gp:beta=2.0"


def test_a_list_of_specs_splits_on_names() -> None:
    assert parse_specs("frontier,safe-gp:beta=2,phi=0.9,thompson", "--strategy") == (
        "frontier", "safe-gp:beta=2,phi=0.9", "thompson")
    with pytest.raises(ParameterError, match="needs a name"):
        parse_specs("beta=2,frontier", "--strategy")


def test_the_command_line_takes_a_spec(capsys: pytest.CaptureFixture[str],
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    code, out, _ = cli(capsys, monkeypatch, "simulate", "--map", SPEC, "--strategy",
                       "safe-gp:beta=3", "--requests", "10", "--json")
    assert code == 0 and '"strategy": "safe-gp"' in out
    code, _, err = cli(capsys, monkeypatch, "simulate", "--map", SPEC, "--strategy",
                       "safe-gp:bogus=3", "--requests", "10")
    assert code == 2 and err.count("\n") == 1 and "unknown option 'bogus'" in err
