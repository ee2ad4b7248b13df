"""Metrics at a configuration: recall, precision and edge coverage (DESIGN §6).

On the native engine each function here is one compiled call (trees, reachable sets,
optimal edges and the score; ``planning/_native.py``) on the arrays Python already holds:
the belief's trip moments, the true energies, the flown mask. The Python path below is the
reference; both give the same masks and metrics bit for bit (tests/test_native_engine.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dronerange import constants as k
from dronerange.belief import Belief
from dronerange.configuration import Configuration
from dronerange.graph import FloatArray
from dronerange.maps import World
from dronerange.planning import (
    Tree,
    TreeJob,
    decision_limit,
    near_threshold,
    optimal_edges,
    probabilistic_reachable,
    reachable_mask,
    trip_jobs,
)


@dataclass(frozen=True)
class Truth:
    """The truly reachable set and the optimal-walk edges at one configuration."""

    reachable: np.ndarray
    optimal_edges: np.ndarray


@dataclass(frozen=True)
class Metrics:
    """Recall, precision and edge coverage of one evaluation (DESIGN §6)."""

    recall: float
    precision: float
    edge_coverage: float


def truth_at(world: World, config: Configuration, *,
             energies: tuple[FloatArray, FloatArray] | None = None) -> Truth:
    """The truth at ``config``; ``energies`` (loaded, empty) if already computed."""
    loaded, empty = world.true_energies(config) if energies is None else energies
    budget_j = world.budget_for(config)
    native = world.kernel.native
    if native is not None:
        return Truth(*native.truth((loaded, empty), budget_j, _limits(world, budget_j, 1.0)[1],
                                   k.TIE_RTOL))
    out, back = world.kernel.trees(_truth_jobs(loaded, empty, budget_j))
    return _truth(world, loaded, empty, out, back, budget_j)


def _limits(world: World, budget_j: float, phi: float) -> tuple[float, float]:
    """The belief's and the true trees' limits as the kernel applies them (native calls)."""
    if not world.kernel.bounded:
        return np.inf, np.inf
    return decision_limit(budget_j, phi), max(budget_j, 0.0)


def _truth_jobs(loaded: FloatArray, empty: FloatArray, budget_j: float) -> list[TreeJob]:
    """The two true trees, bounded at ``B``, on regions of their own (big maps).

    No leg beyond it ends a reachable trip, and the edges on optimal walks to reachable
    destinations all lie within it. True energies are higher than an optimistic prior's,
    so these trees reach less far than a belief's.
    """
    limit = max(budget_j, 0.0)
    return [TreeJob(loaded, None, True, None, limit, "truth"),
            TreeJob(empty, None, False, None, limit, "truth")]


def _truth(world: World, loaded: FloatArray, empty: FloatArray, out: Tree, back: Tree,
           budget_j: float) -> Truth:
    mask = reachable_mask(out, back, budget_j, world.graph.base)
    edges = optimal_edges(world.kernel, loaded, empty, mask, out.dist, back.dist, k.TIE_RTOL,
                          trees=(out, back))
    return Truth(mask, edges)


def learned_reachable(world: World, belief: Belief, config: Configuration, phi: float
                      ) -> np.ndarray:
    """The probabilistic reachable set ``D^t`` (alpha = 0) as a node mask."""
    budget_j = world.budget_for(config)
    native = world.kernel.native
    if native is not None:
        return native.learned(belief.trip_moments(config), budget_j, phi, near_threshold(phi),
                              _limits(world, budget_j, phi)[0])
    out, back = world.kernel.trees(trip_jobs(belief, config,
                                             limit=decision_limit(budget_j, phi)))
    return probabilistic_reachable(out, back, budget_j, phi)


def panel_metrics(world: World, belief: Belief, configs: list[Configuration],
                  truths: list[Truth], phi: float) -> list[Metrics]:
    """The metrics at each configuration against its truth (``truth_at``), one per config.

    On the native engine one compiled call for the whole panel.
    """
    native = world.kernel.native
    if native is None:
        return [score(t, learned_reachable(world, belief, c, phi), belief.flown)
                for c, t in zip(configs, truths, strict=True)]
    budgets = [world.budget_for(c) for c in configs]
    return [Metrics(*m) for m in native.panel_metrics(
        [belief.trip_moments(c) for c in configs], budgets,
        [_limits(world, b, phi)[0] for b in budgets],
        [(t.reachable, t.optimal_edges) for t in truths], belief.flown, phi,
        near_threshold(phi))]


def metrics_at(world: World, belief: Belief, config: Configuration, phi: float, *,
               energies: tuple[FloatArray, FloatArray] | None = None,
               plan_next: Configuration | None = None,
               plan_limit: float = float("inf")) -> Metrics:
    """``score(truth_at(...), learned_reachable(...), belief.flown)`` at one configuration.

    The four trees (belief and truth, both legs) go to the kernel together, so
    small graphs pay scipy's fixed cost per call once instead of four times.
    ``plan_next`` adds the mean trees a planner will ask for at that
    configuration under this same belief (the next request's), to the same call, solved
    as far as ``plan_limit`` (the strategy's :meth:`~dronerange.strategies.Strategy.tree_limit`).
    Every tree stops where nothing beyond can change the metrics (the budget, for
    ``phi >= 0.5``): a node beyond is unreachable by construction.
    """
    loaded, empty = world.true_energies(config) if energies is None else energies
    budget_j = world.budget_for(config)  # less take-off and landing (physics/)
    native = world.kernel.native
    if native is not None and not world.kernel.bounded:
        # One call; the planner solves its own trees (microseconds on a small map). Big maps
        # keep the kernel's cached, prefetched trees (below; a tree there costs milliseconds).
        plan = native.plan_for((belief.tree_key(config), belief.tree_key(config.empty())))
        return Metrics(*native.metrics(belief.trip_moments(config), (loaded, empty),
                                       belief.flown, budget_j, phi, near_threshold(phi),
                                       _limits(world, budget_j, phi), k.TIE_RTOL, plan=plan))
    jobs = [*trip_jobs(belief, config, limit=decision_limit(budget_j, phi)),
            *_truth_jobs(loaded, empty, budget_j)]
    ahead = [] if plan_next is None else trip_jobs(belief, plan_next, variance=False,
                                                   limit=plan_limit)
    lo, lb, out, back = world.kernel.trees(jobs, prefetch=ahead)
    return score(_truth(world, loaded, empty, out, back, budget_j),
                 probabilistic_reachable(lo, lb, budget_j, phi), belief.flown)


def frontier_set(world: World, learned: np.ndarray) -> np.ndarray:
    """Nodes of ``D^t`` with a neighbour (either direction) outside ``D^t``."""
    g = world.graph
    outside = ~learned
    outside[g.base] = False  # the base counts as inside its own coverage
    touches = np.zeros(g.n_nodes, dtype=bool)
    np.logical_or.at(touches, g.tail, outside[g.head])
    np.logical_or.at(touches, g.head, outside[g.tail])
    return learned & touches


def score(truth: Truth, learned: np.ndarray, flown: np.ndarray) -> Metrics:
    """Recall, precision and edge coverage of a learned set against the truth."""
    count = np.count_nonzero
    hit = int(count(learned & truth.reachable))
    n_true, n_learned = int(count(truth.reachable)), int(count(learned))
    n_opt = int(count(truth.optimal_edges))
    return Metrics(
        recall=hit / n_true if n_true else 1.0,
        precision=hit / n_learned if n_learned else 1.0,
        edge_coverage=int(count(truth.optimal_edges & flown)) / n_opt if n_opt else 1.0,
    )
