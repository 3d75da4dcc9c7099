"""The period-2 mode of a fine dam break: the velocity map's smallest eigenvalue along a run.

MODEL1's dam break at a/45 (and at a/50 with ``surface_divr=1.7``) stops near T = 2 after the
pressure of the whole column has alternated from step to step for a few hundred steps. This
script runs the dam break to each of ``--times`` (T = t sqrt(2g/a)) and linearises the step there
(jisph.spectrum.step_spectrum: forward differences, ARPACK) for each variant, recording the
smallest eigenvalue λ_min (< −1: a mode that flips sign and grows every step), how many
particles carry its mode (participation ratio 1/Σw², w the mode's share per particle) and where
(its weighted centroid, in dx). The run itself uses the first variant's model, so the later
variants are linearised about the same states (docs/method.md §5.7).

Writes dam_break_spectrum.csv, dam_break_spectrum.png (the mode of the first variant at the last
time) and a manifest. About 5 min at a/50 on one core of the 2-core CPU:
    python experiments/dam_break_spectrum.py --lod 50 --set surface_divr=1.7 \\
        --out docs/results/dam_break/period_two/a50_surface_divr_1.7
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import jisph  # noqa: E402
from jisph.manifest import write_manifest  # noqa: E402
from jisph.model import parse_overrides  # noqa: E402
from jisph.scenes import dam_break as db  # noqa: E402
from jisph.spectrum import step_spectrum  # noqa: E402

VARIANTS = {  # label: overrides on top of --set
    "paper": {},
    "ppe_self_term=lumped": {"ppe_self_term": "lumped"},
    "ppe_self_term=diagonal": {"ppe_self_term": "diagonal"},
    "kappa=1": {"kappa": 1.0},
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default="MODEL1")
    ap.add_argument("--lod", type=float, default=50.0, help="a/dx")
    ap.add_argument("--a", type=float, default=0.146, help="column width [m]")
    ap.add_argument("--times", default="0.5,1.0,1.5", help="T at which to linearise")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE")
    ap.add_argument("--only", default=None, help="comma-separated variant labels")
    ap.add_argument("--out", default="experiments/out/dam_break_spectrum")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    base = parse_overrides(a.set)
    labels = list(VARIANTS) if a.only is None else a.only.split(",")
    for label in labels:
        if label not in VARIANTS:
            raise SystemExit(f"--only: {label!r} is not one of {', '.join(VARIANTS)}")
    models = {lb: jisph.get_model(a.model, **(base | VARIANTS[lb])) for lb in labels}
    first = models[labels[0]]
    dx = a.a / a.lod
    scene = db.build(h_over_dx=first.h_over_dx, a=a.a, dx=dx)
    sims = {lb: jisph.Simulation(scene, m) for lb, m in models.items()}
    ts = db.time_scale(a.a)
    start = time.perf_counter()
    rows, last = [], None
    state = sims[labels[0]].initial_state()
    for T in (float(x) for x in a.times.split(",")):
        state = _continue(sims[labels[0]], state, T * ts)
        r = np.asarray(state.particles.r)
        for lb in labels:
            t0 = time.perf_counter()
            spec = step_spectrum(sims[lb], state, k=3, which="SR", tol=1e-4)
            lam, mode = spec.extreme("SR")
            w = np.sum(np.abs(mode) ** 2, axis=1)
            w = w / w.sum()
            centre = np.sum(w[:, None] * r[spec.particles], axis=0) / dx
            rows.append({"variant": lb, "T": T, "lambda_min": lam.real,
                         "participation": 1.0 / np.sum(w**2), "centre_x_dx": centre[0],
                         "centre_y_dx": centre[1], "seconds": time.perf_counter() - t0})
            print(f"T = {T:4.2f}  {lb:24s} λ_min = {lam.real:+.3f}  carried by "
                  f"{rows[-1]['participation']:.0f} particles around ({centre[0]:.0f}, "
                  f"{centre[1]:.0f}) dx", flush=True)
            if lb == labels[0]:
                last = (T, r[spec.particles], w)
    with open(out / "dam_break_spectrum.csv", "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
    _figure(out / "dam_break_spectrum.png", last, dx, a.model, labels[0])
    write_manifest(out, command="python experiments/dam_break_spectrum.py " + " ".join(
        [f"--model {a.model}", f"--lod {a.lod:g}", f"--times {a.times}"]
        + [f"--set {s}" for s in a.set] + ([f"--only {a.only}"] if a.only else [])
        + [f"--out {a.out}"]), runtime_s=round(time.perf_counter() - start), n=scene.n,
        dtype="float64")
    print(f"wrote {out} in {time.perf_counter() - start:.0f} s")


def _continue(sim, state, t_end):
    """Run ``sim`` on from ``state`` to t_end [s] (no file)."""
    step = sim.chunk_fn(100)
    nbrs = sim.search.allocate(state.particles.r)
    params = sim.as_traced(sim.model)
    end = jax.numpy.asarray(t_end, sim.dtype)
    while float(state.t) < t_end * (1 - 1e-12):
        state, nbrs, _, _ = step(state, nbrs, params, end)
        if bool(nbrs.did_buffer_overflow):
            raise RuntimeError(f"neighbour list overflowed before t = {float(state.t):.4g} s")
    if not bool(np.all(np.isfinite(np.asarray(state.particles.u)))):
        raise RuntimeError(f"the run blew up before t = {t_end:.4g} s")
    return state


def _figure(path, last, dx, model, label):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    T, r, w = last
    fig, ax = plt.subplots(figsize=(7, 4))
    sc = ax.scatter(r[:, 0] / dx, r[:, 1] / dx, c=w / w.max(), s=4, cmap="viridis")
    fig.colorbar(sc, ax=ax, label="share of |mode|² (max = 1)")
    ax.set_aspect("equal")
    ax.set_xlabel("x / dx")
    ax.set_ylabel("y / dx")
    ax.set_title(f"{model} ({label}): the smallest eigenvalue's velocity mode at T = {T:g}")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


if __name__ == "__main__":
    main()
