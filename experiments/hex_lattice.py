"""Still water on a hexagonal lattice: is the fastest still-water mode a square-lattice effect?

experiments/stability_modes.py finds the fastest growing mode of MODEL1 (12.1 s⁻¹ at dx = 1 cm)
to be a shear of alternate rows of the square lattice near the bottom. Here fluid, walls and
dummies are one hexagonal lattice instead (nearest spacing a = dx·(2/√3)^½, so each particle
still has the area dx²; masses from the hexagonal lattice sum), and the same two checks are run:
the eigenvalues of the linearised step map (0.1 m × 0.1 m tank, dx = 1 cm), and the time domain
(0.3 m × 0.1 m, dx = 1 cm, 1 s: the max fluid speed per 0.1 s window), square against hexagonal.
Also the square lattice's row-shear sum against h/dx (row_shear_sum). Writes hex_lattice.csv
and row_shear_lattice_sum.csv. About 3 min on the 2-core CPU.
    python experiments/hex_lattice.py --out experiments/out/stability
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import jisph  # noqa: E402
import jisph.driver as driver  # noqa: E402
from jisph import kernel  # noqa: E402
from jisph.scenes import hydrostatic  # noqa: E402
from jisph.scenes.builder import Scene  # noqa: E402
from jisph.scenes.geometry import nearest  # noqa: E402
from jisph.state import Kind  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from stability_modes import linearise  # noqa: E402

_BUILD = hydrostatic.build  # the square-lattice tank; main() swaps hydrostatic.build


def hex_lattice_sum(h_over_dx: float) -> float:
    """dx² Σ W over the infinite hexagonal lattice of area dx² per point (self included)."""
    a = math.sqrt(2 / math.sqrt(3))
    i, j = np.meshgrid(np.arange(-8, 9), np.arange(-8, 9))
    x, y = (i + 0.5 * (j % 2)) * a, j * a * math.sqrt(3) / 2
    q = np.hypot(x, y).ravel() / h_over_dx
    s = np.clip(1 - 0.5 * q, 0, None)
    return float(np.sum(7 / (4 * math.pi * h_over_dx**2) * s**4 * (2 * q + 1)))


def row_shear_sum(h_over_dx: float) -> float:
    """dx³ Σ_m ∂/∂δ [F(r) x] at δ = 0 over the next row of the square lattice (x = m dx + δ,
    y = dx), times dx²/lattice sum: the sensitivity of the symmetric gradient's x-force on a
    particle to a sideways slide δ of the row beside it. Under a pressure p the force per unit
    slide is ∝ −p times this sum (for a continuum it would be 0: a lattice aliasing term), so its
    sign says whether a shear of alternate rows is restored (> 0) or amplified (< 0)."""
    h = h_over_dx
    m = np.arange(-8, 9, dtype=float)

    def g(delta):
        x = m + delta
        q = np.hypot(x, 1.0) / h
        f = np.where(q < 2, -(5 * 7 / (4 * math.pi * h**2) / h**2) * (1 - q / 2) ** 3, 0.0)
        return np.sum(f * x)

    e = 1e-6
    return float((g(e) - g(-e)) / (2 * e) / kernel.lattice_sum(h_over_dx))


def hex_tank(model: jisph.Model, *, dx: float, width: float, depth: float) -> Scene:
    """hydrostatic.build's tank with every particle on one hexagonal lattice."""
    base = _BUILD(model=model, dx=dx, width=width, depth=depth)
    h = model.h_over_dx * dx
    a = dx * math.sqrt(2 / math.sqrt(3))
    b = a * math.sqrt(3) / 2
    ni = int(round(width / a))
    w = ni * a
    top = depth + 4 * dx
    jj, ii = np.meshgrid(np.arange(-int(2 * h / b) - 1, int(top / b) + 1),
                         np.arange(-int(2 * h / a) - 2, ni + int(2 * h / a) + 3), indexing="ij")
    pts = np.stack([(ii + 0.5 * (jj % 2)) * a, jj * b], -1).reshape(-1, 2)
    eps = 1e-9 * dx
    inside = (pts[:, 0] > eps) & (pts[:, 0] < w - eps) & (pts[:, 1] > eps)
    fluid = inside & (pts[:, 1] <= depth + eps)
    fluid &= (pts[:, 0] > 0.5 * a - eps) & (pts[:, 0] < w - 0.5 * a + eps)
    cand = pts[~inside]
    gap = np.hypot(np.maximum(np.maximum(-cand[:, 0], cand[:, 0] - w), 0),
                   np.maximum(-cand[:, 1], 0))
    cand = cand[(gap < 2 * h + 0.5 * a) & (cand[:, 1] <= top + eps)]
    interior = pts[inside & (pts[:, 1] <= top)]
    near = np.sqrt(((cand[:, None] - interior[None]) ** 2).sum(-1)).min(1)
    wall = near < 1.01 * a  # the first layer: nearest neighbours of the tank's interior
    r = np.concatenate([pts[fluid], cand[wall], cand[~wall]])
    kind = np.concatenate([np.full(fluid.sum(), Kind.FLUID), np.full(wall.sum(), Kind.WALL),
                           np.full((~wall).sum(), Kind.DUMMY)]).astype(np.int32)
    wall_of = np.arange(len(r))
    dm, wl = np.flatnonzero(kind == Kind.DUMMY), np.flatnonzero(kind == Kind.WALL)
    wall_of[dm] = wl[nearest(r[dm], r[wl])]
    bottom = int(wl[nearest(np.array([[w / 2, 0.0]]), r[wl])[0]])
    probes = tuple(
        pb._replace(index=bottom) if pb.index is not None
        else pb._replace(point=(w / 2, pb.point[1])) for pb in base.probes
    )
    return dataclasses.replace(
        base, r=r, u=np.zeros_like(r), p=np.zeros(len(r)), kind=kind, wall_of=wall_of,
        probes=probes, lower=tuple(r.min(0)), upper=tuple(r.max(0) + np.array([0, 2 * dx])),
    )


def _use_lattice_sum(layout: str, h_over_dx: float) -> None:
    # particle masses are ρ0 dx² / lattice sum (driver.Simulation): the layout's own sum
    s = hex_lattice_sum(h_over_dx) if layout == "hex" else kernel.lattice_sum(h_over_dx)
    driver.lattice_sum = lambda _h: s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="experiments/out/stability")
    ap.add_argument("--t-end", type=float, default=1.0)
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    model, dx = jisph.MODEL1, 0.01
    rows = []
    t_start = time.perf_counter()
    try:
        for layout in ("square", "hex"):
            _use_lattice_sum(layout, model.h_over_dx)

            def build(*, width, depth=0.1, layout=layout, **_):
                if layout == "hex":
                    return hex_tank(model, dx=dx, width=width, depth=depth)
                return _BUILD(model=model, dx=dx, width=width, depth=depth)

            # linearise builds its tank with hydrostatic.build (default Δt): give it this layout
            hydrostatic.build = lambda *, model, dx, width, depth, dt_max, build=build: build(
                width=width, depth=depth)
            try:
                lam, vec, dt, r, nf = linearise(model, width=0.1, depth=0.1, dx=dx,
                                                dt_factor=1.0, t0=0.0025)
            finally:
                hydrostatic.build = _BUILD
            vr = vec[: 2 * nf, 0].real.reshape(-1, 2)
            amp = np.linalg.norm(vr, axis=1)
            sc = build(width=0.3)
            res = jisph.Simulation(sc, model).run(a.t_end, progress=False, chunk_steps=200)
            sp, t = res.info["max_speed"], res.time
            per = [float(sp[(t > s) & (t <= s + 0.1)].max())
                   for s in np.arange(0.0, a.t_end - 1e-9, 0.1)]
            row = {"layout": layout, "n_fluid_eigen": nf,
                   "growth_rate_per_s": float(np.log(abs(lam[0])) / dt),
                   "mode_height_m": float(np.sum(amp * r[:, 1]) / np.sum(amp)),
                   "n_growing": int(np.sum(np.abs(lam) > 1 + 1e-9)),
                   "bottom_mean_pa": float(res.probes["bottom"].mean()),
                   **{f"max_speed_{0.1 * k:.1f}_{0.1 * k + 0.1:.1f}": v
                      for k, v in enumerate(per)}}
            rows.append(row)
            print(f"{layout:6s}: fastest mode {row['growth_rate_per_s']:.2f} /s at y = "
                  f"{row['mode_height_m']:.3f} m ({row['n_growing']} growing); time domain "
                  f"(n = {sc.n}) max speed per 0.1 s: " + " ".join(f"{v:.4f}" for v in per),
                  flush=True)
    finally:
        driver.lattice_sum = kernel.lattice_sum
    sums = [(round(k, 2), row_shear_sum(k)) for k in np.arange(1.0, 2.001, 0.05)]
    print("row-shear lattice sum (> 0 restoring) at h/dx: "
          + ", ".join(f"{k:.2f}: {v:+.4f}" for k, v in sums))
    with open(out / "row_shear_lattice_sum.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["h_over_dx", "row_shear_sum"])
        w.writerows(sums)
    with open(out / "hex_lattice.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {out}/hex_lattice.csv in {time.perf_counter() - t_start:.0f} s")


if __name__ == "__main__":
    main()
