"""What planners, strategies and the simulator ask of a belief, declared (no probing).

:class:`BeliefProtocol` is the interface every belief offers; the paper's per-bucket
belief (:class:`~dronerange.belief.base.Belief` and its subclasses ``paper``,
``residual``, ``continuous``, ``gp``) is one implementation. An optional capability is
declared on the class, never discovered with ``getattr``:

* ``joint_moments = True``: the belief has covariances between edges and gives a trip's
  mean and ``1^T Sigma 1`` directly (:class:`JointMoments`, the ``gp`` belief). Without it
  a trip's variance is the sum of its edges' variances.

:func:`joint_moments` is the one place that reads the flag.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from typing import TYPE_CHECKING, ClassVar, Protocol, TypeGuard

if TYPE_CHECKING:
    import numpy as np

    from dronerange.configuration import Configuration
    from dronerange.graph import FloatArray, Graph, IntArray

Moments = tuple["FloatArray", "FloatArray"]


class BeliefProtocol(Protocol):
    """The interface of every belief (see the module docstring).

    ``version`` counts the updates (tree keys change with it); ``flown`` marks the edges
    measured so far; ``plugin_version`` is the registered version (sweeps key on it).
    """

    name: ClassVar[str]
    plugin_version: ClassVar[str]
    joint_moments: ClassVar[bool]
    graph: Graph
    flown: np.ndarray
    version: int

    def update(self, config: Configuration, edges: IntArray | Sequence[int],
               energy_j: FloatArray | Sequence[float]) -> None:
        """Learn from one leg flown under ``config``: one energy per edge."""

    def moments_for(self, config: Configuration) -> Moments:
        """Mean and variance per edge under ``config``."""

    def trip_moments(self, config: Configuration
                     ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Loaded mean and variance under ``config``, then empty (``config.empty()``)."""

    def tree_key(self, config: Configuration) -> Hashable:
        """The key a tree kernel may cache this belief's trees under (``None``: do not)."""


class JointMoments(BeliefProtocol, Protocol):
    """The capability ``joint_moments``: a trip's moments with every covariance."""

    def trip_mean_variance(self, config: Configuration, out_edges: Sequence[int],
                           back_edges: Sequence[int]) -> tuple[float, float]:
        """A trip's mean and variance ``1^T Sigma 1`` over both legs' edges."""


def joint_moments(belief: BeliefProtocol) -> TypeGuard[JointMoments]:
    """Whether ``belief`` declares covariances (``joint_moments = True`` on its class).

    Read through the instance, so a view (the service's locked belief) answers for the
    belief it wraps.
    """
    return bool(belief.joint_moments)
