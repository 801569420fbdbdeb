"""Small dense linear algebra on the servo's per-tick path."""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import get_cython_function_address, intrinsic
from numpy.typing import NDArray

from armservo._validate import all_finite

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


@numba.njit(cache=True, error_model="numpy")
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


@numba.njit(cache=True, error_model="numpy")
def gram(A: FloatArray, B: FloatArray, e: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``AᵀB`` (n, n) for a symmetric product (``AᵀA``, or ``J_cᵀ(G J_c)`` with G symmetric:
    the upper triangle summed, mirrored) and ``Aᵀe`` (n,), of A, B (m, n) and e (m,), compiled.
    Each entry is one dot product over the rows, summed in row order: its running sum stays
    in a register (accumulating row after row into the matrix took 1.7x as long with the
    phase law's 126 x 6 L)."""
    m, n = A.shape
    AtB, Ate = np.empty((n, n)), np.empty(n)
    for a in range(n):
        acc = 0.0
        for r in range(m):
            acc += A[r, a] * e[r]
        Ate[a] = acc
        for b in range(a, n):
            acc = 0.0
            for r in range(m):
                acc += A[r, a] * B[r, b]
            AtB[a, b] = AtB[b, a] = acc
    return AtB, Ate


@numba.njit(cache=True, error_model="numpy")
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


@numba.njit(cache=True, error_model="numpy")
def cholesky_lower(G: FloatArray, shift: float, C: FloatArray) -> bool:
    """The lower Cholesky factor of ``G + shift I`` (G (n, n) symmetric, its lower triangle
    read) into C's lower triangle, compiled; False (C then partial) if a pivot is not > 0:
    ``G + shift I`` is not numerically positive definite, or holds a NaN."""
    n = G.shape[0]
    for i in range(n):
        for j in range(i + 1):
            acc = G[i, j] + (shift if i == j else 0.0)
            for k in range(j):
                acc -= C[i, k] * C[j, k]
            if i == j:
                if not acc > 0.0:
                    return False
                C[i, i] = math.sqrt(acc)
            else:
                C[i, j] = acc / C[j, j]
    return True


@numba.njit(cache=True, error_model="numpy")
def smallest_eigenvector(G: FloatArray) -> FloatArray:
    """A unit eigenvector (n,) of the symmetric positive semi-definite G (n, n) for its smallest
    eigenvalue, compiled.

    Inverse iteration, ``v ← (G + σI)⁻¹ v`` by one Cholesky factorisation (σ = 1e-12 tr G keeps
    it positive definite), which converges by the ratio of the two smallest eigenvalues per step:
    the phase law's G has one weak direction (a ratio ~1e-4 at the goal), so a few steps, a
    third of the time of LAPACK's eigh. Accepted once the residual ``‖Gv - ρv‖`` (ρ = vᵀGv)
    is below 1e-13 tr G (the vector is then within that over the eigenvalue gap of eigh's:
    1.1e-8 at worst over 918 of the phase law's closed-loop ticks) and ρ is no larger than G's
    smallest diagonal entry (an upper bound of
    the smallest eigenvalue: a start orthogonal to the sought vector would converge to
    another); otherwise, or if G is not finite, the eigenvector of :func:`symmetric_eigh`."""
    n = G.shape[0]
    trace, dmin = 0.0, np.inf
    for i in range(n):
        trace += G[i, i]
        dmin = min(dmin, G[i, i])
    if n > 1 and np.isfinite(trace) and trace > 0:
        C = np.empty((n, n))  # lower Cholesky factor of G + σI
        if cholesky_lower(G, 1e-12 * trace, C):
            v = np.empty(n)
            for i in range(n):  # (a fixed start: the same answer for the same G)
                v[i] = 1.0 + 0.1 * i
            Gv = np.empty(n)
            for _ in range(60):
                for i in range(n):  # C y = v, then Cᵀ v = y
                    acc = v[i]
                    for k in range(i):
                        acc -= C[i, k] * v[k]
                    v[i] = acc / C[i, i]
                for i in range(n - 1, -1, -1):
                    acc = v[i]
                    for k in range(i + 1, n):
                        acc -= C[k, i] * v[k]
                    v[i] = acc / C[i, i]
                norm = 0.0
                for i in range(n):
                    norm += v[i] * v[i]
                norm = math.sqrt(norm)
                if not norm > 0.0 or not np.isfinite(norm):
                    break
                v /= norm
                rho = 0.0
                for i in range(n):
                    acc = 0.0
                    for k in range(n):
                        acc += G[i, k] * v[k]
                    Gv[i] = acc
                    rho += acc * v[i]
                res = 0.0
                for i in range(n):
                    res += (Gv[i] - rho * v[i]) ** 2
                if math.sqrt(res) <= 1e-13 * trace:
                    if rho <= dmin + 1e-13 * trace:
                        return v
                    break
    return np.ascontiguousarray(symmetric_eigh(G)[1][:, 0])


@numba.njit(cache=True, error_model="numpy")
def symmetric_eigh(A: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``np.linalg.eigh`` of a small symmetric A (n, n): eigenvalues ascending (n,) and unit
    eigenvectors in the columns of V (n, n), compiled.

    Householder reduction to tridiagonal form, then the implicit QL iteration with Wilkinson
    shifts (the EISPACK ``tred2`` / ``tql2`` pair, as in JAMA), here in plain loops: LAPACK's
    ``syevd`` spent most of its time on calls and workspace at n = 6-7. Each eigenvalue is
    found within 60 iterations (2-3 are usual); failing that, LAPACK's answer. A matrix with a
    NaN or inf gives NaN throughout (LAPACK's would raise inside the kernel)."""
    n = A.shape[0]
    V = A.copy()
    d, e = np.empty(n), np.zeros(n)
    if n == 0:
        return d, V
    if not all_finite(A):
        d[:] = np.nan
        V[:] = np.nan
        return d, V
    # Householder reduction to tridiagonal form, transformations accumulated in V
    for j in range(n):
        d[j] = V[n - 1, j]
    for i in range(n - 1, 0, -1):
        scale, h = 0.0, 0.0
        for k in range(i):
            scale += abs(d[k])
        if scale == 0.0:
            e[i] = d[i - 1]
            for j in range(i):
                d[j] = V[i - 1, j]
                V[i, j] = 0.0
                V[j, i] = 0.0
        else:
            for k in range(i):
                d[k] /= scale
                h += d[k] * d[k]
            f = d[i - 1]
            g = math.sqrt(h)
            if f > 0:
                g = -g
            e[i] = scale * g
            h -= f * g
            d[i - 1] = f - g
            for j in range(i):
                e[j] = 0.0
            for j in range(i):
                f = d[j]
                V[j, i] = f
                g = e[j] + V[j, j] * f
                for k in range(j + 1, i):
                    g += V[k, j] * d[k]
                    e[k] += V[k, j] * f
                e[j] = g
            f = 0.0
            for j in range(i):
                e[j] /= h
                f += e[j] * d[j]
            hh = f / (h + h)
            for j in range(i):
                e[j] -= hh * d[j]
            for j in range(i):
                f, g = d[j], e[j]
                for k in range(j, i):
                    V[k, j] -= f * e[k] + g * d[k]
                d[j] = V[i - 1, j]
                V[i, j] = 0.0
        d[i] = h
    for i in range(n - 1):
        V[n - 1, i] = V[i, i]
        V[i, i] = 1.0
        h = d[i + 1]
        if h != 0.0:
            for k in range(i + 1):
                d[k] = V[k, i + 1] / h
            for j in range(i + 1):
                g = 0.0
                for k in range(i + 1):
                    g += V[k, i + 1] * V[k, j]
                for k in range(i + 1):
                    V[k, j] -= g * d[k]
        for k in range(i + 1):
            V[k, i + 1] = 0.0
    for j in range(n):
        d[j] = V[n - 1, j]
        V[n - 1, j] = 0.0
    V[n - 1, n - 1] = 1.0
    e[0] = 0.0
    # implicit QL with shifts on the tridiagonal (d, e)
    for i in range(1, n):
        e[i - 1] = e[i]
    e[n - 1] = 0.0
    f, tst1, eps = 0.0, 0.0, 2.0 ** -52
    for lo in range(n):
        tst1 = max(tst1, abs(d[lo]) + abs(e[lo]))
        m = lo
        while m < n - 1 and abs(e[m]) > eps * tst1:
            m += 1
        if m > lo:
            for _ in range(60):
                g = d[lo]
                p = (d[lo + 1] - g) / (2.0 * e[lo])
                r = math.hypot(p, 1.0)
                if p < 0:
                    r = -r
                d[lo] = e[lo] / (p + r)
                d[lo + 1] = e[lo] * (p + r)
                dl1 = d[lo + 1]
                h = g - d[lo]
                for i in range(lo + 2, n):
                    d[i] -= h
                f += h
                p = d[m]
                c = c2 = c3 = 1.0
                el1 = e[lo + 1]
                s = s2 = 0.0
                for i in range(m - 1, lo - 1, -1):
                    c3, c2, s2 = c2, c, s
                    g = c * e[i]
                    h = c * p
                    r = math.hypot(p, e[i])
                    e[i + 1] = s * r
                    s = e[i] / r
                    c = p / r
                    p = c * d[i] - s * g
                    d[i + 1] = h + s * (c * g + s * d[i])
                    for k in range(n):
                        h = V[k, i + 1]
                        V[k, i + 1] = s * V[k, i] + c * h
                        V[k, i] = c * V[k, i] - s * h
                p = -s * s2 * c3 * el1 * e[lo] / dl1
                e[lo] = s * p
                d[lo] = c * p
                if abs(e[lo]) <= eps * tst1:
                    break
            else:  # (no convergence: never seen)
                w, W = np.linalg.eigh(A)
                return w, np.ascontiguousarray(W)
        d[lo] += f
        e[lo] = 0.0
    order = np.argsort(d)
    return d[order], np.ascontiguousarray(V[:, order])
