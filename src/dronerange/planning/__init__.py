"""Shortest-path trees, trip probabilities and reachable sets: the planning package.

Where a newcomer starts reading: :class:`~dronerange.planning.trees.TreeKernel` in
``trees.py``. Its :meth:`~dronerange.planning.trees.TreeKernel.trees` is the one call every
planner, reachable set and metric makes; everything else is a thin public function on top:

* ``trees.py`` -- :class:`Tree`, :class:`TreeJob`, :class:`TreeKernel`, :func:`trip_jobs`;
* ``cache.py`` -- :class:`TreeCache`, solved trees under explicit keys (a belief's
  version and configuration, never an array's identity);
* ``jumping.py`` -- pointer jumping: variance sums along tree paths, ancestor marks;
* ``probability.py`` -- trip success probabilities and the probabilistic reachable set;
* ``reach.py`` -- the truly reachable set, the one ``<= B`` test and optimal-walk edges;
* ``_kernel.py`` (private) -- the one function that solves several trees in scipy calls,
  and the CSR buffers it overwrites. A kernel is therefore **not thread-safe**: one
  ``TreeKernel`` per thread.

Every name below was importable from the old ``dronerange.planning`` module and stays so.
"""

from __future__ import annotations

from dronerange.planning.cache import TreeCache
from dronerange.planning.probability import (
    near_threshold,
    probabilistic_reachable,
    probability_at_least,
    success_probability,
    trip_probability,
)
from dronerange.planning.reach import (
    optimal_edges,
    reach_tight,
    reachable_mask,
    tight_edges,
    truly_reachable,
    within_budget,
)
from dronerange.planning.trees import (
    MomentSource,
    Tree,
    TreeJob,
    TreeKernel,
    decision_limit,
    trip_jobs,
)

_probability_at_least = probability_at_least  # the old private name, for old callers

__all__ = [
    "MomentSource",
    "Tree",
    "TreeCache",
    "TreeJob",
    "TreeKernel",
    "decision_limit",
    "near_threshold",
    "optimal_edges",
    "probabilistic_reachable",
    "probability_at_least",
    "reach_tight",
    "reachable_mask",
    "success_probability",
    "tight_edges",
    "trip_jobs",
    "trip_probability",
    "truly_reachable",
    "within_budget",
]
