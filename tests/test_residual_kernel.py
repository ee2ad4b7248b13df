"""The residual belief's kernel, grown column by column, against the whole rebuild.

``ResidualBelief`` adds a kernel column per newly flown edge (docs/performance.md,
"The residual kernel"). The plain path here is the construction it replaced: every
(edge, flown edge) pair within the cut-off from one k-d tree query, the Gaussian weights,
each flown edge once at weight 1, one CSR matrix and its products. The field must be the
same bits after every flight, in any order of flights, and after a restore.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse import csr_matrix
from scipy.spatial import cKDTree

from dronerange import constants as k
from dronerange.belief import make_belief
from dronerange.belief.residual import ResidualBelief
from dronerange.configuration import random_configurations
from dronerange.graph import FloatArray, Graph
from dronerange.maps import World, load_world

RANDOM = load_world("random:n=120,seed=4")
DENSE = load_world("grid:n=9,spacing=40")  # ~60 edges within the cut-off of each edge


def rebuilt_field(belief: ResidualBelief, graph: Graph) -> FloatArray:
    """``K r / (K 1 + 1)`` with ``K`` built from scratch as one CSR matrix."""
    flown = np.flatnonzero(belief.flown)
    mids = np.column_stack([graph.mid_x, graph.mid_y])
    pairs = cKDTree(mids).sparse_distance_matrix(cKDTree(mids[flown]), k.RESIDUAL_CUTOFF_M,
                                                 output_type="coo_matrix")
    other = pairs.row != flown[pairs.col]
    weight = np.exp(-0.5 * (pairs.data[other] / k.RESIDUAL_BANDWIDTH_M) ** 2)
    kernel = csr_matrix((np.concatenate([weight, np.ones(len(flown))]),
                         (np.concatenate([pairs.row[other], flown]),
                          np.concatenate([pairs.col[other], np.arange(len(flown))]))),
                        shape=(graph.n_edges, len(flown)))
    coef, _ = belief.fit()
    resid = ((belief.res_y[flown] - belief.res_x[flown] @ coef)
             / belief.res_n[flown])
    return (kernel @ resid) / (kernel @ np.ones(len(flown)) + 1.0)


def residual_belief(world: World, seed: int) -> ResidualBelief:
    """A fresh residual belief that uses its regression from the first measurement."""
    belief = make_belief("residual", world.graph, np.random.default_rng(seed),
                         min_measurements=1)
    assert isinstance(belief, ResidualBelief)
    return belief


def fly(belief: ResidualBelief, world: World, rng: np.random.Generator, n_edges: int) -> None:
    """One leg over ``n_edges`` random edges with noisy true energies."""
    config = random_configurations(rng, 1)[0]
    edges = rng.choice(world.graph.n_edges, size=n_edges, replace=False)
    energy = world.true_energy(config)[edges] * rng.uniform(0.7, 1.4, size=n_edges)
    belief.update(config, edges, energy)


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31), legs=st.lists(st.integers(1, 12), min_size=1,
                                                   max_size=15), dense=st.booleans())
def test_grown_kernel_gives_the_rebuilt_field_bit_for_bit(seed: int, legs: list[int],
                                                          dense: bool) -> None:
    world = DENSE if dense else RANDOM
    rng = np.random.default_rng(seed)
    belief = residual_belief(world, seed)
    for n_edges in legs:
        fly(belief, world, rng, n_edges)
        field = belief.residual_field()
        assert np.array_equal(field, rebuilt_field(belief, world.graph))
        assert belief.residual_field() is field  # cached until the next flight


def test_grown_kernel_after_a_restore_with_fewer_flown_edges() -> None:
    """A belief restored to an earlier state (fewer flown edges) drops its columns."""
    rng = np.random.default_rng(7)
    belief = residual_belief(DENSE, 7)
    fly(belief, DENSE, rng, 6)
    early = {name: np.copy(value) for name, value in belief.state().items()}
    for _ in range(4):
        fly(belief, DENSE, rng, 8)
    belief.residual_field()
    before = int(belief.flown.sum())
    belief.restore(early)
    assert int(belief.flown.sum()) < before
    assert np.array_equal(belief.residual_field(),
                          rebuilt_field(belief, DENSE.graph))
    fly(belief, DENSE, rng, 5)
    assert np.array_equal(belief.residual_field(),
                          rebuilt_field(belief, DENSE.graph))
