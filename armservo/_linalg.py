"""Small dense linear algebra on the servo's per-tick path."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

FloatArray = NDArray[np.float64]


def spd_solve(A: FloatArray, b: FloatArray) -> FloatArray | None:
    """``A⁻¹ b`` for a symmetric positive definite A by Cholesky (LAPACK ``posv``, lower
    triangle); None if A is not numerically positive definite."""
    _, x, info = lapack.dposv(A, b, lower=1)
    return x if info == 0 else None
