"""Linear stability of still water: eigenvalues of the step map's Jacobian (issues 2, 3).

The one-step map x^n → x^{n+1} (x = fluid positions, velocities and every pressure) is
linearised with jax.jacfwd about a hydrostatic tank a few steps after the start, and its
eigenvalues λ are computed. |λ| > 1 is a growing mode; its rate is ln|λ|/Δt [1/s]. A rate
that does not change with Δt is an instability of the spatial discretisation, not of the time
stepping. Writes stability_modes.csv (one row per variant), stability_mode.png (the fastest
mode of the first variant: particle displacements) and row_shear_stiffness.csv (the corrector's
response to a shear of alternate rows under the exact hydrostatic pressure, see shear_stiffness).

Default sweep (about 10 min on the 2-core CPU; 90–180 fluid particles, float64):
    python experiments/stability_modes.py --out experiments/out/stability
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jisph  # noqa: E402
from jisph.scenes import hydrostatic  # noqa: E402

# (label, model overrides, scene overrides); dt_factor scales the default Δt
VARIANTS = [
    ("MODEL1", {}, {}),
    ("MODEL1 dt/2", {}, {"dt_factor": 0.5}),
    ("MODEL1 dt*2", {}, {"dt_factor": 2.0}),
    ("MODEL1 no ECS", {"ecs": False}, {}),
    ("MODEL1 h=1.5dx", {"h_over_dx": 1.5}, {}),
    ("MODEL1 shao_lo", {"laplacian": "shao_lo"}, {}),
    ("MODEL1 L=I", {"det_min": 0.9999}, {}),
    ("MODEL1 H=0.05", {}, {"depth": 0.05}),
    ("MODEL1 H=0.2", {}, {"depth": 0.2}),
    ("MODEL2 (GC)", {"gradient": "gc"}, {}),
]


def linearise(model: jisph.Model, *, width: float, depth: float, dx: float, dt_factor: float,
              t0: float):
    """Eigenvalues and eigenvectors of the step map about the tank at time t0 [s]."""
    dt_max = dt_factor * 0.05 * dx / np.sqrt(9.81 * depth)
    sc = hydrostatic.build(h_over_dx=model.h_over_dx, dx=dx, width=width, depth=depth,
                           dt_max=dt_max)
    sim = jisph.Simulation(sc, model, dtype="float64")
    # start a few steps in: at t = 0 every speed is exactly 0 and |u| is not differentiable
    st = sim.run(t0, progress=False, chunk_steps=5).state
    nb = sim.search.allocate(st.particles.r)
    step = sim.make_step(None)
    fi = jnp.asarray(np.where(sc.kind == 0)[0])
    nf = int(fi.shape[0])
    p0 = st.particles

    def pack(p):
        return jnp.concatenate([p.r[fi].ravel(), p.u[fi].ravel(), p.p])

    def one_step(x):
        r = p0.r.at[fi].set(x[: 2 * nf].reshape(-1, 2))
        u = p0.u.at[fi].set(x[2 * nf : 4 * nf].reshape(-1, 2))
        s = st._replace(particles=p0._replace(r=r, u=u, p=x[4 * nf :]))
        return pack(step(s, nb, model)[0].particles)

    jac = np.asarray(jax.jit(jax.jacfwd(one_step))(pack(p0)))
    dt = float(step(st, nb, model)[2].dt)
    lam, vec = np.linalg.eig(jac)
    order = np.argsort(-np.abs(lam))
    r = np.asarray(p0.r)[np.asarray(fi)]
    return lam[order], vec[:, order], dt, r, nf


def shear_stiffness(h_over_dx: float, *, dx: float = 0.01, width: float = 0.1,
                    depth: float = 0.1, eps: float = 1e-3) -> dict[str, float]:
    """Corrector acceleration per unit displacement [1/s²] for a shear of alternate rows.

    Alternate fluid rows are displaced by ±eps·dx·sin(πx/W) under the exact hydrostatic pressure
    ρ0 g (H − y), held fixed, and the change of −⟨∇p/ρ⟩ projected on the displacement (interior
    particles only). Positive: anti-restoring (the mode grows at about √stiffness).
    """
    from jisph import operators as ops
    from jisph.kernel import lattice_sum
    from jisph.transforms import gc_gradient

    model = jisph.get_model("MODEL1", h_over_dx=h_over_dx)
    sc = hydrostatic.build(h_over_dx=model.h_over_dx, dx=dx, width=width, depth=depth)
    sim = jisph.Simulation(sc, model)
    h = h_over_dx * dx
    r0 = np.asarray(sc.r, float)
    f = sc.kind == 0
    row = np.round(r0[:, 1] / dx).astype(int)
    mode = np.zeros_like(r0)
    mode[f, 0] = (-1.0) ** row[f] * np.sin(np.pi * r0[f, 0] / width)
    mass = jnp.full((sc.n,), sc.physics.rho0 * dx * dx / lattice_sum(h_over_dx))
    eye = jnp.broadcast_to(jnp.eye(2), (sc.n, 2, 2))

    def accelerations(r):
        r = jnp.asarray(r)
        pr = ops.make_pairs(r, sim.search.allocate(r).idx, h)
        rho = ops.summation_density(pr, mass, h)
        rho_g = jnp.where(jnp.asarray(f), rho, sc.physics.rho0)
        lmat, _ = ops.renormalisation(ops.correction_matrix(pr, mass / rho_g), model.det_min)
        p = jnp.asarray(sc.physics.rho0 * 9.81 * (depth - np.asarray(r)[:, 1]))
        return {
            "cisph": -ops.cisph_gradient(pr, p, rho_g, mass, lmat),
            "cisph_no_L": -ops.cisph_gradient(pr, p, rho_g, mass, eye),
            "gc": -gc_gradient(pr, p, rho_g, mass, lmat),
        }

    a0 = accelerations(r0)
    a1 = accelerations(r0 + eps * dx * mode)
    inner = f & (r0[:, 1] < depth - 2.5 * dx) & (r0[:, 0] > 2.5 * dx)
    inner &= r0[:, 0] < width - 2.5 * dx
    norm = np.sum(mode[inner, 0] ** 2) * eps * dx
    return {k: float(np.sum((np.asarray(a1[k]) - np.asarray(a0[k]))[inner, 0]
                            * mode[inner, 0]) / norm) for k in a0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dx", type=float, default=0.01)
    ap.add_argument("--width", type=float, default=0.1)
    ap.add_argument("--t0", type=float, default=0.0025)
    ap.add_argument("--only", default=None, help="comma-separated variant labels")
    ap.add_argument("--out", default="experiments/out/stability")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    chosen = VARIANTS if a.only is None else [v for v in VARIANTS if v[0] in a.only.split(",")]
    rows, first = [], None
    t_start = time.perf_counter()
    for label, mkw, skw in chosen:
        base = jisph.get_model("MODEL1")
        model = base.replace(**mkw)
        depth = skw.get("depth", 0.1)
        lam, vec, dt, r, nf = linearise(model, width=a.width, depth=depth, dx=a.dx,
                                        dt_factor=skw.get("dt_factor", 1.0), t0=a.t0)
        rate = np.log(np.abs(lam[0])) / dt
        vr = vec[: 2 * nf, 0].real.reshape(-1, 2)
        # where the mode lives: amplitude-weighted height of its displacement
        amp = np.linalg.norm(vr, axis=1)
        y_c = float(np.sum(amp * r[:, 1]) / np.sum(amp))
        shear = float(np.sum(np.abs(vr[:, 0])) / np.sum(np.abs(vr)))
        rows.append({"variant": label, "dx": a.dx, "width": a.width, "depth": depth, "dt": dt,
                     "n_fluid": nf, "max_abs_lambda": float(np.abs(lam[0])),
                     "growth_rate_per_s": float(rate), "mode_height_m": y_c,
                     "horizontal_fraction": shear,
                     "n_growing": int(np.sum(np.abs(lam) > 1 + 1e-9))})
        print(f"{label:18s} dt {dt * 1e3:.3f} ms  |λ|max {abs(lam[0]):.6f}  rate {rate:6.2f} /s  "
              f"mode at y = {y_c:.3f} m, {100 * shear:.0f} % horizontal, "
              f"{rows[-1]['n_growing']} growing modes", flush=True)
        if first is None:
            first = (label, r, vr, rate)
    with open(out / "stability_modes.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    shear_rows = []
    for hdx in (1.3, 1.5, 2.0):
        k = shear_stiffness(hdx, dx=a.dx, width=a.width)
        shear_rows.append({"h_over_dx": hdx, **{f"stiffness_{n}": v for n, v in k.items()}})
        print(f"row-shear stiffness at h = {hdx} dx [1/s², > 0 anti-restoring]: "
              + ", ".join(f"{n} {v:+.1f}" for n, v in k.items()), flush=True)
    with open(out / "row_shear_stiffness.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(shear_rows[0]))
        w.writeheader()
        w.writerows(shear_rows)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    label, r, vr, rate = first
    s = 0.4 * a.dx / np.abs(vr).max()
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.quiver(r[:, 0], r[:, 1], s * vr[:, 0], s * vr[:, 1], angles="xy", scale_units="xy", scale=1)
    ax.scatter(r[:, 0], r[:, 1], s=4, c="k")
    ax.set_aspect("equal")
    ax.set_title(f"{label}: fastest mode, {rate:.1f} /s (displacements)")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    fig.tight_layout()
    fig.savefig(out / "stability_mode.png", dpi=120)
    print(f"wrote {out}/stability_modes.csv and stability_mode.png in "
          f"{time.perf_counter() - t_start:.0f} s")


if __name__ == "__main__":
    main()
