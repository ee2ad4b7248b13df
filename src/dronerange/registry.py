"""One plug-in pattern for every extension point (strategies, beliefs, map kinds, energy models).

A :class:`Registry` maps an id to a :class:`PluginSpec`: the id, an entry point (the class or
factory, or a ``"module:attr"`` string imported on first use), default keyword arguments, a
**version** and a one-line summary. ``registry.make(id, **kwargs)`` builds an instance with the
defaults overridden by ``kwargs``. Registering an id twice raises
:class:`~dronerange.errors.DuplicateNameError` unless ``replace=True`` is asked for, so a
plug-in never silently replaces another. The version is part of every sweep job's key, so
changing a plug-in's behaviour and bumping its version invalidates stored results.

Plug-ins from installed packages register through entry points (group
``dronerange.<plural>``, e.g. ``dronerange.strategies``): :meth:`Registry.load_entry_points`
imports them once.

>>> reg = Registry("widget")
>>> _ = reg.register("plain", dict, kwargs={"size": 1}, version="2", summary="a dict")
>>> reg.make("plain", colour="red")
{'size': 1, 'colour': 'red'}
>>> reg.spec("plain").version
'2'
>>> reg.make("fancy")
Traceback (most recent call last):
...
dronerange.errors.UnknownNameError: unknown widget 'fancy'; known widgets: plain
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

from dronerange.errors import DuplicateNameError, UnknownNameError

T = TypeVar("T")


@dataclass(frozen=True, kw_only=True)
class PluginSpec(Generic[T]):
    """What a registry knows of one plug-in.

    Attributes
    ----------
    id
        The name users type (``--strategy frontier``).
    entry_point
        The class or factory, or ``"module:attr"`` imported on first use.
    kwargs
        Default keyword arguments; ``make`` overrides them.
    version
        Bump it whenever results change; sweeps key stored rows on it.
    summary
        One line for ``--help`` and listings.
    """

    id: str
    entry_point: Callable[..., T] | str
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    version: str = "1"
    summary: str = ""

    def load(self) -> Callable[..., T]:
        """The entry point as a callable, importing it if it is a ``"module:attr"`` string."""
        if callable(self.entry_point):
            return self.entry_point
        module, _, attr = self.entry_point.partition(":")
        try:
            obj: Any = importlib.import_module(module)
            for part in attr.split("."):
                obj = getattr(obj, part)
        except (ImportError, AttributeError) as exc:  # a plug-in naming what is not there
            raise UnknownNameError(
                f"{self.id!r}: cannot load its entry point {self.entry_point!r} "
                f"({type(exc).__name__}: {exc}); fix or uninstall the package declaring it"
            ) from None
        return obj  # type: ignore[no-any-return]


def _declared(target: Any, *names: str) -> Any:
    """The first of ``names`` that ``target`` (a class, or its class) declares as a string."""
    for name in names:
        for cls in (target.__mro__ if isinstance(target, type) else type(target).__mro__):
            value = vars(cls).get(name)
            if isinstance(value, str):
                return value
    return None


class Registry(Generic[T]):
    """Ids to :class:`PluginSpec`; ``kind`` names the registry in error messages.

    ``plural`` defaults to ``kind`` + "s" ("strategy" -> "strategies"); it names the
    entry-point group ``dronerange.<plural>`` (spaces as underscores).
    """

    def __init__(self, kind: str, *, plural: str | None = None) -> None:
        self.kind = kind
        self.plural = plural or (kind[:-1] + "ies" if kind.endswith("y") else kind + "s")
        self._specs: dict[str, PluginSpec[T]] = {}
        self._entry_points_loaded = False

    def register(self, id: str, entry_point: Callable[..., T] | str, *,
                 kwargs: Mapping[str, Any] | None = None, version: str = "1",
                 summary: str = "", replace: bool = False) -> PluginSpec[T]:
        """Add a plug-in; a duplicate id raises unless ``replace=True``."""
        if not id or not isinstance(id, str):
            raise DuplicateNameError(f"a {self.kind} id must be a non-empty string, got {id!r}")
        if id in self._specs and not replace:
            raise DuplicateNameError(
                f"{self.kind} {id!r} is already registered; pass replace=True to replace it")
        spec = PluginSpec(id=id, entry_point=entry_point, kwargs=dict(kwargs or {}),
                          version=str(version), summary=summary)
        self._specs[id] = spec
        return spec

    def plugin(self, obj: Any = None, /, *, id: str | None = None,
               kwargs: Mapping[str, Any] | None = None, version: str | None = None,
               summary: str | None = None, replace: bool = False) -> Any:
        """The one registration decorator of every plug-in family.

        ``@registry.plugin`` or ``@registry.plugin(id=..., kwargs=...)`` on a class (or a
        factory, or any object given ``id=``); returns the object unchanged. What the class
        declares is the default: the id its ``name`` (or ``id``), the version its
        ``plugin_version`` (or its ``version`` when that is a string), the summary the
        first line of its docstring.

        >>> reg = Registry("gadget")
        >>> @reg.plugin
        ... class Spinner:
        ...     "Spins."
        ...     name = "spinner"
        ...     plugin_version = "3"
        >>> reg.spec("spinner").version, reg.spec("spinner").summary
        ('3', 'Spins.')
        """
        def add(target: Any) -> Any:
            ident = id or _declared(target, "name", "id")
            if not isinstance(ident, str):
                raise DuplicateNameError(f"a {self.kind} needs an id: give id= or a `name`")
            found = version if version is not None else _declared(target, "plugin_version",
                                                                  "version")
            doc = (inspect.getdoc(target) or "").strip() if callable(target) else ""
            self.register(ident, target, kwargs=kwargs,
                          version=found if isinstance(found, str) else "1",
                          summary=summary if summary is not None
                          else (doc.splitlines()[0] if doc else ""), replace=replace)
            return target

        return add if obj is None else add(obj)

    def unregister(self, id: str) -> PluginSpec[T] | None:
        """Remove ``id`` (a test's or a session's plug-in); returns its spec, if it was there."""
        return self._specs.pop(id, None)

    def spec(self, id: str) -> PluginSpec[T]:
        """The spec of ``id``; an unknown id raises :class:`UnknownNameError` listing the known."""
        self.load_entry_points()
        try:
            return self._specs[id]
        except KeyError:
            raise UnknownNameError(
                f"unknown {self.kind} {id!r}; known {self.plural}: {', '.join(self.ids())}"
            ) from None

    def make(self, id: str, /, *args: Any, **kwargs: Any) -> T:
        """Build ``id`` with its default kwargs overridden by ``kwargs``."""
        spec = self.spec(id)
        return spec.load()(*args, **{**spec.kwargs, **kwargs})

    def ids(self) -> list[str]:
        """Registered ids, sorted."""
        self.load_entry_points()
        return sorted(self._specs)

    def versions(self) -> dict[str, str]:
        """Id to version, for keys that must change when a plug-in does."""
        return {id: self._specs[id].version for id in self.ids()}

    def load_entry_points(self, group: str | None = None) -> None:
        """Register plug-ins that installed packages declare under ``dronerange.<plural>``.

        Each entry point's name is the id; its object is the entry point. An entry point's
        object may carry ``version``/``summary`` attributes. Loaded once per registry.
        """
        if self._entry_points_loaded:
            return
        self._entry_points_loaded = True
        from importlib.metadata import entry_points

        for ep in entry_points(group=group or f"dronerange.{self.plural.replace(' ', '_')}"):
            if ep.name in self._specs:
                continue
            self.register(ep.name, ep.value, summary=f"from {ep.value}")

    def __contains__(self, id: object) -> bool:
        return id in self._specs or (isinstance(id, str) and id in self.ids())

    def __iter__(self) -> Iterator[str]:
        return iter(self.ids())

    def __len__(self) -> int:
        return len(self.ids())
