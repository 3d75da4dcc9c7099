"""Relaxed irregular layouts: a short particle packing of a jittered lattice before t = 0.

A lattice jittered by ±ε dx per axis has summation-density errors of about 0.3 ε (3 % at
ε = 0.1, h = 1.3 dx), so an incompressible scheme starts by pushing those errors out at
speeds of order 0.3 ε dx/Δt, and ρ < β ρ0 flags interior particles as free surface. The packing
here removes the density errors while keeping most of the disorder (docs/method.md §9.1).

Each iteration moves the free particles down the gradient of the particle concentration
C_i = Σ_j V W_ij (Fickian shifting, as in Lind et al. 2012, used here as a packing):

    δr_i = −A h² (∇C_i − ∇C_i^lattice),   |δr_i| ≤ 0.1 dx,

where ∇C_i^lattice is the same sum on the unperturbed lattice. Subtracting it leaves the
truncated supports at walls and free surfaces as they are, so the packing neither pushes
particles through the surface nor away from walls. Boundary particles and the particles on
the free surface of the lattice stay where they are. The iterate with the smallest spread of
C over the free particles is kept (the flow is a gradient descent of Σ C and creeps on after
it has converged).

The packing evens out the concentration but not the closest pairs: a jitter of ±0.1 dx per axis
brings neighbours to 0.8 dx, and the packing leaves some there. A pair closer than α_ds dx is a
DS event at t = 0 (DS moves it apart and gives it the velocity δ/Δt, ≈ 0.5 m/s at dx = 5 mm), so
a last pass pushes every free particle out of its neighbours' ``min_separation`` dx, each pair
moved apart symmetrically along its line (fully by the free one against a fixed particle):
a few sweeps, |δr| ≤ 0.05 dx each.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jisph import kernel
from jisph import operators as ops

#: defaults of :func:`relax_layout`, recorded in every relaxed scene's config
ITERATIONS = 40
COEFFICIENT = 0.25
HOLD_SURFACE = False
#: smallest pair distance left by the layout [dx]: above the presets' α_ds = 0.85
MIN_SEPARATION = 0.9
SEPARATION_SWEEPS = 20


@functools.partial(jax.jit, static_argnames=("vol", "h"))
def _concentration(r, idx, vol, h):
    pr = ops.make_pairs(r, idx, h)
    c = vol * kernel.w0(h) + jnp.sum(vol * pr.w, axis=1)
    divr = -jnp.sum(vol * pr.f * pr.r**2, axis=1)
    grad = jnp.sum(vol * ops.grad_w(pr), axis=1)
    return c, divr, grad


def relax_layout(
    r: np.ndarray,
    r_lattice: np.ndarray,
    free: np.ndarray,
    *,
    dx: float,
    h_over_dx: float,
    iterations: int | None = None,
    coefficient: float = COEFFICIENT,
    beta: float = 0.97,
    divr_surface: float = 1.5,
    min_separation: float | None = MIN_SEPARATION,
    calm: np.ndarray | None = None,
) -> tuple[np.ndarray, dict]:
    """Pack the particles ``free`` of ``r`` (m, (N, 2)) towards uniform concentration.

    r_lattice: the same particles before they were jittered; free: (N,) bool, the particles
    that may move (those on the lattice's free surface, ρ < β ρ0 and ∇·r < divr_surface there,
    are held too). iterations ≥ 1, coefficient A in (0, 1]. Returns the packed positions and
    a report (settings, spread of C before and after, how far the layout still is from the
    lattice as an rms distance in dx). min_separation: the smallest pair distance [dx] the
    layout is then pushed to, in (0, 1) (None: no separation pass). calm: (N,) bool, particles
    put back on the lattice after the packing and held by the separation pass (the rows under
    a flat surface at rest, docs/method.md §9.1); the rest keep the packing's disorder.
    """

    iterations = ITERATIONS if iterations is None else iterations
    if iterations < 1:
        raise ValueError(f"iterations = {iterations} must be >= 1")
    if not 0.0 < coefficient <= 1.0:
        raise ValueError(f"coefficient = {coefficient} is outside the allowed range (0, 1]")
    if min_separation is not None and not 0.0 < min_separation < 1.0:
        raise ValueError(f"min_separation = {min_separation} is outside the allowed range (0, 1)")
    r = np.asarray(r, float)
    r_lattice = np.asarray(r_lattice, float)
    free = np.asarray(free, bool)
    h = h_over_dx * dx
    vol = dx * dx / kernel.lattice_sum(h_over_dx)
    # the box rounded out to whole dx: every seed of one scene shares the search and the
    # compiled packing (one compile per scene geometry and process)
    lo = np.floor((np.minimum(r.min(axis=0), r_lattice.min(axis=0)) - dx) / dx) * dx
    hi = np.ceil((np.maximum(r.max(axis=0), r_lattice.max(axis=0)) + dx) / dx) * dx
    search = _search(2 * h, 0.5 * h, tuple(map(float, lo)), tuple(map(float, hi)))
    rl = jnp.asarray(r_lattice)
    # one list, sized on the lattice (the same for every seed, so one compile per geometry);
    # it follows the jittered layout by updates, which report an overflow
    nb = _lattice_list(search, np.ascontiguousarray(r_lattice).tobytes(), rl)
    c_l, divr_l, grad_l = _concentration(rl, nb.idx, vol, h)
    on_surface = np.asarray((c_l < beta) & (divr_l < divr_surface))
    move = jnp.asarray(free & ~(on_surface & HOLD_SURFACE))
    inner = jnp.asarray(free & ~on_surface)  # where the spread of C is measured
    on_surf = jnp.asarray(on_surface)
    gl = np.asarray(grad_l)
    normal = jnp.asarray(gl / np.maximum(np.linalg.norm(gl, axis=1, keepdims=True), 1e-30))
    cap = 0.1 * dx

    statics = dict(search=search, iterations=iterations, coefficient=coefficient, h=h,
                   vol=vol, cap=cap)

    x = jnp.asarray(r)
    nb = _refresh(x, nb, search=search)
    c0, _, _ = _concentration(x, nb.idx, vol, h)
    best, best_spread, best_it, overflow = _pack(x, nb, grad_l, normal, on_surf, move, inner,
                                                 **statics)
    if bool(overflow | nb.did_buffer_overflow):
        raise RuntimeError("packing: the neighbour list overflowed; lower the coefficient")
    best_spread, best_it = float(best_spread), int(best_it)
    if calm is not None:
        calm = jnp.asarray(np.asarray(calm, bool))
        best = jnp.where(calm[:, None], rl.astype(best.dtype), best)
        move = move & ~calm
    d_before = _closest_pair(best, nb.idx) / dx
    if min_separation is not None:
        best = _separate(best, nb, move, search=search, d_min=min_separation * dx)
    out = np.asarray(best)
    mv = np.asarray(move)
    nb = _refresh(jnp.asarray(out), nb, search=search)
    report = {
        "method": "Fickian packing of the jittered lattice",
        "iterations": iterations,
        "coefficient": coefficient,
        "min_separation_dx": min_separation,
        "closest_pair_dx_packed": float(d_before),
        "closest_pair_dx_after": float(_closest_pair(jnp.asarray(out), nb.idx) / dx),
        "concentration_std_separated": float(_spread(_concentration(jnp.asarray(out), nb.idx,
                                                                    vol, h)[0], inner)),
        "kept_iteration": best_it,
        "concentration_std_before": float(_spread(c0, inner)),
        "concentration_std_after": best_spread,
        "rms_offset_from_lattice_dx_before": float(
            np.sqrt(np.mean(np.sum((r[mv] - r_lattice[mv]) ** 2, axis=1))) / dx
        ),
        "rms_offset_from_lattice_dx_after": float(
            np.sqrt(np.mean(np.sum((out[mv] - r_lattice[mv]) ** 2, axis=1))) / dx
        ),
    }
    return out, report


@functools.lru_cache(maxsize=16)
def _search(cutoff: float, skin: float, lower: tuple, upper: tuple):
    from jisph.neighbours import NeighbourSearch

    return NeighbourSearch(cutoff=cutoff, skin=skin, lower=lower, upper=upper)


_LISTS: dict = {}


def _lattice_list(search, key: bytes, rl):
    """The list allocated on the lattice, kept per (search, lattice): jax-md's allocate makes
    new cell-list functions, part of the list's pytree structure, so a fresh list would
    recompile every jitted function it is passed to."""
    k = (search, key)
    if k not in _LISTS:
        if len(_LISTS) >= 16:
            _LISTS.clear()
        _LISTS[k] = search.allocate(rl, extra_capacity=16)
    return _LISTS[k]


@functools.partial(jax.jit, static_argnames=("search",))
def _refresh(x, nb, *, search):
    return search.update(x, nb)


def _spread(c, inner):
    mean = jnp.sum(jnp.where(inner, c, 0.0)) / jnp.sum(inner)
    return jnp.sqrt(jnp.sum(jnp.where(inner, (c - mean) ** 2, 0.0)) / jnp.sum(inner))


@functools.partial(jax.jit, static_argnames=("search", "iterations", "coefficient", "h", "vol",
                                             "cap"))
def _pack(x, nb, grad_l, normal, on_surf, move, inner, *, search, iterations, coefficient, h,
          vol, cap):
    """The packing iterations (module docstring); returns the iterate of smallest spread."""

    def body(carry, it):
        x, nb, best, best_spread, best_it = carry
        nb = search.update(x, nb)
        c, _, grad = _concentration(x, nb.idx, vol, h)
        s = _spread(c, inner)  # of the iterate x, before this move
        better = s < best_spread
        best = jnp.where(better, x, best)
        best_it = jnp.where(better, it, best_it)
        best_spread = jnp.minimum(s, best_spread)
        d = -coefficient * h * h * (grad - grad_l)
        # on the free surface only along it (Lind et al. 2012): no normal drift
        d = jnp.where(on_surf[:, None], d - jnp.sum(d * normal, axis=1, keepdims=True) * normal, d)
        n = jnp.linalg.norm(d, axis=1, keepdims=True)
        d = jnp.where(n > cap, d * cap / jnp.maximum(n, 1e-30), d)
        return (jnp.where(move[:, None], x + d, x), nb, best, best_spread, best_it), None

    init = (x, nb, x, jnp.asarray(jnp.inf, x.dtype), jnp.asarray(0))
    (_, nb, best, best_spread, best_it), _ = jax.lax.scan(body, init, jnp.arange(iterations + 1))
    return best, best_spread, best_it, nb.did_buffer_overflow


def _pair_vectors(x, idx):
    """(N, K, 2) vectors r_i − r_j and (N, K) distances over the list (padding: inf)."""
    n = x.shape[0]
    valid = idx < n
    xj = jnp.where(valid[..., None], x[jnp.minimum(idx, n - 1)], jnp.inf)
    v = x[:, None, :] - xj
    return v, jnp.where(valid, jnp.linalg.norm(jnp.where(valid[..., None], v, 1.0), axis=-1),
                        jnp.inf)


@jax.jit
def _min_distance(x, idx):
    return jnp.min(_pair_vectors(x, idx)[1])


def _closest_pair(x, idx) -> float:
    return float(_min_distance(x, idx))


@functools.partial(jax.jit, static_argnames=("search", "d_min", "sweeps"))
def _separate(x, nb, move, *, search, d_min: float, sweeps: int = SEPARATION_SWEEPS):
    """Push the movable particles out of each other's distance ``d_min`` [m] (see the module
    docstring): Jacobi sweeps of symmetric pair displacements."""
    n = x.shape[0]
    share = jnp.where(move, 0.5, 1.0)  # a free particle takes all the overlap against a fixed one
    cap = 0.05 * d_min

    def sweep(carry, _):
        x, nb = carry
        nb = search.update(x, nb)
        v, d = _pair_vectors(x, nb.idx)
        overlap = jnp.where(d < d_min, d_min - d, 0.0)
        j = jnp.minimum(nb.idx, n - 1)
        w = overlap * share[j] / jnp.where(jnp.isfinite(d) & (d > 0), d, 1.0)
        disp = jnp.sum(w[..., None] * jnp.where(jnp.isfinite(v), v, 0.0), axis=1)
        norm = jnp.linalg.norm(disp, axis=1, keepdims=True)
        disp = jnp.where(norm > cap, disp * cap / jnp.maximum(norm, 1e-30), disp)
        return (jnp.where(move[:, None], x + disp, x), nb), None

    (x, nb), _ = jax.lax.scan(sweep, (x, nb), None, length=sweeps)
    return x
