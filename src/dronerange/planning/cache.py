"""Solved trees kept under explicit keys, so asking twice costs one Dijkstra.

A key names the *content* of a weight vector (and of the variance summed along its tree,
if one is given with it), for example a belief's ``(uid, version, configuration)``. It is
never an array's identity or its write flag: an array that is frozen, thawed, changed in
place and frozen again is a new content, and without a new key it gets no cached tree.
Jobs without a key are solved every time.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Hashable
from dataclasses import dataclass

from dronerange.graph import FloatArray, IntArray
from dronerange.planning._kernel import Solution
from dronerange.planning._region import LocalTree


@dataclass(eq=False)
class CachedTree:
    """A solved tree and what was derived from it on demand (parent edges, variance sums).

    ``local`` is the tree in region ids when it was solved on a region around the base
    (:mod:`dronerange.planning._region`): variance sums then cost the region, not the map.
    ``alone`` marks a native tree the reference would have solved on a region: its
    variance sums run alone, as the reference's region sums do (same rounds, same bits).
    """

    solution: Solution
    limit: float = float("inf")
    parent_edge: IntArray | None = None
    variance: FloatArray | None = None
    local: LocalTree | None = None
    alone: bool = False


class TreeCache:
    """The last ``size`` trees of each direction, least recently used dropped first."""

    def __init__(self, size: int = 8) -> None:
        self.size = size
        self._trees: dict[bool, OrderedDict[Hashable, CachedTree]] = {
            True: OrderedDict(), False: OrderedDict()}

    def get(self, key: Hashable, outbound: bool, limit: float = float("inf")
            ) -> CachedTree | None:
        """The tree stored under ``key`` in that direction, if solved as far as ``limit``.

        A bounded tree is exact within its own limit only; else None.
        """
        trees = self._trees[outbound]
        hit = trees.get(key)
        if hit is None or hit.limit < limit:
            return None
        trees.move_to_end(key)
        return hit

    def put(self, key: Hashable, outbound: bool, tree: CachedTree) -> None:
        """Keep ``tree`` under ``key``, dropping the least recently used beyond ``size``."""
        trees = self._trees[outbound]
        trees[key] = tree
        trees.move_to_end(key)
        while len(trees) > self.size:
            trees.popitem(last=False)

    def clear(self) -> None:
        """Forget every tree."""
        for trees in self._trees.values():
            trees.clear()

    def __len__(self) -> int:
        return sum(len(trees) for trees in self._trees.values())
