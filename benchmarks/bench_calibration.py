"""Calibration of many flights at 10 Hz: wall time and peak memory, against reading the CSVs.

Writes ``--flights`` synthetic flights (tests/_flightlogs.py: the CMU layout, 21 columns,
negative ground current, 5% per-flight noise) at ``--hz``, then runs each measured step
in a fresh Python process ``--repeats`` times and prints the median wall time and the
peak resident memory (``ru_maxrss``) of each:

* ``floor``: ``pandas.read_csv`` of every flight file (the columns calibrate reads);
* ``read``: :func:`dronerange.calibration.read_logs` (checks, phases, quirks);
* ``calibrate``: ``read_logs`` + ``calibrate(..., model="liu")`` (5 folds, final fit,
  baseline, covariance), i.e. ``dronerange calibrate --logs DIR``.

    nice python benchmarks/bench_calibration.py --flights 200 --hz 10 --repeats 3
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

STEPS = ("floor", "read", "calibrate")


def measure(step: str, root: Path) -> dict[str, float]:
    """Run one step in this process; its wall time and this process's peak RSS (imports too)."""
    import resource

    import pandas as pd

    from dronerange.calibration import calibrate, read_logs
    from dronerange.calibration.logs import FLIGHT_COLUMNS
    from dronerange.physics.drones import M100

    start = time.perf_counter()  # after the imports: those are the same for every step
    if step == "floor":
        rows = sum(len(pd.read_csv(p, usecols=list(FLIGHT_COLUMNS)))
                   for p in sorted((root / "flights").glob("*.csv")))
    else:
        logs = read_logs(root)
        rows = sum(len(f.time) for f in logs.flights)
        if step == "calibrate":
            calibrate(logs, model="liu", drone=M100)
    seconds = time.perf_counter() - start
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"seconds": seconds, "peak_mb": peak_mb, "rows": rows}


def write(root: Path, flights: int, hz: float, leg_s: float) -> None:
    """The synthetic logs (a perturbed M100 truth)."""
    from _flightlogs import write_logs
    from dronerange.physics.drones import M100

    truth = replace(M100.liu, k1=M100.liu.k1 * 1.08, c2=M100.liu.c2 * 0.95)
    write_logs(root, truth, M100, flights=flights, noise=0.05, seed=1, hz=hz, leg_s=leg_s)


def main() -> None:
    """Write the logs, run every step in fresh processes, print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--flights", type=int, default=200)
    parser.add_argument("--hz", type=float, default=10.0)
    parser.add_argument("--leg-s", type=float, default=350.0,
                        help="seconds of each cruise leg (sets the samples per flight)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--measure", nargs=2, metavar=("STEP", "DIR"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        print(json.dumps(measure(args.measure[0], Path(args.measure[1]))))
        return
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        write(root, args.flights, args.hz, args.leg_s)
        size_mb = sum(p.stat().st_size for p in root.rglob("*.csv")) / 2**20
        results: dict[str, list[dict[str, float]]] = {step: [] for step in STEPS}
        for _ in range(args.repeats):
            for step in STEPS:
                done = subprocess.run([sys.executable, __file__, "--measure", step, str(root)],
                                      check=True, capture_output=True, text=True)
                results[step].append(json.loads(done.stdout.strip().splitlines()[-1]))
    load = os.getloadavg()
    floor = statistics.median(r["seconds"] for r in results["floor"])
    rows = int(results["read"][0]["rows"])
    print(f"{args.flights + 2} flights listed ({args.flights} R routes, 1 hover, 1 ground test) "
          f"at {args.hz:g} Hz: {rows:,} samples read, {size_mb:.0f} MB of CSV; "
          f"median of {args.repeats}; load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}")
    print(f"{'step':<10} {'seconds':>8} {'x floor':>8} {'peak MB':>8}")
    for step in STEPS:
        seconds = statistics.median(r["seconds"] for r in results[step])
        peak = statistics.median(r["peak_mb"] for r in results[step])
        print(f"{step:<10} {seconds:8.2f} {seconds / floor:8.2f} {peak:8.0f}")


if __name__ == "__main__":
    main()
