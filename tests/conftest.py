"""Fixtures shared by the tests; the helpers live in ``_helpers.py``.

Import helpers with ``from _helpers import ...`` (pytest puts ``tests/`` on the path), never
from this file.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from _helpers import T_SQUARE_LINKS, T_SQUARE_XY, make_graph
from _postgres import INSTALL_HINT, PostgresServer, find_bin
from dronerange.graph import Graph


@pytest.fixture
def t_square() -> Graph:
    return make_graph(T_SQUARE_XY, T_SQUARE_LINKS)


@pytest.fixture(autouse=True, scope="session")
def _private_map_cache(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Keep the OSM disk cache of the test session out of the user's cache folder."""
    import os

    os.environ.setdefault("DRONERANGE_CACHE_DIR", str(tmp_path_factory.mktemp("map-cache")))


@pytest.fixture(autouse=True, scope="session")
def _one_engine_without_notes() -> None:
    """On a Python-only install, name the engine so commands print no fallback note.

    A command run without ``--engine`` where the native module is missing says so in a
    line on stderr (test_engines.py checks that line in a clean environment); the tests
    that check a command's stderr line by line would otherwise count it too.
    """
    import os

    from dronerange.engines import ENV_VAR, native_available

    if not native_available():
        os.environ.setdefault(ENV_VAR, "python")


@pytest.fixture(scope="session")
def postgres() -> Iterator[PostgresServer]:
    """A private PostgreSQL server for the session (skips with an install hint if none)."""
    bindir = find_bin()
    if bindir is None:
        pytest.skip(INSTALL_HINT)
    pytest.importorskip("psycopg", reason="pip install 'dronerange[postgres]' (psycopg 3)")
    server = PostgresServer(bindir)
    try:
        server.start()
        yield server
    finally:
        server.stop()


@pytest.fixture
def pg_url(postgres: PostgresServer) -> str:
    """The URL of a fresh, empty database on the session's server."""
    return postgres.database()
