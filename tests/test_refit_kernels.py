"""The compiled kernels of the refits (ω search, trajectory fits, compensation, sample depths)
against independent references: the generalised eigenproblem they solve in closed form, and the
numpy expressions they replaced (to round-off, or bit for bit where they promise it)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from numpy.typing import NDArray

import armservo.fits as fits
import armservo.traces as traces

FloatArray = NDArray[np.float64]


def _samples(rng: np.random.Generator, k: int, n: int, seen: float = 0.8
             ) -> tuple[FloatArray, NDArray[np.bool_], FloatArray, FloatArray]:
    """k noisy perspective ellipses (k, n, 2) [normalised], missing rows 0, their mask, and the
    cosines and sines of the n phases."""
    phase = np.sort(rng.uniform(0.0, 2.0 * np.pi, n))
    c, s = np.cos(phase), np.sin(phase)
    H = rng.normal(size=(k, 3, 3)) * [[0.1], [0.1], [0.02]] + np.array(
        [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    p = H @ np.stack([c, s, np.ones(n)])  # (k, 3, n)
    arr = np.moveaxis(p[:, :2] / p[:, 2:], 1, 2) + rng.normal(0.0, 1e-3, (k, n, 2))
    mask = rng.random((k, n)) < seen
    arr[~mask] = 0.0
    return arr, mask, c, s


def _hartley(xy: FloatArray, mask: NDArray[np.bool_], mean: FloatArray
             ) -> tuple[FloatArray, FloatArray]:
    """Hartley-normalised samples ``x̂ = σ (x - mean)`` (mean distance √2; missing rows 0) and
    the scales σ (k,), 1 where the samples all coincide: the numpy reference."""
    d = np.where(mask[..., None], xy - mean[:, None, :], 0.0)
    mean_dist = np.sum(np.hypot(d[..., 0], d[..., 1]), axis=1) / np.maximum(mask.sum(axis=1), 1)
    sigma = np.where(mean_dist > 1e-300, math.sqrt(2.0) / np.maximum(mean_dist, 1e-300), 1.0)
    return d * sigma[:, None, None], sigma


def _moments_numpy(arr: FloatArray, mask: NDArray[np.bool_], c: FloatArray, s: FloatArray
                   ) -> tuple[FloatArray, NDArray[np.int64], FloatArray, FloatArray, FloatArray]:
    """Mean, count, spread, Hartley scale and moments (k, 4, 6), the numpy way."""
    mean, cnt = fits._masked_mean(arr, mask)
    d = np.where(mask[..., None], arr - mean[:, None, :], 0.0)
    spread = fits._spread_centred(d, cnt)
    xh, sigma = _hartley(arr, mask, mean)
    w = mask.astype(float)
    F = np.stack([w, xh[..., 0], xh[..., 1], xh[..., 0] ** 2 + xh[..., 1] ** 2], axis=1)
    mono = np.stack([np.ones_like(c), c, s, c * c, c * s, s * s], axis=1)  # (n, 6)
    return mean, cnt, spread, sigma, F @ mono


def _moments_kernel(arr: FloatArray, mask: NDArray[np.bool_], c: FloatArray, s: FloatArray
                    ) -> tuple[FloatArray, NDArray[np.int64], FloatArray, FloatArray, FloatArray]:
    k = arr.shape[0]
    out = (np.empty((k, 2)), np.empty(k, dtype=np.int64), np.empty(k), np.empty(k),
           np.empty((k, 4, 6)))
    fits._projective_moments(arr, mask, c, s, *out)
    return out


@pytest.mark.parametrize("seed", range(5))
def test_projective_moments_are_the_numpy_ones(seed: int) -> None:
    rng = np.random.default_rng(seed)
    arr, mask, c, s = _samples(rng, 9, 60)
    mask[0] = False  # a marker never seen: count 0, mean 0, scale 1
    mask[1, 1:] = False  # seen once
    arr[~mask] = 0.0  # (missing rows are 0, as fit_trajectories' window check makes them)
    for want, got in zip(_moments_numpy(arr, mask, c, s), _moments_kernel(arr, mask, c, s),
                         strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    assert _moments_kernel(arr, mask, c, s)[3][0] == 1.0


def _lambda_min(mom: FloatArray) -> float:
    """min λ of S h = λ Q h for one marker's moments (4, 6), by LAPACK's generalised eigh."""
    Q, X, Y, R = (mom[f][fits._IDX_PROJ] for f in range(4))
    Q = Q + (fits._RIDGE * np.trace(Q) + 1e-300) * np.eye(3)
    S = R - X @ np.linalg.solve(Q, X) - Y @ np.linalg.solve(Q, Y)
    return float(sla.eigh(0.5 * (S + S.T), Q, eigvals_only=True)[0])


def _scores(mom: FloatArray, weight: FloatArray, ms0: FloatArray) -> FloatArray:
    out = np.empty(mom.shape[0])
    fits._projective_scores(mom, weight, ms0, out)
    return out


@pytest.mark.parametrize("seed", range(5))
def test_projective_scores_solve_the_generalised_eigenproblem(seed: int) -> None:
    """Σ_k weight_k λ_min(S_k, Q_k) for g phase sets: the closed form against LAPACK."""
    rng = np.random.default_rng(seed)
    g, k, n = 6, 5, 80
    arr, mask, _, _ = _samples(rng, k, n)
    mom = np.empty((g, k, 4, 6))
    for i in range(g):  # the same samples under g phase sets: near and far from the true one
        phase = np.sort(rng.uniform(0.0, 2.0 * np.pi, n))
        mom[i] = _moments_kernel(arr, mask, np.cos(phase), np.sin(phase))[4]
    weight, ms0 = rng.uniform(0.5, 2.0, k), rng.uniform(0.5, 2.0, k)
    want = [sum(weight[m] * max(_lambda_min(mom[i, m]), 0.0) for m in range(k)) for i in range(g)]
    np.testing.assert_allclose(_scores(mom, weight, ms0), want, rtol=1e-7, atol=1e-14)


def test_projective_scores_of_singular_and_non_finite_moments() -> None:
    """Fewer than 3 distinct phases make Q singular: the marker scores ms0; non-finite moments
    score inf."""
    rng = np.random.default_rng(3)
    arr, mask, _, _ = _samples(rng, 2, 40)
    two = np.where(np.arange(40) % 2 == 0, 0.0, np.pi)  # two phases only
    mom = _moments_kernel(arr, mask, np.cos(two), np.sin(two))[4][None]
    weight, ms0 = np.array([1.0, 3.0]), np.array([0.25, 0.5])
    assert _scores(mom, weight, ms0)[0] == pytest.approx(0.25 + 1.5, rel=1e-15)
    bad = mom.copy()
    bad[0, 1, 0, 0] = np.nan
    assert _scores(bad, weight, ms0)[0] == math.inf


@settings(max_examples=100, deadline=None)
@given(st.integers(1, 40), st.integers(0, 30), st.floats(-50.0, 50.0), st.floats(-0.5, 0.5),
       st.integers(0, 2**32 - 1))
def test_recurrence_basis_is_numpys_cumprod(g: int, n: int, w0: float, dw: float,
                                            seed: int) -> None:
    """The same running product, to half an ulp a step (numpy's complex multiply rounds
    differently on some array lengths: 57 of 2000 random cases differed, by <= 5.6e-17 g)."""
    t = np.random.default_rng(seed).uniform(-20.0, 20.0, n)
    z0, dz = np.exp(1j * w0 * t), np.exp(1j * dw * t)
    z = np.empty((g, n), dtype=complex)
    z[0], z[1:] = z0, dz
    z = np.cumprod(z, axis=0)
    c, s = np.real(z), np.imag(z)
    want = np.stack([c, s, c * c - s * s, 2.0 * c * s], axis=1)
    got = np.empty((g, 4, n))
    fits._recurrence_basis(z0, dz, got)
    np.testing.assert_allclose(got, want, rtol=0.0, atol=8e-16 * g)


@pytest.mark.parametrize("g", [3, 33])  # (3: by np.cos and np.sin; 33: by the recurrence)
def test_grid_monomials_are_the_phase_and_double_phase(g: int) -> None:
    t = np.linspace(-3.0, 0.0, 97)
    om = np.linspace(0.5, 2.5, g)
    ph = om[:, None] * t
    want = np.stack([np.cos(ph), np.sin(ph), np.cos(2 * ph), np.sin(2 * ph)], axis=1)
    np.testing.assert_allclose(fits._grid_monomials(om, t), want, atol=1e-13)


def test_objective_moments_are_those_of_the_six_monomials() -> None:
    """The moments over ``[1, c, s, c², cs, s²]`` that the ω objective builds from the constant
    and ``[c, s, cos 2φ, sin 2φ]``, against the direct sums; and the weights of
    :func:`~armservo.fits._hartley_weights` against the numpy normalisation."""
    rng = np.random.default_rng(8)
    arr, mask, _, _ = _samples(rng, 5, 80)
    t = np.sort(rng.uniform(0.0, 6.0, 80))
    f = fits._Objective(t, arr, mask, "projective")
    mean, _ = fits._masked_mean(arr, mask)
    xh, _ = _hartley(arr, mask, mean)
    F = np.stack([mask.astype(float), xh[..., 0], xh[..., 1], np.sum(xh**2, axis=-1)], -1)
    np.testing.assert_allclose(f.F.reshape(80, 5, 4), F.transpose(1, 0, 2), atol=1e-13)
    om = np.linspace(0.3, 1.9, 11)
    ph = om[:, None] * f.tc  # (g, n)
    mono = np.stack([np.ones_like(ph), np.cos(ph), np.sin(ph), np.cos(ph) ** 2,
                     np.cos(ph) * np.sin(ph), np.sin(ph) ** 2], axis=-1)  # (g, n, 6)
    want = np.einsum("knf,gnm->gkfm", F, mono)
    np.testing.assert_allclose(f._moments(fits._grid_monomials(om, f.tc)), want, rtol=1e-11,
                               atol=1e-11)


def test_projective_residual_is_the_rms_miss() -> None:
    rng = np.random.default_rng(4)
    arr, mask, c, s = _samples(rng, 6, 50)
    mask[0] = False
    params = rng.normal(size=(6, 3, 3)) * 0.1 + np.diag([0.0, 0.0, 1.0])
    got = np.empty(6)
    fits._projective_residual(params, arr, mask, c, s, got)
    cnt = mask.sum(axis=1)
    want = fits._rms_rows(fits._predict_cs("projective", params, c, s), arr, mask, cnt)
    np.testing.assert_allclose(got, want, rtol=1e-13)
    assert got[0] == 0.0
    params[1, 2] = 0.0  # w = 0: an infinite miss reads 0, as numpy's where(isfinite) made it
    fits._projective_residual(params, arr, mask, c, s, got)
    assert got[1] == 0.0


def _rotation(rng: np.random.Generator) -> FloatArray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def test_compensate_is_the_numpy_formula() -> None:
    """``X = Rᵀ(Z r + p_j - p)``, ``X[:2] / X[2]``; NaN behind the camera and for unseen rays."""
    rng = np.random.default_rng(5)
    k, n = 7, 30
    rays = rng.normal(size=(k, n, 3)) * [0.3, 0.3, 0.1] + [0.0, 0.0, 1.0]
    rays[2, 4] = np.nan
    P = rng.normal(size=(n, 3)) * 0.1
    Z = rng.uniform(0.2, 1.0, (k, n))
    R, p = _rotation(rng), rng.normal(size=3) * 0.1  # (a random camera: some points behind it)
    X = ((rays * Z[..., None] + P - p).reshape(-1, 3) @ R).reshape(k, n, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        want = X[..., :2] / X[..., 2:]
    want[X[..., 2] <= 1e-6] = np.nan
    got, mask = np.empty((k, n, 2)), np.empty((k, n), dtype=bool)
    traces._compensate(rays, Z, P, p, R, got, mask)
    assert np.array_equal(np.isnan(got), np.isnan(want))
    assert np.isnan(got[2, 4]).all() and 1 < np.isnan(got[..., 0]).sum() < k * n - 1
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)
    # the samples a fit takes: those fit_trajectories' own check of the window keeps
    assert np.array_equal(mask, fits._check_window(np.arange(float(n)), got)[2])


def _world_orbits(H: FloatArray, R0: FloatArray, p0: FloatArray, depth: float,
                  ref: float | None) -> tuple[FloatArray, FloatArray]:
    """``M = s R0 H + p0 e₃ᵀ`` (k, 3, 3) with ``s = Ẑ / w_ref``, and ``w_ref`` (k,)."""
    u_ref = np.array([0.0, 0.0, 1.0]) if ref is None else np.array([np.cos(ref), np.sin(ref), 1.0])
    w_ref = H[:, 2, :] @ u_ref
    M = np.einsum("ij,kja->kia", R0, H) * (depth / np.where(w_ref > 1e-9, w_ref, 1.0))[:, None, None]
    M[:, :, 2] += p0
    return M, w_ref


def _sample_depths_numpy(H: FloatArray, valid: NDArray[np.bool_], M: FloatArray,
                         w_ref: FloatArray, depth: float, U: FloatArray, rays: FloatArray,
                         P: FloatArray) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """The depths of ``TraceEstimator._depths``, the numpy way, the profile depths and where
    the orbit depths were taken: the
    orbit point's projection on each ray where it lies near the ray, else the depth profile,
    and the frame's median for the markers not trusted (with enough trusted ones)."""
    ok_p = valid & (w_ref > 1e-9)
    ratio = np.where(ok_p[:, None], (H[:, 2, :] @ U) / np.where(ok_p, w_ref, 1.0)[:, None], 1.0)
    base = depth * np.clip(ratio, 0.25, 4.0)
    d = np.matmul(M, U).transpose(0, 2, 1) - P  # (k, n, 3): orbit point - camera
    dr = np.einsum("kni,kni->kn", d, rays)
    with np.errstate(invalid="ignore"):
        Zw = dr / np.einsum("kni,kni->kn", rays, rays)
        off2 = np.einsum("kni,kni->kn", d, d) - dr * Zw
        ok = valid[:, None] & (Zw > 0.05) & (off2 <= (traces._RAY_TOL * Zw) ** 2)
    Z = np.where(ok, Zw, base)
    if (~valid).any() and valid.sum() >= traces._BODY_MARKERS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # frames with nothing ok
            frame = np.nanmedian(np.where(ok, Z, np.nan), axis=0)
        Z[~valid] = np.where(np.isnan(frame), Z[~valid], frame)
    return Z, base, ok


@pytest.mark.parametrize("k", [6, 12])  # (12: the untrusted markers take the frame's median)
@pytest.mark.parametrize("ref", [None, 0.7])
def test_sample_depths_are_the_numpy_formula(k: int, ref: float | None) -> None:
    """Orbit depths where the orbit point lies near the capture ray; the fit's depth profile
    for unseen samples, points off their rays and distrusted markers; for those the median of
    the frame's orbit depths instead once enough markers are trusted."""
    rng = np.random.default_rng(6 + k)
    n, depth, omega, t_ref = 40, 0.45, 1.3, 2.0
    R0 = sla.expm(np.cross(np.eye(3), rng.normal(size=3) * 0.2))  # the fit's camera, turned
    p0 = rng.normal(size=3) * 0.1
    H = rng.normal(size=(k, 3, 3)) * [[0.1], [0.1], [0.02]] + np.diag([0.0, 0.0, 1.0])
    H[3, 2] *= -1.0  # no positive depth at the reference: the profile falls back to Ẑ
    valid = np.ones(k, dtype=bool)
    valid[[2, 5]] = False
    t = np.linspace(0.0, 3.0, n)
    ph = omega * (t - t_ref)
    U = np.stack([np.cos(ph), np.sin(ph), np.ones(n)])
    M, w_ref = _world_orbits(H, R0, p0, depth, ref)
    X = np.matmul(M, U).transpose(0, 2, 1)  # the orbit points (k, n, 3)
    P = rng.normal(size=(n, 3)) * 0.02
    rays = (X - P) / (X - P)[..., 2:] + rng.normal(0.0, 0.01, (k, n, 3)) * [1, 1, 0]
    rays[1, 3] = np.nan
    rays[0, 7:12] += [0.5, 0.0, 0.0]  # far off the orbit point
    want, base, ok = _sample_depths_numpy(H, valid, M, w_ref, depth, U, rays, P)
    got = np.empty((k, n))
    traces._sample_depths(H, valid, R0, p0, depth, ref is not None,
                          0.0 if ref is None else math.cos(ref),
                          0.0 if ref is None else math.sin(ref), omega, t_ref, t, rays, P, got)
    np.testing.assert_allclose(got, want, rtol=1e-12)
    near = np.einsum("kni,kni->kn", X - P, rays) / np.einsum("kni,kni->kn", rays, rays)
    np.testing.assert_allclose(got[4], near[4], rtol=1e-12)  # a trusted marker: its orbit's
    np.testing.assert_allclose(got[0, 7:12], base[0, 7:12], rtol=1e-12)
    assert got[1, 3] == base[1, 3] and got[3, 0] == depth  # unseen; no reference depth
    if k >= traces._BODY_MARKERS:
        medians = [np.median(near[ok[:, j], j]) for j in range(n)]
        np.testing.assert_allclose(got[[2, 5]], [medians, medians], rtol=1e-12)
    else:
        np.testing.assert_allclose(got[[2, 5]], base[[2, 5]], rtol=1e-12)
    assert 0 < ok.sum() < ok.size - n and np.isfinite(got).all()


@settings(max_examples=300, deadline=None)
@given(hnp.arrays(np.float64, st.integers(1, 70),
                  elements=st.floats(0.05, 5.0).map(lambda x: round(x, 2))))
def test_median_inplace_is_numpys_bit_for_bit(depths: FloatArray) -> None:
    """Quickselect's median of the first m entries (ties, even and odd m), as np.median."""
    buf = np.concatenate([depths, [np.nan]])  # (an entry past m: never read)
    assert traces._median_inplace(buf, depths.size) == np.median(depths)


def _fit_projective_lapack(mom: FloatArray, sigma: float, mean: FloatArray) -> FloatArray:
    """One marker's projective params (3, 3) from its moments (4, 6), by LAPACK's generalised
    eigh: h3 the eigenvector of S h = λ Q h for the smallest λ, h1, h2 = Q⁻¹X h3, Q⁻¹Y h3, the
    Hartley normalisation undone, unit norm, H[2, 2] > 0."""
    Q, X, Y, R = (mom[f][fits._IDX_PROJ] for f in range(4))
    Q = Q + (fits._RIDGE * np.trace(Q) + 1e-300) * np.eye(3)
    S = R - X @ np.linalg.solve(Q, X) - Y @ np.linalg.solve(Q, Y)
    h3 = sla.eigh(0.5 * (S + S.T), Q)[1][:, 0]
    H = np.vstack([np.linalg.solve(Q, X) @ h3, np.linalg.solve(Q, Y) @ h3, h3])
    H[:2] = H[:2] / sigma + mean[:, None] * h3
    H /= np.linalg.norm(H)
    return H if H[2, 2] > 0 else -H


@pytest.mark.parametrize("seed", range(5))
def test_fit_projective_solves_the_generalised_eigenproblem(seed: int) -> None:
    """The compiled fit's H against LAPACK's generalised eigh, marker by marker; markers with a
    singular Q (two phases) or non-finite moments are not ok and get params 0."""
    rng = np.random.default_rng(seed)
    k, n = 12, 90
    arr, mask, c, s = _samples(rng, k, n)
    mean, _, _, sigma, mom = _moments_kernel(arr, mask, c, s)
    two = np.where(np.arange(n) % 2 == 0, 0.0, np.pi)
    mom[1] = _moments_kernel(arr[1:2], mask[1:2], np.cos(two), np.sin(two))[4][0]
    mom[2, 3, 0] = np.inf
    params, ok = fits._fit_projective(mom, sigma, mean)
    assert not ok[1] and not ok[2] and ok[3:].all() and ok[0]
    np.testing.assert_array_equal(params[1:3], 0.0)
    for m in [0, *range(3, k)]:
        np.testing.assert_allclose(params[m], _fit_projective_lapack(mom[m], sigma[m], mean[m]),
                                   atol=1e-10)


def _random_symmetric(rng: np.random.Generator, eigvals: FloatArray) -> FloatArray:
    V = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    A = V @ np.diag(eigvals) @ V.T
    return 0.5 * (A + A.T)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3).map(lambda x: x if abs(x) > 1e-100 else 0.0),
                min_size=3, max_size=3), st.integers(0, 2**32 - 1))
def test_sym3_eigvals_are_lapacks(lam: list[float], seed: int) -> None:
    """The closed-form eigenvalues, ascending, against LAPACK's: ~1e-16 ‖A‖ where they are apart,
    ~1e-8 ‖A‖ on two that (nearly) coincide (the trigonometric form near a double root). (Not
    below 1e-100: the squares of tr(B²) would underflow, where no moment matrix lies.)"""
    A = _random_symmetric(np.random.default_rng(seed), np.array(lam))
    want = np.linalg.eigvalsh(A)
    got = np.array(fits._sym3_eigvals(A))
    scale = max(np.abs(want).max(), 1e-300)
    gaps = np.diff(want)
    tol = 1e-13 if gaps.min() > 1e-3 * scale else 1e-7
    np.testing.assert_allclose(got, want, atol=tol * scale, rtol=0.0)


@settings(max_examples=200, deadline=None)
@given(st.floats(-10.0, 10.0), st.floats(1e-6, 10.0), st.floats(0.0, 10.0),
       st.integers(0, 2**32 - 1))
def test_smallest_eigvec3_is_lapacks(low: float, gap: float, more: float, seed: int) -> None:
    """The adjugate's eigenvector for the smallest eigenvalue, against LAPACK's (up to sign),
    within round-off over the eigenvalue gap."""
    A = _random_symmetric(np.random.default_rng(seed), np.array([low, low + gap, low + gap + more]))
    lam, V = np.linalg.eigh(A)
    got = np.empty(3)
    fits._smallest_eigvec3(A, fits._sym3_eigvals(A)[0], got)
    assert np.linalg.norm(got) == pytest.approx(1.0, abs=1e-14)
    scale = max(np.abs(lam).max(), 1.0)
    assert min(np.linalg.norm(got - V[:, 0]), np.linalg.norm(got + V[:, 0])) <= 1e-12 * scale / gap


def test_smallest_eigvec3_of_a_double_root() -> None:
    """A double smallest eigenvalue: no column of the adjugate stands out, the vector is
    LAPACK's, one of the eigenspace."""
    A = _random_symmetric(np.random.default_rng(0), np.array([1.0, 1.0, 3.0]))
    got = np.empty(3)
    fits._smallest_eigvec3(A, fits._sym3_eigvals(A)[0], got)
    np.testing.assert_allclose(A @ got, got, atol=1e-12)
    assert np.linalg.norm(got) == pytest.approx(1.0, abs=1e-14)


def _coverage_numpy(phase: FloatArray, mask: NDArray[np.bool_]) -> FloatArray:
    """2π minus the largest gap between each marker's sorted phases, the numpy way."""
    k, n = mask.shape
    if n == 0:
        return np.zeros(k)
    p = np.where(mask, np.mod(phase, 2 * np.pi), np.nan)
    p.sort(axis=1)
    gap = np.fmax.reduce(np.diff(p, axis=1), axis=1, initial=0.0) if n > 1 else np.zeros(k)
    cov = 2 * np.pi - np.maximum(gap, p[:, 0] + 2 * np.pi - np.fmax.reduce(p, axis=1))
    return np.where(mask.sum(axis=1) >= 2, np.clip(cov, 0.0, 2 * np.pi), 0.0)


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 9), st.integers(0, 40), st.booleans(), st.integers(0, 2**32 - 1))
def test_coverage_is_the_numpy_formula_bit_for_bit(k: int, n: int, shared: bool, seed: int
                                                  ) -> None:
    """The compiled coverage, phases shared by the markers (1, n) or each its own (k, n), with
    repeated phases and any mask."""
    rng = np.random.default_rng(seed)
    phase = np.round(rng.uniform(-30.0, 30.0, (1 if shared else k, n)), int(rng.integers(0, 3)))
    mask = rng.random((k, n)) < rng.random()
    assert np.array_equal(fits._coverage(phase, mask),
                          _coverage_numpy(np.broadcast_to(phase, mask.shape), mask))


def test_fit_window_on_the_compensations_mask_is_fit_trajectories() -> None:
    """The traces' fits skip the window check: on a window with missing rows (NaN, and one
    point beyond ±1e6) fit_window with the compensation's mask gives fit_trajectories' fit,
    for both models."""
    rng = np.random.default_rng(9)
    arr, mask, _, _ = _samples(rng, 6, 90)
    t = np.linspace(0.0, 3.0, 90)
    xy = np.where(mask[..., None], arr, np.nan)
    xy[3, 7] = [2e6, 0.1]
    keep = mask.copy()
    keep[3, 7] = False
    for model in ("projective", "harmonic"):
        want = fits.fit_trajectories(t, xy, 1.1, model, t_ref=3.0, min_coverage=1.0)
        got = fits.fit_window(t, xy, keep, 1.1, model, 3.0, 1.0, 1e-3)
        for name in ("params", "residual", "n_samples", "coverage", "status", "valid"):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
