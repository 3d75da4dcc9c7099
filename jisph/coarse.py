"""The two-level PPE preconditioner: aggregation onto the cells of a background grid
(docs/method.md §5.5, *Two-level preconditioner*).

The unknowns of each grid cell form one aggregate. The coarse operator is the exact Galerkin
product A_c = R K Rᵀ of the reduced PPE operator K, with R the aggregates' indicator rows; it is
assembled from the Laplacian's pair weights (no extra matvec) into a dense matrix over the
occupied cells and factored once per solve. One application is, by default, the additive
ωD⁻¹r + Rᵀ A_c⁻¹ R r (no matvec: the sum of a positive-definite and a semi-definite term), or
a symmetric V(ν, ν) cycle: ν damped-Jacobi sweeps, the coarse correction on the residual, ν
sweeps again (2ν matvecs; with a Galerkin coarse operator and a convergent smoother also
symmetric positive definite). Either keeps CG's requirements.

The occupied cells are numbered at every solve (their count changes as the fluid moves) into
a fixed number of coarse slots, ``capacity``; cells beyond it are left out of the coarse space,
which only weakens the preconditioner, never the answer.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np
from jax import Array

from jisph.operators import gather

#: damping of the Jacobi smoother (λ_max(D⁻¹K) ≤ 2 for the diagonally dominant PPE rows)
JACOBI_OMEGA = 2.0 / 3.0


class CoarseGrid(NamedTuple):
    """A background grid: ``origin`` (2,) [m], square cells of side ``cell`` [m], ``shape``
    (nx, ny), and ``capacity``, the most occupied cells the coarse space holds (static)."""

    origin: tuple[float, float]
    cell: float
    shape: tuple[int, int]
    capacity: int

    @property
    def n_cells(self) -> int:
        return self.shape[0] * self.shape[1]

    def cells(self, r: Array) -> Array:
        """Each position's cell, numbered ix·ny + iy (positions outside are clipped in)."""
        nx, ny = self.shape
        ij = jnp.floor((r - jnp.asarray(self.origin, r.dtype)) / self.cell).astype(jnp.int32)
        ix = jnp.clip(ij[:, 0], 0, nx - 1)
        iy = jnp.clip(ij[:, 1], 0, ny - 1)
        return ix * ny + iy


#: the most coarse slots: the dense factor costs O(slots³) per solve, so past this the cells
#: are made larger instead (docs/method.md §5.5)
MAX_CAPACITY = 2048


def coarse_grid(origin, box, *, cell: float, n_ppe: int, dx: float,
                max_capacity: int = MAX_CAPACITY) -> CoarseGrid:
    """The grid over the search box ``origin`` (2,) + ``box`` (2,) [m] with cells of side
    ``cell`` [m], or larger where the capacity would pass ``max_capacity``. The capacity is 1.5
    times the cells ``n_ppe`` particles at spacing ``dx`` fill, plus 16 (at most the whole
    grid): room for partly filled cells and a spreading fluid."""
    if not cell > 0:
        raise ValueError(f"cell = {cell} must be > 0 (metres)")
    while True:
        nx, ny = (max(1, math.ceil(float(b) / cell)) for b in np.asarray(box))
        full = max(1.0, (cell / dx) ** 2)
        capacity = int(min(nx * ny, math.ceil(1.5 * n_ppe / full) + 16))
        if capacity <= max_capacity:
            break
        cell *= 1.25
    return CoarseGrid(origin=tuple(float(o) for o in np.asarray(origin)), cell=float(cell),
                      shape=(nx, ny), capacity=capacity)


class Aggregation(NamedTuple):
    """Each PPE row's coarse slot (``row``, (N,), ``capacity`` where the row is in no
    aggregate) and the inverse Cholesky factor of the coarse operator (:func:`factor`)."""

    row: Array
    factor: Array
    capacity: int


def aggregate(cell: Array, include: Array, capacity: int, n_grid: int) -> Array:
    """Coarse slot of each row: the occupied cells (cells of the ``n_grid``-cell grid holding an
    ``include`` row) numbered in grid order; rows outside, or in cells past ``capacity``, get
    ``capacity``."""
    occupied = jnp.zeros(n_grid + 1, jnp.int32).at[jnp.where(include, cell, n_grid)].max(1)
    rank = jnp.cumsum(occupied[:n_grid]) - 1
    slot = rank[jnp.clip(cell, 0, n_grid - 1)]
    return jnp.where(include & (slot < capacity), slot, capacity)


def coarse_operator(a: Array, j: Array, slot: Array, row: Array, capacity: int,
                    mirror: Array | None = None) -> Array:
    """A_c = R K Rᵀ (capacity × capacity) for K = Pᵀ K_full P (+ mirror diagonal).

    a, j: (N, K) pair weights and neighbours of the full Laplacian (K_full y)_s = Σ_t a_st
    (y_s − y_t); slot (N,): each particle's coarse slot through P (a lumped dummy its wall
    row's), ``capacity`` for none; row (N,): each PPE row's slot. Empty slots get 1 on the
    diagonal so the matrix stays definite.
    """
    nc = capacity
    live = slot < nc
    rowsum = jnp.sum(a, axis=1)
    diag = jax.ops.segment_sum(jnp.where(live, rowsum, 0.0), slot, nc + 1)
    if mirror is not None:
        diag = diag + jax.ops.segment_sum(jnp.where(row < nc, mirror, 0.0), row, nc + 1)
    slot_j = gather(slot - nc, j) + nc  # the padding neighbour is in no slot
    ac = jnp.zeros((nc + 1, nc + 1), a.dtype).at[slot[:, None], slot_j].add(-a)
    ac = ac[:nc, :nc] + jnp.diag(diag[:nc])
    used = jnp.zeros(nc + 1, bool).at[row].set(True)[:nc]
    return ac + jnp.diag(jnp.where(used, 0.0, 1.0).astype(a.dtype))


def factor(ac: Array) -> Array:
    """L⁻¹ for the Cholesky factor L of the coarse operator (A_c⁻¹ = L⁻ᵀL⁻¹). Applied as two
    matrix–vector products: on the CPU a triangular solve per application costs 3–10× more
    (measured at 150–1 000 slots), and the factor is reused by every PCG iteration."""
    low = jsl.cholesky(ac, lower=True)
    return jsl.solve_triangular(low, jnp.eye(ac.shape[0], dtype=ac.dtype), lower=True)


def coarse_correction(agg: Aggregation, r: Array) -> Array:
    """Rᵀ A_c⁻¹ R r."""
    nc = agg.capacity
    rc = jax.ops.segment_sum(jnp.where(agg.row < nc, r, 0.0), agg.row, nc + 1)[:nc]
    ec = agg.factor.T @ (agg.factor @ rc)
    return jnp.concatenate([ec, jnp.zeros(1, ec.dtype)])[agg.row]


def v_cycle(matvec, dinv: Array, agg: Aggregation, *, sweeps: int = 0,
            omega: float = JACOBI_OMEGA):
    """z = B r for the symmetric two-level cycle: ``sweeps`` damped-Jacobi sweeps, the coarse
    correction, ``sweeps`` sweeps (2·sweeps matvecs); ``sweeps=0``: the additive form
    ωD⁻¹r + Rᵀ A_c⁻¹ R r (no matvec)."""

    def apply(r: Array) -> Array:
        if sweeps == 0:  # additive: no matvec inside the preconditioner
            return omega * dinv * r + coarse_correction(agg, r)
        z = omega * dinv * r
        for _ in range(sweeps - 1):
            z = z + omega * dinv * (r - matvec(z))
        z = z + coarse_correction(agg, r - matvec(z))
        for _ in range(sweeps):
            z = z + omega * dinv * (r - matvec(z))
        return z

    return apply
