"""Figures from run files (matplotlib, Agg backend): probe histories, snapshot frames, GIF."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from jisph.state import Kind

if TYPE_CHECKING:
    from jisph.calibrate import CalibrationResult

PathLike = str | os.PathLike


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _title(run: dict) -> str:
    a = run["attrs"]
    return f"{a.get('scene', '')} / {a.get('model', '')} / {a.get('dtype', '')}"


def plot_probes(run_path: PathLike, png_path: PathLike) -> Path:
    """Probe pressure [Pa] against time [s] for every probe in a run file; returns the PNG path."""
    plt = _plt()
    from jisph.io import load

    run = load(run_path)
    t = run["probes"]["time"]
    fig, ax = plt.subplots(figsize=(8, 4))
    for name, v in run["probes"].items():
        if name != "time":
            ax.plot(t, v, lw=0.8, label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("p [Pa]")
    ax.set_title(_title(run))
    if len(run["probes"]) > 1:
        ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    png_path = Path(png_path)
    png_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png_path, dpi=120)
    plt.close(fig)
    return png_path


def select_frames(n_snapshots: int, frames: int | None = None) -> list[int]:
    """Indices of ``frames`` snapshots spread evenly from the first to the last (all if None
    or frames >= n_snapshots; none if frames is 0)."""
    if frames is not None and frames < 0:
        raise ValueError(f"frames = {frames} must be >= 0")
    if n_snapshots == 0 or frames == 0:
        return []
    if frames is None or frames >= n_snapshots:
        return list(range(n_snapshots))
    if frames == 1:
        return [n_snapshots - 1]
    return sorted({int(round(x)) for x in np.linspace(0, n_snapshots - 1, frames)})


class _FrameArtist:
    """One axes showing one snapshot: particles as discs of diameter d0, coloured by p [Pa]."""

    def __init__(self, run: dict, plt, vlim: tuple[float, float]):
        from matplotlib.collections import EllipseCollection

        snaps, parts = run["snapshots"], run["particles"]
        self.snaps = snaps
        self.kind = parts["kind"]
        self.solid = self.kind == int(Kind.DUMMY)
        d = parts["d0"]
        r_all = snaps["r"]
        lo = r_all.min(axis=(0, 1)) - d.max()
        hi = r_all.max(axis=(0, 1)) + d.max()
        span = hi - lo
        width = 8.0
        height = float(np.clip(width * span[1] / max(span[0], 1e-12), 2.5, 10.0)) + 0.6
        self.fig, self.ax = plt.subplots(figsize=(width, height))
        ax = self.ax
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        self.title = _title(run)
        self.live = live = ~self.solid

        def discs(mask, **style):
            return EllipseCollection(
                widths=0.9 * d[mask], heights=0.9 * d[mask], angles=np.zeros(int(mask.sum())),
                units="xy", offsets=r_all[0][mask], offset_transform=ax.transData,
                edgecolors="none", **style,
            )

        self.dummy = discs(self.solid, facecolors="0.75")
        self.coll = discs(live, cmap="viridis")
        self.coll.set_clim(*vlim)
        ax.add_collection(self.dummy)
        ax.add_collection(self.coll)
        self.fig.colorbar(self.coll, ax=ax, label="p [Pa]", shrink=0.8)
        self.fig.tight_layout()

    def draw(self, k: int) -> None:
        r = self.snaps["r"][k]
        self.dummy.set_offsets(r[self.solid])
        self.coll.set_offsets(r[self.live])
        self.coll.set_array(self.snaps["p"][k][self.live])
        self.ax.set_title(
            f"{self.title}  t = {self.snaps['time'][k]:.4f} s, step {int(self.snaps['step'][k])}"
        )


def _pressure_limits(run: dict, idx: list[int]) -> tuple[float, float]:
    live = run["particles"]["kind"] != int(Kind.DUMMY)
    p = run["snapshots"]["p"][idx][:, live]
    p = p[np.isfinite(p)]
    if p.size == 0:
        return 0.0, 1.0
    lo, hi = np.percentile(p, [1, 99])
    return (float(lo), float(hi)) if hi > lo else (float(lo) - 0.5, float(lo) + 0.5)


def plot_frames(run_path: PathLike, out_dir: PathLike | None = None, *,
                frames: int | None = None, dpi: int = 100) -> list[Path]:
    """PNG scatter plots of the snapshots of a run file, particles coloured by pressure [Pa].

    frames: how many snapshots (spread evenly, first and last included; None: all).
    out_dir defaults to ``<run stem>_frames`` beside the run file; files are ``frame_<k>.png``
    with k the snapshot index. One colour scale (1st–99th percentile of p) for all frames.
    Returns the PNG paths.
    """
    from jisph.io import load

    run_path = Path(run_path)
    run = load(run_path)
    idx = select_frames(len(run["snapshots"]["time"]), frames)
    out_dir = Path(out_dir) if out_dir is not None else run_path.with_name(
        run_path.stem + "_frames")
    if not idx:
        return []
    out_dir.mkdir(parents=True, exist_ok=True)
    plt = _plt()
    art = _FrameArtist(run, plt, _pressure_limits(run, idx))
    paths = []
    try:
        for k in idx:
            art.draw(k)
            p = out_dir / f"frame_{k:05d}.png"
            art.fig.savefig(p, dpi=dpi)
            paths.append(p)
    finally:
        plt.close(art.fig)
    return paths


def animate(run_path: PathLike, gif_path: PathLike | None = None, *,
            frames: int | None = None, fps: int = 5, dpi: int = 80) -> Path:
    """A GIF animation of the snapshots (matplotlib PillowWriter); returns its path.

    gif_path defaults to the run file with suffix ``.gif``; frames as in :func:`plot_frames`.
    Raises RuntimeError when Pillow is not installed and ValueError for a run without snapshots.
    """
    from jisph.io import load

    run_path = Path(run_path)
    run = load(run_path)
    idx = select_frames(len(run["snapshots"]["time"]), frames)
    if not idx:
        raise ValueError(f"{run_path} has no snapshots to animate")
    plt = _plt()
    from matplotlib.animation import FuncAnimation, PillowWriter

    try:
        import PIL  # noqa: F401
    except ImportError as exc:
        raise RuntimeError("a GIF needs Pillow (pip install pillow)") from exc
    gif_path = Path(gif_path) if gif_path is not None else run_path.with_suffix(".gif")
    gif_path.parent.mkdir(parents=True, exist_ok=True)
    art = _FrameArtist(run, plt, _pressure_limits(run, idx))
    try:
        anim = FuncAnimation(art.fig, lambda k: art.draw(k), frames=idx, blit=False)
        anim.save(gif_path, writer=PillowWriter(fps=fps), dpi=dpi)
    finally:
        plt.close(art.fig)
    return gif_path


def plot_calibration(res: CalibrationResult, path: PathLike) -> PathLike:
    """Loss curve, parameter path and probe histories (before/after/target) as one PNG."""
    plt = _plt()
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.6))
    it = np.arange(res.iterations)
    ax[0].semilogy(it, np.maximum(res.history["loss"], 1e-300))
    ax[0].set(xlabel="iteration", ylabel="loss [Pa²]", title="loss")
    for f in res.fit:
        ax[1].plot(it, res.history[f], label=f)
    ax[1].set(xlabel="iteration", ylabel="value", title="parameters")
    ax[1].legend()
    def first(a):  # (n,) | (n, P) | (B, n) | (B, n, P) -> the first history
        a = np.asarray(a)
        if a.ndim == 3 or (a.ndim == 2 and a.shape[0] != len(res.times)):
            a = a[0]
        return a if a.ndim == 1 else a[:, 0]

    ax[2].plot(res.times, first(res.target), "k-", label="target")
    ax[2].plot(res.times, first(res.initial_probe), "--", label="start")
    ax[2].plot(res.times, first(res.fitted_probe), ":", label="fitted")
    ax[2].set(xlabel="t [s]", ylabel="p [Pa]", title="probe (the first one)")
    ax[2].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
