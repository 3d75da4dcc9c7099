"""Where a step's time goes (the profile behind the hot-path choices).

Times the phases of one MODEL1 step separately, each jitted on the same state: the neighbour
update, the pair geometry + kernel values, the summation density, the PPE assembly (Laplacian
weights and source), the PCG solve, one PPE matvec, and the corrector's M_i/L_i + gradient; then
the whole step. Scene: hydrostatic tank 0.4 m × 0.1 m at dx = 5 mm (1 979 particles), float32,
after 0.05 s of simulation. Also reports the neighbour slots K against the pairs inside the
support 2h. Each phase is timed alone (median of 50 calls), so the shares need not add up to
100 %; the solve here starts from p^n with a made-up Δt and takes more iterations than in the run.
Writes profile_step.csv (phase, ms, share_of_step).
    python experiments/profile_step.py --out experiments/out/profile
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jisph
from jisph import operators as ops
from jisph import ppe
from jisph.scenes import hydrostatic


def _time(fn, *args, repeat: int = 50) -> float:
    """Median wall time of fn(*args) [ms], compiled beforehand."""
    jax.block_until_ready(fn(*args))
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="experiments/out/profile")
    ap.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    a = ap.parse_args()
    if a.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    model = jisph.MODEL1
    sc = hydrostatic.build(h_over_dx=model.h_over_dx, dx=0.005, width=0.4)
    sim = jisph.Simulation(sc, model, dtype=a.dtype, pack_pairs=True)  # the packed step
    st = sim.run(0.05, progress=False, chunk_steps=100).state
    step = sim.make_step(None)
    nbrs = sim.search.allocate(st.particles.r)
    params = model
    p = st.particles
    h = sim.h
    rho0 = sc.physics.rho0
    kind = jnp.asarray(sc.kind)

    def f_update(r, nb):
        return sim.search.update(r, nb).idx

    k_s = ops.support_slots(nbrs.idx.shape[1], 2.0 * h, sim.search.cutoff + sim.search.skin)

    def f_pack(r, idx):
        return ops.compact_neighbours(r, idx, 2.0 * h, k_s)[0]

    packed = jax.jit(f_pack)(p.r, nbrs.idx)

    def f_pairs(r, idx):
        return ops.make_pairs(r, idx, h)

    pr = jax.jit(f_pairs)(p.r, packed)

    def f_density(pr_, m):
        return ops.summation_density(pr_, m, h)

    rho = jax.jit(f_density)(pr, p.m)

    def f_assemble(pr_, u, m, rho_):
        a_ = ops.laplacian_weights(pr_, "hl", m=m, rho=rho_, rho0=rho0,
                                   kappa=params.kappa_value, h=h)
        src = ops.hs_source(ops.density_rate(pr_, u, m), rho0, 2.5e-4)
        return a_, src

    a_w, src = jax.jit(f_assemble)(pr, p.u, p.m, rho)
    unknown = (kind == 0) & (rho >= 0.97 * rho0)

    def system(a_):  # a plain system (no wall lumping): the cost of the solve is the same
        return ppe.System(a=a_, j=pr.j, unknown=unknown, group=jnp.arange(sc.n),
                          dummy=jnp.zeros(sc.n, bool), lump=False)

    def f_solve(a_, s, x0):
        return ppe.solve(system(a_), s, jnp.zeros_like(x0), x0, tol=1e-6, maxiter=5000)

    _, info = jax.jit(f_solve)(a_w, src, p.p)

    def f_matvec(a_, x):
        return ppe.make_operator(system(a_))[0](x)

    def f_gradient(pr_, pp, rho_, m):
        lmat, _ = ops.renormalisation(ops.correction_matrix(pr_, m / rho_), model.det_min)
        return ops.cisph_gradient(pr_, pp, rho_, m, lmat)

    def f_step(s, nb):
        return step(s, nb, params)[0].particles.r

    rows = [
        ("neighbour update (no rebuild)", _time(jax.jit(f_update), p.r, nbrs)),
        ("packing the pairs inside 2h", _time(jax.jit(f_pack), p.r, nbrs.idx)),
        ("pair geometry + kernel values", _time(jax.jit(f_pairs), p.r, packed)),
        ("summation density", _time(jax.jit(f_density), pr, p.m)),
        ("PPE assembly (weights + source)", _time(jax.jit(f_assemble), pr, p.u, p.m, rho)),
        (f"PCG solve ({int(info.iterations)} iterations)",
         _time(jax.jit(f_solve), a_w, src, p.p)),
        ("one PPE matvec", _time(jax.jit(f_matvec), a_w, p.p)),
        ("M_i, L_i and CISPH gradient", _time(jax.jit(f_gradient), pr, p.p, rho, p.m)),
        ("whole step", _time(jax.jit(f_step), st, nbrs)),
    ]
    whole = rows[-1][1]
    k_slots = int(nbrs.idx.shape[1])
    inside = np.asarray(jnp.sum(pr.valid, axis=1))
    print(f"device {jax.devices()[0].platform}, {a.dtype}, n = {sc.n}; neighbour slots K = "
          f"{k_slots}, packed slots {k_s}, pairs inside 2h per particle: mean "
          f"{inside.mean():.1f}, max {inside.max()}")
    with open(out / "profile_step.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["phase", "ms", "share_of_step"])
        for name, ms in rows:
            w.writerow([name, f"{ms:.4f}", f"{ms / whole:.3f}"])
            print(f"{name:36s} {ms:8.3f} ms  {100 * ms / whole:5.1f} % of a step")


if __name__ == "__main__":
    main()
