"""The BLAS thread limit jisph sets on import (jisph/_threads.py)."""

import pytest
import threadpoolctl

from jisph._threads import ENV, blas_threads_wanted, limit_blas_threads


def test_blas_threads_wanted_reads_the_environment():
    assert blas_threads_wanted({}) == 1
    assert blas_threads_wanted({ENV: "3"}) == 3
    assert blas_threads_wanted({ENV: "keep"}) is None
    assert blas_threads_wanted({"OPENBLAS_NUM_THREADS": "4"}) is None  # the user's own choice
    assert blas_threads_wanted({ENV: "2", "OPENBLAS_NUM_THREADS": "4"}) == 2
    for bad in ("0", "-1", "two", ""):
        with pytest.raises(ValueError, match=ENV):
            blas_threads_wanted({ENV: bad})


def test_limit_reaches_the_lapack_that_jaxlib_calls():
    import jax.numpy as jnp
    import jax.scipy.linalg as jsl

    jsl.cholesky(jnp.eye(4)).block_until_ready()  # jaxlib's LAPACK is loaded by now
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        assert limit_blas_threads({}) == 1
        pools = threadpoolctl.threadpool_info()
        blas = [p for p in pools if p["user_api"] == "blas"]
        assert blas, pools
        assert all(p["num_threads"] == 1 for p in blas), blas
        assert any("scipy" in p["filepath"] for p in blas), blas
