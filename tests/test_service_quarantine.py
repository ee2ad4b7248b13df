"""A faulty drone cannot poison the belief: per-edge bounds, residuals, quarantine (issue 24).

The two attacks found on loopback, as tests. An honest drone (0) and a faulty one (1)
share a base on a 200-node map; the faulty drone reports 50 poisoned flights:

* *deflate*: ``energy_j = 0`` on every edge (refused by the floor), and a smarter one
  just above the floor (held, then quarantined);
* *inflate*: ``0.999 x`` the ceiling on every edge (held, then quarantined).

The honest run is the same requests with the faulty drone's flights aborted, so the
two runs decide the same requests; the reachable sets must stay within a few nodes of
the honest run's, and releasing the held reports shows what the attack would have done.
"""

from __future__ import annotations

import json
import math
import sqlite3
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from _helpers import as_report
from dronerange.configuration import Configuration, random_configurations
from dronerange.errors import ServiceError
from dronerange.maps import load_world
from dronerange.service.app import create_app
from dronerange.service.client import telemetry_for
from dronerange.service.quarantine import QUARANTINE_AFTER, Z_MAX, edge_bounds
from dronerange.service.state import ServiceSettings, ServiceState, belief_digest

SPEC = "random:n=200,seed=3"
TOKEN = "t" * 32
POISONED = 50
PANEL = (Configuration(0.0, 0.0, 0.0), Configuration(0.5, 4.0, 90.0),
         Configuration(1.0, 8.0, 250.0))


def state_at(db: Path) -> ServiceState:
    return ServiceState(ServiceSettings(map_spec=SPEC, db_path=db, seed=5))


def poisoned(state: ServiceState, answer: dict[str, Any], attack: str) -> dict[str, Any]:
    """The faulty drone's report of an accepted delivery."""
    body = telemetry_for(state.world, answer)
    for m in body["measurements"]:
        if attack == "deflate":
            m["energy_j"] = 0.0
        elif attack == "deflate-floor":
            m["energy_j"] = 1.001 * float(state.min_edge_energy_j[m["edge"]])
        else:
            m["energy_j"] = 0.999 * float(state.max_edge_energy_j[m["edge"]])
    body["energy_used_j"] = math.fsum(m["energy_j"] for m in body["measurements"])
    return body


def run(db: Path, attack: str | None, *, honest_reports: int = 80) -> ServiceState:
    """Honest drone 0 and faulty drone 1 alternate until 50 poisoned reports were sent.

    ``attack`` None: the faulty drone's flights are aborted instead (the honest run).
    """
    state = state_at(db)
    rng = np.random.default_rng(11)
    sent = honest = 0
    while sent < POISONED or honest < honest_reports:
        for drone in (0, 1):
            if drone == 1 and sent >= POISONED:
                continue
            dest = int(rng.choice(state.graph.destinations))
            (config,) = random_configurations(rng, 1)
            answer = state.request_delivery(dest, config, drone_id=drone)
            if not answer["accepted"]:
                continue
            if drone == 0:
                state.report(answer["id"], as_report(telemetry_for(state.world, answer)))
                honest += 1
                continue
            sent += 1
            if attack is None:
                state.abort(answer["id"])
                continue
            try:
                ack = state.report(answer["id"], as_report(poisoned(state, answer, attack)))
            except ServiceError as exc:
                assert attack == "deflate" and "less than edge" in str(exc)
                assert f"/deliveries/{answer['id']}/abort" in str(exc)
                state.abort(answer["id"])  # the refused flight ends; the drone flies again
            else:
                assert ack["held"], ack
    return state


def reachable(state: ServiceState) -> list[set[int]]:
    return [set(state.coverage(c)["reachable"]) for c in PANEL]


@pytest.fixture(scope="module")
def honest(tmp_path_factory: pytest.TempPathFactory) -> ServiceState:
    return run(tmp_path_factory.mktemp("honest") / "log.db", None)


@pytest.mark.parametrize("attack", ["deflate", "deflate-floor", "inflate"])
def test_poisoned_reports_leave_the_reachable_sets_as_the_honest_run(
        tmp_path: Path, honest: ServiceState, attack: str) -> None:
    state = run(tmp_path / "log.db", attack)
    for ours, theirs in zip(reachable(state), reachable(honest), strict=True):
        assert len(ours ^ theirs) <= 3, (attack, len(ours), len(theirs))
    assert all(len(s) > 20 for s in reachable(honest))
    doc = state.quarantined()
    if attack == "deflate":  # refused at the door: nothing held, nobody quarantined
        assert doc["drones"] == [] and state.stats()["aborted"] == POISONED
        return
    (drone,) = doc["drones"]  # the honest drone is not listed
    assert drone["drone_id"] == 1 and drone["quarantined"]
    assert len(drone["held"]) == POISONED and drone["extreme_reports"] == POISONED
    assert all(abs(h["z"]) > Z_MAX for h in drone["held"])


def test_a_restart_rebuilds_the_quarantine_and_the_belief(tmp_path: Path) -> None:
    state = run(tmp_path / "log.db", "inflate", honest_reports=20)
    doc, digest = state.quarantined(), belief_digest(state.belief)
    state.close()
    again = state_at(tmp_path / "log.db")
    assert again.quarantined() == doc and belief_digest(again.belief) == digest
    again.close()


def test_release_learns_the_held_reports_and_discard_drops_them(tmp_path: Path,
                                                                honest: ServiceState) -> None:
    """Released, the inflated reports shrink every reachable set: the attack is real, and
    the release is logged, so a restart applies it at the same point."""
    state = run(tmp_path / "log.db", "inflate")
    with TestClient(create_app(state, token=TOKEN)) as client:
        refused = client.post("/quarantine/release", json={"drone_id": 1})
        assert refused.status_code == 401
        auth = {"Authorization": f"Bearer {TOKEN}"}
        assert client.post("/quarantine/release", json={"drone_id": 0},
                           headers=auth).status_code == 404  # nothing held for drone 0
        listed = client.get("/quarantine").json()
        assert [d["drone_id"] for d in listed["drones"]] == [1]
        assert listed["rule"]["quarantine_after"] == QUARANTINE_AFTER
        answer = client.post("/quarantine/release", json={"drone_id": 1}, headers=auth)
        assert answer.status_code == 200
        assert answer.json() == {"drone_id": 1, "action": "release", "learned": POISONED}
        assert client.get("/quarantine").json()["drones"] == []
    poisoned_sets, honest_sets = reachable(state), reachable(honest)
    for ours, theirs in zip(poisoned_sets, honest_sets, strict=True):
        assert len(ours) < len(theirs) / 2, (len(ours), len(theirs))
    digest = belief_digest(state.belief)
    state.close()
    again = state_at(tmp_path / "log.db")
    assert belief_digest(again.belief) == digest
    assert again.quarantined()["drones"] == []
    again.close()

    other = run(tmp_path / "other.db", "deflate-floor", honest_reports=20)
    assert other.settle_quarantine(1, "discard") == {"drone_id": 1, "action": "discard",
                                                     "learned": 0}
    assert other.quarantined()["drones"] == []
    with pytest.raises(ServiceError, match="not quarantined"):
        other.settle_quarantine(1, "discard")
    other.close()


def test_one_extreme_report_is_held_and_three_quarantine_the_drone(tmp_path: Path) -> None:
    state = state_at(tmp_path / "log.db")
    rng = np.random.default_rng(3)
    verdicts: list[bool] = []
    while len(verdicts) < QUARANTINE_AFTER + 2:
        dest = int(rng.choice(state.graph.destinations))
        answer = state.request_delivery(dest, Configuration(0.0, 0.0, 0.0), drone_id=4)
        if not answer["accepted"]:
            continue
        n = len(verdicts)
        # Extreme, honest, extreme, extreme (quarantined now), then honest: held too.
        bad = n in (0, 2, 3)
        body = (poisoned(state, answer, "inflate") if bad
                else telemetry_for(state.world, answer))
        ack = state.report(answer["id"], as_report(body))
        verdicts.append(ack["held"])
        quarantined = state.quarantined()["drones"][0]["quarantined"]
        assert quarantined == (n >= 3)
    assert verdicts == [True, False, True, True, True]
    assert "quarantined" in state.quarantined()["drones"][0]["held"][-1]["reason"]
    state.close()


@pytest.mark.parametrize("spec", ["random:n=60,seed=2", "random:n=60,seed=2,noise=0.1",
                                  "grid:n=6,seed=4,physics=liu,drone=m100"])
def test_true_energies_lie_within_the_bounds(spec: str) -> None:
    """Invariant: an honest drone is never refused, at any payload and wind."""
    world = load_world(spec)
    floor, ceiling = edge_bounds(world, 4.0)
    assert np.all(floor > 0) and np.all(floor < ceiling)
    rng = np.random.default_rng(0)
    drone = world.drone
    for config in random_configurations(rng, 300):
        if drone is not None and config.payload_kg > drone.max_payload_kg:
            continue  # refused at the request
        for energy in world.true_energies(config):
            assert np.all(energy >= floor) and np.all(energy <= ceiling), config


def test_calibrating_from_the_log_leaves_out_what_the_belief_held(
        tmp_path: Path, honest: ServiceState, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    from _helpers import cli
    from dronerange.calibration.servicelog import calibrate_from_db
    from dronerange.physics import resolve_drone
    from dronerange.service.trusted import learned_deliveries

    state = run(tmp_path / "log.db", "inflate")
    learned, held = learned_deliveries(state.db_path)
    honest_learned, honest_held = learned_deliveries(honest.db_path)
    assert held == POISONED and honest_held == 0
    assert learned == honest_learned  # the same honest flights, the faulty ones out
    drone = resolve_drone("m100")
    assert drone is not None
    fitted = calibrate_from_db(state.db_path, model="paper", drone=drone, trusted=learned)
    clean = calibrate_from_db(honest.db_path, model="paper", drone=drone)
    assert fitted.constants == clean.constants and fitted.heldout_mape == clean.heldout_mape
    assert fitted.warnings == [f"{POISONED} reported deliveries held out of the base's belief "
                               "(a quarantined drone's, or discarded) are left out of the fit"]
    poisoned_fit = calibrate_from_db(state.db_path, model="paper", drone=drone)
    # what the fit would have learned from them: its held-out error several times the clean one
    assert poisoned_fit.heldout_mape > 4 * clean.heldout_mape
    assert poisoned_fit.constants["b"] > 1.1 * clean.constants["b"]
    code, out, err = cli(capsys, monkeypatch, "calibrate", "--db",
                         f"sqlite:///{state.db_path}", "--model", "paper", "--json")
    assert code == 0, err
    assert f"warning: {POISONED} reported deliveries held out" in err
    assert len(json.loads(out)["flights"]) == len(learned)
    fit = tmp_path / "fit.json"
    code, out, err = cli(capsys, monkeypatch, "calibrate", "--db", str(state.db_path),
                         "--model", "paper", "--out", str(fit))
    assert code == 0 and fit.exists(), err
    assert "--prior-from-fit" not in out  # a log's fit has no covariance to widen a prior by
    broken = tmp_path / "broken.db"
    broken.write_bytes(state.db_path.read_bytes())
    with sqlite3.connect(broken) as conn:
        conn.execute("UPDATE meta SET value = 'random:n=40,physics=gone.json' WHERE key = 'map'")
    code, out, err = cli(capsys, monkeypatch, "calibrate", "--db", str(broken))
    assert code == 2 and err.startswith(f"error: {broken}: the map the log names "
                                        "(random:n=40,physics=gone.json) cannot be loaded")
    # An operator's release puts them back: the calibration then sees them too.
    state.settle_quarantine(1, "release")
    learned_after, held_after = learned_deliveries(state.db_path)
    assert held_after == 0 and learned_after > learned
