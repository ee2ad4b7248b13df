"""The request engines: the Python reference and the optional native (Rust) engine.

dronerange computes its shortest-path trees, parent edges and variance sums either in Python
(numpy and scipy: the **reference**) or in the compiled module ``dronerange_native``, built
from ``native/`` (a Rust crate) by ``make`` where cargo is installed. Both give the same
rows bit for bit (``tests/test_native_engine.py``); DESIGN §7 ("Engines").

The engine of a world is chosen when it is loaded (``load_world(spec, engine=...)``,
``--engine`` on the command line); ``None`` means the default: ``native`` where the module
is installed, else ``python``. The environment variable ``DRONERANGE_ENGINE`` sets the
default (``python`` forces the reference everywhere). Asking for ``native`` where it is not
built raises :class:`EngineError`.

Examples
--------
>>> resolve_engine("python")
'python'
>>> resolve_engine(None) in ENGINES
True
"""

from __future__ import annotations

import functools
import importlib
import os
from types import ModuleType

from dronerange.errors import EngineError

ENGINES = ("python", "native")
NATIVE_MODULE = "dronerange_native"
ENV_VAR = "DRONERANGE_ENGINE"

__all__ = ["ENGINES", "ENV_VAR", "NATIVE_MODULE", "EngineError", "default_engine", "describe",
           "fallback_note", "native_available", "native_module", "resolve_engine"]


@functools.cache
def native_module() -> ModuleType | None:
    """The compiled ``dronerange_native`` module, or None when it is not installed."""
    try:
        return importlib.import_module(NATIVE_MODULE)
    except ImportError:
        return None


def native_available() -> bool:
    """Whether the native engine is installed (``make`` with cargo, or ``pip install ./native``)."""
    return native_module() is not None


def default_engine() -> str:
    """``DRONERANGE_ENGINE`` when set, else ``native`` where it is installed, else ``python``."""
    chosen = os.environ.get(ENV_VAR, "").strip().lower()
    if chosen:
        return resolve_engine(chosen)
    return "native" if native_available() else "python"


def resolve_engine(engine: str | None) -> str:
    """The engine ``engine`` names (None: :func:`default_engine`), checked.

    Raises
    ------
    EngineError
        For a name other than ``python`` or ``native``, and for ``native`` where the
        module is not installed.
    """
    if engine is None:
        return default_engine()
    name = str(engine).strip().lower()
    if name not in ENGINES:
        raise EngineError(f"unknown engine {engine!r}: choose one of {', '.join(ENGINES)}")
    if name == "native" and not native_available():
        raise EngineError(f"the native engine is not installed ({fallback_note()})")
    return name


def fallback_note() -> str:
    """The one line that says the native engine is missing and how to build it."""
    return (f"{NATIVE_MODULE} is not installed, so dronerange uses the Python engine; build "
            "the native one with `make` (needs cargo) or `pip install ./native`")


def describe() -> str:
    """The default engine in a few words, for ``dronerange --version``."""
    module = native_module()
    if module is None:
        return "engine python (native not installed)"
    version = getattr(module, "__version__", "?")
    return f"engine {default_engine()} ({NATIVE_MODULE} {version} installed)"
