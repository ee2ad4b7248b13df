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


def option_defaults(factory: Any) -> dict[str, Any] | None:
    """The keyword options ``factory`` takes, with their defaults (None: it takes any)."""
    import inspect as _inspect

    found: dict[str, Any] = {}
    classes = factory.__mro__ if isinstance(factory, type) else (None,)
    for cls in classes:
        target = factory if cls is None else vars(cls).get("__init__")
        if target is None or target is object.__init__:
            continue
        try:
            params = _inspect.signature(target).parameters.values()
        except (TypeError, ValueError):
            return None
        more = False
        for p in params:
            if p.kind is p.VAR_KEYWORD:
                more = True
            elif p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD) and p.name != "self" \
                    and p.default is not p.empty:
                found.setdefault(p.name, p.default)
        if not more:
            return found
    return found


def _typed(raw: str, default: Any, where: str) -> Any:
    """``raw`` as the type of ``default`` (a number when it reads as one, else the text)."""
    from dronerange.errors import ParameterError

    if isinstance(default, bool) or raw.lower() in ("true", "false"):
        if raw.lower() in ("true", "1", "yes"):
            return True
        if raw.lower() in ("false", "0", "no"):
            return False
        raise ParameterError(f"{where} must be true or false, got {raw!r}")
    for kind in ((int,) if isinstance(default, int) else ()) + (
            (float,) if isinstance(default, (int, float)) or default is None else ()):
        try:
            return kind(raw)
        except ValueError:
            continue
    if isinstance(default, (int, float)):
        raise ParameterError(f"{where} must be a number, got {raw!r}")
    return raw


def _format(value: Any) -> str:
    """A typed option as the canonical spec writes it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, float) else str(value)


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

    def parse(self, text: str, *, option: str | None = None) -> tuple[str, dict[str, Any]]:
        """Split a plug-in spec ``id`` or ``id:key=value,...`` into its id and typed options.

        The syntax is the map specs' (``random:n=200,seed=3``). A value is typed like the
        entry point's keyword default (an int, a float, a bool, a string); without a
        default it is a number when it reads as one. An unknown id or option raises,
        naming ``option`` (the command line's ``--strategy``) when given.

        >>> reg = Registry("widget")
        >>> _ = reg.register("box", lambda *, size=1, label="": None)
        >>> reg.parse("box:size=3,label=red")
        ('box', {'size': 3, 'label': 'red'})
        """
        from dronerange.errors import ParameterError, describe_option

        id, _, rest = text.strip().partition(":")
        id = id.strip()
        spec = self.spec(id)
        accepted = option_defaults(spec.load())
        options: dict[str, Any] = {}
        for item in filter(None, (p.strip() for p in rest.split(","))):
            key, eq, raw = (part.strip() for part in item.partition("="))
            where = describe_option(option, text)
            if not eq or not key:
                raise ParameterError(f"{where}: expected key=value after '{id}:', got {item!r}")
            if accepted is not None and key not in accepted:
                known = ", ".join(sorted(accepted)) or "none"
                raise ParameterError(f"{where}: unknown option {key!r} for {self.kind} "
                                     f"{id!r}; its options: {known}")
            default = None if accepted is None else accepted[key]
            options[key] = _typed(raw, default, f"{where}: option {key!r}")
        return id, options

    def normalise(self, text: str) -> str:
        """The canonical spec: the id, then the options sorted by key (``id`` alone if none).

        >>> reg = Registry("widget")
        >>> _ = reg.register("box", lambda *, size=1.0, label="": None)
        >>> reg.normalise(" box:label=red,size=3 ")
        'box:label=red,size=3.0'
        """
        id, options = self.parse(text)
        if not options:
            return id
        return id + ":" + ",".join(f"{k}={_format(v)}" for k, v in sorted(options.items()))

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
