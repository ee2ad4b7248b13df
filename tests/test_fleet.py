"""The fleet's event engine: identity with the per-request loop, clock, drones, waits, drops."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dronerange import SimulationSettings, load_world, simulate
from dronerange.configuration import Configuration, random_configurations
from dronerange.errors import ParameterError
from dronerange.sim import ROW_COLUMNS
from dronerange.sim.clock import edge_seconds, poisson_arrivals
from dronerange.sim.fleet import FLEET_COLUMNS, FleetSettings, simulate_fleet

WORLD = load_world("grid:n=6,seed=3")
OLD_KEYS = ("map", "strategy", "belief", "seed", "requests", "budget_j", "acceptance_rate",
            "success_rate", "delivery_rate", "recall", "precision", "edge_coverage")


@pytest.mark.parametrize("strategy", ["frontier", "shortest-path", "optimal", "random"])
@pytest.mark.parametrize("eval_every", [0, 9])
def test_one_drone_one_base_no_rate_is_the_per_request_loop(strategy: str,
                                                            eval_every: int) -> None:
    settings_ = SimulationSettings(strategy=strategy, requests=90, seed=4,
                                   eval_every=eval_every)
    old = simulate(WORLD, settings_)
    new = simulate_fleet(WORLD, settings_, FleetSettings(drones=1))
    pd.testing.assert_frame_equal(new.rows[list(ROW_COLUMNS)], old.rows)
    assert {key: new.summary[key] for key in OLD_KEYS} == {key: old.summary[key]
                                                           for key in OLD_KEYS}
    np.testing.assert_array_equal(new.belief.known_sum, old.belief.known_sum)
    assert list(new.rows.columns) == [*ROW_COLUMNS, *FLEET_COLUMNS]


def test_back_to_back_one_drone_timeline_by_hand() -> None:
    """No rate, one drone: each request arrives when the drone is free; a trip takes the sum
    of its edges' L / ground speed; the drone is free again a turnaround after landing."""
    turnaround = 90.0
    result = simulate_fleet(WORLD, SimulationSettings(requests=40, seed=2),
                            FleetSettings(turnaround_s=turnaround))
    rows = result.rows
    free = 0.0
    for row in rows.itertuples():
        assert row.time_s == pytest.approx(free) and row.wait_s == 0.0
        if row.accepted:
            assert row.depart_s == row.time_s and row.drone == 0
            free = row.land_s + turnaround
        else:
            assert math.isnan(row.depart_s) and pd.isna(row.drone)
    assert result.summary["sim_time_h"] == pytest.approx(rows["land_s"].max() / 3600)
    assert result.summary["dropped_rate"] == 0.0


def test_flight_time_is_length_over_airspeed_plus_the_felt_tailwind() -> None:
    g = WORLD.graph
    calm = edge_seconds(WORLD, Configuration(0.5, 0.0, 0.0), 15.0)
    np.testing.assert_allclose(calm, g.length_m / 15.0)
    # Wind from the south (180 deg) blows toward the north (heading 0).
    windy = edge_seconds(WORLD, Configuration(0.0, 8.0, 180.0), 15.0)
    felt = 8.0 * (1.0 - WORLD.shelter)
    north = np.isclose(g.heading_deg, 0.0)
    south = np.isclose(g.heading_deg, 180.0)
    east = np.isclose(g.heading_deg, 90.0)
    np.testing.assert_allclose(windy[north], g.length_m[north] / (15.0 + felt[north]))
    np.testing.assert_allclose(windy[south], g.length_m[south] / (15.0 - felt[south]))
    np.testing.assert_allclose(windy[east], g.length_m[east] / 15.0)


def test_trip_duration_is_the_sum_over_its_edges() -> None:
    from dronerange.strategies import ShortestPath

    class Keep(ShortestPath):
        def decide(self, request, ctx, rng):  # type: ignore[no-untyped-def]
            d = super().decide(request, ctx, rng)
            trips.append(d.trip)
            return d

    trips: list = []
    rows = simulate_fleet(WORLD, SimulationSettings(strategy="shortest-path", requests=30),
                          FleetSettings(drones=2, rate_per_h=200.0), strategy=Keep()).rows
    for row, trip in zip(rows.itertuples(), trips, strict=True):
        if trip is None:
            continue
        config = Configuration(row.payload_kg, row.wind_speed, row.wind_direction_deg)
        secs = edge_seconds(WORLD, config, 15.0)
        expected = secs[list(trip.outbound_edges)].sum() + secs[list(trip.return_edges)].sum()
        assert row.land_s - row.depart_s == pytest.approx(expected)


@settings(max_examples=12, deadline=None)
@given(drones=st.integers(1, 4), rate=st.floats(5.0, 400.0), wait=st.sampled_from([0.0, 60.0,
                                                                                   600.0]),
       turnaround=st.sampled_from([0.0, 120.0]), seed=st.integers(0, 2**20),
       live=st.booleans())
def test_drones_never_overlap_and_waits_are_bounded(drones: int, rate: float, wait: float,
                                                    turnaround: float, seed: int,
                                                    live: bool) -> None:
    fleet = FleetSettings(drones=drones, rate_per_h=rate, max_wait_s=wait,
                          turnaround_s=turnaround, live_telemetry=live)
    result = simulate_fleet(WORLD, SimulationSettings(requests=40, seed=seed), fleet)
    rows = result.rows
    arrivals = rows["time_s"] - rows["wait_s"]
    expected = poisson_arrivals(
        np.random.default_rng(np.random.SeedSequence([WORLD.seed, seed, 0xF1EE7])), 40, rate)
    np.testing.assert_allclose(arrivals, expected)
    assert (rows["wait_s"] <= wait + 1e-9).all() and (rows["wait_s"] >= 0).all()
    assert (np.diff(rows["time_s"]) >= -1e-9).all()  # first come, first served
    dropped = rows[rows["dropped"]]
    assert (dropped["wait_s"] == wait).all() and (~dropped["accepted"]).all()
    assert result.summary["dropped_rate"] == pytest.approx(len(dropped) / 40)
    flights = rows[rows["accepted"]]
    assert flights["drone"].between(0, drones - 1).all()
    for _, trips in flights.groupby("drone"):
        trips = trips.sort_values("depart_s")
        gaps = trips["depart_s"].to_numpy()[1:] - (trips["land_s"].to_numpy()[:-1]
                                                   + turnaround)
        assert (gaps >= -1e-9).all()
    # At most ``drones`` trips overlap in time at any departure.
    for dep in flights["depart_s"]:
        busy = ((flights["depart_s"] <= dep) & (flights["land_s"] + turnaround > dep)).sum()
        assert busy <= drones
    assert 0.0 <= result.summary["utilisation"] <= 1.0 + 1e-9
    # The requests themselves are the per-request loop's for the same seed.
    old = simulate(WORLD, SimulationSettings(requests=40, seed=seed)).rows
    pd.testing.assert_frame_equal(rows[list(ROW_COLUMNS[:6])], old[list(ROW_COLUMNS[:6])])


def test_an_overloaded_drone_drops_and_more_drones_do_not() -> None:
    s = SimulationSettings(requests=200, seed=1, eval_every=200)
    one = simulate_fleet(WORLD, s, FleetSettings(drones=1, rate_per_h=120.0, max_wait_s=300))
    many = simulate_fleet(WORLD, s, FleetSettings(drones=8, rate_per_h=120.0, max_wait_s=300))
    assert one.summary["dropped_rate"] > 0.2
    assert many.summary["dropped_rate"] == 0.0
    assert many.summary["wait_p95_s"] < one.summary["wait_p95_s"]
    assert many.summary["utilisation"] < one.summary["utilisation"]


@pytest.mark.parametrize("live", [False, True])
def test_the_belief_at_a_decision_holds_exactly_what_has_arrived(live: bool) -> None:
    """Landing mode: every edge of the trips landed by the decision; live: every edge
    finished by then. Counted independently from the rows and the flight times."""
    from dronerange.strategies import ShortestPath

    seen: list[tuple[int, object]] = []

    class Watch(ShortestPath):
        def decide(self, request, ctx, rng):  # type: ignore[no-untyped-def]
            d = super().decide(request, ctx, rng)
            seen.append((ctx.belief.n_measurements, d.trip))
            return d

    s = SimulationSettings(strategy="shortest-path", requests=60, seed=3, eval_every=60)
    fleet = FleetSettings(drones=3, rate_per_h=400.0, live_telemetry=live)
    rows = simulate_fleet(WORLD, s, fleet, strategy=Watch()).rows
    finished: list[tuple[float, float]] = []  # (finish time of an edge, land time)
    for row, (_, trip) in zip(rows.itertuples(), seen, strict=True):
        if trip is None:
            continue
        config = Configuration(row.payload_kg, row.wind_speed, row.wind_direction_deg)
        secs = edge_seconds(WORLD, config, 15.0)[list(trip.outbound_edges + trip.return_edges)]
        finished += [(t, row.land_s) for t in row.depart_s + np.cumsum(secs)]
    for row, (count, _) in zip(rows.itertuples(), seen, strict=True):
        t = row.time_s
        expected = sum(1 for end, land in finished if (end if live else land) <= t)
        assert count == expected
    assert any(c for c, _ in seen)


def test_the_same_seed_gives_the_same_fleet_rows() -> None:
    s = SimulationSettings(requests=50, seed=7, eval_every=10)
    fleet = FleetSettings(drones=3, rate_per_h=150.0, live_telemetry=True)
    pd.testing.assert_frame_equal(simulate_fleet(WORLD, s, fleet).rows,
                                  simulate_fleet(WORLD, s, fleet).rows)


@pytest.mark.parametrize(("kw", "message"), [
    ({"drones": 0}, "drones must be an integer >= 1"),
    ({"rate_per_h": 0.0}, "rate_per_h must be a positive number"),
    ({"rate_per_h": -3.0}, "rate_per_h must be a positive number"),
    ({"rate_per_h": float("nan")}, "rate_per_h must be a positive number"),
    ({"turnaround_s": -1.0}, "turnaround_s must be >= 0"),
    ({"max_wait_s": -1.0}, "max_wait_s must be >= 0"),
    ({"bases": 0}, "bases must be >= 1"),
])
def test_bad_fleet_settings(kw: dict, message: str) -> None:
    with pytest.raises(ParameterError, match=message):
        FleetSettings(**kw)


def test_the_airspeed_is_the_drone_profiles_when_the_world_has_one() -> None:
    from dronerange.sim.clock import airspeed_of

    assert airspeed_of(WORLD) == 15.0
    m100 = load_world("grid:n=6,seed=3,drone=m100")
    assert m100.drone is not None
    assert airspeed_of(m100) == m100.drone.cruise_airspeed == 12.0
    assert airspeed_of(m100, 14.0) == 14.0
    with pytest.raises(ParameterError, match="airspeed must exceed the largest wind"):
        airspeed_of(WORLD, 9.0)


def test_identity_holds_under_another_energy_model_with_noise() -> None:
    world = load_world("random:n=60,k=4,seed=1,physics=liu,drone=m100,noise=0.1")
    s = SimulationSettings(requests=80, seed=2, eval_every=20)
    old, new = simulate(world, s), simulate_fleet(world, s)
    pd.testing.assert_frame_equal(new.rows[list(ROW_COLUMNS)], old.rows)
    assert new.summary["airspeed_ms"] == 12.0  # the M100's cruise airspeed
    # The noise is really drawn: the first flight (decided on the prior, the same trip
    # without noise) costs another true energy.
    calm = simulate(load_world("random:n=60,k=4,seed=1,physics=liu,drone=m100"), s).rows
    first = int(np.flatnonzero(old.rows["accepted"])[0])
    assert calm.loc[first, "accepted"]
    assert old.rows.loc[first, "true_energy_j"] != calm.loc[first, "true_energy_j"]


def test_the_evaluation_panel_stays_in_the_drones_payload_box() -> None:
    from dronerange.sim.loop import evaluation_panel

    iris = load_world("random:n=60,k=4,seed=1,physics=liu,drone=iris")
    panel = evaluation_panel(iris, np.random.default_rng(3), 64)
    assert max(c.payload_kg for c in panel) <= iris.payload_max_kg == 0.4
    assert evaluation_panel(WORLD, np.random.default_rng(3), 5) == random_configurations(
        np.random.default_rng(3), 5)  # the default box: the panel as before
    s = SimulationSettings(requests=40, seed=2, eval_every=20)
    old, new = simulate(iris, s), simulate_fleet(iris, s)  # raised before the fix
    pd.testing.assert_frame_equal(new.rows[list(ROW_COLUMNS)], old.rows)
