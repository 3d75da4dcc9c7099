"""Where still water goes wrong, and what the quiet and mirror options change (; README
*Quiet still water*, *Mirror-consistent surface*).

Hydrostatic tank 0.3 m × 0.1 m at dx = H/10 = 1 cm (479 particles), float64. Three parts:
1. ``forces``: the CISPH gradient of the exact pressure ρ0 g (H − y) plus gravity, row by row on
   the resting lattice (mid-tank mean a_y [m/s²]), with the summation-density volumes jisph
   uses, with m/ρ0 volumes, and with m/ρ0 volumes and the full-lattice L in the rows next to
   the surface (the mirror treatment).
2. ``drift``: MODEL1 + nu_num = 5e-3: summation density per row at 0.01–2 s, without and with
   density_relaxation = 0.01.
3. ``variants``: 2 s runs of each setting: max speed / √(gH), probe max errors after 1 ms,
   surface-particle count range.
Writes forces.csv, drift.csv, variants.csv and variants.png into --out; about 5 min here.
    python experiments/still_water_diagnosis.py --out experiments/out/still_water_diagnosis
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jisph  # noqa: E402
from jisph import operators as ops  # noqa: E402
from jisph.scenes import hydrostatic  # noqa: E402

DX, WIDTH, DEPTH, G, RHO0 = 0.01, 0.3, 0.1, 9.81, 1000.0
VARIANTS = [
    ("MODEL1", {}),
    ("nu_num 2e-3 + relax 0.01", {"nu_num": 2e-3, "density_relaxation": 0.01}),
    ("nu_num 5e-3", {"nu_num": 5e-3}),
    ("nu_num 5e-3 + relax 0.01", {"nu_num": 5e-3, "density_relaxation": 0.01}),
    ("mirror", {"surface_mirror": True}),
    ("mirror h 1.45", {"surface_mirror": True, "h_over_dx": 1.45}),
]


def _write(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def forces() -> list[dict]:
    model = jisph.MODEL1
    sc = hydrostatic.build(h_over_dx=model.h_over_dx, dx=DX, width=WIDTH)
    sim = jisph.Simulation(sc, model)
    h = model.h_over_dx * DX
    r0 = np.asarray(sc.r, float)
    fl = sc.kind == 0
    m = sim.particles.m
    pr = ops.make_pairs(jnp.asarray(r0), sim.nbrs.idx, h)
    rho = ops.summation_density(pr, m, h)
    p = jnp.asarray(RHO0 * G * (DEPTH - r0[:, 1]))
    rows_of = np.round(r0[:, 1] / DX).astype(int)
    top = rows_of[fl].max()
    mid = fl & (np.abs(r0[:, 0] - WIDTH / 2) < 0.1)

    def accel(rho_g, lmat):
        return np.asarray(-ops.cisph_gradient(pr, p, rho_g, m, lmat))[:, 1] - G

    rho_s = jnp.where(jnp.asarray(fl), rho, RHO0)
    l_s, _ = ops.renormalisation(ops.correction_matrix(pr, m / rho_s), model.det_min)
    rho_0 = jnp.full_like(rho, RHO0)
    l_0, _ = ops.renormalisation(ops.correction_matrix(pr, m / rho_0), model.det_min)
    l_bulk = np.asarray(l_0)[np.flatnonzero(mid & (rows_of == top // 2))[0]]
    l_mir = np.where((fl & (rows_of < top))[:, None, None], l_bulk[None], np.asarray(l_0))
    a_s, a_0, a_m = accel(rho_s, l_s), accel(rho_0, l_0), accel(rho_0, jnp.asarray(l_mir))
    out = []
    for k in range(1, top + 1):
        sel = mid & (rows_of == k)
        out.append({"row": k, "y_m": k * DX, "rho_over_rho0": float(np.asarray(rho)[sel].mean()
                                                                     / RHO0),
                    "a_y_summation_volumes": float(a_s[sel].mean()),
                    "a_y_rho0_volumes": float(a_0[sel].mean()),
                    "a_y_rho0_volumes_full_L": float(a_m[sel].mean())})
    return out


def drift() -> list[dict]:
    out = []
    for gamma in (0.0, 0.01):
        model = jisph.MODEL1.replace(nu_num=5e-3, density_relaxation=gamma)
        sc = hydrostatic.build(h_over_dx=model.h_over_dx, dx=DX, width=WIDTH)
        sim = jisph.Simulation(sc, model)
        fl = sc.kind == 0
        rows_of = np.round(sc.r[:, 1] / DX).astype(int)
        mid = fl & (np.abs(sc.r[:, 0] - WIDTH / 2) < 0.1)
        st = None
        for t in (0.01, 0.5, 1.0, 2.0):
            st = sim.run(t, state=st, progress=False, chunk_steps=200).state
            rho = np.asarray(st.particles.rho) / RHO0
            row = {"density_relaxation": gamma, "t_s": t}
            row.update({f"rho_row{k}": float(rho[mid & (rows_of == k)].mean())
                        for k in range(1, rows_of[fl].max() + 1)})
            out.append(row)
            print(f"relax {gamma}: t = {t} s, rho/rho0 by row "
                  + " ".join(f"{v:.4f}" for k, v in row.items() if k.startswith("rho")),
                  flush=True)
    return out


def variants(t_end: float) -> tuple[list[dict], dict]:
    out, series = [], {}
    for label, kw in VARIANTS:
        model = jisph.MODEL1.replace(**kw)
        sc = hydrostatic.build(h_over_dx=model.h_over_dx, dx=DX, width=WIDTH)
        res = jisph.Simulation(sc, model).run(t_end, progress=False, chunk_steps=200)
        t, sp, ns = res.time, res.info["max_speed"], res.info["n_surface"]
        ok = t > 1e-3
        row = {"variant": label, "max_speed_over_sqrt_gH": float(sp.max() / math.sqrt(G * DEPTH)),
               **{f"max_err_{k}_over_rho_g_H": float(np.abs(v[ok] - sc.theory[k](t[ok])).max()
                                                     / (RHO0 * G * DEPTH))
                  for k, v in res.probes.items()},
               "n_surface_min": int(ns[ok].min()), "n_surface_max": int(ns[ok].max())}
        out.append(row)
        series[label] = (t, sp)
        print(", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                        for k, v in row.items()), flush=True)
    return out, series


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=2.0)
    ap.add_argument("--out", default="experiments/out/still_water_diagnosis")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = forces()
    for r in rows:
        print(", ".join(f"{k} {v:.4g}" for k, v in r.items()))
    _write(out / "forces.csv", rows)
    _write(out / "drift.csv", drift())
    rows, series = variants(a.t_end)
    _write(out / "variants.csv", rows)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    for label, (t, sp) in series.items():
        ax.semilogy(t, sp / math.sqrt(G * DEPTH), lw=0.8, label=label)
    ax.axhline(0.01, color="k", lw=0.8, ls="--", label="bound 1 %")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("max speed / √(gH)")
    ax.set_title(f"still water, dx = H/10, {WIDTH} m tank, float64")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "variants.png", dpi=110)
    print(f"wrote {out}/forces.csv, drift.csv, variants.csv, variants.png")


if __name__ == "__main__":
    main()
