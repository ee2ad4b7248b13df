"""The PostgreSQL log backend against a real, private server (``postgres`` fixture).

Schema migrations, the refusal of another application's database, acknowledged =
committed, ids and reports unique across processes, and the same answers and belief
as the SQLite backend for the same requests.
"""

from __future__ import annotations

import functools
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from _helpers import as_report, drive
from dronerange.errors import ConflictError, ParameterError, ServiceError
from dronerange.service.client import telemetry_for
from dronerange.service.state import ServiceSettings, ServiceState
from dronerange.service.store.postgres import MIGRATIONS, SCHEMA_VERSION

psycopg = pytest.importorskip("psycopg", reason="pip install 'dronerange[postgres]' (psycopg 3)")
SPEC = "random:n=40,seed=3"


def pg_state(url: str, base: str | None = None, node: int | None = None,
             **options: Any) -> ServiceState:
    return ServiceState(ServiceSettings(map_spec=SPEC, db_url=url, seed=7, base=base,
                                        base_node=node, **options))


def timeless(answer: dict[str, Any]) -> dict[str, Any]:
    """An answer without its wall-clock deadline (the one key that depends on the time)."""
    return {k: v for k, v in answer.items() if k != "deadline"}


def sql(url: str, query: str) -> list[tuple[Any, ...]]:
    with psycopg.connect(url, autocommit=True) as conn:
        cur = conn.execute(query)
        return [] if cur.description is None else list(cur.fetchall())


def test_the_same_requests_give_the_same_answers_and_belief_as_sqlite(
        tmp_path: Path, pg_url: str) -> None:
    lite = ServiceState(ServiceSettings(map_spec=SPEC, db_path=tmp_path / "log.sqlite3",
                                        seed=7))
    pg = pg_state(pg_url)
    try:
        answers_lite = drive(lite, np.random.default_rng(4), 30)
        answers_pg = drive(pg, np.random.default_rng(4), 30)
        assert [timeless(a) for a in answers_pg] == [timeless(a) for a in answers_lite]
        assert [a["id"] for a in answers_pg] == list(range(1, 31))
        assert sum(a["accepted"] for a in answers_pg) >= 5
        assert pg.digest() == lite.digest()
        assert pg.stats() == lite.stats()
        assert [timeless(a) for a in pg.recent(5)] == [timeless(a) for a in lite.recent(5)]
        assert timeless(pg.delivery(3)) == timeless(lite.delivery(3))
    finally:
        lite.close()
        pg.close()
    again = pg_state(pg_url)  # a restart replays the log in commit order
    try:
        assert again.digest() == pg.digest()
        assert again.replayed_reports == again.stats()["reported"]
    finally:
        again.close()


def test_a_new_database_gets_every_migration_in_order(pg_url: str) -> None:
    state = pg_state(pg_url)
    state.close()
    rows = sql(pg_url, "SELECT version, description FROM dronerange_schema ORDER BY version")
    assert rows == [(v, d) for v, d, _ in MIGRATIONS]
    assert rows[-1][0] == SCHEMA_VERSION == 2


def test_an_older_schema_is_migrated_and_keeps_its_log(pg_url: str) -> None:
    state = pg_state(pg_url)
    answers = drive(state, np.random.default_rng(1), 8)
    digest = state.digest()
    state.close()
    # Take the database back to version 1, as an older dronerange left it.
    with psycopg.connect(pg_url, autocommit=True) as conn:
        conn.execute("DROP INDEX deliveries_in_flight")
        conn.execute("DROP TABLE bases")
        conn.execute("DELETE FROM dronerange_schema WHERE version = 2")
    again = pg_state(pg_url)
    try:
        assert again.digest() == digest
        recent = again.recent(8)
        assert [r["id"] for r in recent] == [a["id"] for a in reversed(answers)]
        for row, answer in zip(recent, reversed(answers), strict=True):
            assert row["telemetry"] == answer.get("ack")
            decision = {key: v for key, v in answer.items() if key != "ack"}
            assert {key: v for key, v in row.items() if key != "telemetry"} == decision
    finally:
        again.close()
    assert [r[0] for r in sql(pg_url, "SELECT version FROM dronerange_schema")] == [1, 2]
    assert sql(pg_url, "SELECT name FROM bases") == [("default",)]


def test_a_newer_schema_is_refused(pg_url: str) -> None:
    pg_state(pg_url).close()
    sql(pg_url, "INSERT INTO dronerange_schema (version, description) VALUES (9, 'future')")
    with pytest.raises(ServiceError, match=r"schema version 9, newer than this dronerange's 2"):
        pg_state(pg_url)


def test_a_database_of_another_application_is_refused_untouched(pg_url: str) -> None:
    sql(pg_url, "CREATE TABLE invoices (id INT)")
    with pytest.raises(ServiceError, match=r"holds tables of another application \(invoices\)"
                                           r" and no dronerange log"):
        pg_state(pg_url)
    tables = sql(pg_url, "SELECT table_name FROM information_schema.tables WHERE "
                         "table_schema = 'public'")
    assert tables == [("invoices",)]


def test_other_settings_on_the_same_log_are_refused(pg_url: str) -> None:
    pg_state(pg_url).close()
    with pytest.raises(ServiceError, match=r"phi: log has '0\.95', asked for '0\.9'"):
        pg_state(pg_url, phi=0.9)


@pytest.mark.parametrize(("options", "message"), [
    ({"base": "north"}, "^base and base_node need a shared log"),
    ({"base_node": 3}, "^base and base_node need a shared log"),
    ({"db_url": "mysql://x/y"}, "a shared log is a postgresql://"),
])
def test_base_options_need_a_postgresql_log(options: dict[str, Any], message: str,
                                            tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match=message):
        ServiceSettings(map_spec=SPEC, **options)


def test_one_process_per_base_and_a_base_keeps_its_node(pg_url: str) -> None:
    north = pg_state(pg_url, "north", 5)
    try:
        with pytest.raises(ServiceError, match=r"base 'north' is already served by another "
                                               r"process \(dronerange north claim pid \d+"):
            pg_state(pg_url, "north", 5)
    finally:
        north.close()
    with pytest.raises(ServiceError, match=r"base 'north' stands at node 5 in this log; start "
                                           r"it with --base-node 5"):
        pg_state(pg_url, "north", 6)
    with pytest.raises(ParameterError, match=r"base_node 40 is not a node"):
        pg_state(pg_url, "south", 40)
    pg_state(pg_url, "north", 5).close()  # the claim died with its process: free again


def test_acknowledged_means_committed_on_the_server(pg_url: str) -> None:
    state = pg_state(pg_url)
    try:
        for answer in drive(state, np.random.default_rng(2), 10):
            seen = sql(pg_url, f"SELECT accepted, answer FROM deliveries WHERE id = {answer['id']}")
            assert seen and seen[0][0] == answer["accepted"]
        reported = sql(pg_url, "SELECT seq, delivery_id FROM telemetry ORDER BY seq")
        assert [r[0] for r in reported] == list(range(1, state.stats()["reported"] + 1))
        assert sql(pg_url, "SELECT seq FROM log_head") == [(len(reported),)]
        assert sql(pg_url, "SHOW synchronous_commit") == [("on",)]
    finally:
        state.close()


def _accepted(state: ServiceState, rng: np.random.Generator) -> dict[str, Any]:
    dests = state.graph.destinations
    while True:
        answer = state.request_delivery(int(rng.choice(dests)), _config(rng))
        if answer["accepted"]:
            return answer


def _config(rng: np.random.Generator) -> Any:
    from dronerange.configuration import random_configurations

    (config,) = random_configurations(rng, 1)
    return config


def test_delivery_ids_are_unique_across_bases(pg_url: str) -> None:
    bases = [pg_state(pg_url, name, node) for name, node in (("a", 3), ("b", 11), ("c", 20))]
    ids: list[int] = []
    lock = threading.Lock()

    def ask(state: ServiceState, seed: int) -> None:
        rng = np.random.default_rng(seed)
        for _ in range(12):
            dest = int(rng.choice(state.graph.destinations))
            answer = state.request_delivery(dest, _config(rng))
            with lock:
                ids.append(answer["id"])

    try:
        threads = [threading.Thread(target=ask, args=(s, i)) for i, s in enumerate(bases * 2)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        for s in bases:
            s.close()
    assert len(ids) == 72 and len(set(ids)) == 72
    assert sql(pg_url, "SELECT COUNT(DISTINCT id), COUNT(DISTINCT base) FROM deliveries") == [
        (72, 3)]


def _at_once(calls: list[Any]) -> list[Any]:
    """Run each call in its own thread, released together; their results in order."""
    go = threading.Barrier(len(calls))
    results: list[Any] = [None] * len(calls)

    def run(i: int) -> None:
        go.wait()
        results[i] = calls[i]()

    threads = [threading.Thread(target=run, args=(i,)) for i in range(len(calls))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return results


def test_a_report_sent_to_two_bases_at_once_is_recorded_once(pg_url: str) -> None:
    a, b = pg_state(pg_url, "a", 3), pg_state(pg_url, "b", 11)
    try:
        rng = np.random.default_rng(5)
        for _ in range(6):
            answer = _accepted(a, rng)
            body = telemetry_for(a.world, answer)
            report = as_report(body)
            results = _at_once([functools.partial(s.report, answer["id"], report)
                                for s in (a, b)])
            assert results[0] == results[1]
            rows = sql(pg_url, f"SELECT COUNT(*) FROM telemetry WHERE delivery_id = "
                               f"{answer['id']}")
            assert rows == [(1,)]
            other = {**body, "measurements": [{**body["measurements"][0],
                                               "energy_j": body["measurements"][0]["energy_j"]
                                               * 1.01}, *body["measurements"][1:]]}
            other["energy_used_j"] = sum(m["energy_j"] for m in other["measurements"])
            with pytest.raises(ConflictError, match="already has a different telemetry"):
                b.report(answer["id"], as_report(other))
        assert a.catch_up() == b.catch_up() == 6
        assert a.digest() == b.digest()
    finally:
        a.close()
        b.close()


def test_an_sqlite_log_lists_its_one_base(tmp_path: Path) -> None:
    from fastapi.testclient import TestClient

    from dronerange.service.app import create_app

    state = ServiceState(ServiceSettings(map_spec=SPEC, db_path=tmp_path / "log.sqlite3"))
    with TestClient(create_app(state, token="t")) as client:
        doc = client.get("/bases").json()
        assert doc["base"] == "default" and doc["log_seq"] == 0
        assert [(b["name"], b["node"], b["this"], b["alive"]) for b in doc["bases"]] == [
            ("default", state.graph.base, True, True)]


@pytest.mark.parametrize(("extra", "message"), [
    (("--db", "postgresql://postgres@127.0.0.1:{port}/nowhere"),
     "error: cannot connect to the log postgresql://postgres@127.0.0.1:{port}/nowhere"),
    (("--base", "north"), "error: --base and --base-node need a shared log"),
    (("--db", "postgresql://postgres@127.0.0.1:{port}/x", "--base", "no spaces"),
     "error: --base must be 1-40 letters"),
])
def test_serve_refuses_a_bad_shared_log_in_one_line(
        extra: tuple[str, ...], message: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    from _helpers import cli
    from _postgres import free_port

    port = free_port()  # nothing listens there
    monkeypatch.chdir(tmp_path)
    code, _, err = cli(capsys, monkeypatch, "serve", "--map", SPEC, "--port",
                       str(free_port()), "--token", "t",
                       *[e.format(port=port) for e in extra])
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(message.format(port=port)), err
