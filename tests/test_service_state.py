"""The log is the source of truth: replay, determinism across restarts, concurrency."""

from __future__ import annotations

import json
import math
import os
import sqlite3
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from _helpers import as_report, drive, rebuild_from_log, timeless
from dronerange.belief import Belief
from dronerange.configuration import Configuration, random_configurations
from dronerange.constants import N_BUCKETS
from dronerange.service.client import telemetry_for
from dronerange.service.state import (
    ServiceSettings,
    ServiceState,
    TelemetryReport,
    belief_digest,
)
from dronerange.service.store import Measurement

SPEC = "random:n=40,seed=2"


def settings(db: Path, **options: Any) -> ServiceSettings:
    return ServiceSettings(map_spec=SPEC, db_path=db, seed=7, **options)


def assert_same_belief(a: Belief, b: Belief) -> None:
    for bucket in range(N_BUCKETS):
        for x, y in zip(a.moments(bucket), b.moments(bucket), strict=True):
            assert np.array_equal(x, y), bucket
    assert belief_digest(a) == belief_digest(b)


@pytest.mark.parametrize("belief", ["paper", "residual"])
def test_restart_rebuilds_the_same_belief_and_decisions(tmp_path: Path, belief: str) -> None:
    # One service runs 40 requests; another runs 20, restarts, then runs 20 more.
    steady = ServiceState(settings(tmp_path / "steady.db", belief=belief))
    first = drive(steady, np.random.default_rng(1), 40)
    restarted = ServiceState(settings(tmp_path / "restart.db", belief=belief))
    rng = np.random.default_rng(1)
    second = drive(restarted, rng, 20)
    restarted.close()
    restarted = ServiceState(settings(tmp_path / "restart.db", belief=belief))
    assert restarted.replayed_reports == sum(a["accepted"] for a in second)
    second += drive(restarted, rng, 20)
    assert timeless(second) == timeless(first)
    assert sum(a["accepted"] for a in first) >= 10
    assert_same_belief(restarted.belief, steady.belief)
    assert_same_belief(restarted.belief, rebuild_from_log(tmp_path / "restart.db", SPEC, belief, 7))
    assert restarted.stats() == steady.stats()
    # A fresh service on the log, stopped at any point, equals the live one.
    steady.close()
    again = ServiceState(settings(tmp_path / "steady.db", belief=belief))
    assert_same_belief(again.belief, steady.belief)
    restarted.close()
    again.close()


def test_a_failed_commit_changes_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                         ) -> None:
    state = ServiceState(settings(tmp_path / "log.db", strategy="shortest-path"))
    answers = drive(state, np.random.default_rng(3), 10)
    answer = next(a for a in answers if a["accepted"])
    fresh = state.request_delivery(answer["destination"], Configuration(
        answer["payload_kg"], answer["wind_speed"], answer["wind_direction_deg"]))
    assert fresh["accepted"]
    body = as_report(telemetry_for(state.world, fresh))
    digest, stats = belief_digest(state.belief), state.stats()

    def broken(*_args: Any, **_kwargs: Any) -> int:
        raise sqlite3.OperationalError("disk I/O error")

    monkeypatch.setattr(state.store, "insert_telemetry", broken)
    with pytest.raises(sqlite3.OperationalError):
        state.report(fresh["id"], body)
    assert belief_digest(state.belief) == digest and state.stats() == stats
    monkeypatch.undo()
    ack = state.report(fresh["id"], body)  # the drone retries: now it lands
    assert ack["measurements"] == len(body.measurements)
    state.close()


def test_concurrent_clients_never_tear_the_belief(tmp_path: Path) -> None:
    db = tmp_path / "log.db"
    state = ServiceState(settings(db))
    errors: list[BaseException] = []
    coverages: list[dict[str, Any]] = []
    stop = threading.Event()

    def writer(seed: int) -> None:
        try:
            drive(state, np.random.default_rng(seed), 12)
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    def reader(seed: int) -> None:
        # Random configurations: most buckets are not cached yet, so readers fill the
        # belief's lazy caches while decisions fill them too.
        rng = np.random.default_rng(seed)
        try:
            while not stop.is_set():
                (config,) = random_configurations(rng, 1)
                coverages.append(state.coverage(config))
        except BaseException as exc:  # pragma: no cover
            errors.append(exc)

    readers = [threading.Thread(target=reader, args=(100 + i,)) for i in range(2)]
    writers = [threading.Thread(target=writer, args=(s,)) for s in range(4)]
    for t in readers + writers:
        t.start()
    for t in writers:
        t.join()
    stop.set()
    for t in readers:
        t.join()
    assert not errors, errors[0]
    stats = state.stats()
    assert stats["deliveries"] == 48
    conn = sqlite3.connect(db)
    ids = [r[0] for r in conn.execute("SELECT id FROM deliveries ORDER BY id")]
    (n_measurements,) = conn.execute("SELECT COUNT(*) FROM measurements").fetchone()
    conn.close()
    assert ids == list(range(1, 49))
    assert n_measurements == stats["measurements"] == state.belief.n_measurements
    assert_same_belief(state.belief, rebuild_from_log(db, SPEC, "paper", 7))
    # Every read saw a consistent belief: probabilities in [0, 1] with the base certain.
    assert coverages
    for cov in coverages:
        p = np.array(cov["probability"])
        assert ((p >= 0) & (p <= 1)).all() and p[state.graph.base] == 1.0
    # The final coverage equals the one a replayed service computes.
    config = Configuration(0.3, 4.0, 100.0)
    state.close()
    replayed = ServiceState(settings(db))
    assert replayed.coverage(config) == state.coverage(config)
    replayed.close()


def test_stored_answers_are_the_answers_sent(tmp_path: Path) -> None:
    state = ServiceState(settings(tmp_path / "log.db"))
    answers = drive(state, np.random.default_rng(5), 8)
    conn = sqlite3.connect(tmp_path / "log.db")
    stored = [json.loads(a) for (a,) in conn.execute("SELECT answer FROM deliveries ORDER BY id")]
    conn.close()
    assert stored == [{k: v for k, v in a.items() if k != "ack"} for a in answers]
    for a in answers:
        got = state.delivery(a["id"])
        assert got["telemetry"] == a.get("ack")
    state.close()


def test_reads_do_not_take_the_writer_lock(tmp_path: Path) -> None:
    """While a decision or a commit holds the writer lock, every read still answers."""
    state = ServiceState(settings(tmp_path / "log.db"))
    answers = drive(state, np.random.default_rng(8), 5)
    results: dict[str, Any] = {}

    def read() -> None:
        results["coverage"] = state.coverage(Configuration(0.5, 5.0, 10.0))
        results["stats"] = state.stats()
        results["delivery"] = state.delivery(answers[0]["id"])
        results["recent"] = state.recent(3)
        results["digest"] = state.digest()

    with state.write_lock:  # a long update in progress
        reader = threading.Thread(target=read)
        reader.start()
        reader.join(timeout=60)
        finished = not reader.is_alive()
    reader.join()
    assert finished, "a read waited for the writer lock"
    assert results["stats"]["deliveries"] == 5 and len(results["recent"]) == 3
    state.close()


def _other_names(tmp_path: Path, log: Path) -> dict[str, Path]:
    """Every other way to name the same log file."""
    (tmp_path / "hard.db").hardlink_to(log)
    (tmp_path / "soft.db").symlink_to(log)
    (tmp_path / "linked").symlink_to(log.parent, target_is_directory=True)
    (tmp_path / "sub").mkdir()
    return {"same path": log, "hard link": tmp_path / "hard.db",
            "symlink": tmp_path / "soft.db", "symlinked folder": tmp_path / "linked" / log.name,
            "./.. path": tmp_path / "sub" / ".." / "." / log.parent.name / log.name}


def test_one_service_per_log_under_any_name(tmp_path: Path) -> None:
    from dronerange.service import ServiceError

    log = tmp_path / "logs" / "log.db"
    first = ServiceState(settings(log))
    answers = drive(first, np.random.default_rng(1), 8)
    for how, name in _other_names(tmp_path, log).items():
        with pytest.raises(ServiceError, match=f"process {os.getpid()} .*is already serving "
                                               "the log") as info:
            ServiceState(settings(name))
        assert str(name) in str(info.value), how
    # The refused servers changed nothing: the first one's deliveries are all there.
    assert first.store.counts().deliveries == len(answers) == 8
    assert [first.delivery(a["id"])["id"] for a in answers] == [a["id"] for a in answers]
    first.close()
    again = ServiceState(settings(tmp_path / "hard.db"))  # released on close
    assert again.store.counts().deliveries == 8 and again.stats() == first.stats()
    again.close()


def test_log_files_are_private_and_durable(tmp_path: Path) -> None:
    """Log, WAL, shared-memory index and token are 0600; the writer runs WAL, FULL sync."""
    from dronerange.service.state import resolve_token

    state = ServiceState(settings(tmp_path / "state" / "log.db"))
    drive(state, np.random.default_rng(2), 3)
    resolve_token(None, state.db_path)
    writer = state.store._writer
    assert writer.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert writer.execute("PRAGMA synchronous").fetchone()[0] == 2  # FULL
    assert writer.execute("PRAGMA foreign_keys").fetchone()[0] == 1
    folder = state.db_path.parent
    names = sorted(p.name for p in folder.iterdir())
    assert names == ["log.db", "log.db-shm", "log.db-wal", "token"]
    for path in folder.iterdir():
        assert path.stat().st_mode & 0o777 == 0o600, path
    assert folder.stat().st_mode & 0o777 == 0o700
    state.close()


def test_pragmas_are_checked_at_start(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A writer without synchronous=FULL (SIGKILL cannot tell) refuses to start."""
    from dronerange.service import ServiceError, store

    real = store.sqlite3.connect

    class Lax:
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            self.conn = real(*args, **kwargs)

        def execute(self, sql: str, *args: Any) -> Any:
            if sql == "PRAGMA synchronous=FULL":
                sql = "PRAGMA synchronous=OFF"
            return self.conn.execute(sql, *args)

        def __getattr__(self, name: str) -> Any:
            return getattr(self.conn, name)

    monkeypatch.setattr(store.sqlite3, "connect", Lax)
    with pytest.raises(ServiceError, match=r"synchronous=FULL .* has wal, 0, 1"):
        ServiceState(settings(tmp_path / "log.db"))


def test_validation_accepts_exactly_the_trip(tmp_path: Path) -> None:
    """Property: a report passes iff it lists the trip's edges, in order, each energy within
    its edge's bounds (the physics' least / K to K x the prior's upper bound), with their
    sum."""
    from hypothesis import given
    from hypothesis import settings as hsettings
    from hypothesis import strategies as st

    from dronerange.service import ServiceError

    state = ServiceState(settings(tmp_path / "log.db", strategy="shortest-path"))
    answer = next(a for a in drive(state, np.random.default_rng(2), 30)
                  if a["accepted"] and len(a["trip"]["outbound_edges"]) >= 2)
    delivery = state.store.delivery(answer["id"], writer=True)
    assert delivery is not None
    valid = [("outbound", i, e) for i, e in enumerate(delivery.outbound_edges)] + [
        ("return", i, e) for i, e in enumerate(delivery.return_edges)]
    n_edges = state.graph.n_edges
    item = st.tuples(st.sampled_from(["outbound", "return"]), st.integers(0, 6),
                     st.integers(0, n_edges - 1))

    @hsettings(max_examples=150, deadline=None)
    @given(ops=st.lists(st.tuples(st.sampled_from(["keep", "drop", "dup", "swap", "edit"]),
                                  st.integers(0, 40), item), max_size=3),
           energies=st.lists(st.floats(0, 1.25), min_size=60, max_size=60),
           scale=st.sampled_from([1.0, 1 + 2e-7, 1 + 1e-5, 0.5]))
    def check(ops: list[tuple[str, int, tuple[str, int, int]]], energies: list[float],
              scale: float) -> None:
        seq = list(valid)
        for op, at, new in ops:
            i = at % len(seq)
            if op == "drop" and len(seq) > 1:
                del seq[i]
            elif op == "dup":
                seq.insert(i, seq[i])
            elif op == "swap":
                seq[i], seq[-1] = seq[-1], seq[i]
            elif op == "edit":
                seq[i] = new
        # Energies as fractions of each edge's bound: above 1 is implausible.
        bound = state.max_edge_energy_j
        ms = tuple(Measurement(leg, idx, edge, energies[j % 60] * float(bound[edge]))
                   for j, (leg, idx, edge) in enumerate(seq))
        raw = math.fsum(m.energy_j for m in ms)
        report = TelemetryReport(ms, True, raw * scale)
        plausible = all(state.min_edge_energy_j[m.edge] <= m.energy_j <= bound[m.edge]
                        for m in ms)
        ok = (seq == valid and plausible
              and math.isclose(raw * scale, raw, rel_tol=1e-6, abs_tol=1e-9))
        try:
            state._validate(delivery, report)
            passed = True
        except ServiceError:
            passed = False
        assert passed == ok, (seq, scale)

    check()
    state.close()


def test_coverage_cache_follows_the_belief(tmp_path: Path) -> None:
    state = ServiceState(settings(tmp_path / "log.db"))
    a = state.coverage(Configuration(0.0, 0.0, 0.0))
    b = state.coverage(Configuration(0.1, 1.0, 20.0))  # the same two buckets
    assert a["probability"] == b["probability"] and b["payload_kg"] == 0.1
    drive(state, np.random.default_rng(4), 15)
    c = state.coverage(Configuration(0.1, 1.0, 20.0))
    assert c["measurements"] == state.belief.n_measurements > 0
    state.close()
    fresh = ServiceState(settings(tmp_path / "log.db"))  # replayed, empty cache
    assert fresh.coverage(Configuration(0.1, 1.0, 20.0)) == c
    assert c["probability"] != a["probability"]
    fresh.close()


def test_every_belief_call_holds_the_belief_lock(tmp_path: Path) -> None:
    """A belief's lazy caches are not thread-safe: decisions, reports and reads all lock.

    Deterministic check of the discipline (a race itself is a matter of luck): every
    ``moments`` and ``update`` call, from whichever path, finds ``belief_lock`` held.
    """
    state = ServiceState(settings(tmp_path / "log.db"))
    held: list[tuple[str, bool]] = []
    for name in ("moments", "update"):
        original = getattr(state.belief, name)

        def spy(*args: Any, _name: str = name, _original: Any = original, **kw: Any) -> Any:
            held.append((_name, state.belief_lock.locked()))
            return _original(*args, **kw)

        setattr(state.belief, name, spy)
    drive(state, np.random.default_rng(6), 10)
    state.coverage(Configuration(0.9, 9.0, 300.0))
    state.digest()
    assert {name for name, _ in held} == {"moments", "update"}
    assert all(ok for _, ok in held), [name for name, ok in held if not ok]
    state.close()


def test_replay_follows_the_order_reports_were_applied(tmp_path: Path) -> None:
    """Deterministic: reports applied out of id order are replayed in that order (seq),
    and the restarted belief is bit-identical to the live one."""
    db = tmp_path / "log.db"
    state = ServiceState(settings(db, strategy="shortest-path"))
    rng = np.random.default_rng(5)
    answers: list[dict[str, Any]] = []
    while len(answers) < 4:
        dest = int(rng.choice(state.graph.destinations))
        answer = state.request_delivery(dest, Configuration(0.0, 0.0, 0.0))
        if answer["accepted"]:
            answers.append(answer)
    order = [answers[i] for i in (2, 0, 3, 1)]
    for answer in order:
        state.report(answer["id"], as_report(telemetry_for(state.world, answer)))
    replayed = [r.delivery_id for r in state.store.replay()]
    assert replayed == [a["id"] for a in order] != sorted(replayed)
    assert [r.seq for r in state.store.replay()] == [1, 2, 3, 4]
    # Each replayed report carries its own delivery's legs, in index order.
    for (_, delivery_id, _, _, outbound, back), answer in zip(state.store.replay(), order,
                                                              strict=True):
        assert delivery_id == answer["id"]
        assert [m.edge for m in outbound] == answer["trip"]["outbound_edges"]
        assert [m.edge for m in back] == answer["trip"]["return_edges"]
        assert [m.index for m in outbound] == list(range(len(outbound)))
    live = belief_digest(state.belief)
    state.close()
    again = ServiceState(settings(db, strategy="shortest-path"))
    assert belief_digest(again.belief) == live
    again.close()
