"""Small dense linear algebra on the servo's per-tick path."""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import get_cython_function_address, intrinsic
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: The address of LAPACK's ``dposv`` in SciPy's LAPACK, the one ``scipy.linalg.lapack.dposv``
#: calls. Compiled code takes it as an argument: a function pointer held in a global would
#: keep numba from caching every kernel that calls it.
DPOSV = get_cython_function_address("scipy.linalg.cython_lapack", "dposv")


@intrinsic
def _call_with_8_pointers(typingctx: Any, address: Any, p0: Any, p1: Any, p2: Any, p3: Any,
                          p4: Any, p5: Any, p6: Any, p7: Any) -> Any:
    """Call the C function at ``address`` (an integer) with eight pointer arguments (integers:
    ``array.ctypes.data``), returning nothing: LAPACK's Fortran calling convention."""
    sig = types.void(types.uintp, *([types.uintp] * 8))

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        i8p = ir.IntType(8).as_pointer()
        fn = builder.inttoptr(args[0], ir.FunctionType(ir.VoidType(), [i8p] * 8).as_pointer())
        builder.call(fn, [builder.inttoptr(a, i8p) for a in args[1:]])
        return context.get_dummy_value()

    return sig, codegen


@numba.njit(cache=True)
def posv(A: FloatArray, b: FloatArray, x: FloatArray, dposv: int) -> bool:
    """``x = A⁻¹ b`` for a symmetric positive definite A (n, n) by LAPACK's ``dposv`` (Cholesky,
    lower triangle; ``dposv``: :data:`DPOSV`), compiled: what ``scipy.linalg.lapack.dposv(A, b,
    lower=1)`` computes, bit for bit (it hands LAPACK the same Fortran-ordered copy). False
    (``x`` then meaningless) if A is not numerically positive definite."""
    n = A.shape[0]
    a = np.empty((n, n))
    for i in range(n):  # (C-ordered Aᵀ: A's own column-major layout)
        for j in range(n):
            a[j, i] = A[i, j]
    x[:] = b
    ints = np.array([n, 1, 0], dtype=np.int32)  # n = lda = ldb, nrhs, info
    uplo = np.array([76], dtype=np.uint8)  # "L"
    at = ints.ctypes.data
    _call_with_8_pointers(dposv, uplo.ctypes.data, at, at + 4,  # type: ignore[call-arg]
                          a.ctypes.data, at, x.ctypes.data, at, at + 8)
    return ints[2] == 0


def spd_solve(A: FloatArray, b: FloatArray) -> FloatArray | None:
    """``A⁻¹ b`` for a symmetric positive definite float A (n, n) by Cholesky (:func:`posv`);
    None if A is not numerically positive definite."""
    x = np.empty(b.shape[0])
    return x if posv(A, b, x, DPOSV) else None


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
