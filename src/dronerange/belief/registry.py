"""The belief registry: ids to specs on :class:`dronerange.registry.Registry`.

``make_belief(id, graph, rng, **kwargs)`` builds a belief with its spec's default kwargs
overridden by ``kwargs``; :func:`register_belief` adds one (a duplicate id raises
:class:`~dronerange.errors.DuplicateNameError`). :data:`BELIEFS` is a read-only view, id to
class, kept for code written before the registry.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from typing import Any

import numpy as np

from dronerange.belief.base import Belief
from dronerange.belief.paper import PaperBelief
from dronerange.belief.residual import ResidualBelief
from dronerange.graph import Graph
from dronerange.registry import Registry

BELIEF_REGISTRY: Registry[Belief] = Registry("belief")


def register_belief(cls: type[Belief] | str, *, id: str | None = None,
                    kwargs: Mapping[str, Any] | None = None, version: str | None = None,
                    summary: str | None = None, replace: bool = False) -> Any:
    """Add a belief: a :class:`Belief` subclass (returned, so it decorates) or ``"module:Class"``.

    The id defaults to the class's ``name`` (a string needs ``id``), the version to its
    ``plugin_version``: bump it when its moments change, sweeps key stored rows on it.
    """
    if isinstance(cls, str):
        if id is None:
            raise TypeError("register_belief('module:Class') needs id=")
        return BELIEF_REGISTRY.register(id, cls, kwargs=kwargs, version=version or "1",
                                        summary=summary or "", replace=replace)
    return BELIEF_REGISTRY.plugin(cls, id=id, kwargs=kwargs, version=version,
                                  summary=summary, replace=replace)


register_belief(PaperBelief, summary="the paper's global ridge regression, blended in "
                "near measurements (default)")
register_belief(ResidualBelief, summary="the paper's regression plus a smoothed residual of "
                "nearby flown edges (learns local shelter)")
register_belief("dronerange.belief.gp:GPBelief", id="gp", summary="a Gaussian process over "
                "energy per metre (regression + random Fourier features), with covariances")
register_belief("dronerange.belief.continuous:ContinuousBelief", id="continuous",
                summary="the paper's belief where a measurement informs nearby configurations, "
                "its sigma growing with the configuration distance (no buckets)")


def belief_class(name: str) -> Callable[..., Belief]:
    """The class (or factory) registered as ``name``.

    ``name`` may carry options (``paper:sigma_scale=0.5``); they are checked here. Unknown
    names raise :class:`~dronerange.errors.UnknownNameError` listing the known ones.
    """
    return BELIEF_REGISTRY.spec(BELIEF_REGISTRY.parse(name)[0]).load()


def make_belief(name: str, graph: Graph, rng: np.random.Generator, **params: object
                ) -> Belief:
    """A fresh belief of the registered ``name`` (options allowed) with its prior from ``rng``.

    >>> from dronerange.maps import load_world
    >>> make_belief("paper", load_world("grid:n=4").graph, np.random.default_rng(0)).name
    'paper'
    """
    id, options = BELIEF_REGISTRY.parse(name)  # "paper:sigma_scale=0.5": its options
    return BELIEF_REGISTRY.make(id, graph, rng, **{**options, **params})


class _BeliefTable(Mapping[str, Callable[..., Belief]]):
    """A read-only view of the registry, id to class (what ``BELIEFS`` was)."""

    def __getitem__(self, id: str) -> Callable[..., Belief]:
        if id not in BELIEF_REGISTRY:
            raise KeyError(id)
        return BELIEF_REGISTRY.spec(id).load()

    def __iter__(self) -> Iterator[str]:
        return iter(BELIEF_REGISTRY.ids())

    def __len__(self) -> int:
        return len(BELIEF_REGISTRY)

    def __repr__(self) -> str:
        return f"BELIEFS({', '.join(self)})"


BELIEFS: Mapping[str, Callable[..., Belief]] = _BeliefTable()
