"""Storage truth and reads beside a stalled disk (issue 24 items 5 and 6).

* A log deleted or replaced while the server runs refuses writes (503, one log line)
  instead of acknowledging into an unlinked inode.
* An SQLite file of another application is refused and left as it was.
* Paths with ``#`` and ``?`` open the file they name (escaped URIs).
* A write stuck on a frozen disk holds the writer lock: other writes answer 503 with
  ``Retry-After`` after ``--write-timeout``, every read (``/health`` included) answers.
"""

from __future__ import annotations

import logging
import sqlite3
import threading
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from _helpers import as_report
from dronerange.calibration.servicelog import read_db
from dronerange.configuration import Configuration
from dronerange.errors import ServiceError, StorageError
from dronerange.service.app import create_app
from dronerange.service.client import telemetry_for
from dronerange.service.operator import RateLimit
from dronerange.service.state import ServiceSettings, ServiceState

SPEC = "grid:n=6,seed=4"
TOKEN = "storage-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
CALM = Configuration(0.0, 0.0, 0.0)
REQUEST = {"payload_kg": 0.0, "wind_speed": 0.0, "wind_direction_deg": 0.0}


def state_at(db: Path, **options: Any) -> ServiceState:
    return ServiceState(ServiceSettings(map_spec=SPEC, db_path=db, seed=1,
                                        strategy="shortest-path", **options))


def flown(state: ServiceState, count: int) -> None:
    for dest in state.graph.destinations[:count]:
        answer = state.request_delivery(int(dest), CALM)
        if answer["accepted"]:
            state.report(answer["id"], as_report(telemetry_for(state.world, answer)))


@pytest.mark.parametrize("how", ["deleted", "replaced"])
def test_a_log_gone_from_its_path_refuses_writes(tmp_path: Path, how: str,
                                                 caplog: pytest.LogCaptureFixture) -> None:
    db = tmp_path / "log.sqlite3"
    state = state_at(db)
    flown(state, 3)
    before = state.stats()
    if how == "deleted":
        db.unlink()
    else:
        other = tmp_path / "other.sqlite3"
        other.write_bytes(b"")
        other.replace(db)
    with caplog.at_level(logging.ERROR, logger="dronerange.service"):
        for _ in range(3):
            with pytest.raises(StorageError, match="deleted or replaced") as refused:
                state.request_delivery(int(state.graph.destinations[0]), CALM)
    assert "/proc/" in str(refused.value) and "nothing was recorded" in str(refused.value)
    assert len([r for r in caplog.records if "deleted or replaced" in r.message]) == 1
    assert state.stats() == before  # nothing counted, nothing acknowledged
    with TestClient(create_app(state, token=TOKEN)) as client:
        answer = client.post("/deliveries", headers=AUTH, json={**REQUEST, "destination": 1})
        assert answer.status_code == 503 and answer.headers["Retry-After"]
        assert client.get("/health").status_code == 200


def test_an_sqlite_file_of_another_application_is_refused_untouched(tmp_path: Path) -> None:
    db = tmp_path / "app.sqlite3"
    conn = sqlite3.connect(db)
    conn.execute("CREATE TABLE users (id INTEGER PRIMARY KEY, name TEXT)")
    conn.execute("INSERT INTO users (name) VALUES ('ada')")
    conn.commit()
    conn.close()
    db.chmod(0o644)
    raw = db.read_bytes()
    with pytest.raises(ServiceError, match="not a dronerange log"):
        state_at(db)
    assert db.read_bytes() == raw  # not switched to WAL, no table added
    assert sorted(p.name for p in tmp_path.iterdir()) == ["app.sqlite3"]


def test_our_own_log_killed_before_its_meta_was_written_opens(tmp_path: Path) -> None:
    db = tmp_path / "log.sqlite3"
    state_at(db).close()
    conn = sqlite3.connect(db)
    conn.execute("DELETE FROM meta")
    conn.commit()
    conn.close()
    state_at(db).close()


def test_paths_with_uri_characters_open_the_file_they_name(tmp_path: Path) -> None:
    folder = tmp_path / "a#b?mode=rw%20"
    db = folder / "log#1?x.sqlite3"
    state = state_at(db)
    flown(state, 4)
    reported = state.stats()["reported"]
    assert reported > 0
    state.close()
    spec, rows = read_db(db)  # `calibrate --db`
    assert spec == state.world.spec and len({r[0] for r in rows}) == reported
    state = state_at(db)  # the server's reader connections too
    assert state.recent(2) and state.replayed_reports > 0
    state.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == [folder.name]
    assert {p.name for p in folder.iterdir()} <= {db.name, "token", db.name + "-wal",
                                                   db.name + "-shm"}


def test_reads_answer_while_a_write_is_stuck_on_the_disk(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    state = state_at(tmp_path / "log.sqlite3", write_timeout_s=0.2)
    flown(state, 3)
    frozen, inside = threading.Event(), threading.Event()
    real = state.store.insert_delivery

    def stalled(*args: Any, **kwargs: Any) -> None:  # a frozen file system
        inside.set()
        frozen.wait(30)
        real(*args, **kwargs)

    monkeypatch.setattr(state.store, "insert_delivery", stalled)
    with TestClient(create_app(state, token=TOKEN)) as client:
        stuck: dict[str, Any] = {}
        writer = threading.Thread(target=lambda: stuck.setdefault("answer", client.post(
            "/deliveries", headers=AUTH, json={**REQUEST, "destination": 2})))
        writer.start()
        assert inside.wait(30)
        refused = client.post("/deliveries", headers=AUTH,
                              json={**REQUEST, "destination": 3})
        assert refused.status_code == 503 and refused.headers["Retry-After"] == "5"
        assert "has not accepted a write for 0.2 s" in refused.json()["detail"]
        for path in ("/health", "/stats", "/fleet", "/quarantine", "/belief", "/map",
                     "/deliveries", "/coverage", "/history", "/view"):
            assert client.get(path).status_code == 200, path
        frozen.set()
        writer.join(30)
        assert stuck["answer"].status_code == 201  # the stuck write completes, acknowledged


def test_the_rate_limit_is_a_token_bucket_per_client() -> None:
    limit = RateLimit(3, 2.0)
    assert [limit.take("a", 0.0) for _ in range(3)] == [0.0, 0.0, 0.0]
    assert limit.take("a", 0.0) == pytest.approx(2.0)
    assert limit.take("b", 0.0) == 0.0  # another client has its own bucket
    assert limit.take("a", 1.0) == pytest.approx(1.0)
    assert limit.take("a", 2.0) == 0.0  # refilled one token in 2 s
    assert limit.take("a", 2.0) > 0


def test_history_computations_are_rate_limited_per_client(tmp_path: Path) -> None:
    from dronerange.service.operator import HISTORY_BURST

    state = state_at(tmp_path / "log.sqlite3")
    flown(state, 3)
    with TestClient(create_app(state, token=TOKEN)) as client:
        phis = [0.5 + i / 100 for i in range(HISTORY_BURST + 1)]
        codes = [client.get("/history", params={"phi": phi}).status_code for phi in phis]
        assert codes == [200] * HISTORY_BURST + [429]
        again = client.get("/history", params={"phi": phis[0]})  # cached: free
        assert again.status_code == 200
        late = client.get("/history", params={"phi": 0.9})
        assert late.status_code == 429 and int(late.headers["Retry-After"]) >= 1
