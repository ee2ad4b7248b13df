"""The installed version and what ``dronerange --version`` prints, in one place."""

from __future__ import annotations


def package_version() -> str:
    """The installed ``dronerange`` version (``0+unknown`` from a never-installed tree)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("dronerange")
    except PackageNotFoundError:
        return "0+unknown"


def version_line() -> str:
    """``dronerange VERSION``: what the console script and ``--version`` print.

    >>> version_line().startswith("dronerange ")
    True
    """
    return f"dronerange {package_version()}"
