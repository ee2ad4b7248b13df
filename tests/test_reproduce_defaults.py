"""Every profile's defaults run (issue 23 item 6), and points files say how they were made.

``reproduce curves --profile smoke`` used to refuse its own default ``--early 10:500`` (the
smoke runs are 200 requests long) and crashed with ``--early 10:200``; the figure's and the
table's points files came without the metadata docs/experiments.md promises.
"""

from __future__ import annotations

import functools
from pathlib import Path

import pandas as pd
import pytest

from _helpers import cli
from dronerange.errors import MapDataError
from dronerange.experiments import sweep
from dronerange.experiments.profiles import PROFILES, default_early, make_plan
from dronerange.experiments.provenance import read_metadata


def needs_cities(profile: str) -> None:
    """The paper profile reads the eight cities from the shared data folder."""
    if profile != "paper":
        return
    from dronerange import osm

    try:
        folder = osm.resolve_data_dir()
    except MapDataError:
        pytest.skip("the paper profile needs the city extracts in ../shared/data (absent)")
    missing = [c.file for c in osm.CITIES.values() if not (folder / "osm" / c.file).is_file()]
    if missing:
        pytest.skip(f"the paper profile needs {', '.join(missing)} in {folder / 'osm'}")


@pytest.mark.parametrize("command", ["figure", "table", "curves"])
@pytest.mark.parametrize("profile", sorted(PROFILES))
def test_each_profiles_defaults_estimate(profile: str, command: str, tmp_path: Path,
                                         monkeypatch: pytest.MonkeyPatch,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    needs_cities(profile)
    # The plan is checked and every job built as for a real run; the timed sample that
    # --estimate runs per group is cut to 10 requests to keep the test short.
    monkeypatch.setattr(sweep, "estimate",
                        functools.partial(sweep.estimate, sample_requests=10))
    code, out, err = cli(capsys, monkeypatch, "reproduce", command, "--profile", profile,
                         "--estimate", "--no-progress", "--out", str(tmp_path / "out"))
    assert code == 0, err
    assert "expected:" in err and "error" not in err.lower()
    assert "requests" in out  # the measured sample, one row per group


def test_the_default_early_fits_every_profile() -> None:
    for name, profile in PROFILES.items():
        plan = make_plan(name, early="default") if name != "paper" else None
        every, until = default_early(profile.figure_requests)
        assert 1 <= every <= until <= profile.figure_requests, name
        if plan is not None:
            assert (plan.early_every, plan.early_until) == (every, until)
            assert len(plan.early_jobs()) == len(plan.figure_jobs())
    assert default_early(5000) == (10, 500)  # the documented default where it fits


def test_smoke_curves_with_their_defaults_draw_and_keep_their_metadata(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    code, _, err = cli(capsys, monkeypatch, "reproduce", "curves", "--profile", "smoke",
                       "--seeds", "1", "--strategies", "frontier", "--no-progress",
                       "--out", str(out))
    assert code == 0, err
    assert (out / "curves.png").stat().st_size > 0
    points = pd.read_parquet(out / "curves_points.parquet")
    # The early runs are the whole 200-request runs, evaluated every 10 requests.
    assert sorted(points["requests_done"].unique()) == list(range(10, 201, 10))
    meta = read_metadata(out / "curves_points.parquet")
    assert meta["profile"] == "smoke" and meta["command"] == "curves"
    assert (meta["early_every"], meta["early_until"]) == (10, 200)
    assert meta["seeds"] == [1] and meta["figure_strategies"] == ["frontier"]
    assert meta["rows"] == len(points) and meta["dronerange_version"]


def test_figure_and_table_points_carry_their_metadata(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    for command, extra in (("figure", ["--strategies", "frontier"]),
                           ("table", ["--strategies", "shortest-path", "--alphas", "0,0.1"])):
        code, _, err = cli(capsys, monkeypatch, "reproduce", command, "--profile", "smoke",
                           "--seeds", "1", "--no-progress", "--out", str(out), *extra)
        assert code == 0, err
        path = out / f"{command}_points.parquet"
        meta = read_metadata(path)
        assert meta, f"{path} has no dronerange metadata"
        assert meta["command"] == command and meta["profile"] == "smoke"
        assert meta["seeds"] == [1] and meta["maps"] == list(make_plan("smoke").maps)
        assert meta["rows"] == len(pd.read_parquet(path))
        assert meta["note"] and meta["dronerange_version"]
    assert read_metadata(out / "table_points.parquet")["alphas"] == [0.0, 0.1]
