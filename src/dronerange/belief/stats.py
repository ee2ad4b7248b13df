"""Per-bucket storage that grows with what was learned, not with buckets x edges.

* :class:`PriorRatios` -- the prior's ``r ~ U(0.5, 1.5)`` per bucket and edge. On big maps
  it keeps only the random generator's state and redraws a bucket's row when asked
  (PCG64 jumps ahead to the row's first draw), bit for bit the row of the full draw.
* :class:`KnownStats` -- measured joules per (bucket, edge): a dict per bucket of the
  edges measured there, so memory is linear in the measurements.
"""

from __future__ import annotations

import copy
from collections import OrderedDict
from typing import Any

import numpy as np

from dronerange import constants as k
from dronerange.graph import FloatArray, IntArray


class PriorRatios:
    """The prior's ratios: a dense ``(buckets, edges)`` array, or rows redrawn on demand."""

    ROWS_KEPT = 8  # redrawn rows kept (a trip asks for two, an evaluation panel for more)

    def __init__(self, n_edges: int, rng: np.random.Generator | None, *,
                 given: FloatArray | None = None, lazy: bool = False) -> None:
        self.shape = (k.N_BUCKETS, n_edges)
        self._dense: FloatArray | None = None
        self._state: Any = None
        self._rows: OrderedDict[int, FloatArray] = OrderedDict()
        if given is not None:
            self._dense = np.asarray(given, dtype=np.float64).reshape(self.shape)
            return
        assert rng is not None
        state = rng.bit_generator.state
        if lazy and state.get("bit_generator") == "PCG64" and not state.get("has_uint32"):
            self._state = copy.deepcopy(state)
            bits: Any = rng.bit_generator
            bits.advance(k.N_BUCKETS * n_edges)  # as if every row were drawn
        else:
            self._dense = rng.uniform(*k.PRIOR_RATIO_RANGE, self.shape)

    @property
    def lazy(self) -> bool:
        """Whether rows are redrawn on demand (nothing of size buckets x edges is held)."""
        return self._dense is None

    def row(self, bucket: int) -> FloatArray:
        """The ratios of one bucket (read-only when redrawn)."""
        if self._dense is not None:
            return self._dense[bucket]
        hit = self._rows.get(bucket)
        if hit is None:
            bits = np.random.PCG64()
            bits.state = self._state
            bits.advance(bucket * self.shape[1])
            hit = np.random.Generator(bits).uniform(*k.PRIOR_RATIO_RANGE, self.shape[1])
            hit.setflags(write=False)
            self._rows[bucket] = hit
            while len(self._rows) > self.ROWS_KEPT:
                self._rows.popitem(last=False)
        else:
            self._rows.move_to_end(bucket)
        return hit

    def rows(self, buckets: list[int]) -> FloatArray:
        """A fresh ``(len(buckets), edges)`` array of the buckets' ratios."""
        if self._dense is not None:
            return self._dense[buckets]
        return np.stack([self.row(b) for b in buckets])

    def full(self) -> FloatArray:
        """Every row (materialised: buckets x edges doubles)."""
        if self._dense is not None:
            return self._dense
        return np.stack([self.row(b) for b in range(self.shape[0])])


class KnownStats:
    """Sum and count of the measured joules of each (bucket, edge) that has any.

    Dense ``(buckets, edges)`` arrays on small maps (``np.add.at`` on a row: the fastest
    there); on big maps (``sparse=True``) per bucket the measured edge ids (ascending) with
    their sums and counts, so memory is linear in the measurements. Both add in the same
    order, so sums, counts and means are bitwise the same.
    """

    def __init__(self, n_edges: int, *, sparse: bool = False) -> None:
        self.n_edges = n_edges
        self.sparse = sparse
        self._total: FloatArray | None = None
        self._counts: IntArray | None = None
        if not sparse:
            self._total = np.zeros((k.N_BUCKETS, n_edges))
            self._counts = np.zeros((k.N_BUCKETS, n_edges), dtype=np.int64)
        self._idx: dict[int, IntArray] = {}
        self._sum: dict[int, FloatArray] = {}
        self._count: dict[int, IntArray] = {}

    def add(self, bucket: int, edges: IntArray, energy: FloatArray) -> None:
        """Add one leg's measurements, in order (as ``np.add.at`` on a dense row would)."""
        if self._total is not None and self._counts is not None:
            np.add.at(self._total[bucket], edges, energy)
            np.add.at(self._counts[bucket], edges, 1)
            return
        idx = self._idx.get(bucket)
        if idx is None:
            idx = np.zeros(0, dtype=np.int64)
            total, count = np.zeros(0), np.zeros(0, dtype=np.int64)
        else:
            total, count = self._sum[bucket], self._count[bucket]
        pos = np.searchsorted(idx, edges)
        known = idx[np.minimum(pos, max(len(idx) - 1, 0))] == edges if len(idx) else pos < 0
        if not known.all():
            new = np.unique(edges[~known])
            where = np.searchsorted(idx, new)
            idx = np.insert(idx, where, new)
            total = np.insert(total, where, 0.0)
            count = np.insert(count, where, 0)
            pos = np.searchsorted(idx, edges)
        np.add.at(total, pos, energy)
        np.add.at(count, pos, 1)
        self._idx[bucket], self._sum[bucket], self._count[bucket] = idx, total, count

    def row(self, bucket: int) -> tuple[FloatArray, IntArray]:
        """The dense sum and count rows of ``bucket`` (writable views; dense stats only)."""
        assert self._total is not None and self._counts is not None, "dense stats only"
        return self._total[bucket], self._counts[bucket]

    def means(self, bucket: int) -> tuple[IntArray, FloatArray]:
        """The measured edges of ``bucket`` (ascending) and their mean joules."""
        if self._total is not None and self._counts is not None:
            count = self._counts[bucket]
            measured = np.flatnonzero(count)
            return measured, self._total[bucket][measured] / count[measured]
        idx = self._idx.get(bucket)
        if idx is None:
            return np.zeros(0, dtype=np.int64), np.zeros(0)
        return idx, self._sum[bucket] / self._count[bucket]

    def dense(self) -> tuple[FloatArray, IntArray]:
        """``(known_sum, known_count)`` as ``(buckets, edges)`` arrays (the belief file's)."""
        if self._total is not None and self._counts is not None:
            return self._total, self._counts
        total = np.zeros((k.N_BUCKETS, self.n_edges))
        count = np.zeros((k.N_BUCKETS, self.n_edges), dtype=np.int64)
        for bucket, idx in self._idx.items():
            total[bucket, idx] = self._sum[bucket]
            count[bucket, idx] = self._count[bucket]
        return total, count

    @classmethod
    def from_dense(cls, known_sum: FloatArray, known_count: IntArray, *, sparse: bool = False
                   ) -> KnownStats:
        """The stats held by dense ``(buckets, edges)`` arrays (copied)."""
        stats = cls(known_sum.shape[1], sparse=sparse)
        if not sparse:
            stats._total = np.array(known_sum, dtype=np.float64)
            stats._counts = np.array(known_count, dtype=np.int64)
            return stats
        for bucket in np.flatnonzero(known_count.any(axis=1)).tolist():
            idx = np.flatnonzero(known_count[bucket])
            stats._idx[bucket] = idx
            stats._sum[bucket] = known_sum[bucket, idx].astype(np.float64)
            stats._count[bucket] = known_count[bucket, idx].astype(np.int64)
        return stats
