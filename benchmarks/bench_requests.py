"""Time per simulated request against the shortest-path-tree floor (DESIGN §9).

For each map, a Frontier run with evaluation after every request (at the
request's own configuration, the default) is timed, split into plan / fly /
update / evaluate (``SimulationResult.timings_s``), and set beside the floor
measured in the same process: the scipy Dijkstra calls one request needs times
the median time of one scipy ``dijkstra`` tree (one source, with predecessors)
on that graph, timed back to back between the runs (warm caches; the strict
floor) and, as a second reference, between requests during the runs. One
request needs

* plan: 2 trees (belief means, loaded outbound and empty return),
* evaluate: 2 belief trees (with variance) + 2 true trees,
* edge coverage: 2 multi-source reachability calls over the tight edges.

The floor counts all 8 calls (``floor8``); ``floor6`` leaves out the two
reachability calls. ``calls`` is the number of scipy calls a request actually
made (counted in a separate short run): the kernel memoises trees of an
unchanged belief, finds tight-edge reachability from the trees when there are
no ties, and on small graphs solves several trees in one call (block-diagonal
graph), so it is below 8; the floor still counts one full tree per tree needed.

Peak memory is measured with tracemalloc in a separate shorter run (it slows
Python down) and printed per edge, to show it grows linearly with |E|.

Every map runs on each engine asked for (``--engine``; both by default where the
native one is installed), and beside scipy's tree the same run measures the **Rust
binary-heap floor**: one tree of the native crate's textbook lazy binary-heap Dijkstra
(``dijkstra::solve_lazy``) with fresh weights each call, timed inside Rust (``rust_us``;
``ratio6r`` = ms/req over 6 of them); ``heap_us`` is the engine's own solver (an indexed
4-ary heap, the same trees) timed the same way.

Finally 5,000 requests on the 200-node map, wall time on one core (single
thread; ``--pin`` also pins it to one CPU). ``--check`` instead asserts that the
kernel's shortcuts agree with the plain paths.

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

from dronerange import engines, planning  # noqa: E402
from dronerange.constants import TIE_RTOL  # noqa: E402
from dronerange.maps import World, load_world  # noqa: E402
from dronerange.planning import _kernel, _region  # noqa: E402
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


class TreeSampler:
    """Times single scipy Dijkstra trees from the base, with fresh weights each call.

    Called from the simulator's progress hook every ``every`` requests, so the
    floor is sampled under the same machine load as the run it is compared with;
    ``spent_*`` is the sampling's own cost, taken off the run's time.
    """

    def __init__(self, world: World, every: int) -> None:
        self.graph = world.graph
        self.matrix = world.graph.csr()
        self.rng = np.random.default_rng(0)
        self.every, self.count = every, 0
        self.walls: list[float] = []
        self.cpus: list[float] = []
        self.spent_wall = self.spent_cpu = 0.0

    def sample(self) -> None:
        s0, p0 = time.perf_counter(), time.process_time()
        g = self.graph
        self.matrix.data[:] = self.rng.uniform(0.5, 1.5, g.n_edges) * g.length_m
        t0, c0 = time.perf_counter(), time.process_time()
        dijkstra(self.matrix, directed=True, indices=g.base, return_predecessors=True)
        self.walls.append(time.perf_counter() - t0)
        self.cpus.append(time.process_time() - c0)
        self.spent_wall += time.perf_counter() - s0
        self.spent_cpu += time.process_time() - p0

    def __call__(self, done: int) -> None:
        self.count += done
        if self.count % self.every == 0:
            self.sample()


def rust_tree_s(world: World, reps: int) -> tuple[float, float]:
    """Wall and CPU seconds per tree of the native crate's binary-heap Dijkstra.

    Fresh weights each call (8 vectors in turn), timed inside Rust (wall) and by the
    process's CPU clock around the whole loop (CPU, less disturbed by other load).
    """
    module = engines.native_module()
    if module is None:
        return float("nan"), float("nan")
    g = world.graph
    kernel = module.Kernel(g.n_nodes, g.tail, g.head)
    rng = np.random.default_rng(0)
    weights = [rng.uniform(0.5, 1.5, g.n_edges) * g.length_m for _ in range(8)]
    c0 = time.process_time()
    wall = float(kernel.time_trees(weights, True, g.base, reps))
    return wall, (time.process_time() - c0) / reps


def engine_tree_s(world: World, reps: int) -> float:
    """Wall seconds per tree of the engine's own solver (the indexed heap), as ``rust_tree_s``."""
    module = engines.native_module()
    if module is None:
        return float("nan")
    g = world.graph
    kernel = module.Kernel(g.n_nodes, g.tail, g.head)
    rng = np.random.default_rng(0)
    weights = [rng.uniform(0.5, 1.5, g.n_edges) * g.length_m for _ in range(8)]
    return float(kernel.time_trees(weights, True, g.base, reps, lazy=False))


def gym_steps_per_s(world: World, steps: int) -> tuple[float, float]:
    """Steps a second (wall, CPU) of ``DroneRange-v0`` on ``world`` under the Frontier policy.

    Episodes of 1,000 requests (the registered length), reset as they end.
    """
    from dronerange.gym.env import DroneRangeEnv, frontier_policy

    env = DroneRangeEnv(world)
    _, info = env.reset(seed=0)
    t0, c0 = time.perf_counter(), time.process_time()
    for i in range(steps):
        _, _, done, truncated, info = env.step(frontier_policy(info))
        if done or truncated or (i + 1) % 1000 == 0:
            _, info = env.reset(seed=i + 1)
    return steps / (time.perf_counter() - t0), steps / (time.process_time() - c0)


def warm_tree_times_s(world: World, samples: int) -> tuple[list[float], list[float]]:
    """Wall and CPU seconds of back-to-back trees (warm caches): the optimistic floor."""
    sampler = TreeSampler(world, 1)
    for _ in range(samples):
        sampler.sample()
    return sampler.walls, sampler.cpus


@contextlib.contextmanager
def counting_dijkstra() -> Iterator[list[int]]:
    """Count the scipy Dijkstra calls the planning kernel makes (whole-map and region)."""
    count = [0]
    real: Callable[..., Any] = _kernel.dijkstra

    def wrapped(*args: Any, **kwargs: Any) -> Any:
        count[0] += 1
        return real(*args, **kwargs)

    modules = (_kernel, _region)
    for module in modules:
        module.dijkstra = wrapped  # type: ignore[attr-defined]
    try:
        yield count
    finally:
        for module in modules:
            module.dijkstra = real  # type: ignore[attr-defined]


def run(world: World, requests: int, seed: int, sampler: TreeSampler | None = None
        ) -> tuple[float, float, dict[str, float]]:
    """Wall and CPU seconds of one whole run (set-up included) and its timings.

    With a ``sampler``, floor trees are timed during the run and their cost is
    taken off the run's times.
    """
    settings = SimulationSettings(strategy="frontier", requests=requests, seed=seed)
    w0, c0 = (sampler.spent_wall, sampler.spent_cpu) if sampler else (0.0, 0.0)
    t0, p0 = time.perf_counter(), time.process_time()
    result = simulate(world, settings, progress=sampler)
    wall, cpu = time.perf_counter() - t0, time.process_time() - p0
    if sampler:
        wall -= sampler.spent_wall - w0
        cpu -= sampler.spent_cpu - c0
    return wall, cpu, result.timings_s


def peak_memory_mib(world: World, requests: int) -> float:
    """Peak traced allocation (MiB) of a run, on top of the loaded world."""
    tracemalloc.start()
    tracemalloc.reset_peak()
    base, _ = tracemalloc.get_traced_memory()
    simulate(world, SimulationSettings(strategy="frontier", requests=requests, seed=99))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return (peak - base) / 2**20


def check_fast_paths() -> None:
    """Assert that the kernel's shortcuts give what the plain paths give (a smoke check).

    Batched trees equal trees solved one by one; tight-edge reachability from the
    trees equals the multi-source Dijkstra; the probability mask equals
    ``success_probability >= phi``; the paper belief's folded blend equals the
    base formula to rounding.
    """
    from dronerange.configuration import random_configurations
    from dronerange.evaluation import truth_at

    rng = np.random.default_rng(7)
    for spec in ("random:n=200", "grid:n=15", "grid:n=6,seed=3"):
        world = load_world(spec)
        kernel = world.kernel
        result = simulate(world, SimulationSettings(requests=200, seed=5))
        belief = result.belief
        for config in random_configurations(rng, 20):
            loaded, empty = world.true_energies(config)
            lm, lv, em, ev = belief.trip_moments(config)
            jobs = [(lm, True, "lm"), (em, False, "em"), (loaded, True, "loaded"),
                    (empty, False, "empty")]
            kernel.cache.clear()
            kernel.prefetch(jobs)  # batched on these small graphs
            for weights, outbound, key in jobs:
                d0, p0 = kernel.distances(weights.copy(), outbound=outbound)  # not cached
                d1, p1 = kernel.distances(weights, outbound=outbound, key=key)
                assert np.array_equal(d0, d1) and np.array_equal(p0, p1), spec
            t0 = kernel.tree(lm.copy(), lv.copy(), outbound=True)
            t1 = kernel.trees([(lm, lv, True), (em, ev, False)])[0]
            assert np.array_equal(t0.variance, t1.variance)
            assert np.array_equal(t0.parent_edge, t1.parent_edge)
            mask, out, back = planning.truly_reachable(kernel, loaded, empty, world.budget_j)
            slow = planning.optimal_edges(kernel, loaded, empty, mask, out, back,
                                          TIE_RTOL)  # no trees: the reachability Dijkstras
            fast = truth_at(world, config, energies=(loaded, empty))
            assert np.array_equal(slow, fast.optimal_edges), spec
            assert np.array_equal(mask, fast.reachable), spec
        for bucket in range(0, 100, 7):
            folded = belief.moments(bucket)  # the paper belief's folded blend
            mu, sigma = belief.blended(bucket)  # the blend formula of DESIGN §5
            known = belief.known_count[bucket] > 0
            mu = np.maximum(np.where(known, belief.known_sum[bucket] / np.maximum(
                belief.known_count[bucket], 1), mu), 1e-3 * world.graph.length_m)
            var = np.where(known, 0.0, sigma * sigma)
            for a, b in zip(folded, (mu, var), strict=True):
                assert np.allclose(a, b, rtol=1e-12, atol=1e-9), bucket
    mean = rng.uniform(0, 2e4, 5000)
    var = rng.choice([0.0, 1e2, 1e6], 5000) * rng.uniform(0, 1, 5000)
    for phi in (0.05, 0.5, 0.95, 0.999):
        slow_mask = planning.success_probability(mean, var, 1e4) >= phi
        assert np.array_equal(slow_mask, planning.probability_at_least(mean, var, 1e4, phi))
    print("fast paths agree with the plain paths")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5, help="runs per map (median)")
    parser.add_argument("--quick", action="store_true", help="few requests, one repeat")
    parser.add_argument("--maps", nargs="*", default=list(MAPS), help="map specs")
    parser.add_argument("--pin", action="store_true",
                        help="pin the process to one CPU (it is single-threaded either way)")
    parser.add_argument("--long", type=int, default=5000,
                        help="requests of the long run on random:n=200 (0 skips it)")
    parser.add_argument("--check", action="store_true",
                        help="only check the kernel's shortcuts against the plain paths")
    parser.add_argument("--gym", type=int, default=3000,
                        help="DroneRange-v0 steps on random:n=200 per engine (0 skips it)")
    parser.add_argument("--engine", nargs="*", default=None,
                        help="engines to run (default: python and, where installed, native)")
    args = parser.parse_args(argv)
    chosen = args.engine or (["python", "native"] if engines.native_available()
                             else ["python"])
    if args.check:
        check_fast_paths()
        return 0
    repeats = 1 if args.quick else args.repeats
    pinned = pin_one_core() if args.pin else "single-threaded (BLAS/OpenMP threads = 1)"
    print(f"# bench_requests: frontier, paper belief, eval after every request; {pinned}")
    print(f"# numpy {np.__version__}, python {sys.version.split()[0]}, repeats {repeats}")

    header = (f"{'map':<24}{'engine':>7}{'nodes':>6}{'edges':>7}{'req':>5}{'ms/req':>8}{'plan':>7}"
              f"{'fly':>6}{'upd':>6}{'eval':>7}{'tree_us':>8}{'floor8':>7}{'ratio8':>7}"
              f"{'ratio6':>7}{'cpu8':>6}{'run_us':>7}{'rrun8':>6}{'calls':>6}{'peakMiB':>8}"
              f"{'B/edge':>7}{'rust_us':>8}{'ratio6r':>8}{'cpu6r':>6}{'heap_us':>8}")
    rows = []
    for spec, engine in ((s, e) for s in args.maps for e in chosen):
        world = load_world(spec, engine=engine)
        g = world.graph
        big = g.n_edges > 10_000
        requests = (50 if big else 200) if args.quick else (300 if big else 1000)
        run(world, 20, seed=1000)  # warm caches (imports, kernel buffers)
        walls, cpus, parts, tree_wall, tree_cpu = [], [], [], [], []
        # Floor samples during the runs (every 10th/3rd request): the same load and cache
        # state as the requests; and back to back between the runs (warm, optimistic).
        sampler = TreeSampler(world, 10 if big else 3)
        for rep in range(repeats):
            tw, tc = warm_tree_times_s(world, 20 if big else 200)
            tree_wall += tw
            tree_cpu += tc
            wall, cpu, timings = run(world, requests, seed=rep, sampler=sampler)
            walls.append(wall / requests)
            cpus.append(cpu / requests)
            parts.append({key: value / requests for key, value in timings.items()})
        with counting_dijkstra() as calls:
            run(world, min(requests, 200), seed=0)
        per_req, per_req_cpu = statistics.median(walls), statistics.median(cpus)
        t_tree, t_tree_cpu = statistics.median(tree_wall), statistics.median(tree_cpu)
        t_run = statistics.median(sampler.walls)
        part = {key: statistics.median(p[key] for p in parts) for key in parts[0]}
        floor8 = (TREES_PER_REQUEST + REACH_PER_REQUEST) * t_tree
        floor6 = TREES_PER_REQUEST * t_tree
        cpu8 = per_req_cpu / ((TREES_PER_REQUEST + REACH_PER_REQUEST) * t_tree_cpu)
        peak = peak_memory_mib(world, min(requests, 100))
        t_rust, t_rust_cpu = rust_tree_s(world, 50 if big else 5000)
        t_heap = engine_tree_s(world, 50 if big else 5000)
        rows.append((spec, engine, g.n_nodes, g.n_edges, requests, per_req * 1e3,
                     part["plan"] * 1e3, part["fly"] * 1e3, part["update"] * 1e3,
                     part["evaluate"] * 1e3,
                     t_tree * 1e6, floor8 * 1e3, per_req / floor8, per_req / floor6, cpu8,
                     t_run * 1e6, per_req / (8 * t_run),
                     calls[0] / min(requests, 200), peak, peak * 2**20 / g.n_edges,
                     t_rust * 1e6, per_req / (TREES_PER_REQUEST * t_rust),
                     per_req_cpu / (TREES_PER_REQUEST * t_rust_cpu), t_heap * 1e6))
    print()
    print(header)
    for r in rows:
        print(f"{r[0]:<24}{r[1]:>7}{r[2]:>6}{r[3]:>7}{r[4]:>5}{r[5]:>8.3f}{r[6]:>7.3f}"
              f"{r[7]:>6.3f}{r[8]:>6.3f}{r[9]:>7.3f}{r[10]:>8.1f}{r[11]:>7.3f}{r[12]:>7.2f}"
              f"{r[13]:>7.2f}{r[14]:>6.2f}{r[15]:>7.1f}{r[16]:>6.2f}{r[17]:>6.2f}{r[18]:>8.1f}"
              f"{r[19]:>7.0f}{r[20]:>8.1f}{r[21]:>8.2f}{r[22]:>6.2f}{r[23]:>8.1f}")
    print("# ms/req: wall time per request, whole run incl. set-up (median of repeats);")
    print("#   plan/fly/upd/eval: the simulator's own split (ms/req, excludes set-up);")
    print("# tree_us: one scipy Dijkstra tree, back to back between the runs (warm caches);")
    print("# floor8 = 8 calls x tree_us (6 trees + 2 reachability), ms; ratio8/ratio6 =")
    print("#   ms/req over floor8/floor6; cpu8: ratio8 in CPU time (less disturbed by other")
    print("#   load); run_us: one tree timed between requests during the runs (same load and")
    print("#   caches as the requests); rrun8 = ms/req over 8 x run_us;")
    print("# calls: scipy Dijkstra calls made per request;")
    print("# peakMiB: tracemalloc peak of a run beyond the loaded world; B/edge: per edge;")
    print("# rust_us: one tree of the native crate's binary heap, timed in Rust (the floor);")
    print("#   ratio6r = ms/req over 6 x rust_us (issue 21's target: <= 1.5); cpu6r: the same")
    print("#   in CPU time on both sides (the process's clock; steadier on a loaded machine);")
    print("# heap_us: one tree of the engine's own indexed 4-ary heap (same trees, faster).")

    for engine in chosen if args.gym else ():
        wall_rate, cpu_rate = gym_steps_per_s(load_world("random:n=200", engine=engine),
                                              300 if args.quick else args.gym)
        print(f"\nDroneRange-v0 on random:n=200 ({engine}), Frontier policy: "
              f"{wall_rate:,.0f} steps/s wall, {cpu_rate:,.0f} steps/s CPU")
    for engine in chosen if args.long else ():
        long_n = 1000 if args.quick else args.long
        world = load_world("random:n=200", engine=engine)
        runs, trees = [], []
        for rep in range(1 if args.quick else 3):
            trees += warm_tree_times_s(world, 200)[0]
            runs.append(run(world, long_n, seed=rep))
        wall = statistics.median(r[0] for r in runs)
        cpu = statistics.median(r[1] for r in runs)
        tree = statistics.median(trees)
        print(f"\n{long_n} requests on random:n=200 ({engine}), one core: {wall:.2f} s wall, "
              f"{cpu:.2f} s "
              f"CPU (median of {len(runs)}; {wall / long_n * 1e3:.3f} ms/req = "
              f"{wall / long_n / tree:.1f} warm trees of {tree * 1e6:.1f} us)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
