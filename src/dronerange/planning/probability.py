"""Trip success probabilities and the probabilistic reachable set (DESIGN §6)."""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING

import numpy as np

from dronerange.graph import FloatArray
from dronerange.planning.trees import Tree

if TYPE_CHECKING:
    pass


def trip_probability(mean: float, variance: float, budget_j: float, alpha: float = 0.0
                     ) -> float:
    """``success_probability`` of one trip, as a Python float.

    Examples
    --------
    >>> trip_probability(150.0, 0.0, 150.0)  # a known trip costing exactly B
    1.0
    >>> round(trip_probability(900.0, 100.0 ** 2, 1000.0), 4)  # Phi(1)
    0.8413
    >>> round(trip_probability(900.0, 100.0 ** 2, 1000.0, alpha=0.1), 4)  # Phi(2)
    0.9772
    """
    from scipy.special import ndtr
    bound = (1.0 + alpha) * budget_j
    if variance > 0:
        # scipy's ndtr on a scalar (~1 us) rather than math.erf: bitwise the same
        # probability as the array path, so P >= phi never depends on which path ran.
        return float(ndtr((bound - mean) / math.sqrt(variance)))
    return 1.0 if mean <= bound else 0.0


def success_probability(mean: FloatArray | float, variance: FloatArray | float,
                        budget_j: float, alpha: float = 0.0) -> FloatArray:
    """``Phi(((1+alpha) B - mean) / sqrt(variance))``, with the zero-variance rule."""
    from scipy.special import ndtr
    if isinstance(mean, float) and isinstance(variance, float):  # one trip: skip numpy
        return np.asarray(trip_probability(mean, variance, budget_j, alpha))
    mean = np.asarray(mean, dtype=np.float64)
    variance = np.asarray(variance, dtype=np.float64)
    limit = (1.0 + alpha) * budget_j
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (limit - mean) / np.sqrt(variance)
    p = np.where(variance > 0, ndtr(z), (mean <= limit).astype(np.float64))
    return np.asarray(p, dtype=np.float64)


def probabilistic_reachable(outbound: Tree, back: Tree, budget_j: float, phi: float
                            ) -> np.ndarray:
    """Mask of destinations whose mean-shortest trip has ``P >= phi`` (alpha = 0).

    The variance is the outbound tree's path sum plus the return tree's.
    """
    mean = outbound.dist + back.dist
    variance = outbound.variance + back.variance
    if 0.0 < phi < 1.0:
        mask = probability_at_least(mean, variance, budget_j, phi)
    else:
        mask = success_probability(mean, variance, budget_j) >= phi
    mask[outbound.dist.argmin()] = False  # the base is no destination
    return mask


@functools.cache
def near_threshold(phi: float) -> tuple[float, float] | None:
    """``(t, margin)`` of :func:`probability_at_least`'s shortcut: ``t = Phi^-1(phi)``.

    ``None`` where the shortcut does not apply (``phi`` within about 1e-10 of 1, subnormal,
    0 or 1): there every node needs ``Phi``. The native engine decides with the same pair.
    """
    from scipy.special import ndtri
    if not 1e-300 < phi < 1.0 - 1e-10:
        return None
    t = float(ndtri(phi))
    return t, 1e-6 * max(1.0, abs(t))


def probability_at_least(mean: FloatArray, variance: FloatArray, budget_j: float,
                         phi: float) -> np.ndarray:
    """``success_probability(mean, variance, budget_j) >= phi`` for ``0 < phi < 1``.

    ``Phi`` is increasing, so only nodes whose ``z`` lies within a hair of
    ``Phi^-1(phi)`` need ``Phi`` itself (same answer, without ``ndtr`` on every node).
    Within about 1e-10 of 1 (or for subnormal ``phi``) one double ``phi`` is ``Phi`` of
    a band of ``z`` wider than the margin, so there every node gets ``Phi``.
    """
    from scipy.special import ndtr
    threshold = near_threshold(phi)
    if threshold is None:
        return success_probability(mean, variance, budget_j) >= phi
    positive = variance > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (budget_j - mean) / np.sqrt(variance)
    t, margin = threshold
    mask = z > t + margin
    near = np.flatnonzero(np.abs(z - t) <= margin)
    if len(near):
        mask[near] = ndtr(z[near]) >= phi
    return np.where(positive, mask, mean <= budget_j)
