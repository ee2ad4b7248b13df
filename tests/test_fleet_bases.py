"""Several bases: placement, one shared belief, the serving rule, metrics on the union."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from _helpers import ref_dijkstra
from dronerange import SimulationSettings, load_world
from dronerange.belief import make_belief
from dronerange.configuration import Configuration, random_configurations
from dronerange.errors import ParameterError
from dronerange.evaluation import learned_reachable, truth_at
from dronerange.sim import run_streams
from dronerange.sim.bases import base_world, place_bases, serving_base, union_metrics
from dronerange.sim.fleet import FleetSettings, simulate_fleet
from dronerange.strategies import Decision, Frontier, PlanningContext, Request

WORLD = load_world("grid:n=6,seed=3")


def test_one_base_is_the_maps_and_k_bases_spread_over_the_map() -> None:
    assert place_bases(WORLD, count=1) == (WORLD.graph.base,)
    bases = place_bases(WORLD, count=4)
    assert len(set(bases)) == 4 and list(bases) == sorted(bases)
    assert bases == place_bases(WORLD, count=4)  # seeded by the map alone
    g = WORLD.graph
    mid_x, mid_y = g.x.mean(), g.y.mean()
    quadrants = {(bool(g.x[b] > mid_x), bool(g.y[b] > mid_y)) for b in bases}
    assert len(quadrants) == 4  # k-means on a square lattice: one centre per quadrant
    many = place_bases(WORLD, count=35)
    assert len(set(many)) == 35  # snapping never puts two bases on one node


@pytest.mark.parametrize(("kw", "message"), [
    ({"count": 36}, "bases = 36 needs more nodes than the map's 36"),
    ({"count": 0}, "bases must be >= 1"),
    ({"at": [3, 99]}, "base 99 is not a node"),
    ({"at": [-1]}, "base -1 is not a node"),
    ({"at": [3, 7, 3]}, "base 3 is listed twice"),
    ({"at": []}, "needs at least one node id"),
])
def test_bad_bases(kw: dict, message: str) -> None:
    with pytest.raises(ParameterError, match=message):
        place_bases(WORLD, **kw)


def ref_reach(world, base: int, config: Configuration, budget: float) -> tuple[set, np.ndarray]:  # type: ignore[no-untyped-def]
    g = world.graph
    loaded, empty = world.true_energy(config), world.true_energy(config.empty())
    out = np.array(ref_dijkstra(g.n_nodes, g.tail, g.head, loaded, base))
    back = np.array(ref_dijkstra(g.n_nodes, g.tail, g.head, empty, base, reverse=True))
    return {v for v in range(g.n_nodes) if v != base and out[v] + back[v] <= budget}, out + back


def test_union_metrics_against_a_slow_reference() -> None:
    bases = (0, 35)
    worlds = [base_world(WORLD, b) for b in bases]
    belief = make_belief("paper", WORLD.graph, np.random.default_rng(2))
    rng = np.random.default_rng(9)
    for config in random_configurations(rng, 30):  # learn something first
        out = rng.choice(WORLD.graph.n_edges, 6, replace=False)
        belief.update(config, out, WORLD.true_energy(config)[out])
    for config in random_configurations(np.random.default_rng(4), 4):
        truth: set[int] = set()
        for b in bases:
            truth |= ref_reach(WORLD, b, config, WORLD.budget_j)[0]
        truth -= set(bases)
        learned = set()
        optimal = np.zeros(WORLD.graph.n_edges, dtype=bool)
        for w in worlds:
            learned |= set(np.flatnonzero(learned_reachable(w, belief, config, 0.95)).tolist())
            optimal |= truth_at(w, config).optimal_edges
        learned -= set(bases)
        m = union_metrics(worlds, belief, config, 0.95, WORLD.true_energies(config))
        hit = len(truth & learned)
        assert m.recall == pytest.approx(hit / len(truth) if truth else 1.0)
        assert m.precision == pytest.approx(hit / len(learned) if learned else 1.0)
        assert m.edge_coverage == pytest.approx((optimal & belief.flown).sum() / optimal.sum())
        # Two bases reach more than the first alone.
        assert len(truth) > len(ref_reach(WORLD, 0, config, WORLD.budget_j)[0] - {35})
    # A base's own world: the same map rooted elsewhere, the same budget and shelter.
    w = worlds[1]
    assert w.graph.base == 35 and w.budget_j == WORLD.budget_j and w.shelter is WORLD.shelter
    assert w.kernel is not WORLD.kernel


def test_serving_base_is_the_cheapest_within_budget() -> None:
    bases = place_bases(WORLD, at=[0, 35, 5])
    worlds = [base_world(WORLD, b) for b in bases]
    config = Configuration(0.5, 6.0, 45.0)
    serve = serving_base(worlds, config)
    assert (serve == -1).any() and len(set(serve[serve >= 0])) == 3
    costs = {b: ref_reach(WORLD, b, config, WORLD.budget_j) for b in bases}
    for v in range(WORLD.graph.n_nodes):
        if v in bases:
            assert serve[v] == v
            continue
        options = [(costs[b][1][v], b) for b in bases if v in costs[b][0]]
        if not options:
            assert serve[v] == -1
        else:
            assert serve[v] == min(options)[1]


class Keep(Frontier):
    def __init__(self) -> None:
        super().__init__()
        self.calls: list[tuple[int, Request, Decision]] = []

    def decide(self, request: Request, ctx: PlanningContext, rng: np.random.Generator
               ) -> Decision:
        decision = super().decide(request, ctx, rng)
        self.calls.append((ctx.graph.base, request, decision))
        return decision


def test_a_request_goes_to_the_base_whose_accepted_trip_is_likeliest() -> None:
    strategy = Keep()
    fleet = FleetSettings(drones=6, rate_per_h=30.0, bases_at=(0, 35, 5))
    result = simulate_fleet(WORLD, SimulationSettings(requests=80, seed=3), fleet,
                            strategy=strategy)
    rows = result.rows
    assert set(rows["destination"]) & {0, 35, 5} == set()  # no base is a destination
    g = WORLD.graph
    by_request: dict[int, list[tuple[int, Decision]]] = {}
    i = -1
    last_request = None
    for base, request, decision in strategy.calls:
        if request is not last_request:
            i += 1
            last_request = request
        by_request.setdefault(i, []).append((base, decision))
    decided = rows[~rows["dropped"]].reset_index(drop=True)
    assert len(decided) == len(by_request)
    for (_, row), options in zip(decided.iterrows(), by_request.values(), strict=True):
        assert len(options) == 3  # plenty of drones: every base decides
        accepted = [(b, d) for b, d in options if d.accepted]
        assert row["accepted"] == bool(accepted)
        if not accepted:
            continue
        best = max(d.success_probability for _, d in accepted)
        top = [b for b, d in accepted if d.success_probability == best]
        dest = row["destination"]
        near = min(top, key=lambda b: (math.hypot(g.x[b] - g.x[dest], g.y[b] - g.y[dest]), b))
        assert row["base"] == near
        trip = dict(accepted)[near].trip
        assert trip is not None and trip.outbound_nodes[0] == near == trip.return_nodes[-1]
    assert rows.loc[rows["accepted"], "base"].nunique() == 3
    assert result.summary["bases"] == [0, 5, 35]


def test_k_bases_report_union_metrics_of_the_final_belief() -> None:
    s = SimulationSettings(requests=120, seed=2, eval_every=120, panel_size=4)
    result = simulate_fleet(WORLD, s, FleetSettings(drones=2, rate_per_h=60.0, bases=3))
    bases = place_bases(WORLD, count=3)
    assert result.summary["bases"] == list(bases)
    worlds = [base_world(WORLD, b) for b in bases]
    panel = random_configurations(run_streams(WORLD.seed, 2).panel, 4)
    scores = [union_metrics(worlds, result.belief, c, s.phi, WORLD.true_energies(c))
              for c in panel]
    assert result.summary["recall"] == pytest.approx(np.mean([m.recall for m in scores]))
    assert result.summary["edge_coverage"] == pytest.approx(
        np.mean([m.edge_coverage for m in scores]))
    assert result.rows["recall"].notna().tolist() == [False] * 119 + [True]
    # The learned sets per base and their union (mean sizes over the panel).
    by_base = result.summary["learned_by_base"]
    assert list(by_base) == [str(b) for b in bases]
    sizes = [[int(learned_reachable(w, result.belief, c, s.phi).sum()) for w in worlds]
             for c in panel]
    assert [by_base[str(b)] for b in bases] == pytest.approx(np.mean(sizes, axis=0))
    assert max(by_base.values()) - len(bases) <= result.summary["learned_union"] <= sum(
        by_base.values())


def test_map_plot_shows_every_base_and_who_serves_each_node(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    from dronerange.cli import main

    out = tmp_path / "bases.png"
    monkeypatch.setattr(sys, "argv", ["dronerange", "map", "--map", "grid:n=6,seed=3",
                                      "--plot", str(out), "--bases", "3", "--payload-kg",
                                      "0.5", "--wind-speed", "4"])
    main()
    text = capsys.readouterr().out
    bases = place_bases(WORLD, count=3)
    serve = serving_base([base_world(WORLD, b) for b in bases], Configuration(0.5, 4.0, 0.0))
    not_base = np.ones(WORLD.graph.n_nodes, dtype=bool)
    not_base[list(bases)] = False
    counts = {str(b): int(((serve == b) & not_base).sum()) for b in bases}
    assert f"bases {list(bases)}: destinations served {counts}" in text
    assert out.stat().st_size > 10_000
    monkeypatch.setattr(sys, "argv", ["dronerange", "map", "--map", "grid:n=6,seed=3",
                                      "--plot", str(tmp_path / "x.png"), "--bases-at", "3,3"])
    with pytest.raises(SystemExit) as exc:
        main()
    assert exc.value.code == 2 and "listed twice" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


class Tied(Frontier):
    """Every base answers with the same P: all accept (their own trip) or all reject."""

    def __init__(self, accept: bool) -> None:
        super().__init__(beta=0.0)
        self.accept = accept
        self.bases_asked: list[int] = []

    def decide(self, request: Request, ctx: PlanningContext, rng: np.random.Generator
               ) -> Decision:
        self.bases_asked.append(ctx.graph.base)
        if not self.accept:
            return Decision.reject("tied", predicted_energy_j=1.0, decision_probability=0.25,
                                   success_probability=0.25)
        d = super().decide(request, ctx, rng)
        assert d.trip is not None, "the budget accepts every trip"
        return Decision.accept(d.trip, predicted_energy_j=d.predicted_energy_j,
                               decision_probability=0.75, success_probability=0.75)


@pytest.mark.parametrize("accept", [True, False])
def test_bases_tied_on_p_send_the_decision_to_the_nearer_base(accept: bool) -> None:
    """Issue 22: the tie-break is the straight-line distance to the destination, for
    rejections as for acceptances; equal distances go to the lower node id."""
    import dataclasses

    world = dataclasses.replace(WORLD, budget_j=1e12)  # every trip passes: all bases accept
    strategy = Tied(accept)
    bases = (0, 35)  # opposite corners: the nearer base is sometimes the higher id
    fleet = FleetSettings(drones=200, bases_at=bases)
    rows = simulate_fleet(world, SimulationSettings(requests=60, seed=4), fleet,
                          strategy=strategy).rows
    assert len(strategy.bases_asked) == 2 * len(rows)  # both bases decided every request
    g = world.graph
    chosen = []
    for _, row in rows.iterrows():
        dest = int(row["destination"])
        dist = {b: math.hypot(g.x[b] - g.x[dest], g.y[b] - g.y[dest]) for b in bases}
        near = min(bases, key=lambda b: (dist[b], b))
        assert row["base"] == near, (dest, dist)
        assert bool(row["accepted"]) is accept
        chosen.append(near)
    assert set(chosen) == set(bases)  # each base was the nearer one for some destination
