"""jax/jaxlib 0.10.2 miscompile a jitted vmapped matvec + reduction on CPU (jax-ml/jax#39103).

This is exactly the shape of an L-matrix gradient, so the pin to 0.10.1 is guarded here.
"""

import jax
import jax.numpy as jnp
import pytest


@pytest.mark.parametrize("dtype,n", [(jnp.float64, 16385), (jnp.float32, 32769)])
def test_vmapped_matvec_reduction_jit_matches_eager(dtype, n):
    x = jnp.stack((jnp.arange(n, dtype=dtype), jnp.zeros(n, dtype), jnp.zeros(n, dtype)), axis=1)

    def f(r):
        return jnp.sum((jnp.eye(3, dtype=dtype) @ r) ** 2)

    g = jax.vmap(f)
    assert float(g(x)[-1]) == float(jax.jit(g)(x)[-1])


def test_pinned_version():
    assert jax.__version__ == "0.10.1"
