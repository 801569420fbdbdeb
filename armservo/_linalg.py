"""Small dense linear algebra on the servo's per-tick path."""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

FloatArray = NDArray[np.float64]


def spd_solve(A: FloatArray, b: FloatArray) -> FloatArray | None:
    """``A⁻¹ b`` for a symmetric positive definite A by Cholesky (LAPACK ``posv``, lower
    triangle); None if A is not numerically positive definite."""
    _, x, info = lapack.dposv(A, b, lower=1)
    return x if info == 0 else None


@numba.njit(cache=True)
def numpy_sum(a: FloatArray, n: int) -> float:
    """``a[:n].sum()`` of a 1-D float array, compiled, in numpy's order for n <= 128 (eight
    partial sums, then pairs of them): bit for bit what ``np.sum`` gives there, so that a
    figure moved into a kernel stays the one numpy computed. Longer arrays are summed in blocks
    of 128 added in turn, where numpy pairs them (the last bits may differ)."""
    total = 0.0
    for lo in range(0, n, 128):
        m = min(n - lo, 128)
        if m < 8:
            res = 0.0
            for i in range(lo, lo + m):
                res += a[i]
        else:
            r = np.empty(8)
            for j in range(8):
                r[j] = a[lo + j]
            i = 8
            while i < m - m % 8:
                for j in range(8):
                    r[j] += a[lo + i + j]
                i += 8
            res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
            while i < m:
                res += a[lo + i]
                i += 1
        total += res
    return total
