"""Load test of the base-station service on loopback: throughput and latency.

Starts ``dronerange serve`` as a subprocess on a fresh log for each map, then
runs ``--clients`` concurrent client threads (each its own HTTP connection)
that ask for deliveries and post the telemetry of the accepted ones, until
``--requests`` deliveries are done or ``--max-seconds`` pass. One more thread
reads ``/coverage`` throughout, to show that reads do not queue behind writes.
Prints requests/s and p50/p99 latency per endpoint.

    .venv/bin/python benchmarks/bench_service.py                 # random:n=200 + largest city
    .venv/bin/python benchmarks/bench_service.py --maps random:n=200 --clients 4
    nice .venv/bin/python benchmarks/bench_service.py --maps random:n=200 --repeats 5

With ``--repeats N`` each map runs N times on fresh logs and the table shows the
median of each figure over the runs; the machine's load average is printed before
and after, since the two cores are shared.

``--bases 1 2 4`` compares the log backends instead (docs/service.md, "Several
bases"): one base on SQLite (the floor), then 1, 2 and 4 bases, one process each,
on one PostgreSQL database (a fresh one per row, on a private server started like
the tests' in a temporary folder). The clients are spread over the bases; each delivery
is a request plus, when accepted, its report. It prints deliveries/s, the p99 of a
delivery's round trips, and the lag from a report's commit to every base's belief:
a thread per base polls its ``GET /bases`` (its own row's ``applied_seq``, live) and
records when the base first shows each ``seq``; the lag of a report is the last base's
time minus the first's (the committing base applies before it answers), to the
resolution of one poll.

    .venv/bin/python benchmarks/bench_service.py --bases 1 2 4 --maps random:n=200
"""

from __future__ import annotations

import argparse
import math
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from dronerange.configuration import random_configurations
from dronerange.maps import load_world
from dronerange.service.client import telemetry_for
from dronerange.service.state import ServiceSettings, ServiceState

TOKEN = "bench-token"


def largest_city() -> str | None:
    try:
        from dronerange.osm import city_specs
    except ImportError:
        return None
    best: tuple[int, str] | None = None
    for spec in city_specs():
        try:
            n = load_world(spec).graph.n_nodes
        except Exception:  # a city whose extract does not load is skipped
            continue
        if best is None or n > best[0]:
            best = (n, spec)
    return None if best is None else best[1]


def start_server(spec: str, folder: Path, db: str | None = None,
                 base: tuple[str, int] | None = None) -> tuple[subprocess.Popen[bytes], str]:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    name = "server" if base is None else base[0]
    log = open(folder / f"{name}.log", "wb")  # noqa: SIM115 - lives as long as the server
    extra = [] if base is None else ["--base", base[0], "--base-node", str(base[1])]
    proc = subprocess.Popen(
        [sys.executable, "-m", "dronerange.cli", "serve", "--map", spec, "--db",
         db or f"sqlite:///{folder / 'log.sqlite3'}", "--port", str(port), "--token", TOKEN,
         *extra],
        stdout=log, stderr=subprocess.STDOUT,
        env={**os.environ, "PYTHONUNBUFFERED": "1", "DRONERANGE_STATE_DIR": str(folder)})
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 120
    while True:
        if proc.poll() is not None:
            raise SystemExit(f"server exited: {(folder / f'{name}.log').read_text()}")
        try:
            if httpx.get(f"{url}/health", timeout=1).status_code == 200:
                return proc, url
        except httpx.TransportError:
            pass
        if time.monotonic() > deadline:
            raise SystemExit("server did not start in 120 s")
        time.sleep(0.05)


class Quota:
    """The requests the client threads share, until a deadline (the clock starts here)."""

    def __init__(self, requests: int, max_seconds: float) -> None:
        self.requests, self.issued = requests, 0
        self.lock = threading.Lock()  # also guards what the threads record
        self.t0 = time.perf_counter()
        self.deadline = self.t0 + max_seconds

    def take(self) -> bool:
        """Whether the calling client sends one more request."""
        if time.perf_counter() >= self.deadline:
            return False
        with self.lock:
            if self.issued >= self.requests:
                return False
            self.issued += 1
            return True


def delivery_body(world: Any, rng: np.random.Generator) -> dict[str, Any]:
    """A random request: a destination and a configuration."""
    (config,) = random_configurations(rng, 1)
    return {"destination": int(rng.choice(world.graph.destinations)),
            "payload_kg": config.payload_kg, "wind_speed": config.wind_speed,
            "wind_direction_deg": config.wind_direction_deg}


def drive(quota: Quota, clients: list[threading.Thread], watchers: list[threading.Thread],
          stop: threading.Event, *, settle_s: float = 0.0) -> float:
    """Run the clients with the watchers around them; the clients' seconds from the start.

    The watchers stop ``settle_s`` after the last client ends.
    """
    for thread in watchers + clients:
        thread.start()
    for thread in clients:
        thread.join()
    elapsed = time.perf_counter() - quota.t0
    time.sleep(settle_s)
    stop.set()
    for thread in watchers:
        thread.join()
    return elapsed


def run(spec: str, clients: int, requests: int, max_seconds: float) -> list[dict[str, Any]]:
    world = load_world(spec)
    with tempfile.TemporaryDirectory() as tmp:
        proc, url = start_server(spec, Path(tmp))
        try:
            lat: dict[str, list[float]] = {"POST /deliveries": [], "POST telemetry": [],
                                           "GET /coverage": []}
            failed = dict.fromkeys(lat, 0)
            stop = threading.Event()
            quota = Quota(requests, max_seconds)
            lock = quota.lock

            def client(seed: int) -> None:
                rng = np.random.default_rng(seed)
                with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {TOKEN}"},
                                  timeout=60) as http:
                    while quota.take():
                        body = delivery_body(world, rng)
                        a = time.perf_counter()
                        r = http.post("/deliveries", json=body)
                        b = time.perf_counter()
                        if r.status_code != 201:
                            with lock:
                                failed["POST /deliveries"] += 1
                            continue
                        answer = r.json()
                        mine = [("POST /deliveries", b - a)]
                        if answer["accepted"]:
                            report = telemetry_for(world, answer)
                            c = time.perf_counter()
                            r = http.post(f"/deliveries/{answer['id']}/telemetry", json=report)
                            if r.status_code != 200:
                                with lock:
                                    failed["POST telemetry"] += 1
                            else:
                                mine.append(("POST telemetry", time.perf_counter() - c))
                        with lock:
                            for key, value in mine:
                                lat[key].append(value)

            def reader() -> None:
                rng = np.random.default_rng(99)
                with httpx.Client(base_url=url, timeout=60) as http:
                    while not stop.is_set():
                        (config,) = random_configurations(rng, 1)
                        a = time.perf_counter()
                        r = http.get("/coverage", params={
                            "payload_kg": config.payload_kg, "wind_speed": config.wind_speed,
                            "wind_direction_deg": config.wind_direction_deg})
                        with lock:
                            if r.status_code == 200:
                                lat["GET /coverage"].append(time.perf_counter() - a)
                            else:
                                failed["GET /coverage"] += 1

            threads = [threading.Thread(target=client, args=(i,)) for i in range(clients)]
            elapsed = drive(quota, threads, [threading.Thread(target=reader)], stop)
        finally:
            proc.terminate()
            proc.wait(timeout=30)
        # Restart cost: rebuild the belief from the log just written (in this process).
        a = time.perf_counter()
        state = ServiceState(ServiceSettings(map_spec=spec, db_path=Path(tmp) / "log.sqlite3"))
        replay_s = time.perf_counter() - a
        replayed = (state.replayed_reports, state.belief.n_measurements)
        state.close()
    rows = []
    for key, values in lat.items():
        ms = np.array(values) * 1e3
        rows.append({"map": spec, "nodes": world.graph.n_nodes, "edges": world.graph.n_edges,
                     "endpoint": key, "count": len(ms), "per_s": len(ms) / elapsed,
                     "p50_ms": float(np.percentile(ms, 50)) if len(ms) else float("nan"),
                     "p99_ms": float(np.percentile(ms, 99)) if len(ms) else float("nan"),
                     "errors": failed[key], "elapsed_s": elapsed, "replay_s": replay_s,
                     "replayed": replayed})
    return rows


def _private_postgres() -> Any:
    """A throwaway PostgreSQL server like the tests' (tests/_postgres.py)."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from _postgres import INSTALL_HINT, PostgresServer, find_bin

    bindir = find_bin()
    if bindir is None:
        raise SystemExit(INSTALL_HINT)
    server = PostgresServer(bindir)
    server.start()
    return server


def _base_nodes(spec: str, count: int) -> list[tuple[str, int]]:
    """``count`` bases spread over the map (the fleet's k-means placement)."""
    from dronerange.sim.bases import place_bases

    world = load_world(spec)
    nodes = place_bases(world, count=count) if count > 1 else (world.graph.base,)
    return [(f"b{i}", int(n)) for i, n in enumerate(nodes)]


def run_bases(spec: str, db: str | None, bases: int, clients: int, requests: int,
              max_seconds: float) -> dict[str, Any]:
    """``bases`` processes on one log (``db``; None: SQLite), ``clients`` spread over them."""
    with tempfile.TemporaryDirectory() as tmp:
        placed = _base_nodes(spec, bases) if db is not None else [("b0", -1)]
        procs = []
        try:
            for name, node in placed:
                procs.append(start_server(spec, Path(tmp), db,
                                          None if db is None else (name, node)))
            urls = [url for _, url in procs]
            worlds = [load_world(spec) for _ in urls]
            from dronerange.sim.bases import base_world

            worlds = [w if db is None else base_world(w, node)
                      for w, (_, node) in zip(worlds, placed, strict=True)]
            cycle: list[float] = []
            seen: dict[int, list[float]] = {}  # seq -> first time each base showed it
            stop = threading.Event()
            quota = Quota(requests, max_seconds)
            lock = quota.lock

            def client(i: int) -> None:
                url, world = urls[i % len(urls)], worlds[i % len(urls)]
                rng = np.random.default_rng(i)
                with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {TOKEN}"},
                                  timeout=60) as http:
                    while quota.take():
                        body = delivery_body(world, rng)
                        a = time.perf_counter()
                        answer = http.post("/deliveries", json=body).json()
                        if answer.get("accepted"):
                            http.post(f"/deliveries/{answer['id']}/telemetry",
                                      json=telemetry_for(world, answer)).raise_for_status()
                        with lock:
                            cycle.append(time.perf_counter() - a)

            def watcher(b: int) -> None:  # one per base: when it shows each seq
                last = 0
                with httpx.Client(timeout=60) as http:
                    while not stop.is_set():
                        doc = http.get(f"{urls[b]}/bases").json()
                        seq = next(r["applied_seq"] for r in doc["bases"] if r["this"])
                        now = time.perf_counter()
                        with lock:
                            for s in range(last + 1, seq + 1):
                                seen.setdefault(s, [math.inf] * len(urls))[b] = now
                        last = max(last, seq)

            threads = [threading.Thread(target=client, args=(i,)) for i in range(clients)]
            watch = [threading.Thread(target=watcher, args=(b,)) for b in range(len(urls))]
            # A second after the clients: the watchers see every base catch up.
            elapsed = drive(quota, threads, watch, stop, settle_s=1.0)
        finally:
            for proc, _ in procs:
                proc.terminate()
                proc.wait(timeout=30)
    lags = [max(t) - min(t) for t in seen.values() if all(math.isfinite(v) for v in t)]
    ms = np.array(cycle) * 1e3
    return {"backend": "sqlite" if db is None else "postgresql", "bases": len(urls),
            "deliveries": len(cycle), "per_s": len(cycle) / elapsed,
            "p50_ms": float(np.percentile(ms, 50)), "p99_ms": float(np.percentile(ms, 99)),
            "lag_p50_ms": float(np.percentile(lags, 50)) * 1e3 if lags else float("nan"),
            "lag_p99_ms": float(np.percentile(lags, 99)) * 1e3 if lags else float("nan"),
            "lag_max_ms": float(max(lags)) * 1e3 if lags else float("nan"),
            "reports": len(lags)}


def bases_table(maps: list[str], counts: list[int], clients: int, requests: int,
                max_seconds: float) -> None:
    """The backends compared: SQLite (one base) against PostgreSQL with 1, 2, 4 bases."""
    server = _private_postgres()
    print(f"{clients} clients spread over the bases, {requests} deliveries a row (request + "
          f"report when accepted); {os.cpu_count()} cores; load average {_load()}")
    header = (f"{'map':16} {'backend':10} {'bases':>5} {'deliv.':>6} {'deliv/s':>8} "
              f"{'ratio':>6} {'p50 ms':>8} {'p99 ms':>8} {'lag p50':>8} {'lag p99':>8} "
              f"{'lag max':>8}")
    print(header)
    print("-" * len(header))
    try:
        for spec in maps:
            plan: list[tuple[str | None, int]] = [(None, 1)]
            plan += [(server.database(), count) for count in counts]
            floor = None
            for db, count in plan:
                r = run_bases(spec, db, count, clients, requests, max_seconds)
                floor = floor or r["per_s"]
                lag = ("" if db is None else
                       f"{r['lag_p50_ms']:8.1f} {r['lag_p99_ms']:8.1f} {r['lag_max_ms']:8.1f}")
                print(f"{spec:16} {r['backend']:10} {r['bases']:5d} {r['deliveries']:6d} "
                      f"{r['per_s']:8.1f} {r['per_s'] / floor:6.2f} {r['p50_ms']:8.1f} "
                      f"{r['p99_ms']:8.1f} {lag}", flush=True)
    finally:
        server.stop()
    print("ratio = deliveries/s over the SQLite row's; lag = ms from a report's commit to its "
          "last base's belief (1 base: 0)")
    print(f"load average after: {_load()}")


def _load() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def _median_row(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """One endpoint's figures over repeated runs: the median of each number."""
    out = dict(rows[0])
    for key in ("count", "per_s", "p50_ms", "p99_ms", "errors", "elapsed_s", "replay_s"):
        out[key] = type(rows[0][key])(np.median([r[key] for r in rows]))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", nargs="*", default=None,
                        help="map specs (default: random:n=200 and the largest city:)")
    parser.add_argument("--clients", type=int, default=8)
    parser.add_argument("--requests", type=int, default=400,
                        help="deliveries per map (all clients together)")
    parser.add_argument("--max-seconds", type=float, default=60.0)
    parser.add_argument("--repeats", type=int, default=1,
                        help="runs per map on fresh logs; the table shows medians")
    parser.add_argument("--bases", type=int, nargs="*", default=None,
                        help="compare the log backends with these numbers of bases")
    args = parser.parse_args()
    maps = args.maps
    if args.bases is not None:
        bases_table(maps or ["random:n=200"], args.bases or [1, 2, 4], args.clients,
                    args.requests, args.max_seconds)
        return
    if maps is None:
        maps = ["random:n=200"]
        city = largest_city()
        if city is not None:
            maps.append(city)
        else:
            print("no city: map data found; random map only")
    print(f"{args.clients} concurrent clients, up to {args.requests} deliveries or "
          f"{args.max_seconds:.0f} s per map, plus one /coverage reader; loopback, "
          f"SQLite WAL synchronous=FULL; {os.cpu_count()} cores; median of {args.repeats} "
          f"run(s); load average {_load()}")
    header = (f"{'map':28} {'nodes':>6} {'edges':>6} {'endpoint':18} {'count':>6} "
              f"{'req/s':>8} {'p50 ms':>8} {'p99 ms':>8} {'errors':>6}")
    print(header)
    print("-" * len(header))
    totals = []
    for spec in maps:
        runs = [run(spec, args.clients, args.requests, args.max_seconds)
                for _ in range(args.repeats)]
        rows = [_median_row([r[i] for r in runs]) for i in range(len(runs[0]))]
        for row in rows:
            print(f"{row['map']:28} {row['nodes']:6d} {row['edges']:6d} {row['endpoint']:18} "
                  f"{row['count']:6d} {row['per_s']:8.1f} {row['p50_ms']:8.2f} "
                  f"{row['p99_ms']:8.2f} {row['errors']:6d}", flush=True)
        writes = sum(r["per_s"] for r in rows if r["endpoint"].startswith("POST"))
        reports, measurements = rows[0]["replayed"]
        totals.append(f"{spec}: {writes:.1f} writes/s through the one writer "
                      f"({1e3 / writes:.2f} ms each, commit included); a restart replays "
                      f"{reports} reports ({measurements} measurements) in "
                      f"{rows[0]['replay_s']:.2f} s")
    print("req/s = completions of that endpoint over the run's wall time (all run together)")
    print(f"load average after: {_load()}")
    for line in totals:
        print(line)


if __name__ == "__main__":
    main()
