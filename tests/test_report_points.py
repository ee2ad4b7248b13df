"""The report from a committed points file: schema, claims, prose numbers, the CLI.

``tests/fixtures/report_points.parquet`` was written by ``dronerange reproduce report
--profile smoke --maps 'random:n=40,k=4,seed=1;random:n=40,k=4,seed=2;grid:n=7,seed=1;
grid:n=7,seed=2;city:astana;city:dubai' --seeds 2 --figure-requests 300 --table-requests 150
--eval-every 50 --panel-size 4 --alpha 0,0.1,0.2,0.3 --belief paper,residual --table-belief
paper --early 10:100`` (264 jobs, about 90 s on 2 shared cores): three map families, both
beliefs, dense early evaluations.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from dronerange.errors import ParameterError
from dronerange.experiments.report import POINTS_COLUMNS, read_points, report_from_points
from dronerange.experiments.report._claims import (
    CLOSE,
    FULL,
    LEVEL,
    LITTLE,
    SIMILAR,
    THRESHOLDS,
    all_claims,
    first_reach,
    paper_trends,
    table_claims,
)
from dronerange.experiments.report._points import (
    merge_points,
    plan_from_metadata,
    plan_metadata,
    report_points,
    write_points,
)

FIXTURE = Path(__file__).parent / "fixtures" / "report_points.parquet"


@pytest.fixture(scope="module")
def rendered(tmp_path_factory: pytest.TempPathFactory) -> tuple[str, list[Path]]:
    frame, meta = read_points(FIXTURE)
    out = tmp_path_factory.mktemp("report")
    written = report_from_points(frame, meta, report_path=out / "REPORT.md",
                                 assets=out / "figures")
    return (out / "REPORT.md").read_text(), written


def test_the_fixture_follows_the_schema() -> None:
    frame, meta = read_points(FIXTURE)
    assert list(frame.columns) == list(POINTS_COLUMNS)
    assert set(frame["family"]) == {"random", "grid", "city"}
    assert not frame.duplicated(["map", "seed", "strategy", "belief", "alpha", "requests"]).any()
    plan = plan_from_metadata(meta["plan"])
    assert plan_metadata(plan) == meta["plan"]  # round trip
    # every run is one curve: cumulative counts never fall, acceptance within requests
    for _, run in frame.groupby(["map", "seed", "strategy", "belief", "alpha"]):
        run = run.sort_values("requests")
        assert (np.diff(run["accepted"]) >= 0).all() and (np.diff(run["delivered"]) >= 0).all()
        assert (run["delivered"] <= run["accepted"]).all()
        assert (run["accepted"] <= run["requests"]).all()


def test_report_points_keeps_a_shared_point_once() -> None:
    base = {"map": "grid:n=7,seed=1", "seed": 1, "strategy": "frontier", "belief": "paper",
            "alpha": 0.0, "recall": 0.9, "precision": 0.95, "edge_coverage": 0.5,
            "accepted": 5, "delivered": 4, "job": "a"}
    long_run = pd.DataFrame([{**base, "requests": 200, "requests_done": d} for d in (100, 200)])
    early = pd.DataFrame([{**base, "requests": 100, "requests_done": d, "job": "b"}
                          for d in (50, 100)])
    points = report_points(long_run, early)
    assert list(points["requests"]) == [50, 100, 200] and set(points["family"]) == {"grid"}
    assert list(points.columns) == list(POINTS_COLUMNS)


def test_bad_points_files_say_what_to_fix(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="no such file"):
        read_points(tmp_path / "none.parquet")
    (tmp_path / "text.parquet").write_text("not parquet")
    with pytest.raises(ParameterError, match="not a readable Parquet"):
        read_points(tmp_path / "text.parquet")
    frame, meta = read_points(FIXTURE)
    write_points(frame.drop(columns=["recall"]), tmp_path / "cut.parquet", meta)
    with pytest.raises(ParameterError, match="lacks the columns recall"):
        read_points(tmp_path / "cut.parquet")
    write_points(frame, tmp_path / "noplan.parquet", {})
    with pytest.raises(ParameterError, match="no plan"):
        read_points(tmp_path / "noplan.parquet")
    write_points(pd.concat([frame, frame.iloc[:1]]), tmp_path / "dup.parquet", meta)
    with pytest.raises(ParameterError, match="two rows"):
        read_points(tmp_path / "dup.parquet")


def _tables_and_prose(text: str) -> tuple[list[str], list[str]]:
    tables, prose = [], []
    for line in text.splitlines():
        (tables if line.startswith("|") else prose).append(line)
    return tables, prose


def _numbers(line: str) -> list[str]:
    return re.findall(r"(?<![\w.])[+-]?\d+\.\d+", line)


def test_every_number_in_the_prose_is_in_a_table(rendered: tuple[str, list[Path]]) -> None:
    """Each decimal of the prose appears, to its printed digits, in one of the tables.

    The inputs (phi, beta, the decision constants of the tests) are not results and may
    stand alone; the header's command line quotes the options as typed.
    """
    text, _ = rendered
    tables, prose = _tables_and_prose(text)
    _, meta = read_points(FIXTURE)
    plan = plan_from_metadata(meta["plan"])
    inputs = {plan.phi, plan.beta, LEVEL, SIMILAR, CLOSE, FULL, LITTLE, *THRESHOLDS}
    table_values = [float(n) for line in tables for n in _numbers(line)]
    checked = 0
    for line in prose:
        if line.startswith("Generated by"):
            continue
        for number in _numbers(line):
            value = float(number)
            digits = len(number.split(".")[1])
            if abs(value) in inputs:
                continue
            assert any(round(abs(v), digits) == round(abs(value), digits) for v in
                       table_values), f"{number} in the prose is in no table: {line[:120]}"
            checked += 1
    assert checked >= 10  # the levels and the reasons quote numbers


def test_the_report_has_every_part(rendered: tuple[str, list[Path]]) -> None:
    text, written = rendered
    for part in ("## The paper's claims, per map family", "random maps | grid maps | city maps",
                 "pooled (families weighted equally)", "after Holm", "every step",
                 "Frontier reaches recall 0.8 in fewer requests than ShortestPath",
                 "Optimal reaches 100% edge coverage", "Random's recall is low",
                 "Frontier succeeds less often than ShortestPath at alpha 0",
                 "Frontier delivers more than ShortestPath at alpha 0",
                 "The same trend tests on the paper's own Table I",
                 "## What the `residual` belief changes", "## Belief diagnostic",
                 "differences.png", "curves.png"):
        assert part in text, part
    assert "± 0.000 " not in text and "± 0.000)" not in text and "± 0.000 |" not in text
    assert {p.name for p in written} >= {"REPORT.md", "figure.png", "curves.png",
                                        "differences.png"}


def test_paper_table_trends_say_what_the_paper_own_numbers_say() -> None:
    verdicts = {claim: ok for claim, _, ok, _ in paper_trends()}
    assert not verdicts["ShortestPath: recall falls slightly with alpha, every step"]  # 0.849
    assert not verdicts["Frontier: acceptance rises with alpha, every step"]  # 0.965 > 0.903
    assert verdicts["ShortestPath: success falls with alpha, every step"]
    assert verdicts["Frontier: delivery rises with alpha, only a little"]  # +0.015


def test_first_reach_interpolates_and_misses() -> None:
    c = pd.DataFrame({"requests_done": [10, 20, 30, 40], "edge_coverage": [0.1, 0.5, 0.5, 0.9]})
    assert first_reach(c, "edge_coverage", 0.7) == pytest.approx(35.0)
    assert first_reach(c, "edge_coverage", 0.5) == 20.0
    assert np.isnan(first_reach(c, "edge_coverage", 0.95))


def _table_rows(steps: dict[float, list[float]]) -> pd.DataFrame:
    """Two maps x three seeds per family; acceptance per alpha = base + step + noise."""
    rows = []
    rng = np.random.default_rng(1)
    for fam in ("random", "grid"):
        for m in range(2):
            for seed in range(3):
                base = rng.random() * 0.1
                for strategy in ("shortest-path", "frontier"):
                    for alpha, (level, spread) in steps.items():
                        acc = base + level + spread * rng.normal()
                        rows.append({"map": f"{fam}:seed={m}", "seed": seed,
                                     "strategy": strategy, "belief": "paper", "alpha": alpha,
                                     "acceptance_rate": acc, "success_rate": 0.9 - acc / 2,
                                     "delivery_rate": acc * (0.9 - acc / 2),
                                     "precision": 0.99, "recall": 0.9})
    return pd.DataFrame(rows)


def test_a_trend_needs_every_step() -> None:
    rising = _table_rows({0.0: (0.4, 1e-4), 0.1: (0.5, 1e-4), 0.2: (0.6, 1e-4)})
    claims = {c.key: c for c in table_claims(rising, "paper")}
    c = claims["alpha-acceptance_rate-shortest-path"]
    assert c.holds("random") and c.holds("grid") and c.holds("pooled")
    assert c.verdicts["pooled"].text == "2 of 2 steps"
    flat = _table_rows({0.0: (0.4, 1e-4), 0.1: (0.5, 1e-4), 0.2: (0.5, 1e-4)})
    c = {c.key: c for c in table_claims(flat, "paper")}["alpha-acceptance_rate-shortest-path"]
    assert not c.holds("pooled") and c.verdicts["pooled"].text.startswith("1 of 2")
    # flat precision: never "rises"; delivery rising by 0.1 is not "a little"
    assert not {c.key: c for c in table_claims(rising, "paper")}[
        "alpha-precision-shortest-path"].holds("pooled")


def test_the_correction_only_removes_verdicts(rendered: tuple[str, list[Path]]) -> None:
    frame, meta = read_points(FIXTURE)
    plan = plan_from_metadata(meta["plan"])
    sp = frame.rename(columns={"requests": "requests_done"})
    claims = all_claims(sp[sp["belief"] == "paper"], "paper",
                        figure_requests=plan.figure_requests, table_requests=plan.table_requests)
    for c in claims:
        for f, v in c.verdicts.items():
            if v.testable:
                assert c.adjusted[f] >= v.p - 1e-15
                assert not (c.holds(f, corrected=True) and not c.holds(f))


def test_reproduce_report_from_points_cli(tmp_path: Path) -> None:
    report = tmp_path / "R.md"
    cmd = [sys.executable, "-m", "dronerange.cli", "reproduce", "report", "--points",
           str(FIXTURE), "--report-path", str(report), "--assets", str(tmp_path / "fig"),
           "--include", str(tmp_path / "none.md")]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert report.exists() and "wrote" in proc.stdout and "points) in" in proc.stdout
    assert "--points" in report.read_text()  # the report names its data
    assert (tmp_path / "fig" / "differences.png").exists()
    bad = subprocess.run([*cmd[:6], str(tmp_path / "missing.parquet")], capture_output=True,
                         text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.strip().splitlines()[-1].startswith(
        "error: --points")  # one line (a note on the engine may come before it)
    assert "Traceback" not in bad.stderr


def test_delivery_that_does_not_move_is_not_a_rise() -> None:
    """All runs at 1.000 (liu-m100 in the sensitivity grid): no rise, so no "a little"."""
    rows = _table_rows({0.0: (0.4, 1e-4), 0.1: (0.5, 1e-4)})
    rows["delivery_rate"] = 1.0
    c = {c.key: c for c in table_claims(rows, "paper")}["alpha-delivery-shortest-path"]
    assert not c.holds("pooled") and not c.holds("random")
    rows["delivery_rate"] = 0.5 + rows["alpha"] * 0.2 + 1e-4 * np.random.default_rng(0).normal(
        size=len(rows))  # +0.02 from 0% to 10%
    c = {c.key: c for c in table_claims(rows, "paper")}["alpha-delivery-shortest-path"]
    assert c.holds("pooled")


def test_compute_counts_every_job_early_ones_too() -> None:
    from dronerange.experiments.report import _compute

    def jobs(names: list[str], requests: int) -> pd.DataFrame:
        return pd.DataFrame({"job": names, "requests": requests, "run_time_s": 1.0,
                             "cpu_time_s": 0.5})

    figure, table, early = jobs(["a", "b"], 5000), jobs(["b", "c"], 2000), jobs(["d"], 500)
    c = _compute(figure, table, early)
    assert c["jobs"] == 4 and c["requests"] == 5000 * 2 + 2000 + 500  # "b" once


def _split_by_belief(frame: pd.DataFrame, meta: dict) -> list[tuple[pd.DataFrame, dict]]:
    """The fixture as if each belief had been swept on its own (the table: paper only)."""
    plan = meta["plan"]
    parts = []
    for belief, table in (("paper", ["paper"]), ("residual", [])):
        rows = frame[frame["belief"] == belief].reset_index(drop=True)
        part_plan = {**plan, "beliefs": [belief], "table_beliefs": table}
        history = [{**e, "ran": 1} for e in meta.get("history") or []]
        compute = {"jobs": 3, "requests": 30, "core_s": 1.5, "cpu_s": 1.0}
        parts.append((rows, {**meta, "plan": part_plan, "history": history,
                             "compute": compute, "folder": f"out/{belief}",
                             "diagnostics": {belief: meta["diagnostics"][belief]}}))
    return parts


def test_merging_one_file_per_belief_makes_the_one_sweep_report(tmp_path: Path) -> None:
    frame, meta = read_points(FIXTURE)
    merged, merged_meta = merge_points(_split_by_belief(frame, meta))
    pd.testing.assert_frame_equal(merged, frame.sort_values(
        ["map", "seed", "strategy", "belief", "alpha", "requests"]).reset_index(drop=True))
    assert merged_meta["plan"] == meta["plan"]  # beliefs united in order, table paper only
    assert merged_meta["compute"] == {"jobs": 6, "requests": 60, "core_s": 3.0, "cpu_s": 2.0}
    assert merged_meta["diagnostics"] == meta["diagnostics"]
    assert [e["beliefs"] for e in merged_meta["history"]] == (
        ["paper"] * len(meta["history"]) + ["residual"] * len(meta["history"]))
    whole = report_from_points(frame, meta, report_path=tmp_path / "a" / "R.md",
                               assets=tmp_path / "a")[-1].read_text()
    joined = report_from_points(merged, merged_meta, report_path=tmp_path / "b" / "R.md",
                                assets=tmp_path / "b")[-1].read_text()
    def body(text: str) -> str:
        return text[text.index("## Experiment 1"):text.index("## Files")]

    assert body(joined) == body(whole)
    assert "`out/paper/jobs/`, `out/residual/jobs/`" in joined  # both sweeps' folders
    assert "| sweep finished (UTC) | beliefs |" in joined  # each sweep says what it ran
    assert "| sweep finished (UTC) | beliefs |" not in whole


def test_merging_refuses_other_plans_and_shared_rows() -> None:
    frame, meta = read_points(FIXTURE)
    paper, residual = _split_by_belief(frame, meta)
    other = (residual[0], {**residual[1], "plan": {**residual[1]["plan"], "seeds": [1]}})
    with pytest.raises(ParameterError, match=r"different plans \(seeds: 1, 2 in A, 1 in B\)"):
        merge_points([paper, other], names=["A", "B"])
    with pytest.raises(ParameterError, match="A and B both hold rows of belief paper"):
        merge_points([paper, paper], names=["A", "B"])


def test_merging_takes_the_sweeps_in_time_order_whatever_the_order_given() -> None:
    frame, meta = read_points(FIXTURE)
    paper, residual = _split_by_belief(frame, meta)
    late = [{**e, "finished_utc": "2099-01-01T00:00:00Z"} for e in residual[1]["history"]]
    residual = (residual[0], {**residual[1], "history": late,
                              "command": "dronerange reproduce report --belief residual"})
    one, one_meta = merge_points([paper, residual])
    two, two_meta = merge_points([residual, paper])
    pd.testing.assert_frame_equal(one, two)
    assert one_meta == two_meta and one_meta["plan"]["beliefs"] == ["paper", "residual"]
    assert one_meta["commands"][-1] == "dronerange reproduce report --belief residual"


def test_reproduce_report_merges_points_files_cli(tmp_path: Path) -> None:
    frame, meta = read_points(FIXTURE)
    paths = []
    for rows, part_meta in _split_by_belief(frame, meta):
        paths.append(write_points(rows, tmp_path / f"{part_meta['plan']['beliefs'][0]}.parquet",
                                  part_meta))
    cmd = [sys.executable, "-m", "dronerange.cli", "reproduce", "report",
           "--points", str(paths[0]), "--points", str(paths[1]),
           "--report-path", str(tmp_path / "R.md"), "--assets", str(tmp_path / "fig"),
           "--include", str(tmp_path / "none.md")]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    again, again_meta = read_points(tmp_path / "fig" / "points.parquet")
    assert sorted(set(again["belief"])) == ["paper", "residual"] and len(again) == len(frame)
    assert again_meta["plan"] == meta["plan"]
    text = (tmp_path / "R.md").read_text()
    assert "fig/points.parquet" in text
    assert "reproduce report --points fig/points.parquet`; its sweeps" in text
    mixed = [*cmd[:6], str(FIXTURE), "--points", str(paths[0]), *cmd[9:]]
    bad = subprocess.run(mixed, capture_output=True, text=True, timeout=300)
    last = bad.stderr.strip().splitlines()[-1]
    assert bad.returncode == 2 and last.startswith("error: --points: ")
    assert f"{FIXTURE} and {paths[0]} both hold rows of belief paper" in last
    assert "Traceback" not in bad.stderr


def test_the_summary_counts_every_pooled_claim_once() -> None:
    from dronerange.experiments.report._checks import summary_md

    frame, meta = read_points(FIXTURE)
    plan = plan_from_metadata(meta["plan"])
    sp = frame.rename(columns={"requests": "requests_done"})
    claims = {b: all_claims(sp[sp["belief"] == b], b, figure_requests=plan.figure_requests,
                            table_requests=plan.table_requests) for b in plan.beliefs}
    pooled = [c for cs in claims.values() for c in cs if "pooled" in c.verdicts]
    text = summary_md(claims)
    held, failed = map(int, re.search(r"(\d+) hold here and (\d+) do not", text).groups())
    untestable = re.search(r"\((\d+) cannot be tested at this size\)", text)
    left = int(untestable.group(1)) if untestable else 0
    assert held + failed + left == len(pooled)
    assert left == sum(not c.verdicts["pooled"].testable for c in pooled)
