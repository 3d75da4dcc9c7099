"""Figures from run files (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def plot_probes(run_path, png_path) -> Path:
    """Probe pressure [Pa] against time [s] for every probe in a run file; returns the PNG path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jisph.io import load

    run = load(run_path)
    t = run["probes"]["time"]
    fig, ax = plt.subplots(figsize=(8, 4))
    for name, v in run["probes"].items():
        if name != "time":
            ax.plot(t, v, lw=0.8, label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("p [Pa]")
    a = run["attrs"]
    ax.set_title(f"{a.get('scene', '')} / {a.get('model', '')} / {a.get('dtype', '')}")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    png_path = Path(png_path)
    png_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png_path, dpi=120)
    plt.close(fig)
    return png_path
