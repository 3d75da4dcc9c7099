"""Extreme eigenvalues of a simulation's linearised step map, matrix-free (docs/method.md §5.7).

The one-step map of the fluid velocities (``variables="u"``), or of positions and velocities
(``"ru"``), is linearised about a state by forward differences of the compiled step and its
extreme eigenvalues are found with ARPACK (scipy.sparse.linalg.eigs), so each eigenvalue costs a
few dozen steps and nothing of size N² is formed. An eigenvalue below −1 is a mode that flips
sign and grows every step (period 2); one above +1 grows monotonically.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jisph.driver import Simulation
from jisph.scenes.edit import with_physics
from jisph.state import Kind, SimState

WHICH = ("SR", "LR", "LM", "SM")
VARIABLES = ("u", "ru")


class StepSpectrum(NamedTuple):
    """values (k,) complex eigenvalues in ARPACK's order; modes (k, n_fluid, 2) their velocity
    parts (complex, unit norm over all variables); particles (n_fluid,) the fluid indices the
    modes refer to; dt [s] the step linearised."""

    values: np.ndarray
    modes: np.ndarray
    particles: np.ndarray
    dt: float

    def extreme(self, which: str = "SR") -> tuple[complex, np.ndarray]:
        """The smallest-real (``"SR"``), largest-real (``"LR"``) or largest-modulus (``"LM"``)
        eigenvalue found and its mode."""
        key = {"SR": np.real(self.values), "LR": -np.real(self.values),
               "LM": -np.abs(self.values)}
        if which not in key:
            raise ValueError(f"which = {which!r} is not one of {tuple(key)}")
        i = int(np.argmin(key[which]))
        return complex(self.values[i]), self.modes[i]

    def participation(self, i: int, top: int = 5) -> list[tuple[int, float]]:
        """The ``top`` fluid particles carrying most of mode i, with their share of |mode|²."""
        w = np.sum(np.abs(self.modes[i]) ** 2, axis=1)
        w = w / w.sum()
        order = np.argsort(w)[::-1][:top]
        return [(int(self.particles[j]), float(w[j])) for j in order]


def step_spectrum(
    sim,
    state: SimState | None = None,
    *,
    k: int = 4,
    which: str = "SR",
    variables: str = "u",
    eps: float = 1e-7,
    cg_tol: float = 1e-12,
    tol: float = 1e-6,
    maxiter: int = 3000,
) -> StepSpectrum:
    """k extreme eigenvalues of the linearised step of ``sim`` about ``state`` (default: its
    initial state).

    which: ARPACK's ``"SR"`` (smallest real part: the period-2 modes), ``"LR"``, ``"LM"`` or
    ``"SM"``. variables: ``"u"`` for the fluid velocities (positions held: the projection's
    response), ``"ru"`` for positions and velocities (positions scaled by Δt, so both parts are
    velocities). eps [m/s]: the forward-difference step. cg_tol: the PCG tolerance of the
    linearised steps (the difference quotient carries about cg_tol·|Δu|/eps of noise).
    tol, maxiter: ARPACK's. The simulation must be float64: a difference of 1e-7 m/s is below
    float32's resolution. Walls, dummies and bodies are held at the state's values.
    """
    from scipy.sparse.linalg import LinearOperator, eigs

    if sim.dtype_name != "float64":
        raise ValueError(f"step_spectrum needs a float64 simulation; got dtype = "
                         f"{sim.dtype_name!r} (differences of eps = {eps} m/s are below float32's "
                         "resolution)")
    if which not in WHICH:
        raise ValueError(f"which = {which!r} is not one of {WHICH}")
    if variables not in VARIABLES:
        raise ValueError(f"variables = {variables!r} is not one of {VARIABLES}")
    if not eps > 0:
        raise ValueError(f"eps = {eps} must be > 0 (m/s)")
    if not 0 < cg_tol < 1:
        raise ValueError(f"cg_tol = {cg_tol} must be in (0, 1)")
    scene = sim.scene
    fluid = np.where(np.asarray(scene.kind) == Kind.FLUID)[0]
    nf = len(fluid)
    n = (2 if variables == "u" else 4) * nf
    if not 1 <= k <= n - 2:
        raise ValueError(f"k = {k} must be in [1, {n - 2}] for {n} variables")
    twin = Simulation(
        with_physics(scene, cg_tol=cg_tol),
        sim.model, dtype="float64", pack_pairs=sim.pack_pairs,
    )
    state = twin.initial_state() if state is None else state
    nbrs = twin.search.allocate(state.particles.r)
    step = twin.make_step()
    params = twin.as_traced(sim.model)
    base, _, info, _ = step(state, nbrs, params)
    dt = float(info.dt)
    idx = jnp.asarray(fluid)
    r0, u0 = state.particles.r, state.particles.u

    @jax.jit
    def perturbed(x):
        x = x.reshape(-1, 2)
        r, u = r0, u0
        if variables == "ru":
            r = r.at[idx].add(eps * dt * x[:nf])
            x = x[nf:]
        u = u.at[idx].add(eps * x)
        out, _, _, _ = step(state._replace(particles=state.particles._replace(r=r, u=u)),
                            nbrs, params)
        du = (out.particles.u[idx] - base.particles.u[idx]) / eps
        if variables == "u":
            return du.ravel()
        dr = (out.particles.r[idx] - base.particles.r[idx]) / (eps * dt)
        return jnp.concatenate([dr.ravel(), du.ravel()])

    def matvec(v):
        return np.asarray(perturbed(jnp.asarray(np.real(v), jnp.float64)))

    op = LinearOperator((n, n), matvec=matvec, dtype=np.float64)
    v0 = np.random.default_rng(0).standard_normal(n)  # reproducible Arnoldi start
    values, vectors = eigs(op, k=k, which=which, tol=tol, maxiter=maxiter, v0=v0)
    modes = vectors.T.reshape(k, -1, 2)
    if variables == "ru":
        modes = modes[:, nf:]
    return StepSpectrum(values=values, modes=modes, particles=fluid, dt=dt)
