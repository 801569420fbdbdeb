"""The compiled per-tick helpers against the numpy expressions they replaced, bit for bit.

Each was written to leave every command unchanged (a hash of the commands of five closed-loop
scenarios did not move); these tests hold them to that on random inputs, NaN and inf included.
"""

from __future__ import annotations

import importlib
import math
import pkgutil

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from numba.core.registry import CPUDispatcher
from numpy.typing import NDArray
from scipy.linalg import lapack

import armservo
import armservo.servo as servo_mod
from armservo._linalg import (
    DPOSV,
    cholesky_lower,
    gram,
    numpy_sum,
    smallest_eigenvector,
    spd_solve,
    symmetric_eigh,
)
from armservo._validate import all_finite
from armservo.limits import within_bounds
from armservo.qp import _gram_nullspace, interaction_cost
from armservo.traces import _pose_gap

FloatArray = NDArray[np.float64]
_floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
_finite = st.floats(-1e6, 1e6)


@settings(max_examples=200, deadline=None)
@given(hnp.arrays(np.float64, hnp.array_shapes(min_dims=1, max_dims=3, min_side=0, max_side=6),
                  elements=_floats), st.booleans())
def test_all_finite_is_numpys(a: FloatArray, fortran: bool) -> None:
    a = np.asfortranarray(a) if fortran else a
    assert all_finite(a) == bool(np.isfinite(a).all())
    if a.ndim > 1:
        assert all_finite(a.T) == bool(np.isfinite(a).all())  # any layout


@pytest.mark.parametrize("n", [0, 1, 7, 8, 9, 15, 16, 17, 64, 127, 128])
def test_numpy_sum_is_numpys_bit_for_bit(n: int) -> None:
    rng = np.random.default_rng(n)
    for _ in range(200):
        a = rng.standard_normal(n + 3) * 10.0 ** rng.integers(-8, 9, n + 3)
        assert numpy_sum(a, n) == a[:n].sum()


def test_numpy_sum_beyond_a_block_is_the_sum() -> None:
    a = np.random.default_rng(0).random(1000)
    assert numpy_sum(a, 1000) == pytest.approx(a.sum(), rel=1e-14)


@settings(max_examples=200, deadline=None)
@given(hnp.arrays(np.float64, 7, elements=_floats), hnp.arrays(np.float64, 7, elements=_finite),
       hnp.arrays(np.float64, 7, elements=_finite))
def test_within_bounds_is_numpys(x: FloatArray, a: FloatArray, b: FloatArray) -> None:
    lb, ub = np.minimum(a, b), np.maximum(a, b)
    assert within_bounds(x, lb, ub) == bool((x >= lb).all() and (x <= ub).all())


def test_within_bounds_of_another_shape_is_false() -> None:
    assert not within_bounds(np.zeros(3), np.zeros(4), np.ones(4))
    assert not within_bounds(np.zeros(4), np.zeros(4), np.ones(3))


_camera_box = (320.0, 240.0, 1280.0, 960.0, 600.0, 610.0, 321.5, 239.5)


@settings(max_examples=200, deadline=None)
@given(hnp.arrays(np.float64, (5, 2), elements=st.one_of(_floats, st.floats(-2e3, 2e3))))
def test_pixel_cleaning_is_the_numpy_formula(p: FloatArray) -> None:
    """Rows more than twice the image size from its middle, or not finite, become NaN; the
    others are normalised ``(p - c) / f``."""
    mx, my, rx, ry, fx, fy, cx, cy = _camera_box
    xy = np.empty((5, 2))
    n = servo_mod._clean(p, *_camera_box, xy)
    ok = np.abs(p - [mx, my]) <= [rx, ry]
    good = ok[:, 0] & ok[:, 1]
    want = (p - [cx, cy]) / [fx, fy]
    want[~good] = np.nan
    assert n == int(np.count_nonzero(good))
    np.testing.assert_array_equal(xy, want)


@settings(max_examples=200, deadline=None)
@given(hnp.arrays(np.float64, (6, 2), elements=st.one_of(_floats, _finite)),
       hnp.arrays(np.float64, (6, 2), elements=_finite), st.integers(0, 2**32 - 1))
def test_image_outputs_are_the_numpy_formulas(residual: FloatArray, features: FloatArray,
                                              seed: int) -> None:
    fx, fy, cx, cy = _camera_box[4:]
    out, twist = np.empty((6, 2)), np.empty(6)
    rng = np.random.default_rng(seed)
    Jc, qdot = rng.normal(size=(6, 7)), rng.normal(size=7)
    err = servo_mod._image_outputs(residual, features, fx, fy, cx, cy, out, Jc, qdot, twist)
    np.testing.assert_allclose(twist, Jc @ qdot, rtol=1e-14, atol=1e-14)
    with np.errstate(over="ignore", invalid="ignore"):  # (inf and huge rows: not finite)
        r = residual * [fx, fy]
        sq = r[:, 0] * r[:, 0] + r[:, 1] * r[:, 1]
    sq = sq[np.isfinite(sq)]
    want = math.sqrt(float(sq.sum()) / sq.size) if sq.size else math.nan
    assert err == want or (math.isnan(err) and math.isnan(want))
    np.testing.assert_array_equal(out, features * [fx, fy] + [cx, cy])


def test_image_outputs_of_a_law_with_wrong_shapes_raise() -> None:
    out, Jc, qdot, twist = np.empty((4, 2)), np.zeros((6, 6)), np.zeros(6), np.empty(6)
    with pytest.raises(ValueError, match=r"\(k, 2\)"):
        servo_mod._image_outputs(np.zeros((3, 2)), np.zeros((4, 2)), *_camera_box[4:], out, Jc,
                                 qdot, twist)
    with pytest.raises(ValueError, match=r"\(k, 2\)"):
        servo_mod._image_outputs(np.zeros((4, 2)), np.zeros((5, 2)), *_camera_box[4:], out, Jc,
                                 qdot, twist)


@pytest.mark.parametrize("capped", [False, True])
def test_cost_and_minimiser_is_the_cost_its_solve_and_the_speed_scale(capped: bool) -> None:
    """One call for interaction_cost, -H⁻¹g and the camera speed caps: the same bits as the
    separate calls, the minimiser and g slowed by the scale of the twist it asks for."""
    rng = np.random.default_rng(3)
    L, Jc, e = rng.normal(size=(10, 6)), rng.normal(size=(6, 7)), rng.normal(size=10)
    q_home, q = rng.normal(size=7), rng.normal(size=7)
    H0, g0 = interaction_cost(L, Jc, e, 1.5, 1e-6, 1.0, 0.7, q_home, q)
    free0 = spd_solve(H0, -g0)
    assert free0 is not None
    twist = Jc @ free0
    v, w = np.linalg.norm(twist[:3]), np.linalg.norm(twist[3:])
    for caps, want in [((0.5 * v, math.inf), 0.5), ((math.inf, 0.25 * w), 0.25),
                       ((0.5 * v, 0.25 * w), 0.25), ((2 * v, 2 * w), 1.0)]:
        H, g, free = np.empty((7, 7)), np.empty(7), np.empty(7)
        solved, scale = servo_mod._cost_and_minimiser(L, Jc, e, 1.5, 1e-6, 1.0, 0.7, q_home, q,
                                                      capped, *caps, DPOSV, H, g, free)
        assert solved
        np.testing.assert_array_equal(H, H0)
        if not capped or want == 1.0:
            assert scale == 1.0
            np.testing.assert_array_equal(g, g0)
            np.testing.assert_array_equal(free, free0)
        else:
            assert scale == pytest.approx(want)
            np.testing.assert_array_equal(g, scale * g0)
            np.testing.assert_array_equal(free, scale * free0)
    # not positive definite (no task, no damping): no minimiser (the QP's backend decides)
    H, g, free = np.empty((7, 7)), np.empty(7), np.empty(7)
    solved, scale = servo_mod._cost_and_minimiser(0 * L, Jc, e, 1.5, 0.0, 0.0, 0.7, q_home, q,
                                                  capped, 1.0, 1.0, DPOSV, H, g, free)
    assert not solved and scale == 1.0


@settings(max_examples=300, deadline=None)
@given(st.integers(1, 9), st.integers(1, 30), st.integers(0, 2**32 - 1),
       st.sampled_from([0.0, 1e-12, 1e-6, 1.0]), st.sampled_from(["spd", "skew", "nan", "neg"]))
def test_spd_solve_is_scipys_dposv_bit_for_bit(n: int, m: int, seed: int, ridge: float,
                                               kind: str) -> None:
    """The compiled Cholesky solve hands LAPACK what scipy.linalg.lapack.dposv does: the same
    bits, and the same verdict on matrices that are not positive definite (or not even
    symmetric: dposv reads the lower triangle)."""
    rng = np.random.default_rng(seed)
    J = rng.normal(size=(m, n))
    A = J.T @ J + ridge * np.eye(n)
    if kind == "skew":
        A[0, -1] += 1e-3
    elif kind == "nan":
        A[rng.integers(n), rng.integers(n)] = np.nan
    elif kind == "neg":
        A[-1, -1] = -1.0
    b = rng.normal(size=n)
    _, want, info = lapack.dposv(A, b, lower=1)
    x = spd_solve(A, b)
    assert (x is None) == (info != 0)
    if x is not None:
        np.testing.assert_array_equal(x, want)


def test_pose_gap_known_answers() -> None:
    """Distance plus depth times the rotation angle between two camera poses."""
    a = pin.SE3.Identity()
    b = pin.SE3(pin.exp3(np.array([0.0, 0.3, 0.0])), np.array([0.03, 0.0, 0.04]))
    for p, q in [(a, b), (b, a), (b, b)]:
        gap = _pose_gap(np.array(p.rotation), np.array(p.translation), np.array(q.rotation),
                        np.array(q.translation), 0.5)
        want = 0.0 if p is q else 0.05 + 0.5 * 0.3
        assert gap == pytest.approx(want, abs=1e-7)


def _symmetric(n: int, m: int, seed: int, kind: str) -> FloatArray:
    """A symmetric (n, n) test matrix: a Gram matrix of m rows, one with a weak direction, an
    indefinite one or a diagonal one."""
    rng = np.random.default_rng(seed)
    if kind == "diagonal":
        return np.diag(rng.normal(size=n))
    if kind == "indefinite":
        a = rng.normal(size=(n, n))
        return a + a.T
    J = rng.normal(size=(m, n)) * 10.0 ** rng.uniform(-3, 3)
    if kind == "weak" and n > 1:
        u = rng.normal(size=n)
        u /= np.linalg.norm(u)
        J = J - (1.0 - 10.0 ** rng.uniform(-9, -1)) * np.outer(J @ u, u)
    return J.T @ J


_kinds = st.sampled_from(["gram", "weak", "diagonal", "indefinite"])


@settings(max_examples=400, deadline=None)
@given(st.integers(0, 8), st.integers(1, 40), st.integers(0, 2**32 - 1), _kinds)
def test_symmetric_eigh_is_an_eigendecomposition(n: int, m: int, seed: int, kind: str) -> None:
    """The loops' eigh: numpy's eigenvalues, ascending, with orthonormal eigenvectors, to
    round-off of the largest."""
    A = _symmetric(n, m, seed, kind)
    w, V = symmetric_eigh(A)
    assert w.shape == (n,) and V.shape == (n, n)
    if n == 0:
        return
    scale = max(float(np.abs(A).max()), 1e-300)
    np.testing.assert_allclose(w, np.linalg.eigvalsh(A), rtol=0, atol=1e-13 * n * scale)
    assert np.all(np.diff(w) >= 0)
    assert np.abs(A @ V - V * w).max() <= 1e-13 * n * scale
    np.testing.assert_allclose(V.T @ V, np.eye(n), rtol=0, atol=1e-13 * n)


@settings(max_examples=400, deadline=None)
@given(st.integers(1, 8), st.integers(1, 40), st.integers(0, 2**32 - 1),
       st.sampled_from(["gram", "weak", "diagonal"]))
def test_smallest_eigenvector_is_that_of_the_smallest_eigenvalue(n: int, m: int, seed: int,
                                                                 kind: str) -> None:
    """Inverse iteration (with a gap) or the full eigh (without): a unit vector whose Rayleigh
    quotient is the smallest eigenvalue, an eigenvector to round-off."""
    G = _symmetric(n, m, seed, kind)
    if kind == "diagonal":
        G = np.abs(G)  # (positive semi-definite, as the phase law's LᵀL)
    v = smallest_eigenvector(G)
    lam = np.linalg.eigvalsh(G)
    scale = max(float(lam[-1]), 1e-300)
    assert abs(float(v @ v) - 1.0) <= 1e-14 * n
    assert abs(float(v @ G @ v) - lam[0]) <= 1e-12 * scale
    rho = float(v @ G @ v)
    assert np.abs(G @ v - rho * v).max() <= 1e-11 * scale


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 130), st.integers(1, 7), st.integers(0, 2**32 - 1), st.booleans())
def test_gram_is_the_row_by_row_sum_bit_for_bit(m: int, n: int, seed: int, same: bool) -> None:
    """``AᵀB`` summed in row order, its upper triangle mirrored, and ``Aᵀe``: what the loops
    that added row after row into the matrix gave (their sums in numpy's row-by-row form)."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((m, n)) * 10.0 ** rng.integers(-6, 7, (m, n))
    B = A if same else rng.standard_normal((m, n))
    e = rng.standard_normal(m)
    AtB, Ate = np.zeros((n, n)), np.zeros(n)
    for r in range(m):
        AtB += np.outer(A[r], B[r])
        Ate += A[r] * e[r]
    upper = np.triu(AtB)
    G, b = gram(A, B, e)
    np.testing.assert_array_equal(G, upper + np.triu(upper, 1).T)
    np.testing.assert_array_equal(b, Ate)


@settings(max_examples=300, deadline=None)
@given(st.integers(1, 8), st.integers(1, 40), st.integers(0, 2**32 - 1), _kinds,
       st.sampled_from([0.0, 1e-12, -1e-12, 1e-3]))
def test_cholesky_lower_factors_or_says_not_positive_definite(n: int, m: int, seed: int,
                                                              kind: str, shift: float) -> None:
    """A factor of ``G + shift I`` (a shift relative to G's trace) to round-off, and False
    where it is not positive definite (a margin apart: both round)."""
    G = _symmetric(n, m, seed, kind)
    shifted = G + shift * np.trace(np.abs(G)) * np.eye(n)
    C = np.zeros((n, n))
    ok = cholesky_lower(G, shift * float(np.trace(np.abs(G))), C)
    lam = np.linalg.eigvalsh(shifted)
    scale = max(float(np.abs(lam).max()), 1e-300)
    if lam[0] > 1e-10 * scale:
        assert ok
    if lam[0] < -1e-10 * scale:
        assert not ok
    if ok:
        L = np.tril(C)
        assert np.all(np.diag(L) > 0)
        np.testing.assert_allclose(L @ L.T, shifted, rtol=0, atol=1e-12 * n * scale)


def test_cholesky_lower_refuses_nan() -> None:
    G = np.eye(3)
    G[2, 1] = G[1, 2] = np.nan
    assert not cholesky_lower(G, 0.0, np.empty((3, 3)))


@settings(max_examples=300, deadline=None)
@given(st.integers(1, 7), st.integers(0, 2**32 - 1), st.floats(-15.0, 0.0),
       st.integers(0, 3), st.booleans())
def test_the_null_space_skips_its_eigh_only_where_eigh_finds_none(
        n: int, seed: int, log_weakest: float, weak: int, scaled: bool) -> None:
    """The Cholesky test that skips the eigh at full rank decides as the eigh does: the
    null space (the eigenvectors with σ² <= 1e-12 σ²_max) of JᵀJ with ``weak`` eigenvalues
    10^log_weakest times the largest, the threshold crossed; NaN and zero matrices too."""
    rng = np.random.default_rng(seed)
    Q = np.linalg.qr(rng.standard_normal((n, n)))[0]
    lam = 10.0 ** rng.uniform(-2, 0, n)
    lam[-1] = 1.0
    lam[:min(weak, n - 1)] = 10.0 ** log_weakest
    JtJ = (Q * lam) @ Q.T * (1e-30 if scaled else 1.0)
    JtJ = 0.5 * (JtJ + JtJ.T)
    w, V = symmetric_eigh(JtJ)
    expect = int(np.sum(w <= 1e-12 * max(w[-1], 1e-24)))
    N = _gram_nullspace(JtJ)
    assert N.shape == (expect, n)
    np.testing.assert_array_equal(N, np.ascontiguousarray(V[:, :expect].T))
    for bad in (np.full((n, n), np.nan), np.zeros((n, n))):
        assert _gram_nullspace(bad).shape[1] == n


def test_eigen_kernels_of_a_non_finite_matrix_give_nan_not_an_exception() -> None:
    """(numba's LAPACK eigh raises on NaN inside a kernel; these give NaN, which the QP's
    finite check turns into a failed solve and a decelerating command)"""
    G = np.eye(6)
    G[2, 3] = G[3, 2] = np.nan
    assert not np.all(np.isfinite(smallest_eigenvector(G)))
    assert not np.all(np.isfinite(symmetric_eigh(G)[0]))


def _package_kernels() -> dict[str, CPUDispatcher]:
    """Every compiled kernel defined in the package, by qualified name."""
    kernels = {}
    for info in pkgutil.walk_packages(armservo.__path__, "armservo."):
        if info.name == "armservo.__main__":
            continue
        for name, obj in vars(importlib.import_module(info.name)).items():
            if isinstance(obj, CPUDispatcher) and obj.__module__ == info.name:
                kernels[f"{info.name}.{name}"] = obj
    return kernels


def test_every_kernel_caches_and_takes_numpys_error_model() -> None:
    """numpy's error model: a float division by zero gives inf or NaN, as IEEE 754 has it, and
    the callers judge what is not finite (every command passes a finite check). Python's model
    tests each divisor to raise ZeroDivisionError: a branch in every inner loop, which also
    keeps loops from being vectorised (with it, a folded 64-marker approach tick took 3-5%
    longer; the commands are the same bits either way)."""
    kernels = _package_kernels()
    assert len(kernels) >= 40  # (the walk found them)
    for name, kernel in kernels.items():
        assert kernel.targetoptions.get("error_model") == "numpy", name
        cache = kernel._cache  # type: ignore[attr-defined]
        assert type(cache).__name__ == "FunctionCache", f"{name}: cache=True"
