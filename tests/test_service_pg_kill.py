"""Three bases on one PostgreSQL log, four writers, 30 kill -9 trials: nothing acknowledged is lost.

Each base is a real ``dronerange serve --db postgresql://... --base NAME`` process
(forked from :mod:`_forkserve`, so a restart does not pay a fresh interpreter's
imports). Four writer threads ask random live bases for deliveries and post each
accepted delivery's telemetry to a random live base (another base than the one that
decided, often), retrying a report whose answer was lost at another base (reports are
idempotent). The test kills the bases in turn with SIGKILL, each kill once a few more
reports have been acknowledged, and restarts the killed base at once; the restarted
base must have replayed at least every report acknowledged before the kill. At the
end every acknowledged delivery and report is in the log with the answer that was
given, and the three bases, caught up, hold the belief that an independent replay of
the log in commit order gives.
"""

from __future__ import annotations

import contextlib
import json
import os
import random
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from _postgres import free_port
from dronerange.belief import make_belief
from dronerange.configuration import Configuration, random_configurations
from dronerange.maps import load_world
from dronerange.service.client import telemetry_for
from dronerange.service.state import belief_digest, prior_rng

psycopg = pytest.importorskip("psycopg", reason="pip install 'dronerange[postgres]' (psycopg 3)")
SPEC = "random:n=40,seed=3"
SEED = 7
TOKEN = "kill-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
BASES = (("north", 3), ("east", 11), ("south", 20))
TRIALS = 30
WRITERS = 4
REPORTS_PER_TRIAL = 2  # acknowledged reports between two kills


class Fleet:
    """The fork server and the three base processes it forked."""

    def __init__(self, tmp: Path, url: str) -> None:
        self.tmp = tmp
        self.url = url
        env = {**os.environ, "DRONERANGE_TOKEN": TOKEN, "DRONERANGE_STATE_DIR": str(tmp)}
        self.zygote = subprocess.Popen(
            [sys.executable, str(Path(__file__).parent / "_forkserve.py")],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd=tmp, env=env)
        self.pids: dict[str, int] = {}
        self.ports = {name: free_port() for name, _ in BASES}
        self.nodes = dict(BASES)
        self.live: set[str] = set()
        self.lock = threading.Lock()
        self.starts: dict[str, int] = {name: 0 for name, _ in BASES}

    def base_url(self, name: str) -> str:
        return f"http://127.0.0.1:{self.ports[name]}"

    def start(self, name: str) -> dict[str, Any]:
        """Fork base ``name`` and wait (bounded) until it answers; its /health."""
        self.starts[name] += 1
        log = self.tmp / f"{name}-{self.starts[name]}.log"
        args = ["serve", "--map", SPEC, "--db", self.url, "--base", name, "--base-node",
                str(self.nodes[name]), "--port", str(self.ports[name]), "--seed", str(SEED)]
        assert self.zygote.stdin is not None and self.zygote.stdout is not None
        self.zygote.stdin.write(json.dumps({"args": args, "log": str(log)}) + "\n")
        self.zygote.stdin.flush()
        self.pids[name] = int(self.zygote.stdout.readline())
        deadline = time.monotonic() + 60
        while True:
            try:
                r = httpx.get(f"{self.base_url(name)}/health", timeout=2)
                if r.status_code == 200:
                    break
            except httpx.TransportError:
                pass
            assert time.monotonic() < deadline, f"{name} not ready: {log.read_text()}"
            time.sleep(0.02)
        with self.lock:
            self.live.add(name)
        return dict(r.json())

    def kill(self, name: str) -> None:
        """SIGKILL base ``name`` (no cleanup of any kind runs in it)."""
        with self.lock:
            self.live.discard(name)
        os.kill(self.pids[name], signal.SIGKILL)
        deadline = time.monotonic() + 30
        while Path(f"/proc/{self.pids[name]}").exists():  # reaped by the kernel
            assert time.monotonic() < deadline, f"{name} did not die"
            time.sleep(0.005)

    def pick(self, rng: random.Random) -> str | None:
        with self.lock:
            live = sorted(self.live)
        return rng.choice(live) if live else None

    def close(self) -> None:
        for pid in self.pids.values():
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        if self.zygote.stdin is not None:
            self.zygote.stdin.close()
        self.zygote.wait(timeout=30)


@pytest.fixture
def fleet(tmp_path: Path, pg_url: str) -> Iterator[Fleet]:
    f = Fleet(tmp_path, pg_url)
    yield f
    f.close()


class Writer(threading.Thread):
    """One client: deliveries from random bases, each report to a random base until acked."""

    def __init__(self, fleet: Fleet, index: int, stop: threading.Event) -> None:
        super().__init__(daemon=True)
        self.fleet, self.stop_event = fleet, stop
        self.rng = random.Random(index)
        self.np_rng = np.random.default_rng(index)
        self.world = load_world(SPEC)
        self.deliveries: dict[int, dict[str, Any]] = {}  # acknowledged decisions
        self.reports: dict[int, dict[str, Any]] = {}  # acknowledged reports
        self.errors: list[str] = []
        self.client = httpx.Client(headers=AUTH, timeout=10)

    def _post(self, path: str, body: dict[str, Any]) -> tuple[str, httpx.Response] | None:
        name = self.fleet.pick(self.rng)
        if name is None:
            return None
        try:
            return name, self.client.post(f"{self.fleet.base_url(name)}{path}", json=body)
        except httpx.TransportError:  # the base died under the request: unacknowledged
            return None

    def run(self) -> None:
        while not self.stop_event.is_set():
            (config,) = random_configurations(self.np_rng, 1)
            body = {"destination": int(self.rng.choice(range(1, 39))),
                    "payload_kg": config.payload_kg, "wind_speed": config.wind_speed,
                    "wind_direction_deg": config.wind_direction_deg}
            done = self._post("/deliveries", body)
            if done is None:
                continue
            base, r = done
            if r.status_code == 422 and "is the base" in r.text:
                continue  # this destination is the base that was asked
            if r.status_code != 201:
                self.errors.append(f"POST /deliveries at {base}: {r.status_code} {r.text}")
                continue
            answer = r.json()
            self.deliveries[answer["id"]] = answer
            if not answer["accepted"]:
                continue
            report = telemetry_for(self.world, answer)
            for _ in range(50):  # until some base acknowledges it
                sent = self._post(f"/deliveries/{answer['id']}/telemetry", report)
                if sent is None:
                    time.sleep(0.01)
                    continue
                base, ack = sent
                if ack.status_code == 200:
                    self.reports[answer["id"]] = ack.json()
                    break
                if ack.status_code != 503:
                    self.errors.append(f"telemetry at {base}: {ack.status_code} {ack.text}")
                    break


def replay_digest(url: str) -> tuple[int, str]:
    """An independent replay of the log with plain SQL: (reports, belief digest)."""
    belief = make_belief("paper", load_world(SPEC).graph, prior_rng(SEED))
    with psycopg.connect(url) as conn:
        reports = conn.execute(
            "SELECT t.delivery_id, d.payload_kg, d.wind_speed, d.wind_direction_deg"
            " FROM telemetry t JOIN deliveries d ON d.id = t.delivery_id ORDER BY t.seq"
        ).fetchall()
        for delivery_id, p, s, d in reports:
            config = Configuration(p, s, d)
            for leg, leg_config in (("outbound", config), ("return", config.empty())):
                rows = conn.execute("SELECT edge, energy_j FROM measurements WHERE"
                                    " delivery_id = %s AND leg = %s ORDER BY idx",
                                    (delivery_id, leg)).fetchall()
                belief.update(leg_config, [r[0] for r in rows], [r[1] for r in rows])
    return len(reports), belief_digest(belief)


def test_kill_9_of_any_base_loses_nothing_acknowledged(fleet: Fleet, pg_url: str) -> None:
    for name, _ in BASES:
        fleet.start(name)
    stop = threading.Event()
    writers = [Writer(fleet, i, stop) for i in range(WRITERS)]
    for w in writers:
        w.start()

    def acked() -> int:
        return sum(len(w.reports) for w in writers)

    try:
        for trial in range(TRIALS):
            target = acked() + REPORTS_PER_TRIAL
            deadline = time.monotonic() + 60
            while acked() < target:  # some progress between two kills
                assert time.monotonic() < deadline, f"trial {trial}: writers stalled " \
                    f"{[e for w in writers for e in w.errors][:3]}"
                time.sleep(0.005)
            name = BASES[trial % len(BASES)][0]
            before = acked()
            fleet.kill(name)
            health = fleet.start(name)
            # The restarted base replayed every report acknowledged before its death.
            assert health["replayed_reports"] >= before, (trial, health, before)
    finally:
        stop.set()
        for w in writers:
            w.join(timeout=60)
    errors = [e for w in writers for e in w.errors]
    assert errors == []

    deliveries = {k: v for w in writers for k, v in w.deliveries.items()}
    reports = {k: v for w in writers for k, v in w.reports.items()}
    assert len(reports) >= TRIALS * REPORTS_PER_TRIAL
    with psycopg.connect(pg_url) as conn:
        logged = dict(conn.execute("SELECT id, answer FROM deliveries").fetchall())
        told = dict(conn.execute("SELECT delivery_id, answer FROM telemetry").fetchall())
        head = conn.execute("SELECT seq FROM log_head").fetchone()[0]
    # Every acknowledged delivery and report is in the log, with the answer given.
    assert all(json.loads(logged[i]) == a for i, a in deliveries.items())
    assert all(json.loads(told[i]) == a for i, a in reports.items())
    assert head == len(told) >= len(reports)

    # Every base catches up to the log head and holds the replayed belief.
    count, digest = replay_digest(pg_url)
    assert count == head
    beliefs = {}
    for name, _ in BASES:
        deadline = time.monotonic() + 30
        while True:
            doc = httpx.get(f"{fleet.base_url(name)}/belief").json()
            if doc["seq"] == head:
                break
            assert time.monotonic() < deadline, f"{name} stuck at {doc['seq']} of {head}"
            time.sleep(0.02)
        beliefs[name] = doc["digest"]
    assert set(beliefs.values()) == {digest}
    listed = httpx.get(f"{fleet.base_url('north')}/bases").json()
    assert [(b["name"], b["node"]) for b in listed["bases"]] == sorted(
        (n, node) for n, node in BASES)
    assert sum(fleet.starts.values()) == TRIALS + len(BASES)
