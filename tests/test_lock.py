"""requirements.lock covers pyproject.toml: every dependency (all extras but rl) is pinned, with
hashes, at a version inside its range; the rl extra likewise in requirements-rl.lock, which
agrees with requirements.lock on every package both pin. A dependency added without
`make lock` fails here."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]


def locked(lock: str = "requirements.lock") -> dict[str, tuple[str, int]]:
    """Pinned name -> (version, number of hashes) from the lock."""
    pins: dict[str, tuple[str, int]] = {}
    name = ""
    for line in (ROOT / lock).read_text().splitlines():
        pin = re.match(r"^([A-Za-z0-9_.\-]+)==([^\s\\;]+)", line)
        if pin:
            name = canonicalize_name(pin.group(1))
            pins[name] = (pin.group(2), 0)
        elif line.strip().startswith("--hash=sha256:") and name:
            version, count = pins[name]
            pins[name] = (version, count + 1)
    return pins


def wanted(*, rl: bool) -> list[str]:
    """The requirements of the base and every extra but rl, or of the rl extra."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]
    if rl:
        return list(extras["rl"])
    reqs = list(project["dependencies"])
    for name, extra in extras.items():
        if name != "rl":
            reqs += [r for r in extra if not r.startswith(project["name"])]
    return reqs


@pytest.mark.parametrize(("lock", "rl"), [("requirements.lock", False),
                                          ("requirements-rl.lock", True)])
def test_every_dependency_is_locked_in_its_range_with_hashes(lock: str, rl: bool) -> None:
    pins = locked(lock)
    assert pins, f"{lock} has no pins"
    for raw in wanted(rl=rl):
        req = Requirement(raw)
        name = canonicalize_name(req.name)
        assert name in pins, f"{raw} is not in {lock}: run make lock"
        version, hashes = pins[name]
        assert req.specifier.contains(version, prereleases=True), (raw, version)
        assert hashes >= 1, f"{name} has no hash"
    assert all(count >= 1 for _, count in pins.values())


def test_the_lock_keeps_typer_on_the_click_package() -> None:
    """constraints.txt holds typer below its vendored click; the lock must obey it."""
    version = locked()["typer"][0]
    assert tuple(int(p) for p in version.split(".")[:2]) < (0, 26), version
    assert "click" in locked()


def test_torch_stays_out_of_the_default_lock_and_both_locks_agree() -> None:
    """`make test` installs requirements.lock only: no torch (gigabytes) there. What
    `make test-rl` adds is pinned as requirements.lock pins it, and none of the GPU-only
    packages the Makefile leaves out is in the rl lock."""
    light, rl = locked(), locked("requirements-rl.lock")
    assert "torch" not in light and "stable-baselines3" not in light
    assert "torch" in rl and "sb3-contrib" in rl
    for name in light.keys() & rl.keys():
        assert light[name][0] == rl[name][0], name
    makefile = (ROOT / "Makefile").read_text()
    gpu_only = re.search(r"^RL_GPU_ONLY := (.*?)(?<!\\)$", makefile, re.M | re.S)
    assert gpu_only is not None
    left_out = gpu_only.group(1).replace("\\\n", " ").split()
    assert "triton" in left_out and not set(left_out) & rl.keys()
