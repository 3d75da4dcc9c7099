"""Point-set helpers of the scene builders: lattices and nearest points."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["lattice", "min_distance", "nearest"]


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
