"""Shortest-path trees rooted at the base: :class:`Tree`, :class:`TreeJob`, :class:`TreeKernel`.

:meth:`TreeKernel.trees` is the one entry point every planner, reachable set and metric
uses: it looks keyed jobs up in the :class:`~dronerange.planning.cache.TreeCache`, solves
the rest together (:func:`dronerange.planning._kernel.solve_trees`), adds parent edges and
variance sums (:mod:`dronerange.planning.jumping`) and returns :class:`Tree` objects.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import numpy as np

from dronerange.configuration import Configuration
from dronerange.engines import native_module, resolve_engine
from dronerange.graph import FloatArray, Graph, IntArray
from dronerange.planning._kernel import CsrBuffers, distances_from, reachable_from, solve_trees
from dronerange.planning._native import NativeTrees
from dronerange.planning._region import RegionSolver
from dronerange.planning.cache import CachedTree, TreeCache
from dronerange.planning.jumping import parent_edges, path_sums


@dataclass(frozen=True, eq=False)
class Tree:
    """A shortest-path tree rooted at the base.

    ``outbound`` trees hold distances from the base; return trees (built on the
    reversed graph) hold distances to the base. ``parent_edge[v]`` is the tree
    edge at ``v`` (into ``v`` for outbound, out of ``v`` for return; -1 at the
    root), ``parent[v]`` its other end, ``variance[v]`` the summed variance
    along the tree path. All arrays are read-only. A tree solved with a finite
    ``limit`` holds exact entries for every node within it and ``inf`` distance, no
    parent, for nodes beyond: check :meth:`reaches` before :meth:`edges_to`.
    """

    outbound: bool
    dist: FloatArray
    parent: IntArray
    parent_edge: IntArray
    variance: FloatArray
    limit: float = float("inf")

    def reaches(self, node: int) -> bool:
        """Whether the tree reached ``node`` (always, unless it was bounded by ``limit``)."""
        return bool(self.dist.item(node) != np.inf)

    def edges_to(self, node: int) -> list[int]:
        """Edge ids of the tree path, in flight order (base -> node or node -> base)."""
        edges: list[int] = []
        parent, parent_edge = self.parent, self.parent_edge
        v = int(node)
        u = int(parent[v])
        while u >= 0:  # Python ints from .item(): a path is a few dozen steps
            edges.append(parent_edge.item(v))
            v = u
            u = parent.item(v)
        if self.outbound:
            edges.reverse()
        return edges


class TreeJob(NamedTuple):
    """One tree to solve: weights, optional variance, direction, cache key, limit, region.

    Edge ``weights``, an optional ``variance`` to sum along it, the direction, an optional
    cache ``key`` naming the content of weights and variance, the distance ``limit``
    beyond which nodes do not matter (``inf``: all of them), and the name of the region a
    bounded tree is solved on (big maps): trees of different weights that reach different
    distances (the truth's, a belief's) keep regions of their own sizes.
    """

    weights: FloatArray
    variance: FloatArray | None = None
    outbound: bool = True
    key: Hashable | None = None
    limit: float = float("inf")
    region: str = ""


class MomentSource(Protocol):
    """What :func:`trip_jobs` needs of a belief."""

    def trip_moments(self, config: Configuration
                     ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Loaded mean and variance, then empty mean and variance, per edge."""
        ...

    def tree_key(self, config: Configuration) -> Hashable:
        """The key trees of ``trip_moments(config)`` may be cached under; ``None``: never."""
        ...


def trip_jobs(belief: MomentSource, config: Configuration, *, variance: bool = True,
              limit: float = float("inf")) -> list[TreeJob]:
    """The two tree jobs of a trip under a belief: loaded outbound, empty return.

    Keyed by the belief's ``tree_key(config)`` (``None`` means: do not cache), so the
    trees of an unchanged belief are solved once; each leg under its own configuration's
    key (the return is flown empty).
    """
    lm, lv, em, ev = belief.trip_moments(config)
    loaded, empty = belief.tree_key(config), belief.tree_key(config.empty())
    out_key = None if loaded is None else (loaded, 0)
    back_key = None if empty is None else (empty, 1)
    return [TreeJob(lm, lv if variance else None, True, out_key, limit),
            TreeJob(em, ev if variance else None, False, back_key, limit)]


def decision_limit(budget_j: float, phi: float, alpha: float = 0.0) -> float:
    """The largest tree distance that can change a ``P >= phi`` test at ``(1 + alpha) B``.

    A node whose mean distance exceeds ``(1 + alpha) B`` puts every trip through it above
    the bound, so ``P < 0.5`` (0 without variance): for ``phi >= 0.5`` such nodes never
    pass, and trees may stop there. Below ``phi = 0.5`` a trip with a mean above the
    bound can pass, so the trees are not bounded (``inf``).
    """
    return (1.0 + alpha) * budget_j if phi >= 0.5 and budget_j > 0 else float("inf")


class TreeKernel:
    """Shortest-path trees on one graph with per-call edge weights.

    Start reading here: :meth:`trees` takes :class:`TreeJob` (or ``(weights, variance,
    outbound)`` tuples) and returns :class:`Tree` objects. Jobs with a ``key`` are cached
    (``cache``, 8 trees per direction); the rest are solved each time, all misses of one
    call together. Not thread-safe: the kernel overwrites shared CSR buffers on every
    solve, so give each thread its own kernel.

    ``engine`` (:mod:`dronerange.engines`; None: the default) picks who solves the trees
    and sums the variances: scipy and numpy (``python``, the reference) or the compiled
    module (``native``), with the same results bit for bit. Caching, limits and regions
    are decided here for both.
    """

    # Trees honour their jobs' limits on maps this big (where stopping early pays: the
    # whole-map tree costs tens of milliseconds); smaller maps always solve whole trees,
    # so their rows, predictions of far destinations included, are today's exactly.
    BOUNDED_MIN_NODES = 5000

    def __init__(self, graph: Graph, *, cache_size: int = 8, bounded: bool | None = None,
                 engine: str | None = None) -> None:
        self.graph = graph
        self.engine = resolve_engine(engine)
        # The compiled kernel on the native engine (None on the Python engine).
        self.native = (NativeTrees(native_module(), graph)
                       if self.engine == "native" else None)
        # False: every limit is ignored (trees span the whole map); None: by map size.
        self.bounded = graph.n_nodes >= self.BOUNDED_MIN_NODES if bounded is None else bounded
        self._n = graph.n_nodes
        self._buffers = CsrBuffers(graph)
        self._keys = graph.tail * self._n + graph.head
        # Bounded trees on a region around the base (identical to the whole map's).
        self.regions = (RegionSolver(graph, self._buffers.reverse_order)
                        if self.bounded else None)
        self.cache = TreeCache(cache_size)
        self._zeros = np.zeros(self._n)
        self._zeros.setflags(write=False)

    def predecessors(self, node: int) -> IntArray:
        """Tails of the edges into ``node``, ascending (as ``Graph.predecessors``)."""
        r = self._buffers.reverse
        return r.indices[r.indptr[node]: r.indptr[node + 1]].astype(np.int64)

    def edge_id(self, tail: int, head: int) -> int:
        """The id of edge ``tail -> head`` (as ``Graph.edge_ids``, for one pair)."""
        key = tail * self._n + head
        pos = int(np.searchsorted(self._keys, key))
        if pos >= len(self._keys) or self._keys[pos] != key:
            raise KeyError(f"no edge {tail} -> {head}")
        return pos

    def _solved(self, jobs: Sequence[tuple[FloatArray, bool, Hashable | None, float, str]]
                ) -> list[CachedTree]:
        """Each ``(weights, outbound, key, limit, region)`` from the cache or solved.

        Whole trees of one call are solved together and share the largest of their limits
        (one batch, and a tree solved farther than asked is still exact where it was
        asked); bounded trees on big maps go one by one to their named region.
        """
        out: list[CachedTree | None] = [None] * len(jobs)
        todo: list[tuple[FloatArray, bool]] = []
        slots: list[list[int]] = []
        pending: dict[tuple[Hashable, bool], int] = {}
        limits = [job[3] if self.bounded else np.inf for job in jobs]
        for i, (weights, outbound, key, _, _) in enumerate(jobs):
            if key is not None:
                hit = self.cache.get(key, outbound, limits[i])
                if hit is not None:
                    out[i] = hit
                    continue
                slot = pending.get((key, outbound))
                if slot is not None:
                    slots[slot].append(i)
                    continue
                pending[(key, outbound)] = len(todo)
            todo.append((weights, outbound))
            slots.append([i])
        if todo:
            own = [max(limits[i] for i in where) for where in slots]
            limit = max(own)
            if self.native is not None:
                # The bounds the reference uses: each tree its own on a region, else the
                # call's largest (one batch); region trees sum their variances alone.
                region = self.regions is not None and limit < np.inf
                entries = self.native.solve(todo, self.graph.base,
                                             own if region else [limit] * len(todo),
                                             alone=region)
            elif self.regions is not None and limit < np.inf:
                entries = []
                for (w, outbound), where, bound in zip(todo, slots, own, strict=True):
                    solution, edge, local = self.regions.solve(w, outbound, bound,
                                                               jobs[where[0]][4])
                    entries.append(CachedTree(solution, bound, edge, local=local))
            else:
                entries = [CachedTree(solution, limit) for solution in
                           solve_trees(self._buffers, todo, self.graph.base, limit)]
            for entry, where in zip(entries, slots, strict=True):
                for i in where:
                    out[i] = entry
                key = jobs[where[0]][2]
                if key is not None:
                    self.cache.put(key, jobs[where[0]][1], entry)
        return out  # type: ignore[return-value]

    def prefetch(self, jobs: Iterable[tuple[Any, ...]]) -> None:
        """Solve ``(weights, outbound, key[, limit])`` trees into the cache, together.

        Jobs without a key (or 2-tuples, the old form) are skipped: nothing could find them.
        """
        keyed = [(job[0], job[1], job[2], job[3] if len(job) > 3 else np.inf, "")
                 for job in jobs if len(job) >= 3 and job[2] is not None]
        self._solved(keyed)

    def tree(self, weights: FloatArray, variance: FloatArray | None = None, *,
             outbound: bool, key: Hashable | None = None, limit: float = np.inf) -> Tree:
        """The tree of ``weights`` rooted at the base, with ``variance`` summed along it."""
        return self.trees([TreeJob(weights, variance, outbound, key, limit)])[0]

    def trees(self, jobs_in: Sequence[TreeJob | tuple[FloatArray, FloatArray | None, bool]], *,
              prefetch: Iterable[TreeJob] = ()) -> list[Tree]:
        """The tree of each job, solved together.

        The ``prefetch`` jobs' trees are solved in the same call and only go to the cache;
        the variance sums of all trees share one loop.
        """
        jobs = [job if isinstance(job, TreeJob) else TreeJob(*job) for job in jobs_in]
        extra = [(j.weights, j.outbound, j.key, j.limit, j.region) for j in prefetch
                 if j.key is not None]
        entries = self._solved([(j.weights, j.outbound, j.key, j.limit, j.region)
                                for j in jobs] + extra)
        g = self.graph
        for entry, job in zip(entries, jobs, strict=False):
            if entry.parent_edge is None:
                entry.parent_edge = parent_edges(g, entry.solution.pred32, job.outbound)
        todo = [i for i, (entry, job) in enumerate(zip(entries, jobs, strict=False))
                if job.variance is not None and (job.key is None or entry.variance is None)]
        whole = [i for i in todo if entries[i].local is None and not entries[i].alone]
        sums = dict(zip(whole, self._path_sums(
            [entries[i] for i in whole],
            [np.asarray(jobs[i].variance, dtype=np.float64) for i in whole]), strict=True))
        for i in todo:
            local = entries[i].local
            if local is not None:
                sums[i] = local.path_sums(np.asarray(jobs[i].variance, dtype=np.float64),
                                          self._n)
            elif entries[i].alone:
                sums[i] = self._path_sums(
                    [entries[i]], [np.asarray(jobs[i].variance, dtype=np.float64)])[0]
        variances: list[FloatArray] = [
            self._zeros if job.variance is None else entry.variance  # type: ignore[misc]
            for entry, job in zip(entries, jobs, strict=False)]
        for i in todo:
            acc = sums[i]
            acc.setflags(write=False)
            variances[i] = acc
            if jobs[i].key is not None:
                entries[i].variance = acc
        return [Tree(outbound=job.outbound, dist=entry.solution.dist,
                     parent=entry.solution.pred,
                     parent_edge=entry.parent_edge,  # type: ignore[arg-type]
                     variance=variance, limit=entry.limit)
                for entry, job, variance in zip(entries, jobs, variances, strict=False)]

    def _path_sums(self, entries: Sequence[CachedTree], values: Sequence[FloatArray]
                   ) -> list[FloatArray]:
        """The variance sums of ``entries`` (whole-map trees), sharing their rounds."""
        if self.native is not None:
            return self.native.path_sums(entries, values)
        return path_sums([e.solution.pred32 for e in entries],
                         [e.parent_edge for e in entries],  # type: ignore[misc]
                         values, self._n)

    def distances(self, weights: FloatArray, *, outbound: bool, source: int | None = None,
                  key: Hashable | None = None) -> tuple[FloatArray, IntArray]:
        """Distances and predecessors from ``source`` (base by default) in one direction."""
        if source is None or source == self.graph.base:
            s = self._solved([(weights, outbound, key, np.inf, "")])[0].solution
            return s.dist, s.pred
        if self.native is not None:
            s = self.native.solve([(weights, outbound)], source, [np.inf])[0].solution
            return s.dist, s.pred
        return distances_from(self._buffers, weights, outbound, source)

    def reach_within(self, mask: np.ndarray, sources: IntArray, *, forward: bool
                     ) -> np.ndarray:
        """Nodes reachable from any of ``sources`` using only edges in ``mask``.

        ``forward=False`` follows edges backwards (nodes that can reach a source).
        """
        if self.native is not None:
            return self.native.reachable(mask, sources, forward)
        return reachable_from(self._buffers, mask, sources, forward)
