"""The generator's frame loop runs NumPy's BLAS in one thread (its idle OpenBLAS worker spins otherwise)."""
from __future__ import annotations

import numpy as np
from threadpoolctl import threadpool_info

from simgen.dataset import one_blas_thread


def blas_threads() -> list[int]:
    return [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]


def test_one_blas_thread_inside_restored_after():
    np.ones((64, 64)) @ np.ones((64, 64))  # BLAS loaded
    before = blas_threads()
    assert before  # NumPy's OpenBLAS is found
    with one_blas_thread():
        assert blas_threads() == [1] * len(before)
        a = np.arange(12.0).reshape(3, 4)
        np.testing.assert_array_equal(a @ a.T, [[14, 38, 62], [38, 126, 214], [62, 214, 366]])  # by hand
    assert blas_threads() == before
