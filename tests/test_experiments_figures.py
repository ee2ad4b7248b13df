"""Figures for papers: bounded intervals, honest axes, one legend, small multiples, formats."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dronerange.errors import ParameterError
from dronerange.experiments.aggregate import bootstrap_ci, mean_ci, summarise
from dronerange.experiments.figure import (
    COLORS,
    FIGURE_FORMATS,
    draw_figure,
    figure_curves,
    panels_figure,
)
from dronerange.plots import plot_run

OKABE_ITO = {"#E69F00", "#56B4E9", "#009E73", "#F0E442", "#0072B2", "#D55E00", "#CC79A7",
             "#000000"}


def test_bootstrap_interval_by_hand_and_bounded_where_student_t_is_not() -> None:
    # Two runs: the resampled means are 0.6, 0.65, 0.7 with weights 1/4, 1/2, 1/4.
    two = bootstrap_ci([0.6, 0.7])
    assert (two.mean, two.low, two.high) == pytest.approx((0.65, 0.6, 0.7))
    high = [1.0, 1.0, 0.98, 1.0]  # recall near 1: Student-t leaves [0, 1]
    assert mean_ci(high).high > 1.0
    ci = bootstrap_ci(high)
    assert 0.98 <= ci.low <= ci.mean <= ci.high <= 1.0
    assert math.isnan(bootstrap_ci([0.5]).low) and bootstrap_ci([]).n == 0
    assert bootstrap_ci(high) == ci  # seeded: the same runs give the same bounds


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=2, max_size=30))
def test_bootstrap_bounds_stay_inside_the_values(values: list[float]) -> None:
    ci = bootstrap_ci(values)
    assert min(values) - 1e-12 <= ci.low <= ci.mean + 1e-12
    assert ci.mean - 1e-12 <= ci.high <= max(values) + 1e-12


def test_summarise_bootstrap_columns_and_unknown_interval() -> None:
    frame = pd.DataFrame({"g": ["a"] * 4, "x": [1.0, 1.0, 0.98, 1.0]})
    out = summarise(frame, by=["g"], values=["x"], interval="bootstrap").iloc[0]
    assert out["x_high"] <= 1.0 and out["x_ci"] == pytest.approx(
        (out["x_high"] - out["x_low"]) / 2)
    with pytest.raises(ParameterError, match="interval"):
        summarise(frame, by=["g"], values=["x"], interval="wald")


def fake_points() -> pd.DataFrame:
    rng = np.random.default_rng(7)
    rows = []
    for belief in ("paper", "residual"):
        for strategy in ("shortest-path", "frontier", "optimal", "random"):
            for seed in range(4):
                for done in (50, 100, 150):
                    rows.append({"belief": belief, "strategy": strategy, "seed": seed,
                                 "map": f"random:seed={seed % 2}", "requests_done": done,
                                 "recall": float(np.clip(0.97 + rng.normal(0, 0.03), 0, 1)),
                                 "precision": float(np.clip(0.99 + rng.normal(0, 0.02), 0, 1)),
                                 "edge_coverage": float(rng.uniform(0.5, 1.0))})
    return pd.DataFrame(rows)


def test_figure_panels_share_full_axes_one_legend_and_the_palette() -> None:
    import matplotlib.pyplot as plt

    curves = figure_curves(fake_points())
    bounds = [c for c in map(str, curves.columns) if c.endswith(("_low", "_high"))]
    assert (curves[bounds] <= 1.0).all().all()
    fig = panels_figure(curves, rows="belief", note="test")
    try:
        axes = fig.axes
        assert len(axes) == 2 * 3  # beliefs as rows (small multiples) x metrics as columns
        assert all(ax.get_ylim() == (0.0, 1.0) for ax in axes)  # honest: the full range
        assert len(fig.legends) == 1 and all(ax.get_legend() is None for ax in axes)
        labels = [t.get_text() for t in fig.legends[0].get_texts()]
        assert labels == ["ShortestPath", "Frontier", "Optimal", "Random"]
        colours = {line.get_color().upper() for ax in axes for line in ax.get_lines()}
        assert colours <= OKABE_ITO and colours == {c.upper() for c in COLORS.values()}
        styles = {line.get_linestyle() for line in axes[0].get_lines()}
        assert len(styles) == 4  # each strategy also by line style (readable in grey)
    finally:
        plt.close(fig)


@pytest.mark.parametrize("fmt", FIGURE_FORMATS)
def test_figures_save_in_every_format(tmp_path: Path, fmt: str) -> None:
    magic = {"png": b"\x89PNG", "pdf": b"%PDF", "svg": b"<?xml"}[fmt]
    path = draw_figure(figure_curves(fake_points()), tmp_path / f"f.{fmt}", note="n")
    assert path.read_bytes().startswith(magic)
    rows = pd.DataFrame({"request": range(20), "recall": [0.5] * 20, "precision": [0.9] * 20,
                         "edge_coverage": [0.3] * 20, "accepted": [True] * 20,
                         "success": pd.array([True] * 20, dtype="boolean")})
    summary = {"strategy": "frontier", "belief": "paper", "map": "grid:n=5", "seed": 1,
               "budget_j": 1e4}
    assert plot_run(rows, summary, tmp_path / f"run.{fmt}").read_bytes().startswith(magic)


def test_a_figure_with_an_unknown_suffix_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match=r"\.png, \.svg or \.pdf"):
        draw_figure(figure_curves(fake_points()), tmp_path / "f.gif", note="n")
    assert not (tmp_path / "f.gif").exists()


# --- the figure readers expect (issue 14 item 4) ------------------------------------------


def test_early_runs_continue_the_main_runs_exactly(tmp_path: Path) -> None:
    from dronerange.experiments.figure import with_early
    from dronerange.experiments.profiles import make_plan
    from dronerange.experiments.sweep import Executor, run_sweep

    plan = make_plan("smoke", beliefs="paper", figure_strategies="frontier,shortest-path",
                     early="10:100")
    main, early = plan.figure_jobs(), plan.early_jobs()
    assert len(early) == len(main)
    assert all(j.settings.requests == 100 and j.settings.eval_every == 10 for j in early)
    points = run_sweep(main + early, tmp_path, executor=Executor(workers=1),
                       progress=False).points
    is_early = points["job"].isin({j.key for j in early})
    keys = ["map", "seed", "strategy"]
    cols = ["recall", "precision", "edge_coverage", "accepted", "delivered"]
    # Where both evaluate (50 and 100 requests) the early run equals the main run.
    both = points[is_early].merge(points[~is_early], on=[*keys, "requests_done"],
                                  suffixes=("_early", "_main"))
    assert sorted(set(both["requests_done"])) == [50, 100]
    for c in cols:
        assert (both[f"{c}_early"] == both[f"{c}_main"]).all(), c
    merged = with_early(points[~is_early], points[is_early], 100)
    per_run = merged.groupby(keys)["requests_done"].apply(list)
    assert all(done == [*range(10, 101, 10), 150, 200] for done in per_run)


def test_family_figure_has_one_row_per_map_family_in_the_paper_order() -> None:
    import matplotlib.pyplot as plt

    from dronerange.experiments.figure import figure_curves, map_family_of

    points = fake_points()
    points["map"] = np.where(points["seed"] % 2 == 0, "grid:n=7,seed=1", "random:seed=1")
    points["family"] = [map_family_of(m) for m in points["map"]]
    curves = figure_curves(points[points["belief"] == "paper"], by=("family", "strategy"))
    fig = panels_figure(curves, rows="family", note="n", row_title="{} maps")
    try:
        assert len(fig.axes) == 2 * 3
        assert [fig.axes[0].get_ylabel().split("\n")[0],
                fig.axes[3].get_ylabel().split("\n")[0]] == ["random maps", "grid maps"]
        assert all(ax.get_ylim() == (0.0, 1.0) for ax in fig.axes)
    finally:
        plt.close(fig)


def test_early_option_is_checked() -> None:
    from dronerange.experiments.profiles import make_plan

    with pytest.raises(ParameterError, match="EVERY:UNTIL"):
        make_plan("smoke", early="10")
    with pytest.raises(ParameterError, match="EVERY <= UNTIL"):
        make_plan("smoke", early="10:5000")
    assert make_plan("smoke").early_jobs() == []


def test_reproduce_curves_command_writes_and_prints_its_files(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from dronerange.cli import app

    out = tmp_path / "curves"
    result = CliRunner().invoke(app, [
        "reproduce", "curves", "--profile", "smoke", "--maps", "grid:n=5,seed=1;random:n=30,"
        "k=4,seed=2", "--seeds", "1", "--requests", "40", "--eval-every", "20", "--early",
        "10:20", "--strategies", "frontier", "--belief", "paper", "--out", str(out),
        "--workers", "1", "--no-progress", "--figure-format", "png,pdf"])
    assert result.exit_code == 0, result.output
    for name in ("curves.png", "curves.pdf", "curves_points.parquet"):
        assert f"wrote {out / name}" in result.output and (out / name).stat().st_size > 0
    points = pd.read_parquet(out / "curves_points.parquet")
    assert sorted(set(points["requests_done"])) == [10, 20, 40]


@pytest.mark.parametrize("fmt", FIGURE_FORMATS)
def test_simulate_plot_accepts_every_figure_format(tmp_path: Path, fmt: str) -> None:
    from typer.testing import CliRunner

    from dronerange.cli import app

    path = tmp_path / f"run.{fmt}"
    result = CliRunner().invoke(app, ["simulate", "--map", "grid:n=5,seed=3", "--requests",
                                      "20", "--plot", str(path)])
    assert result.exit_code == 0, result.output
    magic = {"png": b"\x89PNG", "pdf": b"%PDF", "svg": b"<?xml"}[fmt]
    assert path.read_bytes().startswith(magic)


def test_report_figures_go_beside_the_report(tmp_path: Path) -> None:
    from dronerange.experiments.report import default_assets

    out = tmp_path / "out" / "experiments" / "quick"
    assert default_assets(out / "REPORT.md", out) == out / "figures"
    assert default_assets(out / "sub" / "R.md", out) == out / "sub" / "figures"
    # The repository's REPORT.md keeps its committed layout: docs/report/ beside it.
    assert default_assets(tmp_path / "REPORT.md", out) == tmp_path / "docs" / "report"
