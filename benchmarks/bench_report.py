"""How long ``reproduce report --points`` takes at the paper profile's size, by stage.

No paper-profile points file is in the repository yet, so this builds a synthetic one with
the same schema and shape (10 random maps, 10 grids, 8 cities x 20 seeds; the figure's four
strategies to 5000 requests every 250, early evaluations every 10 to 500; the table's two
strategies at six alphas to 2000 requests; the paper belief), then times the statistics
(claims per family with Holm, Table I's cluster bootstrap, the curves' cluster bootstrap, the
paired-difference curves) and the whole report with its figures, against a floor measured in
the same run: reading the points file.

    .venv/bin/python benchmarks/bench_report.py            # the paper profile's size
    .venv/bin/python benchmarks/bench_report.py --smoke    # 2 maps a family x 3 seeds
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from dronerange.experiments.figure import figure_curves
from dronerange.experiments.profiles import make_plan
from dronerange.experiments.report import read_points, report_from_points
from dronerange.experiments.report._claims import all_claims
from dronerange.experiments.report._differences import difference_curves
from dronerange.experiments.report._points import report_points, write_points
from dronerange.experiments.table import table_values


def synthetic_points(per_family: int, seeds: int, rng: np.random.Generator) -> pd.DataFrame:
    """Sweep-like points (``requests_done``) of the paper profile's shape, random values."""
    maps = ([f"random:seed={i}" for i in range(per_family)]
            + [f"grid:n=15,seed={i}" for i in range(per_family)]
            + [f"city:c{i}" for i in range(max(per_family - 2, 2))])
    frames = []
    runs = [(m, s) for m in maps for s in range(1, seeds + 1)]

    def curve(strategy: str, alpha: float, marks: list[int]) -> None:
        n = len(runs) * len(marks)
        done = np.tile(marks, len(runs))
        level = 1 - np.exp(-done / 400)
        frames.append(pd.DataFrame({
            "map": np.repeat([m for m, _ in runs], len(marks)),
            "seed": np.repeat([s for _, s in runs], len(marks)),
            "strategy": strategy, "belief": "paper", "alpha": alpha, "requests": marks[-1],
            "requests_done": done,
            "recall": np.clip(0.9 * level + rng.normal(0, 0.02, n), 0, 1),
            "precision": np.clip(0.99 + rng.normal(0, 0.005, n), 0, 1),
            "edge_coverage": np.clip(level + rng.normal(0, 0.02, n), 0, 1),
            "accepted": (done * 0.6).astype(int), "delivered": (done * 0.55).astype(int)}))

    for strategy in ("shortest-path", "frontier", "optimal", "random"):
        curve(strategy, 0.0, list(range(250, 5001, 250)))
        curve(strategy, 0.0, list(range(10, 501, 10)))
    for strategy in ("shortest-path", "frontier"):
        for alpha in (0.1, 0.2, 0.3, 0.4, 0.5):
            curve(strategy, alpha, list(range(250, 2001, 250)))
    return report_points(*frames)


def timed(label: str, fn, rows: list[tuple[str, float]]):  # type: ignore[no-untyped-def]
    started = time.perf_counter()
    out = fn()
    rows.append((label, time.perf_counter() - started))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="a small size (seconds)")
    args = parser.parse_args()
    per_family, seeds = (2, 3) if args.smoke else (10, 20)
    points = synthetic_points(per_family, seeds, np.random.default_rng(7))
    maps = tuple(dict.fromkeys(points["map"]))
    plan = make_plan("paper", maps=";".join(m for m in maps if not m.startswith("city:"))
                     or None, seeds=str(seeds), early="10:500")
    plan_meta = {**plan.as_dict(), "maps": list(maps)}
    rows: list[tuple[str, float]] = []
    with tempfile.TemporaryDirectory() as tmp:
        path = write_points(points, Path(tmp) / "points.parquet", {"plan": plan_meta})
        frame, meta = timed("read the points file (floor)", lambda: read_points(path), rows)
        sp = frame.rename(columns={"requests": "requests_done"})
        timed("claims per family, Holm", lambda: all_claims(
            sp, "paper", figure_requests=5000, table_requests=2000), rows)
        timed("Table I (cluster bootstrap)", lambda: table_values(
            sp[sp["strategy"].isin(["shortest-path", "frontier"])], 2000), rows)
        fig = sp[np.isclose(sp["alpha"], 0.0)]
        timed("curves (cluster bootstrap)", lambda: figure_curves(fig), rows)
        timed("paired-difference curves", lambda: difference_curves(fig), rows)
        timed("whole report with figures", lambda: report_from_points(
            frame, meta, report_path=Path(tmp) / "REPORT.md", assets=Path(tmp) / "fig"), rows)
    floor = rows[0][1]
    print(f"{len(points):,} points ({len(maps)} maps x {seeds} seeds); load average "
          f"{os.getloadavg()[0]:.1f}; peak RSS "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB\n")
    print("| stage | seconds | x floor |\n|---|---:|---:|")
    for label, seconds in rows:
        print(f"| {label} | {seconds:.2f} | {seconds / floor:.0f} |")


if __name__ == "__main__":
    main()
