"""Bytes per particle of a compiled chunk, as XLA accounts for it (arguments + outputs +
temporaries), for the neighbour rebuild by row blocks against jax-md's own.

Each configuration is compiled (not run) in its own process on the hydrostatic tank
(depth 0.1 m, dx = 5 mm; the width sets N), a 10-step chunk as the driver compiles it.

    python experiments/memory.py --out docs/results/memory/hydrostatic_dx5mm
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
from pathlib import Path


def measure(model_name: str, dtype: str, width: float, blocks: int, steps: int) -> dict:
    import jax

    if dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    import jisph
    from jisph.scenes import hydrostatic

    model = getattr(jisph, model_name)
    sc = hydrostatic.build(h_over_dx=model.h_over_dx, dx=0.005, width=width, depth=0.1)
    sim = jisph.Simulation(sc, model, dtype=dtype, rebuild_blocks=blocks)
    st = sim.initial_state()
    t_end = jax.numpy.asarray(steps * sc.physics.dt_max, sim.dtype)
    ma = sim.chunk_fn(steps).lower(st, sim.nbrs, model, t_end).compile().memory_analysis()
    n = sc.n
    return {"model": model_name, "dtype": dtype, "n": n, "rebuild_blocks": blocks,
            "neighbour_slots": int(sim.nbrs.idx.shape[1]),
            "arguments_b_per_particle": ma.argument_size_in_bytes / n,
            "outputs_b_per_particle": ma.output_size_in_bytes / n,
            "temp_b_per_particle": ma.temp_size_in_bytes / n,
            "total_b_per_particle": (ma.argument_size_in_bytes + ma.output_size_in_bytes
                                     + ma.temp_size_in_bytes) / n,
            "device": str(jax.devices()[0].device_kind)}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", default="MODEL1,MODEL4")
    ap.add_argument("--dtypes", default="float32,float64")
    ap.add_argument("--widths", default="1.0,4.0", help="tank widths [m] (1.0 m: 4 739 particles)")
    ap.add_argument("--blocks", default="1,8", help="rebuild_blocks values (1: jax-md's rebuild)")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--memory-gb", type=float, default=80.0,
                    help="device memory for the largest-N column [GB]")
    ap.add_argument("--out", default="experiments/out/memory")
    ap.add_argument("--one", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.one is not None:
        m, d, w, b = a.one.split(":")
        print("RESULT " + json.dumps(measure(m, d, float(w), int(b), a.steps)), flush=True)
        return
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for w in a.widths.split(","):
        for m in a.models.split(","):
            for d in a.dtypes.split(","):
                for b in a.blocks.split(","):
                    cmd = [sys.executable, __file__, "--one", f"{m}:{d}:{w}:{b}",
                           "--steps", str(a.steps)]
                    p = subprocess.run(cmd, capture_output=True, text=True)
                    line = next((ln for ln in p.stdout.splitlines()
                                 if ln.startswith("RESULT ")), None)
                    if line is None:
                        raise SystemExit(f"{' '.join(cmd)} failed:\n{p.stderr[-2000:]}")
                    row = json.loads(line[7:])
                    row["largest_n_in_memory"] = int(a.memory_gb * 1e9
                                                     / row["total_b_per_particle"])
                    rows.append(row)
                    print(f"{m} {d} N={row['n']} rebuild_blocks={b}: "
                          f"{row['total_b_per_particle']:.0f} B/particle "
                          f"(temp {row['temp_b_per_particle']:.0f}); "
                          f"{row['largest_n_in_memory']:.3g} particles in {a.memory_gb:g} GB",
                          flush=True)
    with open(out / "memory.csv", "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    fig, ax = plt.subplots(figsize=(7, 3.5))
    labels = sorted({(r["model"], r["dtype"], r["n"]) for r in rows})
    blocks = sorted({r["rebuild_blocks"] for r in rows})
    width = 0.8 / len(blocks)
    for k, b in enumerate(blocks):
        vals = [next((r["total_b_per_particle"] for r in rows
                      if (r["model"], r["dtype"], r["n"]) == lab and r["rebuild_blocks"] == b),
                     float("nan")) for lab in labels]
        ax.bar([i + k * width for i in range(len(labels))], vals, width,
               label=f"rebuild_blocks={b}" + (" (jax-md)" if b == 1 else ""))
    ax.set_xticks([i + 0.4 - width / 2 for i in range(len(labels))])
    ax.set_xticklabels([f"{m}\n{d}\nN={n}" for m, d, n in labels], fontsize=7)
    ax.set_ylabel("bytes per particle (XLA)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "memory.png", dpi=120)


if __name__ == "__main__":
    main()
