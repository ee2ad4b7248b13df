"""``reproduce fleet``: the measurements by hand, the speed-up decomposition, the command."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from dronerange.experiments import fleet as F


def rows(times: list[float], coverage: list[float], land: list[float]) -> pd.DataFrame:
    accepted = [not math.isnan(x) for x in land]
    depart = [t if a else math.nan for t, a in zip(times, accepted, strict=True)]
    return pd.DataFrame({"time_s": times, "edge_coverage": coverage, "land_s": land,
                         "depart_s": depart, "accepted": accepted})


def test_first_reach_is_the_next_decision_and_counts_landed_flights() -> None:
    r = rows([0.0, 100.0, 250.0, 400.0], [0.2, 0.95, 0.97, 0.99],
             [60.0, 180.0, math.nan, 460.0])
    hours, flights = F.first_reach(r, "edge_coverage", end_s=500.0)
    # Row 1 reaches 0.9; its metrics hold at the next decision (250 s): 2 flights landed.
    assert hours == pytest.approx(250.0 / 3600.0) and flights == 2
    last = rows([0.0, 100.0], [0.1, 0.91], [50.0, 300.0])
    assert F.first_reach(last, "edge_coverage", end_s=300.0) == (pytest.approx(300 / 3600), 2)
    never = rows([0.0], [0.5], [10.0])
    assert all(math.isnan(v) for v in F.first_reach(never, "edge_coverage", end_s=10.0))


def test_trips_in_flight_at_decisions_by_hand() -> None:
    r = rows([0.0, 10.0, 20.0, 100.0], [0, 0, 0, 0], [50.0, 30.0, 60.0, 120.0])
    # At 0: none; at 10: trip 0; at 20: trips 0 and 1; at 100: all landed.
    assert F.in_flight_at_decisions(r) == pytest.approx((0 + 1 + 2 + 0) / 4)


def test_speed_up_is_throughput_times_efficiency() -> None:
    profile = F.profile_with("smoke", variants=("coordinated",), bases=())
    runs = F.run_sweep(profile)
    assert len(runs) == len(F.jobs(profile)) == 2
    summary = F.speedup_summary(runs).set_index(["sweep", "variant", "drones"])
    one = summary.loc[("drones", "coordinated", 1)]
    four = summary.loc[("drones", "coordinated", 4)]
    assert one["coverage_speedup"] == 1.0 and one["coverage_efficiency"] == 1.0
    assert four["coverage_speedup"] == pytest.approx(four["coverage_throughput"]
                                                     * four["coverage_efficiency"])
    r1 = runs[runs["drones"] == 1].iloc[0]
    r4 = runs[runs["drones"] == 4].iloc[0]
    assert four["coverage_speedup"] == pytest.approx(r1["coverage_h"] / r4["coverage_h"])
    assert r4["utilisation"] < r1["utilisation"] + 1e-9


def test_the_command_writes_a_section_a_figure_and_the_runs(tmp_path: Path,
                                                            monkeypatch: pytest.MonkeyPatch
                                                            ) -> None:
    from dronerange.cli import main

    monkeypatch.setattr(sys, "argv", ["dronerange", "reproduce", "fleet", "--profile", "smoke",
                                      "--out", str(tmp_path)])
    main()
    text = (tmp_path / "fleet.md").read_text()
    assert "## Fleet speed-up (profile `smoke`)" in text and "### Why not N x" in text
    assert "Duplicated exploration" in text and "![fleet speed-up](fleet.png)" in text
    assert (tmp_path / "fleet.png").stat().st_size > 1000
    runs = pd.read_csv(tmp_path / "fleet_runs.csv")
    assert set(runs["drones"]) == {1, 4, 2} and set(runs["bases"]) == {1, 2}
    assert np.isfinite(runs["coverage_h"]).all()


def test_a_bad_profile_is_one_line(capsys: pytest.CaptureFixture[str],
                                   monkeypatch: pytest.MonkeyPatch) -> None:
    from dronerange.cli import main

    monkeypatch.setattr(sys, "argv", ["dronerange", "reproduce", "fleet", "--profile", "huge"])
    with pytest.raises(SystemExit) as exc:
        main()
    assert exc.value.code == 2
    assert capsys.readouterr().err.startswith("error: --profile 'huge': choose one of")
