"""The exact projection (docs/method.md §5.8): the PPE with the divergence of the corrector's
own gradient as its operator.

The paper's PPE, A p = S, has the HL Laplacian A standing in for D∘G, the HS divergence D of the
corrector's gradient G. Where the two differ the corrected velocity keeps a divergence, and
where A⁻¹DG has eigenvalues below 0 or above 2 the step amplifies it (§5.7). Here the operator
is D∘G itself, applied matrix-free (one gradient and one divergence per product). It is not
symmetric (G is not −Dᵀ for GC), so it is solved by restarted GMRES, started from the HL
solution and preconditioned with the HL system's own preconditioner.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
from jax import Array


def exact_solve(
    unknown: Array,
    source: Array,
    d_of_g: Callable[[Array], Array],
    x0: Array,
    *,
    precond: Callable[[Array], Array],
    tol: float,
    restart: int = 100,
    maxiter: int = 60,
) -> tuple[Array, Array]:
    """p with D(G p) = S on the ``unknown`` rows and p = 0 elsewhere (the free surface).

    d_of_g: p ↦ D(G p) (N,) [1/s²] for a pressure p (N,) [Pa]; source: S (N,); x0: the start
    (the HL solution); precond: r ↦ an approximation of (−A)⁻¹ r. Returns (p, the relative
    residual ‖S − D(G p)‖/‖S‖ over the unknown rows).
    """

    def k(x):  # −D∘G on the unknowns, the identity elsewhere: the sign of the HL system's K
        return jnp.where(unknown, -d_of_g(jnp.where(unknown, x, 0.0)), x)

    b = jnp.where(unknown, -source, 0.0)
    x, _ = jax.scipy.sparse.linalg.gmres(k, b, x0=jnp.where(unknown, x0, 0.0), tol=tol,
                                         restart=restart, maxiter=maxiter, M=precond,
                                         solve_method="batched")
    x = jnp.where(unknown, x, 0.0)
    bnorm = jnp.maximum(jnp.linalg.norm(b), jnp.finfo(b.dtype).tiny)
    return x, jnp.linalg.norm(b - k(x)) / bnorm


__all__ = ["exact_solve"]
