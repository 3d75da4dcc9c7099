"""Full-size hydrostatic validation: 1.0 m × 0.1 m tank, dx = H/20, 2 s.

Prints (and writes as JSON) the probe means, RMSE and max errors against ρ0 g (H − y), the max
speed (also per 0.25 s window), whether every fluid particle stayed in the tank, CG iterations
and steps/s. About 15 min per dtype on the 2-core CPU.
    python experiments/hydrostatic_validation.py --dtype float64 --out experiments/out/hydro
    python experiments/hydrostatic_validation.py --set beta=0.9 --set nu_num=2e-3 --out ...
"""

import argparse
import json
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import jisph  # noqa: E402
from jisph.scenes import hydrostatic  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--dtype", default="float64", choices=["float32", "float64"])
    p.add_argument("--model", default="MODEL1")
    p.add_argument("--t-end", type=float, default=2.0)
    p.add_argument("--nu", type=float, default=1e-6,
                   help="kinematic viscosity [m²/s] (water: 1e-6; larger values damp the "
                        "still-water instability, README)")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="model override, e.g. --set beta=0.9 --set nu_num=2e-3 (repeatable)")
    p.add_argument("--out", default="experiments/out/hydro")
    a = p.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    overrides = jisph.model.parse_overrides(a.set)
    m = jisph.get_model(a.model, **overrides)
    sc = hydrostatic.build(h_over_dx=m.h_over_dx, nu=a.nu)
    sim = jisph.Simulation(sc, m, dtype=a.dtype)
    res = sim.run(a.t_end, progress=False, chunk_steps=200, out=out / f"{a.model}_{a.dtype}.h5")
    rep = {"model": a.model, "overrides": overrides, "dtype": a.dtype, "nu": a.nu, "n": sc.n,
           "n_fluid": int((sc.kind == 0).sum()),
           "steps": res.steps, "wall_s": res.wall_seconds, "sps": res.steps_per_second,
           "cg_mean": float(res.info["cg_iters"].mean()), "cg_failures": res.cg_failures}
    rho_g_h = sc.physics.rho0 * 9.81 * 0.1
    for k, v in res.probes.items():
        e = v - sc.theory[k](res.time)
        rep[k] = {"mean": float(v.mean()), "theory": float(sc.theory[k](0.0)),
                  "max_abs_err": float(np.abs(e).max()),
                  "max_rel_err_of_rhogH": float(np.abs(e).max() / rho_g_h),
                  # the first PPE (from rest) reads ~4 % low; two steps later it has settled
                  "max_rel_err_after_1ms": float(np.abs(e[res.time > 1e-3]).max() / rho_g_h),
                  "rmse": float(np.sqrt(np.mean(e**2)))}
    sp, t = res.info["max_speed"], res.time
    rep["max_speed"] = float(sp.max())
    rep["max_speed_over_sqrt_gH"] = float(sp.max() / np.sqrt(9.81 * 0.1))
    rep["max_speed_by_0.25s"] = [float(sp[(t > s) & (t <= s + 0.25)].max())
                                 for s in np.arange(0, a.t_end, 0.25)]
    r = np.asarray(res.state.particles.r)
    f = sc.kind == 0
    rep["all_inside"] = bool(np.all((r[f, 0] > 0) & (r[f, 0] < 1.0) & (r[f, 1] > 0)))
    text = json.dumps(rep, indent=1)
    (out / f"hydrostatic_{a.dtype}.json").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
