"""Cached worlds are per thread (issue 22.6): a tree kernel is never shared by two threads.

A kernel overwrites its CSR buffers on every solve, so two threads planning on one kernel
can read each other's weights. ``load_world`` gives each thread its own kernel over the
same read-only graph, shelter and budget; two threads flying runs on one cached map give
the serial runs' rows.
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

import pandas as pd

from dronerange.maps import load_world
from dronerange.sim import SimulationSettings, simulate

SPEC = "random:n=80,seed=7"


def _in_thread(fn):  # type: ignore[no-untyped-def]
    with ThreadPoolExecutor(max_workers=1) as pool:
        return pool.submit(fn).result()


def test_another_thread_gets_its_own_kernel_on_the_same_map() -> None:
    here = load_world(SPEC)
    there = _in_thread(lambda: load_world(SPEC))
    assert there.kernel is not here.kernel
    assert there.graph is here.graph and there.shelter is here.shelter
    assert there.budget_j == here.budget_j and there.spec == here.spec
    assert load_world(SPEC) is here  # one thread keeps one world
    assert _in_thread(lambda: load_world(SPEC)) is not here


def test_two_threads_on_one_cached_world_give_the_serial_rows() -> None:
    settings = [SimulationSettings(strategy=s, requests=60, seed=seed)
                for s, seed in (("frontier", 1), ("shortest-path", 2), ("frontier", 3),
                                ("optimal", 4))]
    serial = [simulate(load_world(SPEC), s).rows for s in settings]
    start = threading.Barrier(2)

    def run(chunk: list[SimulationSettings]) -> list[pd.DataFrame]:
        world = load_world(SPEC)  # the cached map, this thread's kernel
        start.wait()  # both threads plan at once
        return [simulate(world, s).rows for s in chunk]

    with ThreadPoolExecutor(max_workers=2) as pool:
        halves = [pool.submit(run, settings[:2]), pool.submit(run, settings[2:])]
        threaded = halves[0].result() + halves[1].result()
    for one, other in zip(serial, threaded, strict=True):
        pd.testing.assert_frame_equal(one, other)
