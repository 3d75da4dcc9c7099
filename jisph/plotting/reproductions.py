"""The reproductions' figures (``jisph reproduce NAME``): each takes the rows or results its
reproduction computed and writes a PNG."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from jisph.scenes import dam_break, floating_cylinder, square_patch
from jisph.state import Kind


def table1_pressure_figure(out: Path, rows) -> None:
    """table1_pressure.png: the bottom pressure per case, one colour per model; a row's
    ``_series`` is (t, p_wall, p_probe, p_theory, ...)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = sorted({r["case"] for r in rows})
    colour = {m: f"C{k}" for k, m in enumerate(sorted({r["model"] for r in rows}))}
    fig, axes = plt.subplots(len(cases), 1, figsize=(10, 2.6 * len(cases)), squeeze=False)
    for ax, c in zip(axes[:, 0], cases, strict=True):
        theory_drawn = False
        for r in rows:
            if r["case"] != c or "_series" not in r:
                continue
            t, pw, _pi, th, *_ = r["_series"]
            if not theory_drawn:
                ax.plot(t, th, "k-", lw=1.5, label="theory ρ0 g_d H")
                theory_drawn = True
            ax.plot(t, pw, lw=0.7, color=colour[r["model"]],
                    label=f"{r['model']} ({r['rmse_wall']:.1f} Pa)")
        ax.set_title(c)
        ax.set_ylabel("p bottom [Pa]")
        if theory_drawn:
            ax.legend(fontsize=7, ncol=3)
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(out / "table1_pressure.png", dpi=110)
    plt.close(fig)


def table1_figures(out: Path, rows) -> None:
    """table1_pressure.png (bottom pressure per case) and table1_diagnostics.png into out."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table1_pressure_figure(out, rows)
    cases = sorted({r["case"] for r in rows})
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.5))
    for r in rows:
        if "_series" not in r or r["case"] != cases[0]:
            continue
        t, *_, info = r["_series"]
        axes[0].plot(t, info["min_det_m"], lw=0.7, label=r["model"])
        axes[1].semilogy(t, info["max_speed"], lw=0.7, label=r["model"])
    axes[0].set_ylabel("min det M_i (fluid)")
    axes[1].set_ylabel("max speed [m/s]")
    for ax in axes:
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "table1_diagnostics.png", dpi=110)
    plt.close(fig)


def speed_accuracy_figure(rows, path) -> None:
    """Error against wall time per simulated second, one panel per scene."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenes = sorted({r["scene"] for r in rows})
    fig, axes = plt.subplots(1, len(scenes), figsize=(6 * len(scenes), 4.5), squeeze=False)
    for ax, s in zip(axes[0], scenes, strict=True):
        for r in rows:
            if r["scene"] != s or not math.isfinite(r["error"]):
                continue
            mk = "o" if r["dtype"] == "float64" else "s"
            ax.scatter(r["wall_per_sim_s"], r["error"], marker=mk,
                       color=f"C{int(r['model'][-1]) - 1}")
            ax.annotate(f"{r['resolution']}", (r["wall_per_sim_s"], r["error"]), fontsize=7)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time per simulated second [s]")
        ax.set_ylabel(next((r["error_name"] for r in rows if r["scene"] == s), "error"))
        ax.set_title(f"{s} (colour: MODEL1–4; o float64, s float32; label H/dx or L/dx)",
                     fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def dam_break_figure(rows, path: Path) -> None:
    """Z(T) of every model with the experiments, and each model's particles at its end."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 1 + len(rows), figsize=(4.5 * (1 + len(rows)), 3.8))
    ax = axes[0]
    data = dam_break.front_data()
    ax.plot(*data["martin_moyce"], "ks", ms=4, label="Martin & Moyce 1952")
    ax.plot(*data["koshizuka_oka"], "k^", ms=4, label="Koshizuka & Oka 1996")
    for r in rows:
        T, Z, *_ = r["_series"]
        ax.plot(T, Z, lw=1, label=f"{r['model']}" + ("" if r["status"] == "ok" else " (stopped)"))
    ax.set_xlim(0, max(r["reached_T"] for r in rows) + 0.2)
    ax.set_ylim(1, 4.5)
    ax.set_xlabel("T = t sqrt(2g/a)")
    ax.set_ylabel("Z = x_front / a")
    ax.legend(fontsize=7)
    for ax, r in zip(axes[1:], rows, strict=True):
        _, _, r_end, kind = r["_series"]
        if r_end is not None:
            fl = kind == Kind.FLUID
            ax.scatter(r_end[fl, 0], r_end[fl, 1], s=0.5, c="tab:blue")
            ax.scatter(r_end[~fl, 0], r_end[~fl, 1], s=0.5, c="0.5")
        ax.set_aspect("equal")
        ax.set_title(f"{r['model']} at T = {r['reached_T']:.2f}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def heave_figure(curves: dict, path: Path, title: str) -> None:
    """Heave y(t) of every model, {name: (t, y)}, against the linear-theory reference."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ref = floating_cylinder.reference()
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(ref["t_s"], ref["y_m"] * 1e3, "k-", lw=2, label="linear theory (reference)")
    for name, (t, y) in curves.items():
        ax.plot(t, y * 1e3, lw=1, label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("heave y [mm]")
    ax.set_title(f"Floating cylinder heave, {title}")
    ax.axhline(0.0, color="0.7", lw=0.5)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def patch_pressure_figure(results: list[dict], path: Path, t_omega_acc: float) -> None:
    """p_c(t) of every result against the reference, one panel per L/dx."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lods = sorted({r["l_over_dx"] for r in results})
    fig, axes = plt.subplots(1, len(lods), figsize=(6 * len(lods), 4.2), squeeze=False)
    ref = square_patch.reference()
    for ax, lod in zip(axes[0], lods, strict=True):
        ax.plot(ref["t_omega"], ref["p_c_nondim"], "k-", lw=2.5, alpha=0.5, label="reference")
        for r in results:
            if r["l_over_dx"] != lod:
                continue
            lab = f"{r['model']} (max err {100 * r['rel_err']:.1f} %)"
            if r["failure"]:
                lab = f"{r['model']} (failed at tω = {r['reached_t_omega']:.2f})"
            ax.plot(r["t"], r["pc"] / r["scale"], lw=1.0, label=lab)
        ax.axvline(t_omega_acc, color="0.6", ls=":", lw=0.8)
        ax.set_xlabel("tω")
        ax.set_ylabel("p_c / (ρ ω² L²)")
        ax.set_title(f"rotating square patch, L/dx = {lod}")
        ax.set_ylim(-0.2, 0.05)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _snapshot(r: dict, tw) -> tuple[float, np.ndarray, np.ndarray] | None:
    """(tω, positions, pressure) of run r at checkpoint tw, or its last clean state."""
    if tw == "last":
        return r["last_clean"] if r["failure"] else None
    return (tw, *r["snaps"][tw]) if tw in r["snaps"] else None


def patch_snapshots_figure(results: list[dict], lod: int, path: Path) -> None:
    """The particles coloured by pressure at the checkpoints, a row per model."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in results if r["l_over_dx"] == lod]
    cols: list = sorted({tw for r in rows for tw in r["snaps"]})
    if any(r["failure"] for r in rows):
        cols.append("last")  # the last clean checkpoint of a run that failed
    fig, axes = plt.subplots(len(rows), len(cols), figsize=(3.4 * len(cols) + 1, 3.4 * len(rows)),
                             squeeze=False, constrained_layout=True)
    sc = None
    for k, tw in enumerate(cols):
        # one scale per column: the patch's extent (capped at 3.5 L against stray particles)
        lim = 0.6
        for r in rows:
            snap = _snapshot(r, tw)
            if snap is not None:
                ext = np.quantile(np.abs(snap[1]), 0.999) / r["side"]
                lim = max(lim, 1.05 * float(ext))
        lim = min(lim, 3.5)
        for i, r in enumerate(rows):
            ax = axes[i][k]
            ax.set_aspect("equal")
            ax.set_xlim(-lim, lim)
            ax.set_ylim(-lim, lim)
            ax.set_xticks([])
            ax.set_yticks([])
            snap = _snapshot(r, tw)
            if snap is None:
                label = "last clean: run did not fail" if tw == "last" else f"tω = {tw:g}: no data"
                ax.set_title(f"{r['model']}, {label}", fontsize=9)
                continue
            tws, pos, p = snap
            size = max(0.5, 4000.0 / len(p))
            sc = ax.scatter(pos[:, 0] / r["side"], pos[:, 1] / r["side"], c=p / r["scale"], s=size,
                            cmap="viridis", vmin=-0.16, vmax=0.02, linewidths=0)
            extra = " (last clean)" if tw == "last" else ""
            ax.set_title(f"{r['model']}, tω = {tws:g}{extra}", fontsize=9)
    if sc is not None:
        fig.colorbar(sc, ax=axes, shrink=0.8, label="p / (ρ ω² L²)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def table1_layouts_figure(out: Path, summary, members) -> None:
    """layouts.png: each member's wall RMSE, the mean ± standard deviation, and the paper's
    single value, per (case, model)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = sorted({r["case"] for r in summary})
    models = list(dict.fromkeys(r["model"] for r in summary))
    fig, axes = plt.subplots(1, len(cases), figsize=(4.2 * len(cases), 3.8), squeeze=False)
    for ax, c in zip(axes[0], cases, strict=True):
        for k, m in enumerate(models):
            pts = [r["rmse_wall"] for r in members if r["case"] == c and r["model"] == m]
            row = next((r for r in summary if r["case"] == c and r["model"] == m), None)
            if pts:
                ax.plot(np.full(len(pts), k) - 0.12, pts, ".", color="0.6", ms=4)
            if row is not None and row["status"] == "ok":
                ax.errorbar(k, row["mean_wall"], yerr=row["std_wall"], fmt="o", color="C0",
                            capsize=4, label="mean ± sd" if k == 0 else None)
            elif row is not None:
                ax.text(k, 0.5, "unstable", rotation=90, ha="center", va="bottom",
                        transform=ax.get_xaxis_transform(), fontsize=8)
            if row is not None and np.isfinite(row["paper"]):
                ax.plot(k + 0.12, row["paper"], "s", color="C3",
                        label="paper" if k == 0 else None)
        ax.set_xticks(range(len(models)), models, fontsize=8)
        ax.set_title(c)
        ax.set_ylabel("wall RMSE [N/m²]")
        ax.set_ylim(bottom=0)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "layouts.png", dpi=110)
    plt.close(fig)
