"""reproduce explorers: paired cells, intervals and fronts by hand, the template, the engine."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from dronerange.experiments import explorers as ex
from dronerange.experiments import explorers_md as md
from dronerange.experiments.stats import cluster_t

TINY = ex.ExplorerProfile("tiny", ("random:n=20,k=4,seed=1",), ("grid:n=4,seed=1",), (),
                          (1, 2), (0.0,), 20, "tests")


def needs_city(spec: str) -> str:
    """``spec`` if its data file is at hand; skip the test with the reason otherwise."""
    from dronerange import osm

    try:
        folder = osm.resolve_data_dir()
    except osm.MapDataError:
        pytest.skip("shared data folder ../shared/data is absent (city maps need "
                    "../shared/data/osm; set DRONERANGE_DATA_DIR to run this)")
    if spec not in osm.city_specs(folder):
        pytest.skip(f"{folder}/osm holds no extract for {spec}")
    return spec


def synthetic_final(effects: dict[str, tuple[float, float]], *, seed: int = 0) -> pd.DataFrame:
    """Final rows: 3 families x 2 maps x 2 seeds; a cell adds (success, recall) to a base."""
    rng = np.random.default_rng(seed)
    rows = []
    for fam, kind in (("random", "random"), ("grid", "grid"), ("city", "city")):
        for m in (1, 2):
            for s in (1, 2):
                base = rng.uniform(0.5, 0.9, size=len(ex.METRICS))
                for cell, (d_success, d_recall) in effects.items():
                    values = dict(zip(ex.METRICS, base, strict=True))
                    values["success_rate"] += d_success + 0.01 * rng.standard_normal()
                    values["recall"] += d_recall + 0.01 * rng.standard_normal()
                    rows.append({"cell": cell, "alpha": 0.0, "family": fam,
                                 "map": f"{kind}:seed={m}", "seed": s, **values})
    return pd.DataFrame(rows)


def test_paired_difference_is_cluster_robust_by_family_and_pooled_equally() -> None:
    final = synthetic_final({"shortest-path": (0.0, 0.0), "frontier": (-0.1, 0.02)})
    found = ex.paired(final, "frontier", "shortest-path", "recall", 0.0)
    means = []
    for fam in ex.FAMILIES:  # by hand: the run-by-run differences, maps as clusters
        a = final[(final["family"] == fam) & (final["cell"] == "frontier")]
        b = final[(final["family"] == fam) & (final["cell"] == "shortest-path")]
        diff = a["recall"].to_numpy() - b["recall"].to_numpy()
        e = cluster_t(diff, a["map"].to_numpy())
        assert found[fam].mean == pytest.approx(e.mean) and found[fam].se == pytest.approx(e.se)
        assert found[fam].runs == 4 and found[fam].maps == 2
        means.append(e.mean)
    assert found["pooled"].mean == pytest.approx(np.mean(means))  # families weighted equally
    assert found["pooled"].mean == pytest.approx(0.02, abs=0.02)


def test_optimal_is_paired_at_alpha_zero_whatever_the_alpha() -> None:
    final = synthetic_final({"shortest-path": (0.0, 0.0), "optimal": (0.2, 0.0)})
    at_03 = final[final["cell"] == "shortest-path"].assign(alpha=0.3)
    final = pd.concat([final, at_03], ignore_index=True)
    a = ex.paired(final, "optimal", "shortest-path", "success_rate", 0.3)["pooled"]
    b = ex.paired(final, "optimal", "shortest-path", "success_rate", 0.0)["pooled"]
    assert a.runs == b.runs == 12 and a.mean == pytest.approx(b.mean)


def test_pareto_front_by_hand() -> None:
    """b dominates a; c trades success for recall; optimal is left out; ties keep both."""
    summary = pd.DataFrame([
        {"family": "pooled", "alpha": 0.0, "cell": c, "success_rate": s, "recall": r}
        for c, s, r in (("a", 0.80, 0.80), ("b", 0.90, 0.85), ("c", 0.70, 0.95),
                        ("d", 0.90, 0.85), ("optimal", 1.0, 1.0))])
    assert ex.pareto_front(summary, 0.0) == ["c", "b", "d"]
    assert ex.pareto_front(summary, 0.0, "grid") == []


def test_every_number_of_the_prose_is_in_its_tables() -> None:
    cells = {label: (0.0, 0.0) for label, _, _ in ex.CELLS}
    cells.update({"frontier": (-0.08, 0.01), "frontier (gp)": (-0.05, 0.04),
                  "safe-gp (gp)": (-0.02, 0.035)})
    final = synthetic_final(cells, seed=3)
    summary, diffs = ex.levels(final), ex.differences(final)
    text = md.render(summary, diffs, TINY, figure="f.png", command="cmd", maps=["m"])
    assert text.startswith(md.TITLE) and "$" not in text
    prose = text[text.index("### Belief and rule"):text.index("| difference |")]
    tables = "\n".join(line for line in text.splitlines() if line.startswith("|"))
    numbers = re.findall(r"[+-]\d\.\d+(?: ± (?:< )?\d\.\d+)?", prose)
    assert len(numbers) >= 2 * len(ex.CONTRASTS)  # success and recall of every contrast
    for number in numbers:
        assert number in tables, number
    # the belief's effect on Frontier's recall, pooled, is the mean of the families' means
    row = diffs[(diffs["what"] == ex.CONTRASTS[0][0]) & (diffs["family"] == "pooled")].iloc[0]
    assert row["recall"] == pytest.approx(0.04, abs=0.02)
    for fam in ("random", "grid", "city", "pooled"):
        assert f"| {fam} | frontier (gp) | 0 | 4 |" in text or fam == "pooled"
    assert "| pooled | frontier (gp) | 0 | 12 |" in text


def test_jobs_pair_every_cell_on_the_same_runs() -> None:
    jobs = ex.explorer_jobs(["grid:n=4,seed=1", "random:n=20,k=4,seed=1"], [1, 2], [0.0, 0.3],
                            20)
    runs = {}
    for job in jobs:
        s = job.settings
        runs.setdefault((s.strategy, s.belief, s.alpha), set()).add((job.map_spec, job.seed))
    assert len(runs) == 2 * (len(ex.CELLS) - 1) + 1  # optimal at alpha 0 only
    assert all(r == next(iter(runs.values())) for r in runs.values())
    assert ("frontier", "gp", 0.3) in runs and ("optimal", "paper", 0.3) not in runs


def test_every_cell_meets_the_same_requests(tmp_path: Path) -> None:
    """Through the engine with every row kept: destination and configuration of request i
    are those of every other cell on the same map and seed."""
    from dronerange.experiments.sweep import ResultStore, run_sweep

    jobs = ex.explorer_jobs(["grid:n=4,seed=1"], [1, 2], [0.0], 15)
    run_sweep(jobs, tmp_path, keep_rows=True, progress=False)
    store = ResultStore(tmp_path)
    columns = ["request", "destination", "payload_kg", "wind_speed", "wind_direction_deg"]
    by_seed: dict[int, list[pd.DataFrame]] = {}
    for job in jobs:
        rows = pd.read_parquet(store.rows_dir / f"{job.key}.parquet")
        by_seed.setdefault(job.seed, []).append(rows[columns].reset_index(drop=True))
    for frames in by_seed.values():
        assert len(frames) == len(ex.CELLS)
        for frame in frames[1:]:
            pd.testing.assert_frame_equal(frame, frames[0])
    assert not by_seed[1][0].equals(by_seed[2][0])  # another seed, other requests


def test_the_study_resumes_without_recomputing(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    from dronerange.experiments.sweep import Job

    final, wall = ex.run_explorers(TINY, tmp_path)
    assert len(final) == 2 * 2 * len(ex.CELLS) and wall > 0
    assert set(final["family"]) == {"random", "grid"}

    def never(self: Job, keep_rows: bool = False) -> None:
        raise AssertionError("recomputed a stored job")

    monkeypatch.setattr(Job, "run", never)
    again, wall_again = ex.run_explorers(TINY, tmp_path)
    pd.testing.assert_frame_equal(again.drop(columns=["run_time_s", "cpu_time_s"]),
                                  final.drop(columns=["run_time_s", "cpu_time_s"]))
    assert wall_again == wall  # nothing ran, nothing added


def test_a_city_joins_as_its_own_family(tmp_path: Path) -> None:
    city = needs_city("city:astana")
    final, _ = ex.run_explorers(TINY, tmp_path, maps=["grid:n=4,seed=1", city])
    assert set(final["family"]) == {"grid", "city"}
    summary = ex.levels(final)
    assert set(summary["family"]) == {"grid", "city", "pooled"}


def test_the_profiles_keep_twenty_runs_a_cell_in_full() -> None:
    assert ex.PROFILES["full"].runs_per_cell() >= 20
    assert ex.PROFILES["full"].maps(["city:berlin"])[-1] == "city:berlin"
    assert not any(m.startswith("city") for m in ex.PROFILES["full"].maps([]))
    with pytest.raises(ex.ParameterError, match="unknown explorers profile 'huge'"):
        ex.explorer_profile("huge")


@pytest.mark.parametrize(("args", "message"), [
    (("--profile", "huge"), "unknown explorers profile 'huge'"),
    (("--maps", ";"), "--maps ';': give map specs"),
    (("--workers", "0"), "workers must be >= 1"),
])
def test_reproduce_explorers_refuses_bad_options_in_one_line(
        args: tuple[str, ...], message: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    from dronerange.cli import main

    out = tmp_path / "never"
    monkeypatch.setattr(sys, "argv", ["dronerange", "reproduce", "explorers", *args,
                                      "--out", str(out)])
    with pytest.raises(SystemExit) as exc:
        main()
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.startswith("error: ") and message in err
    assert err.count("\n") == 1


def test_reproduce_explorers_checks_out_before_any_run(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    from dronerange.cli import main

    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError("ran the comparison before checking --out")

    monkeypatch.setattr(ex, "run_explorers", never)
    blocker = tmp_path / "afile"
    blocker.write_text("in the way")
    monkeypatch.setattr(sys, "argv", ["dronerange", "reproduce", "explorers",
                                      "--out", str(blocker)])
    with pytest.raises(SystemExit) as exc:
        main()
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.startswith("error: --out") and "is a file" in err
    assert err.count("\n") == 1 and blocker.read_text() == "in the way"
