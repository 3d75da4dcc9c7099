"""Point-set helpers of the scene builders: lattices, nearest points and tanks."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["check_fluid_in_tanks", "lattice", "min_distance", "nearest", "tank_particles"]


def lattice(lower, upper, dx: float) -> np.ndarray:
    """Points lower + (i, j)·dx for every point inside [lower, upper] (both ends included)."""
    lo = np.asarray(lower, float)
    hi = np.asarray(upper, float)
    n = np.floor((hi - lo) / dx + 1e-9).astype(int) + 1
    if np.any(n < 1):
        raise ValueError(f"empty lattice: lower {tuple(lo)} is above upper {tuple(hi)}")
    xs = lo[0] + dx * np.arange(n[0])
    ys = lo[1] + dx * np.arange(n[1])
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


def nearest(a: np.ndarray, b: np.ndarray, chunk: int = 2048) -> np.ndarray:
    """For each point of a, the index of its nearest point of b (chunked: O(chunk·|b|) memory)."""
    out = np.empty(len(a), dtype=np.int64)
    for s in range(0, len(a), chunk):
        d = np.sum((a[s : s + chunk, None, :] - b[None, :, :]) ** 2, axis=-1)
        out[s : s + chunk] = np.argmin(d, axis=1)
    return out


def min_distance(a: np.ndarray, b: np.ndarray, chunk: int = 2048) -> float:
    """The smallest distance between a point of a and a point of b [m] (inf if one is empty)."""
    if len(a) == 0 or len(b) == 0:
        return math.inf
    best = math.inf
    for s in range(0, len(a), chunk):
        d = np.sum((a[s : s + chunk, None, :] - b[None, :, :]) ** 2, axis=-1)
        best = min(best, float(np.sqrt(d.min())))
    return best


def tank_particles(x0: float, y0: float, width: float, height: float, dx: float, layers: int,
                   *, closed: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(wall, dummy) positions [m] of a rectangular tank: wall particles on x = x0,
    x = x0 + width (up to y0 + height) and y = y0 (and y = y0 + height if ``closed``), with
    ``layers`` − 1 dummy layers outside."""
    n_l = layers
    x1, y1 = x0 + width, y0 + height
    top = y1 + (n_l - 1) * dx if closed else y1
    pts = lattice((x0 - (n_l - 1) * dx, y0 - (n_l - 1) * dx), (x1 + (n_l - 1) * dx, top), dx)
    eps = 1e-6 * dx
    inside = (pts[:, 0] > x0 + eps) & (pts[:, 0] < x1 - eps) & (pts[:, 1] > y0 + eps)
    if closed:
        inside &= pts[:, 1] < y1 - eps
    pts = pts[~inside]
    on_wall = ((np.abs(pts[:, 0] - x0) < eps) | (np.abs(pts[:, 0] - x1) < eps)) & (
        pts[:, 1] > y0 - eps
    )
    on_wall |= (np.abs(pts[:, 1] - y0) < eps) & (pts[:, 0] > x0 - eps) & (pts[:, 0] < x1 + eps)
    if closed:
        on_wall |= (np.abs(pts[:, 1] - y1) < eps) & (pts[:, 0] > x0 - eps) & (pts[:, 0] < x1 + eps)
        on_wall &= pts[:, 1] < y1 + eps
    return pts[on_wall], pts[~on_wall]


def check_fluid_in_tanks(fluid: np.ndarray, boundary: np.ndarray, tanks, dx: float) -> None:
    """Raise ValueError unless every fluid particle [m] starts inside one of ``tanks``
    ((x0, y0, x1, y1, closed) each) and at least 0.5 dx from every boundary particle."""
    out = np.ones(len(fluid), bool)
    for x0, y0, x1, y1, closed in tanks:
        outside = (fluid[:, 0] <= x0) | (fluid[:, 0] >= x1) | (fluid[:, 1] <= y0)
        if closed:
            outside |= fluid[:, 1] >= y1
        out &= outside
    if np.any(out):
        i = int(np.flatnonzero(out)[0])
        where = "; ".join(f"x in ({x0}, {x1}), y > {y0}" for x0, y0, x1, _, _ in tanks)
        raise ValueError(
            f"fluid particle at {tuple(np.round(fluid[i], 6))} is outside the tank {where}")
    dmin = min_distance(fluid, boundary)
    if dmin < 0.5 * dx:
        raise ValueError(
            f"fluid comes within {dmin:.3g} m of the tank walls (minimum 0.5 dx = "
            f"{0.5 * dx:.3g} m): keep fluid at least one dx inside the walls"
        )
