"""Declared capabilities and the one registration decorator (issue 22.5).

A belief's optional capability (covariances: ``joint_moments``) is read from its class, never
discovered with ``getattr``; every plug-in family registers through ``Registry.plugin``,
with the version declared on the class.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

import dronerange
from dronerange.belief import BELIEF_REGISTRY, register_belief
from dronerange.belief.paper import PaperBelief
from dronerange.belief.protocol import joint_moments
from dronerange.configuration import Configuration
from dronerange.maps import load_world
from dronerange.registry import Registry
from dronerange.strategies import PlanningContext, StrategyParams
from dronerange.strategies.covariance import trip_moments

SRC = Path(dronerange.__file__).resolve().parent
CONFIG = Configuration(0.5, 3.0, 90.0)


class _Covariant(PaperBelief):
    """The paper's belief with a made-up joint variance: 1000 J^2 per trip, mean 7 J."""

    name = "covariant-test"
    joint_moments = True

    def trip_mean_variance(self, config: Configuration, out_edges: Sequence[int],
                           back_edges: Sequence[int]) -> tuple[float, float]:
        return 7.0, 1000.0


class _Undeclared(_Covariant):
    """Has the method but does not declare the capability: the method is never asked."""

    joint_moments = False


def _ctx(belief: PaperBelief) -> PlanningContext:
    world = load_world("grid:n=4,seed=1")
    return PlanningContext(world.graph, world.kernel, belief, world.budget_j, StrategyParams())


def test_a_declared_capability_is_used() -> None:
    world = load_world("grid:n=4,seed=1")
    belief = _Covariant(world.graph, np.random.default_rng(0))
    assert joint_moments(belief)
    assert _ctx(belief).moments(CONFIG, [0, 1], [2]) == (7.0, 1000.0)
    assert trip_moments(_ctx(belief), CONFIG, [0, 1], [2]) == (7.0, 1000.0)


def test_an_undeclared_method_is_not_probed() -> None:
    world = load_world("grid:n=4,seed=1")
    belief = _Undeclared(world.graph, np.random.default_rng(0))
    assert not joint_moments(belief)
    lm, lv, em, ev = belief.trip_moments(CONFIG)
    mean, var = _ctx(belief).moments(CONFIG, [0, 1], [2])
    assert mean == pytest.approx(lm[0] + lm[1] + em[2])  # independent edges: sums
    assert var == pytest.approx(lv[0] + lv[1] + ev[2])


def test_the_gp_belief_declares_covariances_and_the_paper_one_does_not() -> None:
    assert BELIEF_REGISTRY.spec("gp").load().joint_moments is True
    assert BELIEF_REGISTRY.spec("paper").load().joint_moments is False


def test_no_capability_is_probed_with_getattr() -> None:
    probes = re.compile(r"getattr\([^)]*[\"'](trip_mean_variance|tree_key|joint_moments|"
                        r"avoid_in_flight|overrides)[\"']")
    found = [f"{p.relative_to(SRC)}:{i}" for p in SRC.rglob("*.py")
             for i, line in enumerate(p.read_text().splitlines(), 1) if probes.search(line)]
    assert found == []


def test_one_decorator_takes_the_version_from_the_class() -> None:
    @register_belief
    class Versioned(PaperBelief):
        """A test belief."""

        name = "versioned-test"
        plugin_version = "7"

    try:
        assert Versioned.name == "versioned-test"  # the decorator returns the class
        spec = BELIEF_REGISTRY.spec("versioned-test")
        assert (spec.version, spec.summary, spec.load()) == ("7", "A test belief.", Versioned)
    finally:
        BELIEF_REGISTRY.unregister("versioned-test")


def test_the_decorator_with_options_and_without_an_id() -> None:
    reg: Registry[object] = Registry("thing")

    @reg.plugin(kwargs={"size": 2})
    class Box:
        name = "box"
        version = "5"

        def __init__(self, size: int) -> None:
            self.size = size

    assert reg.spec("box").version == "5" and reg.make("box").size == 2
    with pytest.raises(dronerange.errors.DuplicateNameError, match="needs an id"):
        reg.plugin(lambda: None)
