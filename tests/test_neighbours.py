"""The neighbour rebuild by row blocks is jax-md's rebuild, slot for slot."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jisph.neighbours import NeighbourSearch

DX = 0.01


def _search(blocks: int) -> NeighbourSearch:
    return NeighbourSearch(cutoff=2.8 * DX, skin=0.7 * DX, lower=(-0.05, -0.05),
                           upper=(0.45, 0.25), rebuild_blocks=blocks)


@pytest.fixture(scope="module")
def layouts():
    rng = np.random.default_rng(3)
    xs, ys = np.meshgrid(np.arange(37) * DX, np.arange(19) * DX)  # 703 rows: no whole blocks
    r0 = np.stack([xs.ravel(), ys.ravel()], 1) + rng.uniform(-0.3, 0.3, (xs.size, 2)) * DX
    moved = r0 + rng.uniform(-0.6, 0.6, r0.shape) * DX  # past skin/2: a rebuild
    crowded = moved.copy()
    crowded[:30] = crowded[0] + rng.uniform(-0.1, 0.1, (30, 2)) * DX  # overflows the list
    return r0, moved, crowded


@pytest.mark.parametrize("blocks", [3, 8])
def test_blocked_rebuild_equals_jax_md(layouts, blocks):
    r0, moved, crowded = layouts
    ref, mine = _search(1), _search(blocks)
    nb = ref.allocate(jnp.asarray(r0))
    for r in (moved, crowded):
        a = jax.jit(mine.update)(jnp.asarray(r), nb)
        b = jax.jit(ref.update)(jnp.asarray(r), nb)
        np.testing.assert_array_equal(np.asarray(a.idx), np.asarray(b.idx))
        np.testing.assert_array_equal(np.asarray(a.reference_position),
                                      np.asarray(b.reference_position))
        assert int(a.error.code) == int(b.error.code)
    assert int(b.error.code) != 0  # the crowded layout did overflow
    assert not np.array_equal(np.asarray(a.idx), np.asarray(nb.idx))  # it did rebuild


def test_no_rebuild_below_half_the_skin(layouts):
    r0, _, _ = layouts
    s = _search(8)
    nb = s.allocate(jnp.asarray(r0))
    out = jax.jit(s.update)(jnp.asarray(r0 + 0.3 * s.skin), nb)  # 0.42 skin < skin/2
    np.testing.assert_array_equal(np.asarray(out.idx), np.asarray(nb.idx))
    np.testing.assert_array_equal(np.asarray(out.reference_position),
                                  np.asarray(nb.reference_position))


@pytest.mark.parametrize("bad", [0, -1, 2.0])
def test_rebuild_blocks_validated(bad):
    with pytest.raises(ValueError, match="rebuild_blocks"):
        _search(bad)


def test_simulation_blocks_the_rebuild_of_large_scenes_only():
    import jisph
    from jisph.driver import BLOCKED_REBUILD_MIN_PARTICLES
    from jisph.scenes import hydrostatic

    m = jisph.MODEL1
    small = hydrostatic.build(h_over_dx=m.h_over_dx, dx=0.01, width=0.3, depth=0.1)
    large = hydrostatic.build(h_over_dx=m.h_over_dx, dx=0.005, width=1.0, depth=0.1)
    assert small.n < BLOCKED_REBUILD_MIN_PARTICLES <= large.n
    assert jisph.Simulation(small, m).search.rebuild_blocks == 1
    assert jisph.Simulation(large, m).search.rebuild_blocks == 8
    assert jisph.Simulation(small, m, rebuild_blocks=4).search.rebuild_blocks == 4
