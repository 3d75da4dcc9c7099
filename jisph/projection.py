"""The exact projection (docs/method.md §5.8): the PPE with the divergence of the corrector's
own gradient as its operator.

The paper's PPE, A p = S, has the HL Laplacian A standing in for D∘G, the HS divergence D of the
corrector's gradient G. Where the two differ the corrected velocity keeps a divergence, and
where A⁻¹DG has eigenvalues below 0 or above 2 the step amplifies it (§5.7). Here the PPE is
that the source of the corrected velocity vanish, S(u* − Δt G p) = 0 on every unknown row,
applied matrix-free (one gradient and one source per product). It is not symmetric (G is not
−Dᵀ with L_i in it), so it is solved by restarted GMRES, started from the HL solution and
preconditioned with the HL system's own preconditioner.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
from jax import Array


def exact_solve(
    unknown: Array,
    left_over: Callable[[Array], Array],
    x0: Array,
    *,
    precond: Callable[[Array], Array],
    tol: float,
    restart: int = 100,
    maxiter: int = 60,
) -> tuple[Array, Array]:
    """x with left_over(x) = 0 on the ``unknown`` rows (x = 0 elsewhere).

    left_over: x ↦ the PPE source of the velocity corrected with p = P x + c, (N,) [1/s²], zero
    off the unknown rows; its Jacobian ≈ the HL system's K. It is linearised at x0 (the HL
    solution) and one Newton step is solved by GMRES: exact, left_over being affine in every
    scene the option accepts (no walls, so no continued dry wall with its max). precond: r ↦ an
    approximation of K⁻¹ r. Returns (x, ‖left_over(x)‖ / ‖left_over(x0)‖).
    """
    x0 = jnp.where(unknown, x0, 0.0)
    f0, jvp = jax.linearize(left_over, x0)

    def k(dx):  # the identity off the unknowns
        return jnp.where(unknown, jvp(dx), dx)

    b = jnp.where(unknown, -f0, 0.0)
    dx, _ = jax.scipy.sparse.linalg.gmres(k, b, x0=jnp.zeros_like(b), tol=tol, restart=restart,
                                          maxiter=maxiter, M=precond, solve_method="batched")
    x = jnp.where(unknown, x0 + dx, 0.0)
    bnorm = jnp.maximum(jnp.linalg.norm(b), jnp.finfo(b.dtype).tiny)
    return x, jnp.linalg.norm(left_over(x)) / bnorm


__all__ = ["exact_solve"]
