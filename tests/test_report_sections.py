"""The report's added pieces: the profile's wall time, included sections, measured reasons."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from dronerange.experiments.report import REASONS, default_sections, included_sections
from dronerange.experiments.report._prose import LEVELS_MEASURED, levels_md, wall_time_md


def test_wall_time_sums_resumed_sweeps_and_ignores_reuse() -> None:
    history = [{"description": "report", "ran": 10, "wall_s": 3600.0},
               {"description": "report", "ran": 0, "wall_s": 2.0},  # everything reused
               {"description": "sensitivity", "ran": 5, "wall_s": 99.0},  # another study
               {"description": "report", "ran": 4, "wall_s": 1800.0}]
    text = wall_time_md(history)
    assert text == ("Wall time of this profile: 1h30m00s over 2 sweep runs (14 jobs; resumed "
                    "runs summed).")
    assert "not recorded" in wall_time_md([{"description": "report", "ran": 0}])


def test_included_sections_relink_and_skip_missing(tmp_path: Path) -> None:
    study = tmp_path / "out" / "study"
    study.mkdir(parents=True)
    (study / "sensitivity.md").write_text(
        "## Sensitivity\n\n![fig](sensitivity.png) [web](https://x.org/a) [top](#files)\n")
    report_dir = tmp_path / "docs"
    report_dir.mkdir()
    text = included_sections([study / "sensitivity.md", tmp_path / "missing.md"], report_dir)
    assert "![fig](../out/study/sensitivity.png)" in text
    assert "[web](https://x.org/a)" in text and "[top](#files)" in text
    assert text.count("## ") == 1
    assert included_sections([tmp_path / "missing.md"], report_dir) == ""


def test_default_sections_prefer_the_results_folder(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.chdir(tmp_path)
    assert default_sections("quick") == [Path("docs/sensitivity.md"), Path("docs/theorem.md"),
                                         Path("docs/report/explorers.md"),
                                         Path("docs/report/fleet.md")]
    Path("out/experiments/sensitivity-quick").mkdir(parents=True)
    Path("out/experiments/sensitivity-quick/sensitivity.md").write_text("x")
    assert default_sections("quick")[0] == Path(
        "out/experiments/sensitivity-quick/sensitivity.md")
    Path("out/experiments/fleet-full").mkdir(parents=True)
    Path("out/experiments/fleet-full/fleet.md").write_text("x")
    assert default_sections("quick")[3] == Path("out/experiments/fleet-full/fleet.md")


def test_levels_text_states_what_was_measured() -> None:
    values = pd.DataFrame({"alpha": [0.0, 0.0], "belief": "paper",
                           "strategy": ["shortest-path", "frontier"],
                           "acceptance_rate": [0.5, 0.6], "success_rate": [0.9, 0.8],
                           "recall": [0.95, 0.94], "precision": [0.99, 0.98]})
    text = levels_md(values, 2000)
    assert "ShortestPath: acceptance 0.500 (paper 0.534)" in text
    assert text.rstrip().endswith(LEVELS_MEASURED)
    # No number typed by hand: the reasons quote only the report's own numbers (templates).
    import re

    from dronerange.experiments.report import RESIDUAL_LARGE, RESIDUAL_SMALL

    assert "line 560" in LEVELS_MEASURED
    for text in (LEVELS_MEASURED, RESIDUAL_SMALL, RESIDUAL_LARGE, *REASONS.values()):
        assert not re.findall(r"\d+\.\d+", text), text


def test_city_table_measures_each_extract_against_the_paper_square(
        tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """A hand-made 3 x 4 block town (300 x 200 m) standing in for Berlin's file is reported
    smaller than the paper's 2 km square, with its measured extent and size; synthetic
    maps are left out, and a plan without cities gets no table."""
    import shutil

    from dronerange import osm
    from dronerange.experiments.report._cities import city_extracts_md
    from dronerange.maps import load_world

    fixture = Path(__file__).parent / "fixtures" / "osm" / "town.osm"
    (tmp_path / "osm").mkdir()
    shutil.copy(fixture, tmp_path / "osm" / osm.CITIES["berlin"].file)
    monkeypatch.setenv(osm.DATA_DIR_ENV, str(tmp_path))
    monkeypatch.setenv(osm.CACHE_DIR_ENV, str(tmp_path / "cache"))
    g = load_world("city:berlin").graph
    text = city_extracts_md(["random:n=20", "city:berlin"])
    rows = [line for line in text.splitlines() if line.startswith("| Berlin")]
    assert len(rows) == 1, text
    width, height = (g.x.max() - g.x.min()) / 1000, (g.y.max() - g.y.min()) / 1000
    share = width * height / 4.0
    assert f"| {width:.1f} x {height:.1f} | 2 | {g.n_nodes:,} | {g.n_edges:,} |" in rows[0]
    assert f"smaller than the paper's 2 km square ({share:.0%} of its area)" in rows[0]
    assert city_extracts_md(["random:n=20", "grid:n=4"]) == ""
