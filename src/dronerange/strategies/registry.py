"""The strategy registry: ids to specs on :class:`dronerange.registry.Registry`.

``make_strategy(id, **kwargs)`` builds a strategy with its spec's default kwargs overridden
by ``kwargs``; :func:`register_strategy` adds one (a duplicate id raises
:class:`~dronerange.errors.DuplicateNameError`). :data:`STRATEGIES` is a read-only view, id to
class, kept for code written before the registry.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Iterator, Mapping
from typing import Any, overload

from dronerange.errors import DroneRangeError, ParameterError
from dronerange.registry import PluginSpec, Registry
from dronerange.strategies.base import Strategy
from dronerange.strategies.frontier import Frontier
from dronerange.strategies.optimal import Optimal
from dronerange.strategies.random_trip import RandomTrip
from dronerange.strategies.shortest_path import ShortestPath

STRATEGY_REGISTRY: Registry[Strategy] = Registry("strategy")


@overload
def register_strategy(cls: type[Strategy], /) -> type[Strategy]: ...
@overload
def register_strategy(*, id: str | None = ..., kwargs: Mapping[str, Any] | None = ...,
                      version: str | None = ..., summary: str | None = ...,
                      replace: bool = ...) -> Callable[[type[Strategy]], type[Strategy]]: ...


def register_strategy(cls: type[Strategy] | None = None, /, *, id: str | None = None,
                      kwargs: Mapping[str, Any] | None = None, version: str | None = None,
                      summary: str | None = None, replace: bool = False
                      ) -> type[Strategy] | Callable[[type[Strategy]], type[Strategy]]:
    """Add a strategy class to the registry (usable as ``@register_strategy`` or with options).

    Parameters
    ----------
    cls
        The :class:`Strategy` subclass.
    id
        The registry id; defaults to ``cls.name``.
    kwargs
        Default constructor kwargs; ``make_strategy(id, **overrides)`` overrides them.
    version
        Defaults to ``cls.version``; bump it when decisions change (sweeps key on it).
    summary
        One line for ``--help``; defaults to the first line of the class docstring.
    replace
        Replace an existing id instead of raising ``DuplicateNameError``.

    Returns
    -------
    type[Strategy] or callable
        ``cls`` itself, or a decorator when called with options only.
    """
    add = STRATEGY_REGISTRY.plugin(id=id, kwargs=kwargs, version=version, summary=summary,
                                   replace=replace)
    return add if cls is None else add(cls)


def make_strategy(id: str, /, **kwargs: Any) -> Strategy:
    """Build the strategy registered as ``id``, its default kwargs overridden by ``kwargs``.

    Parameters
    ----------
    id
        A registered id (``shortest-path``, ``frontier``, ``optimal``, ``random``, ...), or
        a spec with options in the map specs' syntax (``safe-gp:beta=2``).
    **kwargs
        Constructor options: ``phi``, ``alpha``, ``beta`` (override the run's
        :class:`~dronerange.strategies.base.StrategyParams`) and the strategy's own.

    Returns
    -------
    Strategy
        A fresh instance.

    Raises
    ------
    UnknownNameError
        ``id`` is not registered (the message lists the known ids).
    ParameterError
        An option is unknown to the strategy or out of range.

    Examples
    --------
    >>> make_strategy("frontier", beta=0.5).overrides
    {'beta': 0.5}
    >>> make_strategy("random", low=0.1).low
    0.1
    >>> make_strategy("safe-gp:beta=3").get_params()["beta"]
    3.0
    """
    id, options = STRATEGY_REGISTRY.parse(id)  # "safe-gp:beta=2": the spec's options
    spec = STRATEGY_REGISTRY.spec(id)
    factory = spec.load()
    merged = {**spec.kwargs, **options, **kwargs}
    try:
        inspect.signature(factory).bind(**merged)
        return factory(**merged)
    except DroneRangeError:
        raise
    except TypeError as exc:
        # An option the strategy does not take, found by the signature or (for a strategy
        # that passes **params on) by the base constructor: a bad input, not a bug.
        if "argument" not in str(exc):
            raise
        raise ParameterError(f"strategy {id!r}: {exc}") from None
    except ValueError as exc:  # an option's value the constructor cannot read ("beta=x")
        raise ParameterError(f"strategy {id!r}: {exc}") from None


def strategy_spec(id: str) -> PluginSpec[Strategy]:
    """The spec (entry point, default kwargs, version, summary) of strategy ``id``."""
    return STRATEGY_REGISTRY.spec(id)


class _StrategyTable(Mapping[str, type[Strategy]]):
    """A read-only view of the registry, id to class (what ``STRATEGIES`` was)."""

    def __getitem__(self, id: str) -> type[Strategy]:
        if id not in STRATEGY_REGISTRY:
            raise KeyError(id)
        return STRATEGY_REGISTRY.spec(id).load()  # type: ignore[return-value]

    def __iter__(self) -> Iterator[str]:
        return iter(STRATEGY_REGISTRY.ids())

    def __len__(self) -> int:
        return len(STRATEGY_REGISTRY)

    def __repr__(self) -> str:
        return f"STRATEGIES({', '.join(self)})"


STRATEGIES: Mapping[str, type[Strategy]] = _StrategyTable()

for _cls in (ShortestPath, Frontier, Optimal, RandomTrip):
    register_strategy(_cls)
