"""Time per simulated request against the shortest-path-tree floor (DESIGN §9).

For each map, a Frontier run with evaluation after every request (at the
request's own configuration, the default) is timed, split into plan / fly /
update / evaluate (``SimulationResult.timings_s``), and set beside the floor
measured in the same process: the scipy Dijkstra calls one request needs times
the median time of one scipy ``dijkstra`` tree (one source, with predecessors)
on that graph. One request needs

* plan: 2 trees (belief means, loaded outbound and empty return),
* evaluate: 2 belief trees (with variance) + 2 true trees,
* edge coverage: 2 multi-source reachability calls over the tight edges.

The floor counts all 8 calls (``floor8``); ``floor6`` leaves out the two
reachability calls. ``calls/req`` is what the run actually made (counted in a
separate short run): below 8 when a rejected request's evaluation reuses the
planning trees (the belief did not change).

Peak memory is measured with tracemalloc in a separate shorter run (it slows
Python down) and printed per edge, to show it grows linearly with |E|.

Finally 5,000 requests on the 200-node map, wall time on one core.

    .venv/bin/python benchmarks/bench_requests.py            # full (a few minutes)
    .venv/bin/python benchmarks/bench_requests.py --quick    # a smoke run (~20 s)
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import sys
import time
import tracemalloc
from collections.abc import Callable, Iterator
from typing import Any

# One core: pin before numpy/scipy start any thread pools.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from scipy.sparse.csgraph import dijkstra  # noqa: E402

from dronerange import planning  # noqa: E402
from dronerange.maps import World, load_world  # noqa: E402
from dronerange.sim import SimulationSettings, simulate  # noqa: E402

MAPS = ("random:n=200", "grid:n=15", "random:n=5000,size=5000")
TREES_PER_REQUEST = 6  # plan 2 + evaluation 2 belief + 2 true
REACH_PER_REQUEST = 2  # multi-source reachability for edge coverage


def pin_one_core() -> str:
    """Run on one CPU (Linux); returns a note for the table header."""
    if hasattr(os, "sched_setaffinity"):
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
        return f"pinned to CPU {cpu}"
    return "not pinned (no sched_setaffinity)"


def tree_time_s(world: World, samples: int) -> float:
    """Median seconds of one scipy Dijkstra tree from the base, fresh weights each call."""
    g = world.graph
    matrix = g.csr()
    rng = np.random.default_rng(0)
    times = []
    for _ in range(samples):
        matrix.data[:] = rng.uniform(0.5, 1.5, g.n_edges) * g.length_m
        t0 = time.perf_counter()
        dijkstra(matrix, directed=True, indices=g.base, return_predecessors=True)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


@contextlib.contextmanager
def counting_dijkstra() -> Iterator[list[int]]:
    """Count the scipy Dijkstra calls the planning kernel makes."""
    count = [0]
    real: Callable[..., Any] = planning.dijkstra

    def wrapped(*args: Any, **kwargs: Any) -> Any:
        count[0] += 1
        return real(*args, **kwargs)

    planning.dijkstra = wrapped  # type: ignore[assignment]
    try:
        yield count
    finally:
        planning.dijkstra = real  # type: ignore[assignment]


def run(world: World, requests: int, seed: int) -> tuple[float, dict[str, float]]:
    settings = SimulationSettings(strategy="frontier", requests=requests, seed=seed)
    t0 = time.perf_counter()
    result = simulate(world, settings)
    wall = time.perf_counter() - t0
    return wall, result.timings_s


def peak_memory_mib(world: World, requests: int) -> float:
    """Peak traced allocation (MiB) of a run, on top of the loaded world."""
    tracemalloc.start()
    tracemalloc.reset_peak()
    base, _ = tracemalloc.get_traced_memory()
    simulate(world, SimulationSettings(strategy="frontier", requests=requests, seed=99))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return (peak - base) / 2**20


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5, help="runs per map (median)")
    parser.add_argument("--quick", action="store_true", help="few requests, one repeat")
    parser.add_argument("--maps", nargs="*", default=list(MAPS), help="map specs")
    parser.add_argument("--long", type=int, default=5000,
                        help="requests of the long run on random:n=200 (0 skips it)")
    args = parser.parse_args(argv)
    repeats = 1 if args.quick else args.repeats
    pinned = pin_one_core()
    print(f"# bench_requests: frontier, paper belief, eval after every request; {pinned}")
    print(f"# numpy {np.__version__}, python {sys.version.split()[0]}, repeats {repeats}")

    header = (f"{'map':<26}{'nodes':>6}{'edges':>7}{'req':>6}{'ms/req':>8}{'plan':>7}"
              f"{'fly':>7}{'upd':>7}{'eval':>7}{'tree_us':>8}{'floor8':>7}{'ratio8':>7}"
              f"{'ratio6':>7}{'calls/req':>10}{'peakMiB':>8}{'B/edge':>7}")
    rows = []
    for spec in args.maps:
        world = load_world(spec)
        g = world.graph
        big = g.n_edges > 10_000
        requests = (50 if big else 200) if args.quick else (300 if big else 1000)
        t_tree = tree_time_s(world, 30 if big else 300)
        run(world, 20, seed=1000)  # warm caches (imports, kernel buffers)
        walls, parts = [], []
        for rep in range(repeats):
            wall, timings = run(world, requests, seed=rep)
            walls.append(wall / requests)
            parts.append({key: value / requests for key, value in timings.items()})
        with counting_dijkstra() as calls:
            run(world, min(requests, 200), seed=0)
        per_req = statistics.median(walls)
        part = {key: statistics.median(p[key] for p in parts) for key in parts[0]}
        floor8 = (TREES_PER_REQUEST + REACH_PER_REQUEST) * t_tree
        floor6 = TREES_PER_REQUEST * t_tree
        peak = peak_memory_mib(world, min(requests, 100))
        rows.append((spec, g.n_nodes, g.n_edges, requests, per_req * 1e3, part["plan"] * 1e3,
                     part["fly"] * 1e3, part["update"] * 1e3, part["evaluate"] * 1e3,
                     t_tree * 1e6, floor8 * 1e3, per_req / floor8, per_req / floor6,
                     calls[0] / min(requests, 200), peak, peak * 2**20 / g.n_edges))
    print()
    print(header)
    for r in rows:
        print(f"{r[0]:<26}{r[1]:>6}{r[2]:>7}{r[3]:>6}{r[4]:>8.3f}{r[5]:>7.3f}{r[6]:>7.3f}"
              f"{r[7]:>7.3f}{r[8]:>7.3f}{r[9]:>8.1f}{r[10]:>7.3f}{r[11]:>7.2f}{r[12]:>7.2f}"
              f"{r[13]:>10.2f}{r[14]:>8.1f}{r[15]:>7.0f}")
    print("# ms/req: wall time per request (median of repeats); plan/fly/upd/eval: its parts;")
    print("# tree_us: one scipy Dijkstra tree; floor8 = 8 calls x tree (6 trees + 2 "
          "reachability); ratio8/6 = ms/req over floor8/floor6")

    if args.long:
        long_n = 1000 if args.quick else args.long
        world = load_world("random:n=200")
        walls = [run(world, long_n, seed=rep)[0] for rep in range(1 if args.quick else 3)]
        print(f"\n{long_n} requests on random:n=200, one core: {statistics.median(walls):.2f} s "
              f"(median of {len(walls)}; {statistics.median(walls) / long_n * 1e3:.3f} ms/req)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
