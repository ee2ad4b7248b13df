"""reproduce explorers: the Pareto front and the intervals by hand, and a tiny end-to-end run."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pandas as pd
import pytest

from dronerange.experiments.explorers import (
    METRICS,
    pareto_front,
    pareto_summary,
    run_explorers,
    section,
)


def final_rows(points: dict[str, list[tuple[float, float]]]) -> pd.DataFrame:
    rows = []
    for rule, runs in points.items():
        for success, recall in runs:
            rows.append({"rule": rule, "alpha": 0.0, "success_rate": success, "recall": recall,
                         **{m: 0.5 for m in METRICS if m not in ("success_rate", "recall")}})
    return pd.DataFrame(rows)


def test_intervals_are_student_t_by_hand() -> None:
    summary = pareto_summary(final_rows({"a": [(0.8, 0.5), (0.9, 0.7), (1.0, 0.9)]}))
    row = summary.iloc[0]
    assert row["runs"] == 3 and row["success_rate"] == pytest.approx(0.9)
    # t(0.975, 2) = 4.302653; sd = 0.1; half-width = 4.302653 * 0.1 / sqrt(3)
    assert row["success_rate_ci"] == pytest.approx(4.302653 * 0.1 / math.sqrt(3), rel=1e-6)
    assert row["recall_ci"] == pytest.approx(4.302653 * 0.2 / math.sqrt(3), rel=1e-6)


def test_pareto_front_by_hand() -> None:
    """b dominates a; c trades success for recall; optimal is left out; ties keep both."""
    summary = pareto_summary(final_rows({
        "a": [(0.80, 0.80)], "b": [(0.90, 0.85)], "c": [(0.70, 0.95)], "d": [(0.90, 0.85)],
        "optimal": [(1.0, 1.0)]}))
    assert pareto_front(summary, 0.0) == ["c", "b", "d"]


def test_a_tiny_comparison_end_to_end() -> None:
    final = run_explorers(["grid:n=4,seed=1"], seeds=[1], alphas=[0.0], requests=20,
                          eval_every=10)
    assert set(final["rule"]) == {"shortest-path", "frontier", "random", "optimal", "thompson",
                                  "risk-aware", "safe-gp (gp)", "thompson (gp)",
                                  "frontier (continuous)"}
    summary = pareto_summary(final)
    text = section(summary, None, figure="f.png", note="note")
    assert text.startswith("## Exploration rules compared") and "alpha = 0:" in text


@pytest.mark.parametrize(("args", "message"), [
    (("--seeds", "one"), "--seeds and --alpha are comma-separated numbers"),
    (("--requests", "0"), "--requests, --eval-every and --workers must be >= 1"),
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
    assert err.count("\n") == 1 and not out.exists()


def test_reproduce_explorers_checks_out_before_any_run(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    from dronerange import experiments
    from dronerange.cli import main

    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError("ran the comparison before checking --out")

    monkeypatch.setattr(experiments.explorers, "run_explorers", never)
    blocker = tmp_path / "afile"
    blocker.write_text("in the way")
    monkeypatch.setattr(sys, "argv", ["dronerange", "reproduce", "explorers",
                                      "--out", str(blocker)])
    with pytest.raises(SystemExit) as exc:
        main()
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.startswith("error: --out") and "is a file" in err
    assert err.count("\n") == 1 and blocker.read_text() == "in the way"
