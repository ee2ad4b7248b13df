"""The native true energies (``dronerange_native.paper_energies``) against ``PaperModel``.

Worlds on the native engine compute eq. 3's two legs in one compiled call; here they equal
``PaperModel.edge_energies`` bit for bit over many configurations (calm, the strongest wind,
every direction, payloads to the maximum) on maps with and without building shelter and
with scalar shelter, other physics keep numpy, and the boundary refuses bad input.
"""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dronerange import constants as k
from dronerange.configuration import Configuration, random_configurations
from dronerange.maps import load_world
from dronerange.physics.paper import DEFAULT, PaperModel

native = pytest.importorskip("dronerange_native")

CONFIGS = [Configuration(0.0, 0.0, 0.0), Configuration(k.PAYLOAD_MAX_KG, k.WIND_SPEED_MAX, 359.9),
           *random_configurations(np.random.default_rng(8), 40)]


@pytest.mark.parametrize("spec", ["random:n=150,seed=2", "grid:n=7,seed=2",
                                  "grid:n=6,seed=3,noise=0.1"])
def test_both_legs_equal_the_numpy_model(spec):
    world = load_world(spec, engine="native")
    model = PaperModel(ad=0.011, airspeed=17.0)  # constants other than the defaults, too
    for physics in (DEFAULT, model):
        for shelter in (world.shelter, 0.25):
            for config in CONFIGS:
                a = physics.edge_energies(world.graph, shelter, config)
                b = physics.native_energies(world.graph, shelter, config)
                for x, y in zip(a, b, strict=True):
                    assert x.tobytes() == y.tobytes()
    pair = world.true_energies(CONFIGS[5])
    assert pair[0].tobytes() == DEFAULT.edge_energies(world.graph, world.shelter,
                                                      CONFIGS[5])[0].tobytes()


def test_other_physics_keep_numpy(monkeypatch):
    world = load_world("grid:n=5,seed=1,physics=liu", engine="native")
    monkeypatch.setattr(native, "paper_energies", lambda *a: pytest.fail("called"))
    world.true_energies(CONFIGS[3])


ONE = np.ones(3)


def energies(trig=(ONE, 0 * ONE), shelter=0 * ONE, length=100 * ONE, wind=(1.0, 0.0, 0.0),
             model=(10.0, 2.0, 5.0), legs=(3.0, 2.0, 7.0)):
    return native.paper_energies(trig, shelter, length, wind, model, legs)


def test_calm_air_by_hand_and_bad_input():
    loaded, empty = energies()
    assert loaded.tolist() == [3.0 * 20_500.0 + 7.0] * 3
    assert empty.tolist() == [2.0 * 20_500.0 + 7.0] * 3
    with pytest.raises(ValueError, match="2 entries"):
        energies(shelter=np.zeros(2))
    with pytest.raises(ValueError, match="finite"):
        energies(length=np.array([1.0, np.nan, 1.0]))
    with pytest.raises(ValueError, match="finite"):
        energies(wind=(1.0, 0.0, np.inf))


arrays = st.one_of(
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4).map(np.array),
    st.just(np.zeros((2, 2))), st.just(np.zeros(3, dtype=np.int64)),
)


@settings(max_examples=200, deadline=None)
@given(a=arrays, b=arrays, c=arrays, x=st.floats(allow_nan=True, allow_infinity=True))
def test_fuzzed_physics_boundary_raises_or_answers(a, b, c, x):
    with contextlib.suppress(ValueError, TypeError):
        loaded, empty = energies(trig=(a, b), shelter=c, length=a, wind=(x, 0.0, 1.0))
        assert len(loaded) == len(empty) == len(a)
