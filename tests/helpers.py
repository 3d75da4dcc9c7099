"""Small particle clouds for operator tests."""

import jax.numpy as jnp
import numpy as np

from jisph import operators as ops
from jisph.kernel import lattice_sum
from jisph.neighbours import NeighbourSearch
from jisph.scenes.builder import lattice


def cloud(
    n: int = 24, dx: float = 0.01, h_over_dx: float = 1.3, jitter: float = 0.0, seed: int = 0
):
    """An n × n lattice on [0, (n−1)dx]², optionally jittered by ±jitter·dx per axis.

    Returns (r, pairs, m, interior mask, h); interior = farther than 4h + jitter from the edge,
    so that the neighbours' own sums (densities, volumes) are complete too.
    """
    r = lattice((0.0, 0.0), ((n - 1) * dx, (n - 1) * dx), dx)
    if jitter:
        r = r + np.random.default_rng(seed).uniform(-jitter, jitter, r.shape) * dx
    h = h_over_dx * dx
    search = NeighbourSearch(cutoff=2 * h, skin=0.0, lower=tuple(r.min(0)), upper=tuple(r.max(0)))
    rj = jnp.asarray(r)
    nbrs = search.allocate(rj)
    pr = ops.make_pairs(rj, nbrs.idx, h)
    m = jnp.full((len(r),), 1000.0 * dx * dx / lattice_sum(h_over_dx))
    span = (n - 1) * dx
    margin = 4 * h + 2 * jitter * dx
    interior = np.all((r > margin) & (r < span - margin), axis=1)
    return rj, pr, m, interior, h
