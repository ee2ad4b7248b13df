"""Experiments: CIs by hand, the store, profiles, the table text, the smoke profile end to end."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from dronerange.errors import DroneRangeError, ParameterError, UnknownNameError
from dronerange.experiments.aggregate import mean_ci, summarise, with_rates
from dronerange.experiments.profiles import (
    PROFILES,
    first_of_each_kind,
    make_plan,
    map_set,
    parse_seeds,
)
from dronerange.experiments.sweep import (
    Executor,
    Job,
    ResultStore,
    estimate,
    job_grid,
    points_of,
    run_sweep,
)
from dronerange.experiments.table import (
    PAPER_TABLE,
    markdown_table,
    table_values,
)
from dronerange.maps import load_world
from dronerange.sim import SimulationSettings, simulate

TINY = "grid:n=5,seed=3"

# --- confidence intervals against hand-computed values ------------------------------------


def test_mean_ci_three_values_by_hand() -> None:
    # mean 2, s = 1, sem = 1/sqrt(3), t_{0.975, 2} = 4.302652729911275
    ci = mean_ci([1.0, 2.0, 3.0])
    assert ci.mean == pytest.approx(2.0)
    assert ci.half_width == pytest.approx(4.302652729911275 / math.sqrt(3))
    assert (ci.low, ci.high) == pytest.approx((2.0 - ci.half_width, 2.0 + ci.half_width))
    assert ci.n == 3


def test_mean_ci_two_values_and_degenerate_cases() -> None:
    # s = sqrt(2), sem = 1, t_{0.975, 1} = 12.706204736174698
    ci = mean_ci([1.0, 3.0])
    assert ci.mean == pytest.approx(2.0)
    assert ci.half_width == pytest.approx(12.706204736174698)
    one = mean_ci([0.7])
    assert one.mean == 0.7 and math.isnan(one.half_width) and one.n == 1
    none = mean_ci([])
    assert math.isnan(none.mean) and none.n == 0
    # NaNs are left out; equal values have zero width
    same = mean_ci([0.5, float("nan"), 0.5, 0.5])
    assert same.n == 3 and same.mean == 0.5 and same.half_width == 0.0


def test_mean_ci_other_confidence() -> None:
    # 90%: t_{0.95, 3} = 2.3533634348018264; values 0, 1, 2, 3: mean 1.5, s^2 = 5/3
    ci = mean_ci([0.0, 1.0, 2.0, 3.0], confidence=0.90)
    assert ci.half_width == pytest.approx(2.3533634348018264 * math.sqrt(5 / 3) / 2)


def test_summarise_groups_per_run_values() -> None:
    frame = pd.DataFrame({"strategy": ["a", "a", "a", "b", "b"],
                          "x": [1.0, 2.0, 3.0, 10.0, 12.0]})
    out = summarise(frame, by=["strategy"], values=["x"]).set_index("strategy")
    assert out.loc["a", "runs"] == 3
    assert out.loc["a", "x"] == pytest.approx(2.0)
    assert out.loc["a", "x_ci"] == pytest.approx(4.302652729911275 / math.sqrt(3))
    assert out.loc["b", "x"] == pytest.approx(11.0)
    assert out.loc["b", "x_ci"] == pytest.approx(12.706204736174698)  # s = sqrt(2), sem = 1
    assert out.loc["b", "x_high"] == pytest.approx(11.0 + 12.706204736174698)


def test_rates_from_cumulative_counts() -> None:
    points = pd.DataFrame({"requests_done": [10, 20, 20], "accepted": [5, 8, 0],
                           "delivered": [4, 6, 0]})
    rates = with_rates(points)
    assert rates["acceptance_rate"].tolist() == pytest.approx([0.5, 0.4, 0.0])
    assert rates["success_rate"].iloc[:2].tolist() == pytest.approx([0.8, 0.75])
    assert math.isnan(rates["success_rate"].iloc[2])  # nothing accepted: undefined
    assert rates["delivery_rate"].tolist() == pytest.approx([0.4, 0.3, 0.0])
    # delivery = acceptance x success wherever success is defined
    ok = rates.iloc[:2]
    assert (ok["acceptance_rate"] * ok["success_rate"]).tolist() == pytest.approx(
        ok["delivery_rate"].tolist())


def test_points_of_hand_built_rows() -> None:
    job = Job.of(TINY, 1, requests=4, eval_every=2)
    rows = pd.DataFrame({
        "request": [0, 1, 2, 3], "accepted": [True, False, True, True],
        "success": pd.array([True, None, False, True], dtype="boolean"),
        "recall": [np.nan, 0.5, np.nan, 0.75], "precision": [np.nan, 1.0, np.nan, 0.9],
        "edge_coverage": [np.nan, 0.1, np.nan, 0.3],
    })
    pts = points_of(job, rows, budget_j=123.0, run_time_s=0.5)
    assert pts["requests_done"].tolist() == [2, 4]
    assert pts["accepted"].tolist() == [1, 3]
    assert pts["delivered"].tolist() == [1, 2]
    assert pts["recall"].tolist() == [0.5, 0.75]
    assert (pts["job"] == job.key).all() and (pts["map_seed"] == 3).all()
    assert job.evaluated() == [2, 4]
    assert Job.of(TINY, 1, requests=5, eval_every=2).evaluated() == [2, 4, 5]


# --- jobs, grid, errors -------------------------------------------------------------------


def test_job_key_is_stable_and_rounds_floats() -> None:
    a = Job.of(TINY, 1, alpha=0.1 * 3)
    b = Job.of(TINY, 1, alpha=0.3)
    assert a.key == b.key
    assert a.key != Job.of(TINY, 2, alpha=0.3).key


def test_job_grid_cross_product_and_errors() -> None:
    jobs = job_grid(maps=[TINY, "random:n=30,seed=2"], seeds=[1, 2, 3],
                    strategies=["frontier", "shortest-path"], alphas=[0.0, 0.2], requests=20,
                    eval_every=10)
    assert len(jobs) == 2 * 3 * 2 * 2
    assert len({j.key for j in jobs}) == len(jobs)
    with pytest.raises(UnknownNameError):
        Job.of(TINY, 1, strategy="teleport")
    with pytest.raises(ParameterError, match="eval_every"):
        Job.of(TINY, 1, eval_every=0)
    with pytest.raises(ParameterError, match="alpha"):
        Job.of(TINY, 1, alpha=-0.1)
    with pytest.raises(ParameterError, match="not both"):
        Executor(scheduler="tcp://127.0.0.1:1", dask_local=2)
    for address in ("nosuch", "tcp://host", "tcp://host:0", "tcp://host:70000",
                    "http://host:8786", "tcp://:8786"):
        with pytest.raises(ParameterError, match="tcp://HOST:PORT"):
            Executor(scheduler=address)
    for address in ("tcp://127.0.0.1:8786", "127.0.0.1:8786", "tls://[::1]:8786"):
        assert Executor(scheduler=address).kind == f"dask {address}"
    with pytest.raises(ParameterError, match="at least one"):
        job_grid(maps=[TINY], seeds=[], strategies=["frontier"])


def test_a_runs_first_requests_are_a_shorter_run() -> None:
    """What lets the table read its alpha = 0 rows off the figure's longer runs."""
    world = load_world(TINY)
    for strategy in ("frontier", "shortest-path"):
        short = simulate(world, SimulationSettings(strategy=strategy, requests=60, seed=4,
                                                   eval_every=30, panel_size=3)).rows
        long = simulate(world, SimulationSettings(strategy=strategy, requests=150, seed=4,
                                                  eval_every=30, panel_size=3)).rows
        pd.testing.assert_frame_equal(short, long.iloc[:60].reset_index(drop=True))


# --- the store ----------------------------------------------------------------------------


def test_store_ignores_and_cleans_partial_files(tmp_path: Path) -> None:
    job = Job.of(TINY, 1, strategy="shortest-path", requests=20, eval_every=10)
    store = ResultStore(tmp_path)
    store.jobs_dir.mkdir(parents=True)
    dead = store.jobs_dir / f".{job.key}.parquet.999999999.tmp"  # no such pid
    dead.write_bytes(b"half a parquet file")
    assert not store.done(job)
    result = run_sweep([job], tmp_path, executor=Executor(workers=1), progress=False)
    assert not dead.exists()
    assert result.ran == 1 and store.done(job)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["jobs"][job.key]["seed"] == 1
    again = run_sweep([job], tmp_path, executor=Executor(workers=1), progress=False)
    assert again.ran == 0 and again.skipped == 1
    pd.testing.assert_frame_equal(result.points, again.points)
    history = store.history()
    assert len(history) == 1 and history[0]["ran"] == 1  # nothing to run: no entry


def test_failed_job_is_reported_and_the_others_kept(tmp_path: Path) -> None:
    good = Job.of(TINY, 1, requests=10, eval_every=5)
    bad = Job.of("random:n=3,k=2,seed=1", seed=1, requests=10, eval_every=5)
    with pytest.raises(DroneRangeError, match=r"1 of 2 jobs failed.*rerun"):
        run_sweep([good, bad], tmp_path, executor=Executor(workers=1), progress=False)
    assert ResultStore(tmp_path).done(good) and not ResultStore(tmp_path).done(bad)


def test_estimate_scales_a_measured_sample() -> None:
    jobs = job_grid(maps=[TINY, "grid:n=5,seed=4"], seeds=[1, 2],
                    strategies=["shortest-path"], requests=60, eval_every=20, panel_size=2)
    est = estimate(jobs, workers=2, sample_requests=20)
    assert len(est.sample) == 1  # one family (grid n=5), one strategy, one belief
    assert est.total_requests == 4 * 60
    per_request = est.sample["ms_per_request"].iloc[0] / 1e3
    assert est.core_seconds == pytest.approx(per_request * 240)
    assert est.wall_seconds == pytest.approx(est.core_seconds / 2)


# --- profiles -----------------------------------------------------------------------------


def test_profiles_and_map_sets() -> None:
    specs, _ = map_set("synthetic")
    assert len(specs) == 20 and specs[0] == "random:seed=1" and specs[-1] == "grid:n=15,seed=10"
    paper, note = map_set("paper")
    assert paper[:20] == specs and "random graphs" in note
    assert first_of_each_kind(specs, 2) == ["random:seed=1", "random:seed=2",
                                            "grid:n=15,seed=1", "grid:n=15,seed=2"]
    quick = make_plan("quick")
    assert len(quick.maps) == 6 and len(quick.seeds) == 4
    assert quick.can_reuse_figure and quick.figure_requests == 5000
    full = make_plan("paper")
    assert len(full.seeds) == 20 and full.maps[:20] == tuple(specs)
    plan = make_plan("smoke", seeds="3-4", alphas="0,0.25", beliefs="paper,residual")
    assert plan.seeds == (3, 4) and plan.alphas == (0.0, 0.25)
    assert set(PROFILES) == {"smoke", "quick", "paper"}
    # the table's alpha 0 jobs are the figure's own jobs when reused
    fig = {j.key for j in plan.figure_jobs()}
    reused = [j for j in plan.table_jobs(reuse_figure=True) if j.settings.alpha == 0.0]
    assert reused and all(j.key in fig for j in reused)
    fresh = [j for j in plan.table_jobs(reuse_figure=False) if j.settings.alpha == 0.0]
    assert all(j.settings.requests == plan.table_requests for j in fresh)
    assert parse_seeds("4") == (1, 2, 3, 4)
    with pytest.raises(ParameterError, match=r"^seeds 'x'"):
        parse_seeds("x")
    with pytest.raises(ParameterError, match=r"^maps 'nowhere'"):
        map_set("nowhere")


# --- the table's text -----------------------------------------------------------------------


def test_markdown_table_puts_the_paper_beside_ours_and_flags_its_bad_rows() -> None:
    rows = []
    for strategy in ("shortest-path", "frontier"):
        for alpha in (0.0, 0.1):
            for seed in (1, 2):
                rows.append({"belief": "paper", "strategy": strategy, "alpha": alpha,
                             "map": TINY, "seed": seed, "requests_done": 10,
                             "accepted": 5 + seed, "delivered": 4, "recall": 0.8,
                             "precision": 0.9})
    values = table_values(pd.DataFrame(rows), 10)
    text = markdown_table(values, requests=10)
    assert "| 0% |" in text and "| 10% |" in text
    # acceptance 0.6 and 0.7 -> mean 0.65; the bootstrap means of two runs are 0.6, 0.65
    # and 0.7 (1/4, 1/2, 1/4), so the 2.5% and 97.5% percentiles are the two values.
    assert "0.650 [0.600, 0.700]" in text
    assert f"{PAPER_TABLE['shortest-path'][0.0][0]:.3f}" in text  # 0.534
    assert "0.458 [" in text and "0.965 [" in text
    assert "| ShortestPath 10% | 0.645 | 0.752 | 0.458 | 0.485 |" in text  # 0.645 x 0.752
    assert "| Frontier 10% | 0.965 | 0.588 | 0.487 | 0.567 | 0.828 |" in text  # 0.487 / 0.588
    with pytest.raises(ParameterError, match="eval-every"):
        table_values(pd.DataFrame(rows), 7)


def test_sweep_checks_physics_and_drone_before_any_job(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from dronerange.cli import main

    for extra, message in ((["--physics", "nosuch"], "unknown energy model 'nosuch'"),
                           (["--drone", "nosuch"], "unknown drone 'nosuch'"),
                           (["--physics", str(tmp_path / "missing.json")], "missing.json")):
        out = tmp_path / "study"
        with pytest.raises(SystemExit) as exit_info:
            main(["reproduce", "sweep", "--maps", TINY, "--out", str(out), "--seeds", "1",
                  "--requests", "10", "--eval-every", "5", "--no-progress", *extra])
        err = capsys.readouterr().err
        assert exit_info.value.code == 2 and not out.exists(), err
        assert err.startswith("error: ") and message in err and len(err.splitlines()) == 1


@pytest.mark.parametrize("command", ["figure", "table", "report", "curves"])
@pytest.mark.parametrize("bad", [["--strategy", "nosuch"], ["--belief", "nosuch"],
                                 ["--phi", "2"], ["--workers", "0"]])
def test_reproduce_bad_settings_are_the_only_line_and_write_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str,
        bad: list[str]) -> None:
    from dronerange.cli import main

    out = tmp_path / "results"
    with pytest.raises(SystemExit) as exit_info:
        main(["reproduce", command, "--profile", "smoke", "--out", str(out), "--no-progress",
              *bad])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and not out.exists(), err
    assert err.startswith("error: ") and len(err.splitlines()) == 1, err


@pytest.mark.parametrize(("command", "bad", "message"), [
    ("figure", ["--requests", "0"], "--requests/--figure-requests must be >= 1, got 0"),
    ("table", ["--requests", "0"], "--requests/--table-requests must be >= 1, got 0"),
    ("report", ["--figure-requests", "0"], "--figure-requests must be >= 1, got 0"),
    ("figure", ["--eval-every", "0"], "--eval-every must be >= 1, got 0"),
    ("curves", ["--panel-size", "0"], "--panel-size must be >= 1, got 0"),
    ("figure", ["--maps-per-kind", "0"], "--maps-per-kind must be >= 1, got 0"),
    ("curves", ["--early", "0:-1"], "--early '0:-1': give EVERY:UNTIL"),
    ("curves", ["--early", "50:10"], "--early '50:10': give EVERY:UNTIL"),
])
def test_zero_is_a_value_not_the_profiles_default(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str, bad: list[str],
        message: str) -> None:
    from dronerange.cli import main

    out = tmp_path / "results"
    with pytest.raises(SystemExit) as exit_info:
        main(["reproduce", command, "--profile", "smoke", "--out", str(out), "--no-progress",
              *bad])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and not out.exists(), err
    assert message in err and len(err.splitlines()) == 1, err


@pytest.mark.parametrize("command", ["figure", "table", "report", "curves"])
@pytest.mark.parametrize("bad", ["0", "-5", "nan", "inf"])
def test_reproduce_refuses_a_bad_budget(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                        command: str, bad: str) -> None:
    from dronerange.cli import main

    out = tmp_path / "results"
    with pytest.raises(SystemExit) as exit_info:
        main(["reproduce", command, "--profile", "smoke", "--out", str(out), "--no-progress",
              "--budget-j", bad])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and not out.exists(), err
    assert "--budget-j" in err and len(err.splitlines()) == 1, err


def test_a_physical_budget_reaches_every_job_of_a_plan() -> None:
    calibrated = make_plan("smoke")
    battery = make_plan("smoke", budget_j=30000.0)
    assert "calibrated" in calibrated.describe() and "30000 J" in battery.describe()
    jobs = battery.figure_jobs() + battery.early_jobs() + battery.table_jobs(reuse_figure=False)
    assert jobs and all("budget_j=30000.0" in job.map_spec for job in jobs)
    assert not any("budget_j" in job.map_spec for job in calibrated.figure_jobs())
    world = load_world(battery.maps[0])
    assert world.budget_j == 30000.0
    assert load_world(calibrated.maps[0]).budget_j != 30000.0


def test_reproduce_figure_with_a_budget_records_it(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    from dronerange.cli import main

    out = tmp_path / "results"
    main(["reproduce", "figure", "--profile", "smoke", "--out", str(out), "--no-progress",
          "--workers", "1", "--seeds", "1", "--requests", "20", "--eval-every", "10",
          "--budget-j", "25000"])
    points = pd.read_parquet(out / "figure_points.parquet")
    assert set(points["budget_j"]) == {25000.0}
    assert points["map"].str.contains("budget_j=25000.0").all()
    assert "budget 25000 J on every map" in capsys.readouterr().err


# --- the smoke profile end to end -------------------------------------------------------------


def test_smoke_profile_end_to_end(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from dronerange.cli import app

    runner = CliRunner()
    out = tmp_path / "smoke"
    result = runner.invoke(app, ["reproduce", "report", "--profile", "smoke", "--belief",
                                 "paper", "--out", str(out), "--report",
                                 str(tmp_path / "REPORT.md"), "--assets",
                                 str(tmp_path / "assets"), "--workers", "2", "--no-progress"])
    assert result.exit_code == 0, result.output
    report = (tmp_path / "REPORT.md").read_text()
    assert "![figure](assets/figure.png)" in report
    assert "Profile **smoke**" in report and "panel of 4 configurations" in report
    assert (tmp_path / "assets" / "figure.png").stat().st_size > 10_000
    plan = make_plan("smoke", beliefs="paper")
    store = ResultStore(out)
    n_jobs = len({j.key for j in plan.figure_jobs() + plan.table_jobs(reuse_figure=True)})
    assert len(list(store.jobs_dir.glob("*.parquet"))) == n_jobs
    figure = pd.read_parquet(out / "figure_points.parquet")
    runs = len(plan.maps) * len(plan.seeds)
    assert len(figure) == runs * 4 * (plan.figure_requests // plan.eval_every)
    assert figure[["recall", "precision", "edge_coverage"]].notna().all().all()

    # The figure and table commands reuse every finished job.
    fig = runner.invoke(app, ["reproduce", "figure", "--profile", "smoke", "--belief", "paper",
                              "--out", str(out), "--no-progress"])
    assert fig.exit_code == 0, fig.output
    assert "0 jobs run" in fig.output and (out / "figure_curves.csv").exists()
    tab = runner.invoke(app, ["reproduce", "table", "--profile", "smoke", "--belief", "paper",
                              "--out", str(out), "--no-progress"])
    assert tab.exit_code == 0, tab.output
    assert "0 jobs run" in tab.output and "50%" in tab.output
    reused = pd.read_csv(out / "table.csv")

    # A table of fresh 100-request runs equals the one read off the 200-request figure runs.
    fresh_dir = tmp_path / "fresh"
    tab2 = runner.invoke(app, ["reproduce", "table", "--profile", "smoke", "--belief", "paper",
                               "--out", str(fresh_dir), "--no-progress", "--alphas", "0",
                               "--workers", "1"])
    assert tab2.exit_code == 0, tab2.output
    fresh = pd.read_csv(fresh_dir / "table.csv")
    assert (pd.read_parquet(fresh_dir / "table_points.parquet")["requests"] == 100).all()
    cols = ["strategy", "acceptance_rate", "success_rate", "delivery_rate", "recall",
            "precision", "acceptance_rate_ci"]
    pd.testing.assert_frame_equal(
        reused[reused["alpha"] == 0.0][cols].reset_index(drop=True),
        fresh[cols].reset_index(drop=True))

    # Without --report-path everything goes under --out, in every format asked for, and the
    # command prints every file it wrote; nothing lands in the current folder.
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    again = runner.invoke(app, ["reproduce", "report", "--profile", "smoke", "--belief",
                                "paper", "--out", str(out), "--no-progress",
                                "--figure-format", "png,svg,pdf", "--early", "10:50"])
    assert again.exit_code == 0, again.output
    assert list(cwd.iterdir()) == []
    written = [Path(line.removeprefix("wrote ")) for line in again.output.splitlines()
               if line.startswith("wrote ")]
    assert written[-1] == out / "REPORT.md" and all(p.is_file() for p in written)
    for fmt in ("png", "svg", "pdf"):
        assert out / "figures" / f"figure.{fmt}" in written
        assert out / f"figure.{fmt}" in written
    assert {out / "table.md", out / "table.csv", out / "figure_points.parquet"} <= set(written)
    assert "![figure](figures/figure.png)" in (out / "REPORT.md").read_text()
    # The readers' figure: one row per map family (random, grid), early evaluations.
    assert out / "figures" / "curves.pdf" in written
    assert "per map family](figures/curves.png)" in (out / "REPORT.md").read_text()
    assert (out / "figures" / "figure.pdf").read_bytes().startswith(b"%PDF")
    assert b"<svg" in (out / "figures" / "figure.svg").read_bytes()[:2000]
    bad = runner.invoke(app, ["reproduce", "report", "--profile", "smoke", "--out", str(out),
                              "--no-progress", "--figure-format", "gif"])
    assert bad.exit_code != 0 and "png, svg, pdf" in str(bad.exception or bad.output)


def test_cli_errors_are_one_line(tmp_path: Path) -> None:
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "dronerange.cli", "reproduce", "figure", "--profile", "smoke",
           "--seeds", "zero", "--out", str(tmp_path)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith("error: --seeds 'zero'")
    with pytest.raises(ParameterError, match="unknown profile 'huge'"):
        make_plan("huge")


def test_report_claims_pair_runs_by_map_and_seed_clustered_by_map() -> None:
    from dronerange.experiments.report._claims import figure_claims, table_claims

    rows = []
    # precision differences: map 1 seeds 0.10, 0.08; map 2 seeds 0.09, 0.07 (mean 0.085)
    cases = {("grid:n=7,seed=1", 1): (0.90, 0.80), ("grid:n=7,seed=1", 2): (0.92, 0.84),
             ("grid:n=7,seed=2", 1): (0.94, 0.85), ("grid:n=7,seed=2", 2): (0.93, 0.86)}
    for (spec, seed), (fp, sp) in cases.items():
        for strategy, precision in (("frontier", fp), ("shortest-path", sp)):
            rows.append({"map": spec, "seed": seed, "strategy": strategy, "belief": "paper",
                         "precision": precision, "recall": 0.9, "edge_coverage": 0.5})
    claims = {c.key: c for c in figure_claims(pd.DataFrame(rows), "paper")}
    # equal seeds a map: the t interval over the map means 0.09, 0.08 on 1 degree of freedom
    half = 12.706204736174698 * (0.01 / math.sqrt(2)) / math.sqrt(2)
    prec = claims["frontier-precision"]
    assert prec.holds("grid") and prec.holds("pooled")  # one family: pooled = the family
    assert prec.verdicts["pooled"].text == f"+0.085 ± {half:.3f}"
    assert not claims["frontier-edge_coverage"].holds("pooled")  # equal: not above
    # equal recall everywhere: se 0, within +-0.02 holds
    assert claims["frontier-recall"].holds("pooled")

    per_run = []
    for spec in ("grid:n=7,seed=1", "grid:n=7,seed=2"):
        for seed in (1, 2, 3):
            for alpha, acc in ((0.0, 0.5), (0.5, 0.7)):
                per_run.append({"map": spec, "seed": seed, "strategy": "shortest-path",
                                "belief": "paper", "alpha": alpha, "requests_done": 10,
                                "accepted": int(10 * acc) + (seed == 3), "delivered": 4,
                                "recall": 0.8, "precision": 0.9})
    frame = with_rates(pd.DataFrame(per_run))
    trend = {c.claim.split(": ")[1]: c for c in table_claims(frame, "paper")}
    assert trend["acceptance rises with alpha, every step"].holds("pooled")
    assert trend["success falls with alpha, every step"].holds("pooled")  # 4/5 -> 4/7
    assert not trend["precision rises with alpha, every step"].holds("pooled")  # flat
