"""Several bases over one map: where they stand, and metrics on the union of what they reach.

Placement (``bases=K``): one base is the map's own base (DESIGN §3). For
``K >= 2``, k-means (scipy's ``kmeans2``, the best of ten k-means++ starts by
within-cluster sum of squares) clusters the node positions into ``K`` groups;
each centre snaps to its nearest node not taken by
an earlier centre. The stream is seeded by the map's seed and ``K`` alone, so a
map has the same bases in every run and for every strategy. ``bases_at`` names
the nodes instead. Bases are listed in ascending node id.

Each base sees the map as a :class:`~dronerange.maps.World` rooted at it (its
own :class:`~dronerange.planning.TreeKernel`); the belief is one for all. The
truly reachable set, the learned set ``D^t`` and the optimal-walk edges are
computed per base; the metrics use their unions, and no base is a destination.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from dronerange import constants as k
from dronerange.belief import Belief
from dronerange.configuration import Configuration
from dronerange.errors import ParameterError
from dronerange.evaluation import Metrics, Truth, learned_reachable, score, truth_at
from dronerange.graph import FloatArray, IntArray
from dronerange.maps import World
from dronerange.planning import TreeKernel, truly_reachable

if TYPE_CHECKING:
    pass

KMEANS_STARTS = 10


def place_bases(world: World, *, count: int = 1, at: Sequence[int] | None = None
                ) -> tuple[int, ...]:
    """The base node ids: ``at`` (checked), or ``count`` by the k-means rule above."""
    from scipy.cluster.vq import kmeans2
    from scipy.spatial import cKDTree
    g = world.graph
    n = g.n_nodes
    if at is not None:
        ids = [int(b) for b in at]
        if not ids:
            raise ParameterError("at needs at least one node id")
        bad = [b for b in ids if not 0 <= b < n]
        if bad:
            raise ParameterError(f"base {bad[0]} is not a node of {world.spec} "
                                 f"(node ids are 0..{n - 1})")
        seen: set[int] = set()
        for b in ids:
            if b in seen:
                raise ParameterError(f"base {b} is listed twice in at")
            seen.add(b)
        return tuple(sorted(ids))
    if count < 1:
        raise ParameterError(f"bases must be >= 1, got {count}")
    if count >= n:
        raise ParameterError(f"bases = {count} needs more nodes than the map's {n} "
                             "(at least one destination must remain)")
    if count == 1:
        return (g.base,)
    points = np.column_stack([g.x, g.y])
    rng = np.random.default_rng(np.random.SeedSequence([world.seed, count, 0xBA5E]))
    best = math.inf
    centres = points[:count]
    for _ in range(KMEANS_STARTS):  # k-means is local: keep the best of several starts
        found, label = kmeans2(points, count, minit="++", seed=rng)
        inertia = float(((points - found[label]) ** 2).sum())
        if inertia < best:
            best, centres = inertia, found
    _, order = cKDTree(points).query(centres, k=min(n, count + 1))
    taken: list[int] = []
    for row in np.atleast_2d(order):
        node = next(int(v) for v in row if int(v) not in taken)
        taken.append(node)
    return tuple(sorted(taken))


def base_world(world: World, base: int) -> World:
    """``world`` rooted at ``base``: the same map, shelter and budget; its own kernel."""
    if base == world.graph.base:
        return world
    graph = dataclasses.replace(world.graph, base=base)
    return dataclasses.replace(world, graph=graph, kernel=TreeKernel(graph, engine=world.engine))


def destinations(world: World, bases: Sequence[int]) -> IntArray:
    """Every node that is no base."""
    keep = np.ones(world.graph.n_nodes, dtype=bool)
    keep[list(bases)] = False
    return np.flatnonzero(keep).astype(np.int64)


def union_truth(worlds: Sequence[World], config: Configuration,
                energies: tuple[FloatArray, FloatArray]) -> Truth:
    """The truth of several bases: reachable from some base, optimal from some base."""
    parts = [truth_at(w, config, energies=energies) for w in worlds]
    reach = np.logical_or.reduce([p.reachable for p in parts])
    reach[[w.graph.base for w in worlds]] = False
    return Truth(reach, np.logical_or.reduce([p.optimal_edges for p in parts]))


def union_learned(worlds: Sequence[World], belief: Belief, config: Configuration,
                  phi: float) -> np.ndarray:
    """``D^t`` of several bases: destinations some base's mean-shortest trip reaches."""
    mask = np.logical_or.reduce([learned_reachable(w, belief, config, phi) for w in worlds])
    mask[[w.graph.base for w in worlds]] = False
    return mask


def union_metrics(worlds: Sequence[World], belief: Belief, config: Configuration, phi: float,
                  energies: tuple[FloatArray, FloatArray]) -> Metrics:
    """Recall, precision and edge coverage on the unions (DESIGN §6 metrics, several bases)."""
    return score(union_truth(worlds, config, energies),
                 union_learned(worlds, belief, config, phi), belief.flown)


def serving_base(worlds: Sequence[World], config: Configuration) -> IntArray:
    """Per node, the base whose true optimal trip to it is cheapest if within ``B``; else -1.

    Ties go to the nearest base (straight line), then the lower id. Bases serve
    themselves. This is what ``map --plot`` colours nodes by.
    """
    g = worlds[0].graph
    loaded, empty = worlds[0].true_energies(config)
    costs = []
    for w in worlds:
        mask, out, back = truly_reachable(w.kernel, loaded, empty, w.budget_for(config))
        costs.append(np.where(mask, out + back, np.inf))
    cost = np.vstack(costs)
    bx = np.array([g.x[w.graph.base] for w in worlds])
    by = np.array([g.y[w.graph.base] for w in worlds])
    dist = np.hypot(g.x[None, :] - bx[:, None], g.y[None, :] - by[:, None])
    best = cost.min(axis=0)
    tied = np.isclose(cost, best[None, :], rtol=k.TIE_RTOL, atol=0.0) & np.isfinite(cost)
    choice = np.where(tied, dist, np.inf).argmin(axis=0)
    ids = np.array([w.graph.base for w in worlds])
    out_ids = np.where(np.isfinite(best), ids[choice], -1).astype(np.int64)
    out_ids[ids] = ids
    return out_ids
