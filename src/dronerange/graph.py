"""The flight graph: an immutable directed graph on arrays (DESIGN §3).

Edges are stored in CSR order (sorted by tail, then head), so an edge id is its
position in the CSR arrays and a weight vector indexed by edge id can be handed
to scipy's csgraph without reordering.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from dronerange.errors import MapDataError

if TYPE_CHECKING:
    from scipy.sparse import csr_matrix

MIN_NODES = 10
FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class CleaningReport:
    """What building the graph dropped, so callers can report it."""

    self_loops: int = 0
    parallel_edges: int = 0
    dropped_nodes: int = 0
    dropped_edges: int = 0

    def describe(self) -> str:
        """One line saying what the cleaning dropped, merged and raised."""
        return (
            f"dropped {self.dropped_nodes} nodes and {self.dropped_edges} edges outside the "
            f"largest strongly connected component; merged {self.parallel_edges} parallel "
            f"edges; removed {self.self_loops} self-loops"
        )


@dataclass(frozen=True, eq=False)
class Graph:
    """Directed, strongly connected flight graph; positions in metres (x east, y north).

    ``crs`` names the projected frame of ``x``/``y`` (a pyproj string such as
    ``"EPSG:32633"``, the local UTM zone, for maps read from OpenStreetMap), so they
    convert back to longitude/latitude; None for generated maps, whose metres are
    local to the map and have no place on Earth.

    ``shape_ptr``/``shape_xy`` keep each edge's shape as the street runs (the OSM way's
    nodes between two intersections), as a ragged array: edge ``e``'s interior points,
    tail to head, are ``shape_xy[shape_ptr[e]:shape_ptr[e + 1]]`` (none for a straight
    edge). Both are None when no edge has a shape (generated maps); :meth:`edge_line`
    gives the whole line either way.
    """

    x: FloatArray
    y: FloatArray
    tail: IntArray
    head: IntArray
    length_m: FloatArray
    base: int
    osm_id: IntArray | None = None
    report: CleaningReport = field(default_factory=CleaningReport)
    crs: str | None = None
    shape_ptr: IntArray | None = None
    shape_xy: FloatArray | None = None
    heading_deg: FloatArray = field(init=False)
    mid_x: FloatArray = field(init=False)
    mid_y: FloatArray = field(init=False)
    indptr: IntArray = field(init=False)

    def __post_init__(self) -> None:
        dx = self.x[self.head] - self.x[self.tail]
        dy = self.y[self.head] - self.y[self.tail]
        object.__setattr__(self, "heading_deg", np.degrees(np.arctan2(dx, dy)) % 360.0)
        object.__setattr__(self, "mid_x", (self.x[self.tail] + self.x[self.head]) / 2)
        object.__setattr__(self, "mid_y", (self.y[self.tail] + self.y[self.head]) / 2)
        indptr = np.zeros(self.n_nodes + 1, dtype=np.int64)
        np.add.at(indptr, self.tail + 1, 1)
        object.__setattr__(self, "indptr", np.cumsum(indptr))
        if (self.shape_ptr is None) != (self.shape_xy is None) or (
                self.shape_ptr is not None and len(self.shape_ptr) != self.n_edges + 1):
            raise MapDataError("graph: shape_ptr needs one entry per edge plus one, and "
                               "comes with shape_xy")
        for array in (self.x, self.y, self.tail, self.head, self.length_m, self.heading_deg,
                      self.mid_x, self.mid_y, self.indptr, self.shape_ptr, self.shape_xy):
            if array is not None:
                array.setflags(write=False)

    @property
    def n_nodes(self) -> int:
        """The number of nodes."""
        return int(self.x.shape[0])

    @property
    def n_edges(self) -> int:
        """The number of edges (edge ids are ``0 .. n_edges - 1``, in CSR order)."""
        return int(self.tail.shape[0])

    @property
    def destinations(self) -> IntArray:
        """Every node but the base."""
        nodes = np.arange(self.n_nodes)
        return nodes[nodes != self.base]

    def edge_ids(self, tails: IntArray | list[int], heads: IntArray | list[int]) -> IntArray:
        """Edge ids of (tail, head) pairs; raises KeyError for a pair that is no edge."""
        t = np.asarray(tails, dtype=np.int64)
        h = np.asarray(heads, dtype=np.int64)
        keys = self.tail * self.n_nodes + self.head
        wanted = t * self.n_nodes + h
        pos = np.searchsorted(keys, wanted)
        pos = np.minimum(pos, len(keys) - 1)
        if not np.all(keys[pos] == wanted):
            bad = int(np.flatnonzero(keys[pos] != wanted)[0])
            raise KeyError(f"no edge {int(t[bad])} -> {int(h[bad])}")
        return pos

    def edge_line(self, edge: int) -> FloatArray:
        """The ``(k, 2)`` points of edge ``edge`` as drawn: tail, its shape's points, head."""
        ends = np.array([[self.x[self.tail[edge]], self.y[self.tail[edge]]],
                         [self.x[self.head[edge]], self.y[self.head[edge]]]])
        if self.shape_ptr is None or self.shape_xy is None:
            return ends
        inner = self.shape_xy[self.shape_ptr[edge]: self.shape_ptr[edge + 1]]
        return np.concatenate([ends[:1], inner, ends[1:]])

    def successors(self, node: int) -> IntArray:
        """Heads of the edges out of ``node``, ascending."""
        return self.head[self.indptr[node]: self.indptr[node + 1]]

    def predecessors(self, node: int) -> IntArray:
        """Tails of the edges into ``node``, ascending."""
        return self.tail[self.head == node]

    def csr(self, weights: FloatArray | None = None) -> csr_matrix:
        """A CSR matrix of this graph with ``weights`` (edge lengths by default)."""
        from scipy.sparse import csr_matrix
        data = self.length_m if weights is None else weights
        return csr_matrix(
            (np.array(data, dtype=np.float64), self.head.copy(), self.indptr.copy()),
            shape=(self.n_nodes, self.n_nodes),
        )

    @classmethod
    def from_edges(  # noqa: PLR0913  (four arrays, six keyword-only cleaning options)
        cls,
        x: FloatArray,
        y: FloatArray,
        tail: IntArray,
        head: IntArray,
        *,
        length_m: FloatArray | None = None,
        osm_id: IntArray | None = None,
        min_length_m: float = 0.1,
        source: str = "graph",
        min_nodes: int = MIN_NODES,
        crs: str | None = None,
        shapes: Sequence[FloatArray | None] | None = None,
    ) -> Graph:
        """Clean raw edges into a Graph.

        Drops self-loops, merges parallel edges (keeping the shortest), raises
        lengths below ``min_length_m`` to it (zero-length edges would make free
        flights), keeps the largest strongly connected component, relabels nodes
        ``0..n-1`` and puts the base at the node nearest the centre of the area.
        Fewer than ``min_nodes`` remaining nodes is an error (tests lower it to
        build hand-checked 4-node graphs). ``crs`` is kept as given: the frame of
        ``x``/``y`` (see :class:`Graph`). ``shapes`` gives each edge's interior points
        (a ``(k, 2)`` array, tail to head, or None for a straight edge); a merged
        parallel edge keeps the shape of the one kept.
        """
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import connected_components
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        tail = np.asarray(tail, dtype=np.int64)
        head = np.asarray(head, dtype=np.int64)
        if length_m is None:
            length = np.hypot(x[head] - x[tail], y[head] - y[tail])
        else:
            length = np.asarray(length_m, dtype=np.float64)
        if not np.all(np.isfinite(length)) or not np.all(np.isfinite(x)) or not np.all(
            np.isfinite(y)
        ):
            raise MapDataError(f"{source}: coordinates and lengths must be finite")
        loops = tail == head
        raw = np.flatnonzero(~loops)  # each kept edge's index in the input
        tail, head, length = tail[~loops], head[~loops], length[~loops]
        length = np.maximum(length, min_length_m)
        n = len(x)
        order = np.lexsort((length, head, tail))
        tail, head, length, raw = tail[order], head[order], length[order], raw[order]
        keys = tail * n + head
        first = np.ones(len(keys), dtype=bool)
        first[1:] = keys[1:] != keys[:-1]
        parallel = int((~first).sum())
        tail, head, length, raw = tail[first], head[first], length[first], raw[first]

        matrix = csr_matrix((np.ones(len(tail)), (tail, head)), shape=(n, n))
        _, labels = connected_components(matrix, directed=True, connection="strong")
        counts = np.bincount(labels)
        keep = labels == int(np.argmax(counts)) if len(counts) else np.zeros(n, dtype=bool)
        kept_nodes = int(keep.sum())
        if kept_nodes < max(min_nodes, 2):
            raise MapDataError(
                f"{source}: only {kept_nodes} nodes remain in the largest strongly connected "
                f"component; at least {max(min_nodes, 2)} are needed"
            )
        new_id = np.full(n, -1, dtype=np.int64)
        new_id[keep] = np.arange(kept_nodes)
        edge_keep = keep[tail] & keep[head]
        report = CleaningReport(
            self_loops=int(loops.sum()),
            parallel_edges=parallel,
            dropped_nodes=n - kept_nodes,
            dropped_edges=int((~edge_keep).sum()),
        )
        nx, ny = x[keep], y[keep]
        cx = (nx.min() + nx.max()) / 2
        cy = (ny.min() + ny.max()) / 2
        base = int(np.argmin(np.hypot(nx - cx, ny - cy)))
        shape_ptr, shape_xy = _pack_shapes(shapes, raw[edge_keep])
        return cls(
            x=nx,
            y=ny,
            tail=new_id[tail[edge_keep]],
            head=new_id[head[edge_keep]],
            length_m=length[edge_keep],
            base=base,
            osm_id=None if osm_id is None else np.asarray(osm_id, dtype=np.int64)[keep],
            report=report,
            crs=crs,
            shape_ptr=shape_ptr,
            shape_xy=shape_xy,
        )


def _pack_shapes(shapes: Sequence[FloatArray | None] | None, raw: IntArray
                 ) -> tuple[IntArray | None, FloatArray | None]:
    """The ragged ``(shape_ptr, shape_xy)`` of input edges ``raw``; None when none has points."""
    if shapes is None:
        return None, None
    chosen = [np.empty((0, 2)) if shapes[i] is None
              else np.asarray(shapes[i], dtype=np.float64).reshape(-1, 2) for i in raw]
    counts = np.array([len(points) for points in chosen], dtype=np.int64)
    if not counts.any():
        return None, None
    ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    xy = np.concatenate(chosen)
    if not np.all(np.isfinite(xy)):
        raise MapDataError("graph: edge shapes must be finite")
    return ptr, xy
