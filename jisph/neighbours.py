"""Neighbour lists on ``jax_md.partition`` in a free-space domain (docs/method.md §4).

The list is built once on the host with spare capacity and a skin; inside jit it is only
``update``-d, which rebuilds (with the same capacity) when some particle has moved more than
half the skin. An overflow inside jit raises nothing, so the driver checks
:meth:`NeighbourSearch.check` after every jitted chunk and reallocates.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from jisph._jax_md import partition, space

PEC = partition.PEC


class DomainError(RuntimeError):
    """A particle left the padded neighbour-search box."""


@dataclass(frozen=True)
class NeighbourSearch:
    """Fixed-capacity jax-md neighbour lists over an axis-aligned free-space box.

    cutoff: interaction radius (2h) [m]; skin: extra radius so the list survives motion [m];
    lower/upper: corners of the region particles may occupy [m]; the search box adds one
    cutoff + skin of margin on every side and is widened to at least 3 cells per axis,
    so jax-md never falls back to all-pairs. capacity_multiplier: spare neighbour slots.
    The lists are jax-md's Dense format, (N, K) indices padded with N: it was faster than
    Sparse for every pair sum measured (docs/performance.md).
    rebuild_blocks: the rebuild inside jit goes through the rows in this many blocks (>= 1;
    1: jax-md's own rebuild). jax-md's gathers 9 cells × their capacity candidates for every
    row at once, (N, 180) arrays at h = 1.4 dx, the largest of a step (docs/performance.md,
    *Memory*); by blocks they take 1/rebuild_blocks of that, and the list is the same, slot
    for slot.
    """

    cutoff: float
    skin: float
    lower: tuple[float, float]
    upper: tuple[float, float]
    capacity_multiplier: float = 1.3
    rebuild_blocks: int = 8
    origin: np.ndarray = field(init=False, repr=False, compare=False)
    box: np.ndarray = field(init=False, repr=False, compare=False)
    fns: partition.NeighborListFns = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        if not self.cutoff > 0:
            raise ValueError(f"cutoff = {self.cutoff} must be > 0")
        if self.skin < 0:
            raise ValueError(f"skin = {self.skin} must be >= 0")
        if not (isinstance(self.rebuild_blocks, int) and self.rebuild_blocks >= 1):
            raise ValueError(f"rebuild_blocks = {self.rebuild_blocks!r} must be an int >= 1")
        lo = np.asarray(self.lower, dtype=np.float64)
        hi = np.asarray(self.upper, dtype=np.float64)
        if np.any(hi <= lo):
            raise ValueError(f"domain upper {tuple(hi)} must exceed lower {tuple(lo)}")
        reach = self.cutoff + self.skin
        margin = reach
        box = hi - lo + 2 * margin
        # jax-md uses a cell list only when cell < box/3; pad to 3.2 cells.
        box = np.maximum(box, 3.2 * reach)
        centre = 0.5 * (lo + hi)
        origin = centre - 0.5 * box
        displacement, _ = space.free()
        fns = partition.neighbor_list(
            displacement,
            jnp.asarray(box),
            r_cutoff=self.cutoff,
            dr_threshold=self.skin,
            capacity_multiplier=self.capacity_multiplier,
            format=partition.NeighborListFormat.Dense,
        )
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "box", box)
        object.__setattr__(self, "fns", fns)

    def shift(self, r: Array) -> Array:
        """Positions in the search box's frame (what jax-md's lists are built on)."""
        return r - jnp.asarray(self.origin, dtype=r.dtype)

    def allocate(self, r: Array, extra_capacity: int = 0) -> partition.NeighborList:
        """Build a list on the host (not jittable). Raises DomainError if r is outside the box."""
        self.check_inside(np.asarray(r))
        return self.fns.allocate(self.shift(r), extra_capacity=extra_capacity)

    def update(self, r: Array, nbrs: partition.NeighborList) -> partition.NeighborList:
        """Jittable update; rebuilds only when something moved more than skin/2."""
        return self._update_shifted(self.shift(r), nbrs)

    def _update_shifted(self, shifted: Array, nbrs: partition.NeighborList):
        if self.rebuild_blocks == 1 or nbrs.cell_list_fn is None:
            return nbrs.update(shifted)
        # jax-md's own test in its own arithmetic (a float32 threshold), so both rebuild alike
        threshold_sq = (jax.lax.stop_gradient(self.skin) / jnp.float32(2)) ** 2
        moved = jnp.any(jnp.sum((shifted - nbrs.reference_position) ** 2, axis=-1)
                        > threshold_sq)
        return jax.lax.cond(moved, lambda nb: self._rebuild(shifted, nb), lambda nb: nb, nbrs)

    def _rebuild(self, position: Array, nbrs: partition.NeighborList):
        """jax-md's Dense cell-list rebuild (same candidates, same order, same overflow
        flags), ``rebuild_blocks`` blocks of rows at a time."""
        n, dim = position.shape
        cl = nbrs.cell_list_fn.update(position, nbrs.cell_list_capacity)
        err = nbrs.error.update(PEC.CELL_LIST_OVERFLOW, cl.did_buffer_overflow)
        cap = cl.id_buffer.shape[dim]
        buf_shape = cl.id_buffer.shape[:dim]
        per_side = jnp.asarray(buf_shape[::-1], jnp.int32)
        offsets = jnp.asarray(np.stack(np.meshgrid(*([np.arange(-1, 2)] * dim),
                                                   indexing="ij"), -1).reshape(-1, dim),
                              jnp.int32)
        mult = np.ones(dim, np.int64)
        for i in range(1, dim):
            mult[i] = mult[i - 1] * buf_shape[dim - i]
        mult = jnp.asarray(mult, jnp.int32)
        flat_ids = cl.id_buffer.reshape((-1, cap))
        k = nbrs.idx.shape[1]
        cutoff_sq = (self.cutoff + self.skin) ** 2
        rows = -(-n // self.rebuild_blocks)
        pad = rows * self.rebuild_blocks - n
        cell_id = jnp.concatenate([cl.particle_cell_id,
                                   jnp.zeros((pad, dim), cl.particle_cell_id.dtype)])
        own = jnp.arange(n + pad, dtype=jnp.int32)
        pos_pad = jnp.concatenate([position, jnp.zeros((pad + 1, dim), position.dtype)])

        def block(args):
            cid, i = args
            cells = jnp.sum(jnp.mod(cid[:, None, :] + offsets[None], per_side) * mult, axis=2)
            cand = flat_ids[cells.reshape(-1)].reshape(rows, -1)
            d2 = jnp.sum((pos_pad[i][:, None, :] - pos_pad[cand]) ** 2, axis=-1)
            keep = (d2 < cutoff_sq) & (cand < n) & (cand != i[:, None]) & (i[:, None] < n)
            count = jnp.cumsum(keep, axis=1)
            slot = jnp.where(keep, count - 1, k)
            out = jnp.full((rows, k), n, jnp.int32).at[jnp.arange(rows)[:, None], slot].set(
                cand, mode="drop")
            return out, count[:, -1]

        idx, occupancy = jax.lax.map(
            block, (cell_id.reshape(self.rebuild_blocks, rows, dim),
                    own.reshape(self.rebuild_blocks, rows)))
        idx = idx.reshape(-1, k)[:n]
        err = err.update(PEC.NEIGHBOR_LIST_OVERFLOW, jnp.max(occupancy) > nbrs.max_occupancy)
        return nbrs.set(idx=idx, reference_position=position, error=err)

    def check_inside(self, r: np.ndarray, *, where: str = "") -> None:
        lo = self.origin
        hi = self.origin + self.box
        bad = np.any((r < lo) | (r > hi) | ~np.isfinite(r), axis=1)
        if np.any(bad):
            i = int(np.argmax(bad))
            raise DomainError(
                f"particle {i} at ({r[i, 0]:.6g}, {r[i, 1]:.6g}) is outside the neighbour-search "
                "box "
                f"[{lo[0]:.4g}, {hi[0]:.4g}] x [{lo[1]:.4g}, {hi[1]:.4g}]{where}; "
                "enlarge the scene's domain"
            )

    @staticmethod
    def capacity(nbrs: partition.NeighborList) -> int:
        return int(nbrs.idx.shape[-1])

    # -- one list shape for a batch of layouts (jisph.ensemble) ----------------------------

    def allocate_shared(self, positions, lists=None, extra: int = 0) -> partition.NeighborList:
        """A host-allocated list whose capacities cover every layout in ``positions`` plus
        ``extra`` slots (lists: their own lists, if already allocated)."""
        rs = [np.asarray(r) for r in positions]
        dtype = jnp.asarray(positions[0]).dtype
        lists = [self.allocate(jnp.asarray(r, dtype)) for r in rs] if lists is None else lists
        occ = [nb.max_occupancy for nb in lists]
        cells = [nb.cell_list_capacity or 0 for nb in lists]
        t = int(np.argmax(occ))
        need = max(max(occ) - occ[t], max(cells) - cells[t], 0) + extra
        return self.allocate(jnp.asarray(rs[t], dtype), extra_capacity=need)

    def batch_lists(self, template: partition.NeighborList, r_batch: Array):
        """Each layout's own list, of the template's shape, built inside jit (batched)."""
        stale = template.set(reference_position=jnp.full_like(template.reference_position,
                                                               jnp.inf))
        return jax.vmap(lambda r: self._update_shifted(self.shift(r), stale))(r_batch)

    def batch_update(self, r: Array, nbrs: partition.NeighborList, axis_name: str):
        """:meth:`update` inside a ``vmap`` over ``axis_name``, with the rebuild-or-not decided
        once for the whole batch (a pmax), so every member keeps the same list shape."""
        shifted = self.shift(r)
        d2 = jnp.max(jnp.sum((shifted - nbrs.reference_position) ** 2, axis=-1))
        moved = (d2 > (0.99 * 0.5 * self.skin) ** 2).astype(jnp.int32)
        need = jax.lax.pmax(moved, axis_name) > 0
        return jax.lax.cond(need, lambda nb: self._update_shifted(shifted, nb), lambda nb: nb,
                            nbrs)


def default_skin(h: float) -> float:
    """Skin [m]: 0.5h lets particles move 0.25h between rebuilds."""
    return 0.5 * h

