"""The projection's variants against the paper's (docs/method.md §5.8): the velocity map's
largest eigenvalues with one PPE solve, with two (``projection_passes=2``) and with the exact
operator D∘G (``projection="exact"``, scenes without walls only).

For each row the one-step map of the fluid velocities is linearised at t = 0
(jisph.spectrum.step_spectrum, largest modulus, k = 3). Scenes: the still tank 0.3 m × 0.1 m at
dx = 1 cm (290 fluid particles) and the rotating square patch at L/dx = 16 (289), each jittered
by ±ε dx. |λ| > 1 is a growing mode. Writes projection_variants.csv and projection_variants.png;
about 3 min on the 2-core CPU (float64):

    python experiments/projection_variants.py --out OUT
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import jisph  # noqa: E402
from jisph.scenes import hydrostatic, square_patch  # noqa: E402
from jisph.spectrum import step_spectrum  # noqa: E402

VARIANTS = {"one solve": {}, "two passes": {"projection_passes": 2},
            "exact": {"projection": "exact"}}
CASES = (  # (scene, model, jitter)
    ("still tank", "MODEL1", 0.2), ("still tank", "MODEL2", 0.3), ("still tank", "MODEL4", 0.3),
    ("patch", "MODEL1", 0.3), ("patch", "MODEL2", 0.3), ("patch", "MODEL4", 0.3),
)


def _scene(name: str, model: jisph.Model, jitter: float):
    if name == "still tank":
        return hydrostatic.build(h_over_dx=model.h_over_dx, dx=0.01, width=0.3, depth=0.1,
                                 jitter=jitter, seed=0)
    return square_patch.build(h_over_dx=model.h_over_dx, l_over_dx=16, jitter=jitter, seed=0)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for scene_name, preset, jitter in CASES:
        for label, changes in VARIANTS.items():
            if scene_name == "still tank" and label == "exact":
                continue  # refused: the exact operator is built without walls
            model = jisph.get_model(preset, **changes)
            t0 = time.time()
            spec = step_spectrum(jisph.Simulation(_scene(scene_name, model, jitter), model),
                                 k=3, which="LM")
            lam = spec.extreme("LM")[0]
            rows.append({"scene": scene_name, "model": preset, "jitter": jitter,
                         "variant": label, "lm_real": lam.real, "lm_imag": lam.imag,
                         "lm_abs": abs(lam), "seconds": time.time() - t0})
            print(f"{scene_name:10s} {preset} ε = {jitter}: {label:10s} largest |λ| = "
                  f"{abs(lam):9.3f} (λ = {lam.real:+.3f}{lam.imag:+.3f}j)", flush=True)
    with open(a.out / "projection_variants.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.4f}" if isinstance(v, float) else v) for k, v in r.items()})
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    cases = sorted({(r["scene"], r["model"], r["jitter"]) for r in rows},
                   key=lambda c: (c[0], c[1]))
    for k, label in enumerate(VARIANTS):
        xs, ys = [], []
        for i, c in enumerate(cases):
            for r in rows:
                if (r["scene"], r["model"], r["jitter"]) == c and r["variant"] == label:
                    xs.append(i + 0.25 * (k - 1))
                    ys.append(r["lm_abs"])
        ax.bar(xs, ys, width=0.25, label=label)
    ax.axhline(1.0, color="k", lw=0.7, ls=":")
    ax.set_yscale("log")
    ax.set_xticks(range(len(cases)), [f"{s}\n{m} ε={j}" for s, m, j in cases], fontsize=7)
    ax.set_ylabel("largest |λ| of the velocity map")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(a.out / "projection_variants.png", dpi=120)
    print(f"wrote {a.out / 'projection_variants.csv'} and .png")


if __name__ == "__main__":
    main()
