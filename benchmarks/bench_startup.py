"""How fast the command starts (issue 22.4): fresh interpreters, median of ``--repeats``.

Targets on a quiet machine: ``dronerange --version`` <= 0.3 s, ``dronerange --help``
<= 0.8 s, ``import dronerange`` <= 0.5 s. Rows, each a fresh process, interleaved:

* ``python -c pass``: the interpreter's own start (the floor of this table);
* ``import numpy``: what any numerical command pays at least;
* ``import dronerange``: the package's top level (lazy: PEP 562);
* ``dronerange --version`` and ``dronerange --help``: the console script;
* ``import path of simulate``: what ``dronerange simulate`` imports before it runs
  (``dronerange.cli`` plus the loop), with whether pandas and scipy.stats are among it.

Each row shows the median and min wall seconds, the ratio to the floor, and the target.
The machine's load is printed before and after (figures from a loaded machine are not
the targets' "quiet machine"; the ratio to the floor travels better).

    nice .venv/bin/python benchmarks/bench_startup.py              # ~1 min
    nice .venv/bin/python benchmarks/bench_startup.py --repeats 5
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import time

PY = sys.executable
SCRIPT = shutil.which("dronerange", path=os.path.dirname(PY)) or "dronerange"
SIMULATE_PATH = ("import sys, dronerange.cli, dronerange.sim.loop; "
                 "print(int('pandas' in sys.modules), int('scipy.stats' in sys.modules))")
CASES: list[tuple[str, list[str], float | None]] = [
    ("python -c pass", [PY, "-c", "pass"], None),
    ("import numpy", [PY, "-c", "import numpy"], None),
    ("import dronerange", [PY, "-c", "import dronerange"], 0.5),
    ("dronerange --version", [SCRIPT, "--version"], 0.3),
    ("dronerange --help", [SCRIPT, "--help"], 0.8),
    ("import path of simulate", [PY, "-c", SIMULATE_PATH], None),
]


def once(cmd: list[str]) -> tuple[float, str]:
    """Wall seconds of one fresh process, and what it printed."""
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return time.perf_counter() - t0, done.stdout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=9)
    args = parser.parse_args()
    print(f"load before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}; "
          f"{args.repeats} repeats, interleaved")
    times: dict[str, list[float]] = {name: [] for name, _, _ in CASES}
    printed: dict[str, str] = {}
    for _ in range(args.repeats):
        for name, cmd, _ in CASES:
            seconds, out = once(cmd)
            times[name].append(seconds)
            printed[name] = out
    floor = statistics.median(times[CASES[0][0]])
    print(f"{'case':<26} {'median s':>9} {'min s':>7} {'x floor':>8} {'target s':>9}  ok")
    for name, _, target in CASES:
        med = statistics.median(times[name])
        ok = "" if target is None else ("yes" if med <= target else "NO")
        print(f"{name:<26} {med:9.3f} {min(times[name]):7.3f} {med / floor:8.1f} "
              f"{'' if target is None else f'{target:.1f}':>9}  {ok}")
    pandas, stats = printed["import path of simulate"].split()
    print(f"simulate's import path: pandas {'yes' if pandas == '1' else 'no'}, "
          f"scipy.stats {'yes' if stats == '1' else 'no'}")
    print(f"load after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
