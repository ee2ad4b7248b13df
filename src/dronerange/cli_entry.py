"""The ``dronerange`` console script: ``--version`` at once, the rest via :mod:`dronerange.cli`.

``dronerange --version`` imports neither typer nor numpy (benchmarks/bench_startup.py
measures it); anything else loads the full command line.
"""

from __future__ import annotations

import sys

from dronerange.about import version_line


def main(argv: list[str] | None = None) -> None:
    """Console entry point; the same exit codes and messages as :func:`dronerange.cli.main`."""
    args = sys.argv[1:] if argv is None else argv
    if args == ["--version"]:
        from dronerange.engines import describe  # the engine: no numpy either

        sys.stdout.write(f"{version_line()} ({describe()})\n")
        return
    from dronerange.cli import main as run

    run(argv)
