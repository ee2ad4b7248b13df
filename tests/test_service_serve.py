"""``dronerange serve`` as a user and an attacker meet it: every bad option or path is one
line and exit 2 before any file exists; a live server keeps to its Host allow-list, sends
security headers and drops clients that never finish a request."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from dronerange.service.serving import exposure_warnings
from dronerange.service.settings import ServiceSettings
from test_service_reliability import env, free_port, run_cli

SPEC = "grid:n=4"


def serve_args(db: Path, *extra: str) -> tuple[str, ...]:
    return ("serve", "--map", SPEC, "--db", f"sqlite:///{db}", *extra)


def refused(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
            *args: str) -> str:
    code, out, err = run_cli(capsys, monkeypatch, *args)
    assert (code, out) == (2, ""), (code, out, err)
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    return err


def test_bad_options_and_paths_leave_nothing_behind(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("DRONERANGE_TOKEN", raising=False)
    (tmp_path / "afile").write_text("x")
    db = tmp_path / "state" / "log.db"
    cases = [
        (serve_args(db, "--port", "70000"), "--port must be in 1..65535, got 70000"),
        (serve_args(db, "--port", "0"), "--port must be in 1..65535"),
        (serve_args(db, "--log-level", "bogus"), "--log-level must be one of"),
        (serve_args(db, "--max-energy-factor", "0.5"), "--max-energy-factor must be"),
        (serve_args(db, "--request-timeout", "0"), "--request-timeout must be a positive"),
        (serve_args(db, "--seed", "-1"), "--seed must be in [0, 2**63)"),
        (serve_args(db, "--belief", "nosuch"), "unknown belief 'nosuch'"),
        (serve_args(db, "--strategy", "nosuch"), "unknown strategy 'nosuch'"),
        (serve_args(tmp_path / "afile" / "log.db"), "afile is a file, not a folder"),
        (serve_args(tmp_path), "is not a regular file"),
    ]
    for args, message in cases:
        assert message in refused(capsys, monkeypatch, *args), args
    assert not (tmp_path / "state").exists()
    # A token path that is a folder, a symlink, or someone else's file.
    state = tmp_path / "state"
    state.mkdir(mode=0o700)
    (state / "token").mkdir()
    assert "is a folder" in refused(capsys, monkeypatch, *serve_args(db))
    (state / "token").rmdir()
    (tmp_path / "real-token").write_text("secret\n")
    (tmp_path / "real-token").chmod(0o600)
    (state / "token").symlink_to(tmp_path / "real-token")
    assert "is a symbolic link" in refused(capsys, monkeypatch, *serve_args(db))
    (state / "token").unlink()
    (state / "token").write_text("secret\n")
    (state / "token").chmod(0o600)
    if os.geteuid() == 0:
        os.chown(state / "token", 65534, 65534)
        assert "belongs to uid 65534" in refused(capsys, monkeypatch, *serve_args(db))
        os.chown(state / "token", 0, 0)
    assert sorted(p.name for p in state.iterdir()) == ["token"]  # no log was made


def test_unreadable_and_read_only_files_are_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    """As root, permission bits stop nothing, so the kernel's answer (``os.access``) is
    stood in for; as another user the real bits are used."""
    monkeypatch.delenv("DRONERANGE_TOKEN", raising=False)
    state = tmp_path / "state"
    state.mkdir(mode=0o700)
    db = state / "log.db"
    denied: set[tuple[Path, int]] = set()
    if os.geteuid() == 0:
        real = os.access
        monkeypatch.setattr(os, "access", lambda p, mode, **kw: (
            False if any(Path(p) == d and mode & m for d, m in denied)
            else real(p, mode, **kw)))
    token = state / "token"
    token.write_text("secret\n")
    token.chmod(0o000)
    denied.add((token, os.R_OK))
    assert "cannot read the token file" in refused(capsys, monkeypatch, *serve_args(db))
    token.unlink()
    denied.clear()
    # A log that exists but is read-only: refused at the start, not 503 for ever.
    db.write_bytes(b"")
    db.chmod(0o400)
    denied.add((db, os.W_OK))
    assert "is read-only" in refused(capsys, monkeypatch, *serve_args(db, "--token", "t"))
    db.unlink()
    denied.clear()
    # A folder that cannot be written.
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    denied.add((locked, os.W_OK))
    err = refused(capsys, monkeypatch, *serve_args(locked / "sub" / "log.db", "--token", "t"))
    assert "is not writable" in err
    assert list(locked.iterdir()) == []


def test_a_busy_port_is_one_line_and_no_log(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        err = refused(capsys, monkeypatch,
                      *serve_args(tmp_path / "state" / "log.db", "--port", str(port),
                                  "--token", "t"))
    assert f"port {port} on 127.0.0.1 is already in use" in err
    assert not (tmp_path / "state").exists()


def test_exposure_warnings() -> None:
    settings = ServiceSettings(map_spec=SPEC)
    assert exposure_warnings("127.0.0.1", settings) == []
    assert exposure_warnings("localhost", settings) == []
    assert exposure_warnings("::1", settings) == []
    public = exposure_warnings("0.0.0.0", settings)
    assert any("reads (map, coverage, deliveries) are public" in w for w in public)
    assert any("token travels in clear text" in w for w in public)
    private = exposure_warnings("192.0.2.1", ServiceSettings(map_spec=SPEC,
                                                             private_reads=True))
    assert not any("are public" in w for w in private) and len(private) == 2


@pytest.fixture
def live(tmp_path: Path) -> Iterator[tuple[str, int, subprocess.Popen[bytes]]]:
    port = free_port()
    log = tmp_path / "serve.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "dronerange.cli", *serve_args(
                tmp_path / "state" / "log.db", "--port", str(port), "--token", "t0k3n",
                "--request-timeout", "1")],
            stdout=out, stderr=subprocess.STDOUT, cwd=tmp_path, env=env())
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while True:
        assert proc.poll() is None, log.read_text()
        try:
            if httpx.get(f"{url}/health", timeout=1).status_code == 200:
                break
        except httpx.TransportError:
            pass
        assert time.monotonic() < deadline, log.read_text()
        time.sleep(0.05)
    yield url, port, proc
    proc.terminate()
    proc.wait(timeout=20)


def test_live_server_hosts_headers_and_slow_clients(
        live: tuple[str, int, subprocess.Popen[bytes]]) -> None:
    url, port, _ = live
    ok = httpx.get(f"{url}/health")
    assert ok.status_code == 200
    for name, value in (("x-content-type-options", "nosniff"), ("x-frame-options", "DENY")):
        assert ok.headers[name] == value
    assert "default-src 'self'" in ok.headers["content-security-policy"]
    assert "server" not in ok.headers
    # Any loopback name or address (a server on --host 127.0.0.2 is asked for that).
    for host in ("localhost", f"localhost:{port}", f"127.0.0.1:{port}", f"[::1]:{port}",
                 f"127.0.0.2:{port}", "127.1.2.3", "[::1]"):
        assert httpx.get(f"{url}/health", headers={"Host": host}).status_code == 200, host
    # uvicorn's own answer to a request it cannot parse carries the headers too.
    with socket.create_connection(("127.0.0.1", port), timeout=15) as conn:
        conn.sendall(b"NOT HTTP AT ALL\r\n\r\n")
        raw = b""
        while chunk := conn.recv(4096):
            raw += chunk
    head = raw.split(b"\r\n\r\n", 1)[0].lower()
    assert head.startswith(b"http/1.1 400") and b"x-frame-options: deny" in head, raw
    assert b"content-security-policy: default-src 'self'" in head
    # DNS rebinding: a foreign name resolving to this machine is refused, headers still set.
    bad = httpx.get(f"{url}/map", headers={"Host": "evil.example"})
    assert bad.status_code == 400 and "not served here" in bad.json()["detail"]
    assert bad.headers["x-frame-options"] == "DENY"
    # A client that starts a request and never finishes it is disconnected.
    for partial in (b"GET /health HTTP/1.1\r\nHost: localhost\r\n",
                    b"POST /deliveries HTTP/1.1\r\nHost: localhost\r\n"
                    b"Authorization: Bearer t0k3n\r\n"
                    b"Content-Length: 50\r\n\r\n{\"destination\""):
        with socket.create_connection(("127.0.0.1", port), timeout=15) as conn:
            conn.sendall(partial)
            started = time.monotonic()
            assert conn.recv(1024) == b""  # closed by the server, no answer
            assert time.monotonic() - started < 10
    # A complete request on a fresh connection is still answered.
    assert httpx.get(f"{url}/health").status_code == 200


def test_a_second_serve_on_another_name_of_a_live_log_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A real server process holds the log; a hard link or a symlink to it is refused with
    one line naming that process, and the server's deliveries are untouched."""
    from test_service_reliability import SPEC as LIVE_SPEC
    from test_service_reliability import Server

    log = tmp_path / "state" / "log.sqlite3"
    first = Server(tmp_path, log, "first")
    try:
        token = (log.parent / "token").read_text().strip()
        for dest in (1, 2, 3):
            r = httpx.post(f"{first.url}/deliveries", headers={"Authorization": f"Bearer {token}"},
                           json={"destination": dest, "payload_kg": 0.0, "wind_speed": 0.0,
                                 "wind_direction_deg": 0.0})
            assert r.status_code == 201, r.text
        (tmp_path / "hard.sqlite3").hardlink_to(log)
        (tmp_path / "soft.sqlite3").symlink_to(log)
        for name in ("hard.sqlite3", "soft.sqlite3"):
            err = refused(capsys, monkeypatch, "serve", "--map", LIVE_SPEC, "--seed", "11",
                          "--db", f"sqlite:///{tmp_path / name}", "--port",
                          str(free_port()), "--token", token)
            assert f"process {first.proc.pid} " in err and "is already serving the log" in err
        assert httpx.get(f"{first.url}/stats").json()["deliveries"] == 3
    finally:
        first.stop()


def test_fly_refuses_bad_numbers_before_connecting(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    for args, message in ((("--retries", "-1"), "--retries must be >= 0, got -1"),
                          (("--seed", "-1"), "--seed must be in [0, 2**63), got -1"),
                          (("--requests", "0"), "--requests must be >= 1"),
                          (("--physics", "nosuch"), "unknown energy model 'nosuch'"),
                          (("--drone", "nosuch"), "unknown drone 'nosuch'")):
        err = refused(capsys, monkeypatch, "fly", "--server", "http://127.0.0.1:9",
                      "--map", SPEC, *args)
        assert message in err, err
    for args, message in ((("--map", "nosuch:1"), "unknown map kind 'nosuch'"),
                          (("--physics", "liu"), "give them with --map SPEC")):
        err = refused(capsys, monkeypatch, "fly", "--server", "http://127.0.0.1:9", *args)
        assert message in err and "cannot talk" not in err, err


def test_allowed_hosts_with_ports_and_errors_with_headers(tmp_path: Path) -> None:
    from fastapi.testclient import TestClient

    from dronerange.service.app import create_app
    from dronerange.service.state import ServiceState

    state = ServiceState(ServiceSettings(map_spec=SPEC, db_path=tmp_path / "log.db"))
    app = create_app(state, token="t0k3n", allowed_hosts=["base.example:8443",
                                                          "plain.example", "loopback"])

    @app.get("/boom", include_in_schema=False)
    def boom() -> None:
        raise RuntimeError("a bug")

    with TestClient(app, raise_server_exceptions=False) as client:
        for host, status in (("base.example:8443", 200), ("BASE.example:8443", 200),
                             ("base.example:9999", 400), ("base.example", 400),
                             ("plain.example", 200), ("plain.example:81", 200),
                             ("127.0.0.5:1", 200), ("evil.example", 400)):
            answer = client.get("/health", headers={"Host": host})
            assert answer.status_code == status, host
            assert answer.headers["x-frame-options"] == "DENY"
        crash = client.get("/boom", headers={"Host": "plain.example"})
        assert crash.status_code == 500 and crash.headers["x-frame-options"] == "DENY"
        assert "default-src 'self'" in crash.headers["content-security-policy"]
