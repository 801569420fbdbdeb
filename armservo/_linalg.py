"""Small dense linear algebra on the servo's per-tick path."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

FloatArray = NDArray[np.float64]


def sym_eig(A: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Eigenvalues (ascending) and eigenvectors (columns) of one symmetric matrix.

    ``np.linalg.eigh``'s answer (the same LAPACK driver, ``syevd`` on the lower triangle)
    without its per-call checks, which cost as much as the decomposition of a 6x6 or 7x7
    matrix. Falls back to ``np.linalg.eigh`` if LAPACK reports a failure.
    """
    w, v, info = lapack.dsyevd(A, lower=1)
    if info != 0:
        return np.linalg.eigh(A)
    return w, v


def spd_solve(A: FloatArray, b: FloatArray) -> FloatArray | None:
    """``A⁻¹ b`` for a symmetric positive definite A by Cholesky (LAPACK ``posv``, lower
    triangle); None if A is not numerically positive definite."""
    _, x, info = lapack.dposv(A, b, lower=1)
    return x if info == 0 else None
