"""Hostile input files (issue 24 item 6): beliefs, drone profiles, physics models.

Each bad file is refused by the real CLI with exit 2 and one line that names it, never
an "internal error", and a bad belief never loads silently.
"""

from __future__ import annotations

import io
import json
import pickle
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from _helpers import cli
from dronerange.belief import load_belief, make_belief, save_belief
from dronerange.belief.io import max_belief_bytes
from dronerange.errors import BeliefFileError
from dronerange.maps import load_world

MAP = "random:n=30,seed=2"


@pytest.fixture
def run(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
        ) -> Callable[..., tuple[int, str, str]]:
    return lambda *args: cli(capsys, monkeypatch, *args)


def refused(run: Callable[..., tuple[int, str, str]], path: Path, *args: str) -> str:
    command = ("reachable", "--map", MAP) if args[0] == "--load-belief" else (
        "simulate", "--map", MAP, "--requests", "3")
    code, _, err = run(*command, *args)
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and str(path) in lines[0], err
    assert "internal error" not in err and "Traceback" not in err
    return lines[0]


def good_state() -> dict[str, np.ndarray]:
    world = load_world(MAP)
    belief = make_belief("paper", world.graph, np.random.default_rng(0))
    buf = io.BytesIO()
    meta = {"meta_format": "dronerange-belief/1", "meta_belief": "paper",
            "meta_map_fingerprint": world.fingerprint, "meta_map_spec": world.spec}
    np.savez(buf, **{key: np.array(v) for key, v in meta.items()}, **belief.state())
    buf.seek(0)
    with np.load(buf) as data:
        return {key: data[key] for key in data.files}


def write(path: Path, state: dict[str, np.ndarray]) -> Path:
    np.savez_compressed(path, **state)  # type: ignore[arg-type]
    return path


@pytest.mark.parametrize(("change", "says"), [
    (lambda s: s.update(flown=np.array(True)), "flown has shape ()"),
    (lambda s: s.update(params=np.array(0.9)), "params has shape ()"),
    (lambda s: s.update(known_sum=np.full_like(s["known_sum"], np.nan)), "NaN or infinite"),
    (lambda s: s.update(xtx=np.full_like(s["xtx"], np.inf)), "NaN or infinite"),
    (lambda s: s.update(known_count=-s["known_count"] - 1), "negative"),
    (lambda s: s.update(prior_ratio=-s["prior_ratio"]), "negative"),
    (lambda s: s.update(meta_belief=np.array([1, 2])), "one text value"),
    (lambda s: s.update(flown=s["flown"].astype(float)), "booleans"),
    (lambda s: s.update(xty=np.array(["a"] * 6)), "not numbers"),
])
def test_crafted_beliefs_are_refused(run: Callable[..., tuple[int, str, str]], tmp_path: Path,
                                     change: Callable[[dict[str, np.ndarray]], None],
                                     says: str) -> None:
    state = good_state()
    change(state)
    path = write(tmp_path / "bad.npz", state)
    assert says in refused(run, path, "--load-belief", str(path))


def test_a_good_belief_still_loads(tmp_path: Path) -> None:
    world = load_world(MAP)
    path = write(tmp_path / "good.npz", good_state())
    load_belief(path, world.graph, map_fingerprint=world.fingerprint)
    belief = make_belief("residual", world.graph, np.random.default_rng(1))
    save_belief(belief, tmp_path / "r.npz", map_fingerprint=world.fingerprint, spec=world.spec)
    load_belief(tmp_path / "r.npz", world.graph, map_fingerprint=world.fingerprint)


def test_a_zip_bomb_is_refused_before_it_is_inflated(run: Callable[..., tuple[int, str, str]],
                                                     tmp_path: Path) -> None:
    world = load_world(MAP)
    path = tmp_path / "bomb.npz"
    size = max_belief_bytes(world.graph) + 1
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive, \
            archive.open("known_sum.npy", "w", force_zip64=True) as member:
        chunk = bytes(1 << 20)
        for _ in range(size // len(chunk) + 1):
            member.write(chunk)
    assert path.stat().st_size < size / 100
    assert "refused before decompressing" in refused(run, path, "--load-belief", str(path))


def test_pickles_are_refused_as_pickles(run: Callable[..., tuple[int, str, str]],
                                        tmp_path: Path) -> None:
    path = tmp_path / "evil.npz"
    path.write_bytes(pickle.dumps({"prior_ratio": [1.0]}))
    assert "pickle" in refused(run, path, "--load-belief", str(path))
    with pytest.raises(BeliefFileError, match="object array"):
        state = good_state()
        np.savez(tmp_path / "obj.npz", **state, extra=np.array([{"a": 1}], dtype=object))
        load_belief(tmp_path / "obj.npz", load_world(MAP).graph)
    profile = tmp_path / "drone.json"
    profile.write_bytes(pickle.dumps({"mass_kg": 1.0}))
    assert "pickle" in refused(run, profile, "--drone", str(profile))


@pytest.mark.parametrize(("text", "says"), [
    (b"\xff\xfe{}", "not UTF-8"),
    (b"[" * 5000 + b"]" * 5000, "nested deeper"),
    (b'{"mass_kg": 1' + b"0" * 5000 + b"}", "characters"),
    (b'{"mass_kg": 1e999}', "mass_kg must be a finite number"),
    (b'{"mass_kg": NaN}', "mass_kg must be a finite number"),
    (b'{"mass_kg": ', "not JSON"),
    (b'{"id": {"a": 1}}', "'id' must be a name"),
    (b" " * (2 << 20), "larger than"),
])
def test_hostile_drone_profiles_and_models(run: Callable[..., tuple[int, str, str]],
                                           tmp_path: Path, text: bytes, says: str) -> None:
    profile = tmp_path / "drone.json"
    profile.write_bytes(text)
    assert says in refused(run, profile, "--drone", str(profile))
    if b"mass_kg" in text:
        model = tmp_path / "model.json"
        model.write_bytes(text.replace(b"mass_kg", b"constants"))
        refused(run, model, "--physics", str(model))


def test_model_constants_must_be_non_negative_numbers(run: Callable[..., tuple[int, str, str]],
                                                      tmp_path: Path) -> None:
    model = tmp_path / "model.json"
    for value in (-1.0, "3", True):
        model.write_text(json.dumps({"format": "dronerange-energy-model", "model": "paper",
                                     "constants": {"ad": value}}))
        code, _, err = run("simulate", "--map", MAP, "--requests", "3", "--physics",
                           str(model))
        assert code == 2 and "internal error" not in err, err
