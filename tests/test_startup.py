"""The command starts at once: what a fresh interpreter imports (issue 22.4).

Speed itself is measured by benchmarks/bench_startup.py; these tests pin the imports that
make it: the package top level is lazy (PEP 562), the Gymnasium registration imports
nothing heavy, and a plain simulate's import path has no pandas and no scipy.stats.
"""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("gymnasium", "pandas", "scipy", "scipy.stats", "typer", "dronerange.sim",
         "dronerange.maps")


def loaded_after(code: str, names: tuple[str, ...] = HEAVY) -> dict[str, bool]:
    """Which of ``names`` a fresh interpreter has imported after running ``code``."""
    report = f"print(json.dumps({{n: n in sys.modules for n in {names!r}}}))"
    probe = f"{code}\nimport json, sys\n{report}"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_import_dronerange_imports_nothing_heavy() -> None:
    assert not any(loaded_after("import dronerange").values())


def test_a_core_module_does_not_pay_for_the_package() -> None:
    seen = loaded_after("import dronerange.graph")
    assert not seen["pandas"] and not seen["gymnasium"] and not seen["dronerange.sim"]


def test_public_names_still_resolve_on_first_use() -> None:
    seen = loaded_after("import dronerange\n"
                        "assert dronerange.simulate.__module__ == 'dronerange.sim.loop'\n"
                        "assert dronerange.__version__\n"
                        "assert 'simulate' in dir(dronerange)")
    assert seen["dronerange.sim"] and not seen["gymnasium"]


def test_an_unknown_name_is_an_attribute_error() -> None:
    import dronerange

    try:
        dronerange.no_such_name  # noqa: B018
    except AttributeError as exc:
        assert "no_such_name" in str(exc)
    else:  # pragma: no cover - the test fails here
        raise AssertionError("dronerange.no_such_name resolved")


def test_simulate_import_path_has_no_pandas_or_scipy_stats() -> None:
    seen = loaded_after("import dronerange.cli, dronerange.sim.loop, dronerange.maps")
    assert not seen["pandas"] and not seen["scipy.stats"]


def test_help_imports_no_scipy_or_pandas() -> None:
    seen = loaded_after("import dronerange.cli")
    assert not seen["scipy"] and not seen["pandas"] and not seen["gymnasium"]


def test_the_env_is_registered_when_gymnasium_came_first() -> None:
    seen = loaded_after("import gymnasium\nimport dronerange\n"
                        "assert 'dronerange/DroneRange-v0' in gymnasium.registry",
                        ("dronerange.gym.env", "dronerange.sim"))
    assert seen == {"dronerange.gym.env": False, "dronerange.sim": False}


def test_version_needs_neither_typer_nor_numpy() -> None:
    seen = loaded_after("import io, contextlib\nfrom dronerange.cli_entry import main\n"
                        "buf = io.StringIO()\n"
                        "with contextlib.redirect_stdout(buf):\n    main(['--version'])\n"
                        "assert buf.getvalue().startswith('dronerange ')",
                        ("typer", "numpy"))
    assert seen == {"typer": False, "numpy": False}


def test_every_top_level_module_and_package_has_a_layer() -> None:
    """A new module joins a layer of the import contract (pyproject.toml), or this fails."""
    import tomllib
    from pathlib import Path

    import dronerange

    root = Path(dronerange.__file__).resolve().parent
    config = tomllib.loads((root.parents[1] / "pyproject.toml").read_text())
    contract = next(c for c in config["tool"]["importlinter"]["contracts"]
                    if c["id"] == "layers")
    layered = {m.strip() for layer in contract["layers"] for m in layer.replace("|", ":")
               .split(":")}
    parts = {f"dronerange.{p.stem}" for p in root.glob("*.py") if p.stem != "__init__"}
    parts |= {f"dronerange.{p.name}" for p in root.iterdir() if (p / "__init__.py").is_file()}
    assert sorted(parts - layered) == []
