"""Tests that bite (issue 22.8), the service's: the idempotency hash and the Host check."""

from __future__ import annotations

from pathlib import Path

from fastapi.testclient import TestClient

from dronerange.service.app import create_app
from test_service_api import AUTH, make_client, reported, snapshot


def test_a_resent_report_moving_energy_between_measurements_is_409(tmp_path: Path) -> None:
    """Slip: the idempotency hash covers the total, not each measurement. The same total
    with 1 J moved from one edge's measurement to another's is a different report."""
    client, state = make_client(tmp_path)
    with client:
        answer, report = reported(client, state)
        before = snapshot(client, state)
        moved = [dict(m) for m in report["measurements"]]
        assert len(moved) >= 2
        moved[0]["energy_j"] += 1.0
        moved[1]["energy_j"] -= 1.0
        assert sum(m["energy_j"] for m in moved) == sum(
            m["energy_j"] for m in report["measurements"])
        r = client.post(f"/deliveries/{answer['id']}/telemetry", headers=AUTH,
                        json={**report, "measurements": moved})
        assert r.status_code == 409 and "already has a different" in r.json()["detail"]
        assert snapshot(client, state) == before
        again = client.post(f"/deliveries/{answer['id']}/telemetry", headers=AUTH,
                            json=report)
        assert again.status_code == 200  # the very same body is a retry


def test_a_host_header_is_matched_without_case(tmp_path: Path) -> None:
    """Slip: the Host header compared as sent. ``LocalHost:8000`` is ``localhost``."""
    _, state = make_client(tmp_path)
    app = create_app(state, token="t", allowed_hosts=["localhost"])
    with TestClient(app) as client:
        for host, status in (("localhost:8000", 200), ("LocalHost:8000", 200),
                             ("LOCALHOST", 200), ("localhost.evil:8000", 400)):
            assert client.get("/health", headers={"Host": host}).status_code == status, host
