"""``reproduce fleet``: capacity and crossings by hand, the speed-up's factors, the engine's
store and resume, the generated section."""

from __future__ import annotations

import math
import re
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from dronerange.experiments import fleet as F
from dronerange.experiments import fleet_md as M
from dronerange.experiments.sweep import Job, ResultStore, _jobs
from dronerange.maps import load_world
from dronerange.sim import FleetSettings

GRID4 = "grid:n=4,seed=1"  # a 4 x 4 lattice of 100 m edges, the base at node 5 = (1, 1)
TINY = F.FleetProfile("tiny", (GRID4,), (1,), drones=(1, 2), multiples=(0.5,), requests=40,
                      fastest=50, panel_size=2)


def test_capacity_by_hand_on_a_lattice() -> None:
    # Manhattan hops from (1, 1) to the 15 other nodes sum to 16 (x) + 16 (y) = 32: the mean
    # round trip is 2 x 3200 m / 15 at the 15 m/s cruise airspeed, plus 120 s turnaround.
    expected = 3600.0 / (2 * 3200.0 / 15 / 15.0 + 120.0)
    assert F.capacity_per_h(load_world(GRID4)) == pytest.approx(expected)
    assert F.capacity_per_h(load_world(GRID4), turnaround_s=0.0) == pytest.approx(
        3600.0 / (2 * 3200.0 / 15 / 15.0))


def test_the_rates_are_multiples_of_the_hand_computed_capacity() -> None:
    capacity = 3600.0 / (2 * 3200.0 / 15 / 15.0 + 120.0)
    profile = replace(TINY, drones=(1, 4), multiples=(0.25, 4.0), fastest=200)
    planned = F.study_jobs(profile)
    got = {(p.multiple, p.job.fleet.drones, p.variant): p.job.fleet.rate_per_h
           for p in planned if p.job.fleet is not None}
    assert got == {(0.25, 1, "coordinated"): pytest.approx(0.25 * capacity),
                   (0.25, 4, "coordinated"): pytest.approx(0.25 * capacity),
                   (0.25, 4, "naive"): pytest.approx(0.25 * capacity),  # unsaturated only
                   (4.0, 1, "coordinated"): pytest.approx(4 * capacity),
                   (4.0, 4, "coordinated"): pytest.approx(4 * capacity)}
    by = {(p.multiple, p.job.fleet.drones): p.job.settings for p in planned
          if p.job.fleet is not None}
    # Four times one drone's capacity: 4 x the requests for one drone (N = 4 keeps up), and
    # every run evaluated every 2% of the fastest crossing's 200 requests.
    assert (by[(4.0, 1)].requests, by[(4.0, 1)].eval_every) == (160, 4)
    assert (by[(4.0, 4)].requests, by[(4.0, 4)].eval_every) == (40, 4)
    assert {p.job.settings.strategy for p in planned if p.variant == "naive"} == {
        "frontier:avoid_in_flight=false"}


def test_crossing_interpolates_between_the_two_evaluations_around_it() -> None:
    # 0.8 -> 0.95 between points 1 and 2: 0.9 is 2/3 of the way.
    assert F.crossing([0.5, 0.8, 0.95, 0.85]) == pytest.approx(1 + 2 / 3)
    assert F.at(1 + 2 / 3, [0.0, 3600.0, 7200.0, 9000.0]) == pytest.approx(3600 + 2400)
    assert F.crossing([0.91, 0.95]) == 0.0 and math.isnan(F.crossing([0.1, 0.89]))
    assert F.crossing([0.7, 0.9]) == 1.0  # reaching it exactly is a crossing


def _points(job: Job, t: list[float], flights: list[int], cov: list[float],
            rec: list[float]) -> pd.DataFrame:
    n = len(t)
    return pd.DataFrame({"job": job.key, "requests_done": np.arange(1, n + 1) * 10,
                         "sim_time_s": t, "flights": flights, "edge_coverage": cov,
                         "recall": rec, "rate_per_h": 30.0, "utilisation": 0.5,
                         "dropped": [0] * (n - 1) + [3], "in_flight": 0.25})


def test_run_measures_by_hand() -> None:
    job = Job.of(GRID4, 1, requests=40, eval_every=10, fleet=FleetSettings(drones=2,
                                                                          rate_per_h=30.0))
    planned = [F.Planned(job, 1.0, F.COORDINATED, 30.0)]
    points = _points(job, [1800.0, 3600.0, 5400.0, 9000.0], [2, 6, 9, 15],
                     [0.5, 0.8, 0.95, 0.97], [0.9, 0.95, 0.99, 1.0])
    row = F.run_measures(points, planned).iloc[0]
    # Coverage crosses 2/3 of the way from 3600 s (6 flights) to 5400 s (9 flights).
    assert row["edge_coverage_h"] == pytest.approx((3600 + 1200) / 3600)
    assert row["edge_coverage_flights"] == pytest.approx(8.0)
    # Gaps up to the crossing: 1800 s each; as a share of the 4800 s crossing time.
    assert row["edge_coverage_gap"] == pytest.approx(1800 / 4800)
    assert row["edge_coverage_evals"] == 2 and row["recall_evals"] == 0
    # Recall reaches 0.9 at the first evaluation: its time is that evaluation's.
    assert row["recall_h"] == pytest.approx(0.5) and row["recall_gap"] == pytest.approx(1.0)
    assert row["dropped"] == pytest.approx(3 / 40) and row["drones"] == 2
    assert row["family"] == "grid" and row["sim_time_h"] == pytest.approx(2.5)


def _runs(**changes: object) -> pd.DataFrame:
    base = {"map": GRID4, "family": "grid", "seed": 1, "multiple": 1.0, "rate_per_h": 20.0,
            "utilisation": 0.5, "dropped": 0.0, "in_flight": 0.0, "edge_coverage_gap": 0.01,
            "recall_gap": 0.02, "recall_h": 1.0, "recall_flights": 10.0,
            "edge_coverage_evals": 60, "recall_evals": 0}
    rows = [{**base, "variant": "coordinated", "drones": 1, "edge_coverage_h": 10.0,
             "edge_coverage_flights": 100.0},
            {**base, "variant": "coordinated", "drones": 4, "edge_coverage_h": 4.0,
             "edge_coverage_flights": 120.0},
            {**base, "variant": "naive", "drones": 4, "edge_coverage_h": 5.0,
             "edge_coverage_flights": 130.0}]
    return pd.DataFrame([{**r, **changes} for r in rows])


def test_speed_up_is_throughput_times_learning_per_flight_by_hand() -> None:
    table = F.summary(_runs()).set_index(["variant", "drones"])
    four = table.loc[("coordinated", 4)]
    assert four["edge_coverage_speedup"] == pytest.approx(10 / 4)
    assert four["edge_coverage_throughput"] == pytest.approx((120 / 4) / (100 / 10))
    assert four["edge_coverage_per_flight"] == pytest.approx(100 / 120)
    assert four["edge_coverage_speedup"] == pytest.approx(
        four["edge_coverage_throughput"] * four["edge_coverage_per_flight"])
    one = table.loc[("coordinated", 1)]
    assert one["edge_coverage_speedup"] == 1.0 and one["edge_coverage_per_flight"] == 1.0
    diff = F.naive_differences(_runs()).iloc[0]
    assert diff["edge_coverage_flights"] == pytest.approx(10.0)
    assert diff["edge_coverage_h"] == pytest.approx(1.0)


def test_intervals_are_the_clustered_student_t_of_stats() -> None:
    from dronerange.experiments.stats import by_family

    runs = pd.concat([_runs(map=f"grid:n=4,seed={s}", seed=1, edge_coverage_h=h)
                      for s, h in ((1, 2.0), (2, 4.0), (3, 9.0))], ignore_index=True)
    row = F.summary(runs).set_index(["variant", "drones"]).loc[("coordinated", 4)]
    e = by_family([2.0, 4.0, 9.0], ["a", "b", "c"], ["grid"] * 3)["pooled"]
    assert row["edge_coverage_h"] == pytest.approx(5.0)
    assert row["edge_coverage_h_ci"] == pytest.approx(e.half_width())


def test_the_study_runs_on_the_engine_and_resumes_without_recomputing(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    first = F.run_study(TINY, tmp_path)
    assert len(first.runs) == 3  # N = 1, N = 2 coordinated, N = 2 naive
    assert len(list(ResultStore(tmp_path).jobs_dir.glob("*.parquet"))) == 3
    assert set(first.runs["variant"]) == {"coordinated", "naive"}

    def boom(*_a: object, **_k: object) -> None:
        raise AssertionError("a finished run was recomputed")

    monkeypatch.setattr(_jobs, "simulate_fleet_run", boom)
    again = F.run_study(TINY, tmp_path)
    pd.testing.assert_frame_equal(again.runs, first.runs)


def test_the_command_writes_the_section_figure_and_runs(tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    from dronerange.cli import main

    section = tmp_path / "doc" / "fleet.md"
    monkeypatch.setattr(sys, "argv", ["dronerange", "reproduce", "fleet", "--profile", "smoke",
                                      "--out", str(tmp_path / "runs"), "--section",
                                      str(section), "--workers", "1", "--no-progress",
                                      "--note", "A note."])
    main()
    text = section.read_text()
    assert text.startswith(M.TITLE) and "A note." in text and "![" in text
    assert (section.parent / "fleet.png").stat().st_size > 1000
    assert "edge coverage (recall)" not in text
    # Every column that reports a crossing names its measure.
    for head in re.findall(r"^\| rate.*$", text, flags=re.M):
        for col in head.split("|"):
            if "hours" in col or "flights to" in col:
                assert "edge coverage" in col or "recall" in col, col
    runs = pd.read_csv(tmp_path / "runs" / "fleet_runs.csv")
    assert set(runs["drones"]) == {1, 4} and set(runs["multiple"]) == {0.5, 4.0}
    # The prose's numbers are the table's cells.
    table = F.summary(runs)
    cover = "\n".join(M.coverage_table(table))
    for line in M.speedup_prose(table)[:-1]:
        numbers = re.findall(r"\d+\.\d+(?: ± (?:< )?\d+\.\d+)?", line)
        assert numbers and all(n in cover for n in numbers), line


def test_a_bad_profile_is_one_line(capsys: pytest.CaptureFixture[str],
                                   monkeypatch: pytest.MonkeyPatch) -> None:
    from dronerange.cli import main

    monkeypatch.setattr(sys, "argv", ["dronerange", "reproduce", "fleet", "--profile", "huge"])
    with pytest.raises(SystemExit) as exc:
        main()
    assert exc.value.code == 2
    err = capsys.readouterr().err.splitlines()
    assert err[-1].startswith("error: --profile 'huge': choose one of smoke")
