"""Four drones against one server, SIGKILL mid-stream: the restart replays the same belief,
and a new ``fly --drones 4`` settles the flights left in the air and resumes.

The server and ``fly --drones 4`` run as separate processes through the real command line;
each drone holds its report for its trip's flight time (scaled), so deliveries of different
drones are in flight together and their reports commit interleaved.
"""

from __future__ import annotations

import itertools
import json
import os
import re
import signal
import sqlite3
from pathlib import Path
from typing import Any

import httpx

from _helpers import rebuild_from_log
from dronerange.maps import load_world
from dronerange.service.client import telemetry_for
from dronerange.service.state import belief_digest
from test_service_reliability import SEED, SPEC, Server, fly, servers  # noqa: F401


def test_four_drones_sigkill_mid_stream_replays_the_commit_order(
        tmp_path: Path, servers: list[Server]) -> None:  # noqa: F811
    db = tmp_path / "state" / "log.sqlite3"
    first = Server(tmp_path, db, "first")
    servers.append(first)
    found = re.search(r"shown only now\): (\S+)", first.output())
    assert found, first.output()
    token = found.group(1)
    client = fly(first, token, "--map", SPEC, "--requests", "4000", "--seed", "5", "--drones",
                 "4", "--time-scale", "0.002", "--jsonl")
    assert client.stdout is not None
    acked: list[dict[str, Any]] = []
    for line in client.stdout:
        record = json.loads(line)
        if record.get("acknowledged"):
            acked.append(record)
        if len(acked) >= 40 and len({r["drone_id"] for r in acked}) == 4:
            os.kill(first.proc.pid, signal.SIGKILL)
            first.proc.wait()
            break
    assert first.proc.returncode == -signal.SIGKILL, (
        f"the stream ended before the kill: {client.stderr.read() if client.stderr else ''}")
    assert client.wait(timeout=60) == 2

    conn = sqlite3.connect(db)
    committed = conn.execute("SELECT t.delivery_id, d.answer FROM telemetry t JOIN deliveries d"
                             " ON d.id = t.delivery_id ORDER BY t.seq").fetchall()
    in_air = conn.execute("SELECT d.id, d.answer FROM deliveries d WHERE d.accepted = 1 AND"
                          " d.id NOT IN (SELECT delivery_id FROM telemetry) ORDER BY d.id"
                          ).fetchall()
    conn.close()
    ids = [row[0] for row in committed]
    drones = [json.loads(row[1])["drone_id"] for row in committed]
    # Reports committed out of delivery order, drones interleaved: a real fleet stream.
    assert ids != sorted(ids)
    assert sum(a != b for a, b in itertools.pairwise(drones)) > len(drones) // 4
    assert {r["id"] for r in acked} <= set(ids)

    second = Server(tmp_path, db, "second")
    servers.append(second)
    # The belief after the restart is the log replayed in commit order, array for array.
    assert httpx.get(f"{second.url}/belief").json()["digest"] == belief_digest(
        rebuild_from_log(db, SPEC, "paper", SEED))
    # The fleet board is rebuilt: the deliveries that were in the air, on their drones.
    board = httpx.get(f"{second.url}/fleet").json()
    assert [f["delivery_id"] for f in board["flights"]] == [row[0] for row in in_air]
    assert board["drones_in_flight"] == sorted({json.loads(a)["drone_id"] for _, a in in_air})
    assert len(board["flights"]) <= 4
    # A drone still in the air is refused; a free one flies on.
    headers = {"Authorization": f"Bearer {token}"}
    busy = board["drones_in_flight"]
    if len(busy) == 4:  # every drone was in the air at the kill: land one to free it
        flight = board["flights"][0]
        answer = httpx.get(f"{second.url}/deliveries/{flight['delivery_id']}").json()
        landed = httpx.post(f"{second.url}/deliveries/{flight['delivery_id']}/telemetry",
                            json=telemetry_for(load_world(SPEC), answer), headers=headers)
        assert landed.status_code == 200
        busy = httpx.get(f"{second.url}/fleet").json()["drones_in_flight"]
        assert flight["drone_id"] not in busy
    free = next(d for d in range(4) if d not in busy)
    body = {"destination": 1, "payload_kg": 0.1, "wind_speed": 1.0, "wind_direction_deg": 0.0}
    ok = httpx.post(f"{second.url}/deliveries", json={**body, "drone_id": free},
                    headers=headers)
    assert ok.status_code == 201 and ok.json().get("drone_id") == free
    if busy:
        refused = httpx.post(f"{second.url}/deliveries", json={**body, "drone_id": busy[0]},
                             headers=headers)
        assert refused.status_code == 409 and "is flying delivery" in refused.json()["detail"]
    # A new `fly --drones 4` settles the flights its drones left in the air, then flies on.
    left = httpx.get(f"{second.url}/fleet").json()["flights"]
    resumed = fly(second, token, "--map", SPEC, "--requests", "8", "--seed", "6", "--drones",
                  "4", "--json")
    out, err = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, err
    assert json.loads(out.strip().splitlines()[-1])["settled"] == len(left) >= 1
    assert httpx.get(f"{second.url}/fleet").json()["in_flight"] == 0
    for flight in left:  # each re-reported with its trip's true energies, not aborted
        tel = httpx.get(f"{second.url}/deliveries/{flight['delivery_id']}").json()["telemetry"]
        assert tel["measurements"] == len(flight["outbound_edges"] + flight["return_edges"])
    second.stop()
