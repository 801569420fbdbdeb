"""Tests of armservo.fits: ellipse fits, trajectory models and the spin-rate search.

Known answers come from the exact perspective image of a 3D circle traversed at constant rate:
``X(t) = C + r (cos(ωt + φ0) u + sin(ωt + φ0) v)``, ``x = X[:2] / X[2]``, whose homogeneous image is
``H [cos, sin, 1]ᵀ`` with ``H = [r u | r v | C]`` and whose image ellipse is the conic
``H⁻ᵀ diag(1, 1, -1) H⁻¹``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from armservo.fits import (
    MIN_SAMPLES,
    Ellipse,
    FitStatus,
    TrajectoryFit,
    conic_ellipses,
    estimate_omega,
    fit_conic,
    fit_conics,
    fit_trajectories,
    static_fit,
    still_markers,
    trajectory_point,
)

FPS = 30.0
NYQUIST = math.pi * FPS
NOISE = 0.5 / 600.0  # 0.5 px at f = 600 px, in normalised units
N = 90
T = np.arange(N) / FPS  # 3 s window
SPAN = T[-1] - T[0]


# --------------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------------


def random_circle(
    rng: np.random.Generator, depth: tuple[float, float] = (0.3, 0.6), r: float | None = None
) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
    """Random 3D circle (centre C, radius r, orthonormal in-plane axes u, v) in front of the camera.

    The plane normal is kept away from edge-on (|n·Ĉ| > 0.3) so the image is a proper ellipse.
    """
    C = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(*depth)])
    radius = rng.uniform(0.05, 0.15) if r is None else r
    while True:
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        if abs(n @ C) / np.linalg.norm(C) > 0.3:
            break
    u = np.cross(n, rng.normal(size=3))
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    return C, radius, u, v


def circle_image(
    t: np.ndarray, omega: float, C: np.ndarray, r: float, u: np.ndarray, v: np.ndarray, phi0: float
) -> np.ndarray:
    """Exact perspective image (n, 2) of the marker at times t."""
    ph = omega * np.asarray(t) + phi0
    X = C + r * (np.cos(ph)[:, None] * u + np.sin(ph)[:, None] * v)
    return X[:, :2] / X[:, 2:3]


def circle_image_affine(
    t: np.ndarray, omega: float, C: np.ndarray, r: float, u: np.ndarray, v: np.ndarray, phi0: float
) -> np.ndarray:
    """Weak-perspective (affine) image: every point divided by the centre's depth; harmonic."""
    ph = omega * t + phi0
    return (C[:2] + r * (np.cos(ph)[:, None] * u[:2] + np.sin(ph)[:, None] * v[:2])) / C[2]


def true_homography(C: np.ndarray, r: float, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.column_stack([r * u, r * v, C])


def analytic_ellipse(H: np.ndarray) -> Ellipse:
    Hi = np.linalg.inv(H)
    return Ellipse.from_conic(Hi.T @ np.diag([1.0, 1.0, -1.0]) @ Hi)


def markers(
    rng: np.random.Generator,
    omega: float,
    k: int = 4,
    t: np.ndarray = T,
    depth: tuple[float, float] = (0.3, 0.6),
    noise: float = 0.0,
) -> np.ndarray:
    """k markers of one rigid body (same ω), random circles and phases: (k, n, 2)."""
    xy = np.stack(
        [
            circle_image(t, omega, *random_circle(rng, depth), rng.uniform(0, 2 * np.pi))
            for _ in range(k)
        ]
    )
    return xy + rng.normal(0.0, noise, xy.shape) if noise else xy


def assert_same_ellipse(e1: Ellipse, e2: Ellipse, tol: float) -> None:
    assert e1.x0 == pytest.approx(e2.x0, abs=tol)
    assert e1.y0 == pytest.approx(e2.y0, abs=tol)
    assert e1.a == pytest.approx(e2.a, abs=tol)
    assert e1.b == pytest.approx(e2.b, abs=tol)
    d = math.remainder(e1.alpha - e2.alpha, math.pi)  # axes have no direction
    assert abs(d) < tol / max(e1.a - e1.b, 1e-12) + tol


def all_finite(fit: TrajectoryFit) -> bool:
    ph = np.linspace(-10.0, 10.0, 37)
    arrays = [fit.params, fit.residual, fit.coverage, fit.predict(ph), fit.tangent(ph)]
    return all(bool(np.all(np.isfinite(a))) for a in arrays)


# --------------------------------------------------------------------------------------------------
# Ellipse
# --------------------------------------------------------------------------------------------------


def test_ellipse_conic_roundtrip_and_points() -> None:
    e = Ellipse(0.1, -0.2, 0.3, 0.1, 0.4)
    C = e.conic()
    np.testing.assert_allclose(C, C.T)
    th = np.linspace(0, 2 * np.pi, 50)
    p = np.column_stack([e.point(th), np.ones(50)])
    np.testing.assert_allclose(np.einsum("ni,ij,nj->n", p, C, p), 0.0, atol=1e-12)
    assert_same_ellipse(Ellipse.from_conic(-7.0 * C), e, 1e-12)  # any scale and sign
    np.testing.assert_allclose(
        e.major_end(), [0.1 + 0.3 * math.cos(0.4), -0.2 + 0.3 * math.sin(0.4)]
    )
    np.testing.assert_allclose(
        e.minor_end(), [0.1 - 0.1 * math.sin(0.4), -0.2 + 0.1 * math.cos(0.4)]
    )
    assert e.point(th).shape == (50, 2)


def test_ellipse_alpha_wrapped_and_validated() -> None:
    assert Ellipse(0, 0, 2, 1, math.pi + 0.3).alpha == pytest.approx(0.3)
    assert Ellipse(0, 0, 2, 1, -math.pi / 2).alpha == pytest.approx(math.pi / 2)
    for bad in [(0, 0, 1, 2, 0), (0, 0, 1, 0, 0), (0, 0, 1, -1, 0), (math.nan, 0, 2, 1, 0)]:
        with pytest.raises(ValueError):
            Ellipse(*bad)


@pytest.mark.parametrize(
    "C",
    [
        np.diag([1.0, -1.0, -1.0]),  # hyperbola
        np.array([[1.0, 0, 0], [0, 0, -0.5], [0, -0.5, 0]]),  # parabola y = x²
        np.diag([1.0, 1.0, 1.0]),  # imaginary
        np.diag([1.0, 1.0, 0.0]),  # single point
        np.diag([1.0, 0.0, -1.0]),  # two lines
        np.zeros((3, 3)),
        np.full((3, 3), np.nan),
    ],
)
def test_from_conic_rejects_non_ellipses(C: np.ndarray) -> None:
    with pytest.raises(ValueError):
        Ellipse.from_conic(C)


@settings(max_examples=200, deadline=None)
@given(
    x0=st.floats(-1.0, 1.0), y0=st.floats(-1.0, 1.0), a=st.floats(1e-3, 2.0),
    ratio=st.floats(1e-2, 1.0), alpha=st.floats(-4.0, 4.0),  # b/a: the conic's conditioning
    scale=st.floats(1e-6, 1e6), negative=st.booleans(),
)
def test_conic_ellipses_recovers_any_ellipse_at_any_scale(
        x0: float, y0: float, a: float, ratio: float, alpha: float, scale: float,
        negative: bool) -> None:
    ell = Ellipse(x0, y0, a, a * ratio, alpha)
    C = ell.conic() * (-scale if negative else scale)
    params, ok = conic_ellipses(C[None])
    assert ok[0]
    got = Ellipse(*params[0])
    assert_same_ellipse(got, ell, 1e-6 * max(1.0, a))
    assert_same_ellipse(Ellipse.from_conic(C), ell, 1e-6 * max(1.0, a))


def test_conic_ellipses_flags_non_ellipses_in_a_batch() -> None:
    good = Ellipse(0.1, -0.2, 0.3, 0.1, 0.4).conic()
    bad = [np.diag([1.0, -1.0, -1.0]), np.array([[1.0, 0, 0], [0, 0, -0.5], [0, -0.5, 0]]),
           np.diag([1.0, 1.0, 1.0]), np.diag([1.0, 1.0, 0.0]), np.diag([1.0, 0.0, -1.0]),
           np.zeros((3, 3)), np.full((3, 3), np.nan), np.full((3, 3), np.inf)]
    params, ok = conic_ellipses(np.stack([good, *bad, good]))
    assert ok.tolist() == [True] + [False] * len(bad) + [True]
    assert np.all(params[1:-1] == 0.0) and np.all(np.isfinite(params))
    np.testing.assert_allclose(params[0], [0.1, -0.2, 0.3, 0.1, 0.4], atol=1e-12)
    with pytest.raises(ValueError, match="shape"):
        conic_ellipses(good)


@pytest.mark.parametrize("model", ["harmonic", "projective"])
def test_ellipse_params_equal_the_ellipse_objects(model: str) -> None:
    rng = np.random.default_rng(6)
    xy = markers(rng, 2.0, k=4)
    xy[3] = np.nan  # one marker without samples: no ellipse
    fit = fit_trajectories(T, xy, 2.0, model)  # type: ignore[arg-type]
    params, ok = fit.ellipse_params()
    ells = fit.ellipses()
    assert ok.tolist() == [e is not None for e in ells] == [True, True, True, False]
    for p, e in zip(params, ells, strict=True):
        if e is not None:
            np.testing.assert_allclose(p, [e.x0, e.y0, e.a, e.b, e.alpha])
    assert np.all(params[3] == 0.0)


# --------------------------------------------------------------------------------------------------
# Halir–Flusser conic fit
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("arc", [2 * np.pi, np.pi, np.pi / 2])
def test_fit_conic_exact_ellipse(arc: float) -> None:
    e = Ellipse(0.12, -0.05, 0.25, 0.09, -0.7)
    xy = e.point(np.linspace(0.3, 0.3 + arc, 40, endpoint=arc < 2 * np.pi))
    fit = fit_conic(xy)
    assert fit.status is FitStatus.OK and fit.ellipse is not None
    assert_same_ellipse(fit.ellipse, e, 1e-9)
    assert fit.residual < 1e-10
    assert fit.coverage == pytest.approx(arc, abs=0.2)


def test_fit_conic_projected_circle_matches_analytic_conic() -> None:
    rng = np.random.default_rng(1)
    for _ in range(10):
        C, r, u, v = random_circle(rng)
        xy = circle_image(T, 2.0, C, r, u, v, rng.uniform(0, 6))
        fit = fit_conic(xy)
        assert fit.status is FitStatus.OK and fit.ellipse is not None
        assert_same_ellipse(fit.ellipse, analytic_ellipse(true_homography(C, r, u, v)), 1e-9)


def test_fit_conic_noise_and_nan_rows() -> None:
    rng = np.random.default_rng(2)
    C, r, u, v = random_circle(rng)
    xy = circle_image(T, 2.0, C, r, u, v, 0.0)
    truth = analytic_ellipse(true_homography(C, r, u, v))
    noisy = xy + rng.normal(0, NOISE, xy.shape)
    noisy[10:30] = np.nan  # NaN rows are ignored
    fit = fit_conic(noisy)
    assert fit.status is FitStatus.OK and fit.ellipse is not None
    assert_same_ellipse(fit.ellipse, truth, 5e-3)
    assert 0.3 * NOISE < fit.residual < 3 * NOISE  # Sampson ≈ geometric distance
    # batched version agrees with the single one
    many = fit_conics(np.stack([noisy, xy]))
    assert many[0] == fit and many[1].ellipse is not None
    assert_same_ellipse(many[1].ellipse, truth, 1e-9)


def test_fit_conic_edge_on_and_degenerate_inputs() -> None:
    C = np.array([0.05, -0.03, 0.5])
    u = C / np.linalg.norm(C)  # circle plane contains the optical centre: image is a segment
    v = np.cross(C, [1.0, 0.0, 0.0])
    v /= np.linalg.norm(v)
    xy = circle_image(T, 2.0, C, 0.1, u, v, 0.3)
    fit = fit_conic(xy)
    assert fit.status is FitStatus.DEGENERATE and fit.ellipse is None
    assert fit.residual == 0.0
    still = np.tile([0.1, 0.2], (20, 1))
    assert fit_conic(still).status is FitStatus.DEGENERATE
    e = Ellipse(0, 0, 0.2, 0.1, 0.3)
    four = e.point(np.arange(4.0))
    assert fit_conic(four).status is FitStatus.TOO_FEW_SAMPLES
    assert fit_conic(np.r_[four, four]).status is FitStatus.DEGENERATE  # 4 distinct points
    hyper = np.column_stack([np.linspace(1, 3, 20), 1 / np.linspace(1, 3, 20)])  # on xy = 1
    assert fit_conic(hyper).status in (FitStatus.DEGENERATE, FitStatus.OK)
    nan5 = np.full((10, 2), np.nan)
    nan5[:4] = four
    assert fit_conic(nan5).status is FitStatus.TOO_FEW_SAMPLES


def test_fit_conic_short_arc_flag() -> None:
    e = Ellipse(0, 0, 0.2, 0.1, 0.3)
    fit = fit_conic(e.point(np.linspace(0, np.pi / 2, 20)), min_coverage=np.pi)
    assert fit.status is FitStatus.SHORT_ARC and fit.ellipse is not None
    assert fit.coverage == pytest.approx(np.pi / 2, abs=1e-6)


# --------------------------------------------------------------------------------------------------
# Trajectory models at a known ω
# --------------------------------------------------------------------------------------------------


def test_projective_model_is_exact_and_predicts_the_future() -> None:
    rng = np.random.default_rng(3)
    omega = 2 * np.pi / SPAN * 1.3
    circles = [(*random_circle(rng), rng.uniform(0, 6)) for _ in range(5)]
    xy = np.stack([circle_image(T, omega, *c) for c in circles])
    fit = fit_trajectories(T, xy, omega, "projective")
    assert fit.model == "projective" and fit.params.shape == (5, 3, 3)
    assert all(s is FitStatus.OK for s in fit.status) and fit.valid.all()
    assert np.all(fit.residual < 1e-9)
    np.testing.assert_allclose(fit.predict(fit.phase_at(T)), xy, atol=1e-9)
    t_future = T[-1] + np.array([0.1, 1.0, 5.0, 20.0])
    future = np.stack([circle_image(t_future, omega, *c) for c in circles])
    np.testing.assert_allclose(fit.predict(fit.phase_at(t_future)), future, atol=1e-9)
    # params normalised: unit Frobenius norm, positive depth on the whole orbit
    np.testing.assert_allclose(np.linalg.norm(fit.params, axis=(1, 2)), 1.0)
    assert np.all(fit.params[:, 2, 2] > np.hypot(fit.params[:, 2, 0], fit.params[:, 2, 1]))
    # ellipses equal the analytic image conics
    for ell, c in zip(fit.ellipses(), circles, strict=True):
        assert ell is not None
        assert_same_ellipse(ell, analytic_ellipse(true_homography(*c[:4])), 1e-9)
    assert fit.coverage == pytest.approx(np.full(5, 2 * np.pi), abs=0.1)


@pytest.mark.parametrize("model", ["harmonic", "projective"])
def test_tangent_matches_finite_differences(model: str) -> None:
    rng = np.random.default_rng(4)
    xy = markers(rng, 2.0, k=3)
    fit = fit_trajectories(T, xy, 2.0, model)  # type: ignore[arg-type]
    ph = np.linspace(-3, 3, 13)
    h = 1e-6
    fd = (fit.predict(ph + h) - fit.predict(ph - h)) / (2 * h)
    np.testing.assert_allclose(fit.tangent(ph), fd, atol=1e-7)
    assert fit.predict(0.5).shape == (3, 1, 2)  # scalar phase


@pytest.mark.parametrize("omega_dt", [0.01, 0.3, math.pi / 2, 2 * math.pi / 5, 0.99 * math.pi])
def test_still_markers_tell_white_noise_from_any_motion(omega_dt: float) -> None:
    rng = np.random.default_rng(7)
    n = 120
    ph = omega_dt * np.arange(n)
    circle = 0.01 * np.column_stack([np.cos(ph), np.sin(ph)])
    xy = np.zeros((5, n, 2))
    xy[0] = circle  # moving: r/√2 = 7e-3 > tol
    xy[1] = rng.normal(scale=0.003, size=(n, 2))  # still, 2 px of noise at f = 600 px
    xy[2] = 3 * circle + rng.normal(scale=0.003, size=(n, 2))  # moving (>= 5 px RMS) in it
    xy[3] = 1e-4 * circle  # within tol
    xy[4] = xy[1]
    xy[4, ::2] = np.nan  # no consecutive pairs: no whiteness test, the spread decides
    tol = 2e-3
    assert still_markers(xy, tol).tolist() == [False, True, False, True, False]


@pytest.mark.parametrize("model", ["harmonic", "projective", "static"])
def test_single_phase_evaluation_equals_the_batched_one(model: str) -> None:
    rng = np.random.default_rng(5)
    xy = markers(rng, 2.0, k=3)
    fit = static_fit(T, xy) if model == "static" else \
        fit_trajectories(T, xy, 2.0, model)  # type: ignore[arg-type]
    for ph in (-2.0, 0.0, 0.7, 4.0):
        x, dx = trajectory_point(fit.model, fit.params, ph)
        np.testing.assert_allclose(x, fit.predict(ph)[:, 0], atol=1e-15)
        np.testing.assert_allclose(dx, fit.tangent(ph)[:, 0], atol=1e-15)


def test_harmonic_model_exact_under_weak_perspective_and_approximate_under_strong() -> None:
    rng = np.random.default_rng(5)
    omega = 2.0
    # affine (weak perspective) image: exactly harmonic
    C, r, u, v = random_circle(rng)
    affine = circle_image_affine(T, omega, C, r, u, v, 0.4)
    fit = fit_trajectories(T, affine[None], omega, "harmonic")
    assert fit.residual[0] < 1e-12
    np.testing.assert_allclose(
        fit.predict(fit.phase_at(T + 7.0))[0],
        circle_image_affine(T + 7.0, omega, C, r, u, v, 0.4),
        atol=1e-10,
    )
    # strong perspective (depth 0.3-0.6 m, radius 5-15 cm): clearly nonzero error. Measured over
    # 40 random circles: RMS residual / RMS trajectory radius between ~1.4 % and ~22 %.
    ratios = []
    for _ in range(40):
        C, r, u, v = random_circle(rng)
        xy = circle_image(T, omega, C, r, u, v, rng.uniform(0, 6))
        fit = fit_trajectories(T, xy[None], omega, "harmonic")
        assert fit.status[0] is FitStatus.OK
        size = np.sqrt(np.mean(np.sum((xy - xy.mean(0)) ** 2, axis=1)))
        ratios.append(fit.residual[0] / size)
    assert min(ratios) > 1e-3 and max(ratios) < 0.3


def test_batch_equals_individual_fits() -> None:
    rng = np.random.default_rng(6)
    xy = markers(rng, 1.7, k=4, noise=NOISE)
    xy[1, 20:50] = np.nan
    for model in ("harmonic", "projective"):
        batch = fit_trajectories(T, xy, 1.7, model, t_ref=1.0)  # type: ignore[arg-type]
        for i in range(4):
            one = fit_trajectories(T, xy[i : i + 1], 1.7, model, t_ref=1.0)  # type: ignore[arg-type]
            np.testing.assert_allclose(batch.params[i], one.params[0], atol=1e-12)
            assert batch.status[i] is one.status[0]


def test_t_ref_defaults_to_newest_sample_and_arrays_are_read_only() -> None:
    rng = np.random.default_rng(7)
    xy = markers(rng, 2.0, k=2)
    xy[:, -5:] = np.nan
    fit = fit_trajectories(T, xy, 2.0, "projective")
    assert fit.t_ref == T[-6]
    assert fit.phase_at(T[-6]) == 0.0
    with pytest.raises(ValueError):
        fit.params[0, 0, 0] = 1.0


def test_coverage_short_arc_and_gaps() -> None:
    rng = np.random.default_rng(8)
    omega = 2.0
    C, r, u, v = random_circle(rng)
    t_arc = np.linspace(0.0, (np.pi / 2) / omega, 30)  # a 90-degree arc
    xy = circle_image(t_arc, omega, C, r, u, v, 0.2)[None]
    for model in ("harmonic", "projective"):
        fit = fit_trajectories(t_arc, xy, omega, model)  # type: ignore[arg-type]
        assert fit.coverage[0] == pytest.approx(np.pi / 2, rel=1e-9)
        assert fit.status[0] is FitStatus.SHORT_ARC and not fit.valid[0]
        assert all_finite(fit)
        # the short-arc fit is kept (finite, inspectable) but not offered as a trusted ellipse
        assert fit.ellipses() == [None] and fit.ellipses(only_valid=False)[0] is not None
        relaxed = fit_trajectories(t_arc, xy, omega, model, min_coverage=1.0)  # type: ignore[arg-type]
        assert relaxed.status[0] is FitStatus.OK
    # one revolution, marker hidden for the middle half of the window: covers half a turn
    omega = 2 * np.pi / (T[-1] + 1 / FPS)
    xy = markers(rng, omega, k=2)
    xy[1, 23:68] = np.nan
    fit = fit_trajectories(T, xy, omega, "projective")
    assert fit.coverage[0] == pytest.approx(2 * np.pi - omega / FPS)
    assert fit.coverage[1] == pytest.approx(np.pi, abs=omega / FPS + 1e-9)
    assert fit.residual[1] < 1e-9  # the gap does not hurt an exact model
    full = markers(np.random.default_rng(8), omega, k=1)
    assert fit_trajectories(T, full, omega, "projective", min_coverage=0).coverage[0] > 6.0


def test_edge_on_circle_projective_fits_harmonic_finite() -> None:
    C = np.array([0.05, -0.03, 0.5])
    u = C / np.linalg.norm(C)
    v = np.cross(C, [1.0, 0.0, 0.0])
    v /= np.linalg.norm(v)
    omega = 2.0
    xy = circle_image(T, omega, C, 0.1, u, v, 0.3)[None]
    proj = fit_trajectories(T, xy, omega, "projective")
    # the trajectory (a segment traversed back and forth) is still a homography of the circle
    assert proj.status[0] is FitStatus.OK and proj.residual[0] < 1e-9
    assert proj.ellipses() == [None]  # but it has no ellipse: H is singular
    harm = fit_trajectories(T, xy, omega, "harmonic")
    assert harm.status[0] is FitStatus.OK and harm.ellipses() == [None]
    assert all_finite(proj) and all_finite(harm)
    noisy = xy + np.random.default_rng(9).normal(0, NOISE, xy.shape)
    assert all_finite(fit_trajectories(T, noisy, omega, "projective"))


def test_too_few_samples_degenerate_and_still_markers() -> None:
    rng = np.random.default_rng(10)
    xy = markers(rng, 2.0, k=5)
    xy[0, MIN_SAMPLES["harmonic"] - 1 :] = np.nan  # 3 samples
    xy[1, MIN_SAMPLES["projective"] - 1 :] = np.nan  # 4 samples
    xy[2] = np.nan
    xy[3] = [0.1, -0.2]  # a marker on the spin axis
    for model in ("harmonic", "projective"):
        fit = fit_trajectories(T, xy, 2.0, model)  # type: ignore[arg-type]
        assert fit.status[0] is FitStatus.TOO_FEW_SAMPLES
        # 4 samples: too few for the projective model; enough for the harmonic one, but they span
        # 0.2 rad of phase
        assert fit.status[1] is (
            FitStatus.TOO_FEW_SAMPLES if model == "projective" else FitStatus.SHORT_ARC
        )
        assert fit.status[2] is FitStatus.TOO_FEW_SAMPLES
        assert fit.status[3] is FitStatus.STILL and fit.valid[3]
        np.testing.assert_allclose(fit.predict([0.0, 1.0])[3], [[0.1, -0.2]] * 2)
        np.testing.assert_allclose(fit.tangent([0.0, 1.0])[3], 0.0, atol=1e-15)
        assert fit.status[4] is FitStatus.OK
        assert list(fit.valid) == [False, False, False, True, True]
        # only the OK marker has an ellipse: the still one is valid but constant
        assert fit.ellipse_params()[1].tolist() == [False, False, False, False, True]
        assert all_finite(fit)
        np.testing.assert_allclose(fit.predict(0.0)[2], 0.0)  # no sample: predicts 0
        np.testing.assert_allclose(fit.predict(3.0)[0], np.nanmean(xy[0], axis=0)[None])


def test_rank_loss_is_degenerate() -> None:
    # at ω = π·fps every sample has phase 0 or π: fewer than 3 distinct phases
    rng = np.random.default_rng(11)
    xy = rng.normal(0, 0.1, (2, N, 2))
    for model in ("harmonic", "projective"):
        fit = fit_trajectories(T, xy, NYQUIST, model)  # type: ignore[arg-type]
        assert all(s is FitStatus.DEGENERATE for s in fit.status) and not fit.valid.any()
        assert all_finite(fit)


def test_static_fit() -> None:
    rng = np.random.default_rng(12)
    xy = np.array([0.1, 0.2]) + rng.normal(0, NOISE, (3, N, 2))
    xy[2] = np.nan
    fit = static_fit(T, xy)
    assert fit.model == "static" and fit.omega == 0.0
    assert fit.status == (FitStatus.OK, FitStatus.OK, FitStatus.TOO_FEW_SAMPLES)
    np.testing.assert_allclose(fit.predict([0.0, 2.0])[0], [xy[0].mean(0)] * 2)
    np.testing.assert_allclose(fit.tangent([0.0, 2.0]), 0.0)
    assert fit.residual[0] == pytest.approx(NOISE * math.sqrt(2), rel=0.3)
    assert all_finite(fit) and fit.ellipses() == [None, None, None]


# --------------------------------------------------------------------------------------------------
# Spin-rate search
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("revs", [0.6, 0.9, 1.3, 2.0])
def test_estimate_omega_projective_strong_perspective(revs: float) -> None:
    omega = 2 * np.pi * revs / SPAN
    for seed in range(3):
        rng = np.random.default_rng(100 + seed)
        xy = markers(rng, omega, k=4, noise=NOISE)
        for init in (None, 1.02 * omega, 2.0 * omega, 0.5 * omega):
            est = estimate_omega(T, xy, 0.1, NYQUIST, omega_init=init, model="projective")
            assert est.status is FitStatus.OK
            assert est.omega == pytest.approx(omega, rel=0.01), (seed, init)
            assert est.residual < 3 * NOISE and est.n_evaluations > 0


@pytest.mark.parametrize("revs", [0.6, 1.0, 2.0])
def test_estimate_omega_harmonic_weak_perspective(revs: float) -> None:
    omega = 2 * np.pi * revs / SPAN
    rng = np.random.default_rng(200)
    xy = np.stack(
        [circle_image_affine(T, omega, *random_circle(rng), rng.uniform(0, 6)) for _ in range(4)]
    ) + rng.normal(0, NOISE, (4, N, 2))
    for init in (None, 1.02 * omega, 2.0 * omega, 0.5 * omega):
        est = estimate_omega(T, xy, 0.1, NYQUIST, omega_init=init, model="harmonic")
        assert est.status is FitStatus.OK
        assert est.omega == pytest.approx(omega, rel=0.01)


def test_estimate_omega_noise_free_precision_and_direction() -> None:
    rng = np.random.default_rng(300)
    omega = 2.3
    xy = markers(rng, omega, k=3)
    est = estimate_omega(T, xy, 0.1, NYQUIST, model="projective")
    assert est.omega == pytest.approx(omega, rel=1e-5)
    # the same motion backwards in time (spinning the other way) gives the same |ω|
    est_rev = estimate_omega(T, xy[:, ::-1], 0.1, NYQUIST, model="projective")
    assert est_rev.omega == pytest.approx(omega, rel=1e-5)


def test_harmonic_omega_bias_under_strong_perspective_is_bounded() -> None:
    """The harmonic model's perspective error biases ω (measured: up to ~15 % on 0.6-rev windows).

    The projective model on the same data is within 1 %.
    """
    worst_h, worst_p = 0.0, 0.0
    for seed in range(6):
        rng = np.random.default_rng(400 + seed)
        omega = 2 * np.pi * rng.uniform(0.6, 2.0) / SPAN
        xy = markers(rng, omega, k=4, noise=NOISE)
        h = estimate_omega(T, xy, 0.1, NYQUIST, model="harmonic").omega
        p = estimate_omega(T, xy, 0.1, NYQUIST, model="projective").omega
        worst_h = max(worst_h, abs(h / omega - 1))
        worst_p = max(worst_p, abs(p / omega - 1))
    assert worst_p < 0.01
    assert worst_h < 0.25  # never a sub/super-harmonic (that would be 50 % or 100 % off)


def test_objective_has_no_subharmonic_or_superharmonic_minimum() -> None:
    # residual of the fit at ω/2 and 2ω is far above the noise floor at ω (for the harmonic model
    # on data it can represent: under strong perspective its own model error is the floor)
    for revs in (0.6, 1.0, 2.0):
        omega = 2 * np.pi * revs / SPAN
        rng = np.random.default_rng(500)
        persp = markers(rng, omega, k=4, noise=NOISE)
        affine = np.stack(
            [circle_image_affine(T, omega, *random_circle(rng), 1.0 * i) for i in range(4)]
        ) + rng.normal(0, NOISE, (4, N, 2))
        for model, xy in (("harmonic", affine), ("projective", persp)):
            at = {
                f: np.sqrt(np.mean(fit_trajectories(T, xy, f * omega, model).residual ** 2))  # type: ignore[arg-type]
                for f in (0.5, 1.0, 2.0)
            }
            assert at[0.5] > 3 * at[1.0] and at[2.0] > 3 * at[1.0], (revs, model, at)


def test_estimate_omega_with_gaps() -> None:
    omega = 2 * np.pi * 1.2 / SPAN
    rng = np.random.default_rng(600)
    xy = markers(rng, omega, k=4, noise=NOISE)
    xy[0, :45] = np.nan  # hidden for the first half of the window
    xy[1, 45:] = np.nan  # hidden for the second half
    xy[2, ::3] = np.nan  # random drop-outs
    xy[3] = np.nan  # never seen
    for model in ("harmonic", "projective"):
        est = estimate_omega(T, xy, 0.1, NYQUIST, model=model)  # type: ignore[arg-type]
        assert est.status is FitStatus.OK
        tol = 0.01 if model == "projective" else 0.1  # harmonic: perspective bias
        assert est.omega == pytest.approx(omega, rel=tol)


def test_estimate_omega_still_target() -> None:
    rng = np.random.default_rng(700)
    xy = rng.uniform(-0.2, 0.2, (4, 1, 2)) + rng.normal(0, 0.3 / 600, (4, N, 2))
    xy[1, 30:] = np.nan
    for model in ("harmonic", "projective"):
        est = estimate_omega(T, xy, 0.1, NYQUIST, omega_init=2.0, model=model)  # type: ignore[arg-type]
        assert est.status is FitStatus.STILL and est.omega == 0.0
        assert est.residual < 1e-3


def test_estimate_omega_still_target_under_heavy_noise_only_from_a_still_camera() -> None:
    """3 px of noise (more than still_tol): still by whiteness, unless the caller says the
    samples were compensated across camera motion (then only the spread counts)."""
    rng = np.random.default_rng(701)
    xy = rng.uniform(-0.2, 0.2, (4, 1, 2)) + rng.normal(0, 3.0 / 600, (4, N, 2))
    est = estimate_omega(T, xy, 0.1, NYQUIST, model="projective", still_tol=2e-3)
    assert est.status is FitStatus.STILL and est.omega == 0.0
    est = estimate_omega(T, xy, 0.1, NYQUIST, model="projective", still_tol=2e-3,
                         white_still=False)
    assert est.status is not FitStatus.STILL


def test_estimate_omega_aliased_near_nyquist() -> None:
    rng = np.random.default_rng(800)
    for factor in (0.99, 1.01):  # just below and just above Nyquist: both look like ~Nyquist
        xy = markers(rng, factor * NYQUIST, k=4, noise=NOISE)
        est = estimate_omega(T, xy, 0.1, NYQUIST, model="projective")
        assert est.status is FitStatus.ALIASED
        assert est.omega > 0.97 * NYQUIST


def test_estimate_omega_short_window_and_too_few_samples() -> None:
    rng = np.random.default_rng(900)
    omega = 2.0
    t = T[:20]  # 0.63 s: a fifth of a revolution
    xy = markers(rng, omega, k=4, t=t, noise=NOISE)
    est = estimate_omega(t, xy, 0.1, NYQUIST, model="projective")
    assert est.status is FitStatus.SHORT_ARC and math.isfinite(est.omega)
    few = markers(rng, omega, k=3)[:, :4]  # 4 samples each: enough for harmonic, not projective
    t4 = T[:4]
    assert estimate_omega(t4, few, 0.1, NYQUIST, model="projective").status is (
        FitStatus.TOO_FEW_SAMPLES
    )
    est = estimate_omega(t4, few, 0.1, NYQUIST, omega_init=1.5, model="projective")
    assert est.omega == 1.5 and est.residual == math.inf and est.n_evaluations == 0
    empty = np.full((2, N, 2), np.nan)
    assert estimate_omega(T, empty, 0.1, NYQUIST).status is FitStatus.TOO_FEW_SAMPLES


@pytest.mark.parametrize("omega", [0.4, 3.0, 12.0])
def test_estimate_omega_long_window_banded_search(omega: float) -> None:
    """20 s at 30 fps (600 frames): the banded search (decimated full span + recent full rate)."""
    t = np.arange(600) / FPS
    rng = np.random.default_rng(1000 + int(omega))
    xy = markers(rng, omega, k=3, t=t, noise=NOISE)
    xy[1, 100:400] = np.nan
    for init in (None, 1.01 * omega, 2.0 * omega, 0.5 * omega):
        est = estimate_omega(t, xy, 0.05, NYQUIST, omega_init=init, model="projective")
        assert est.status is FitStatus.OK
        assert est.omega == pytest.approx(omega, rel=1e-3)
        assert est.n_evaluations < 800  # vs ~1200 grid points x 600 samples for a direct grid


def test_long_random_window_is_safe() -> None:
    rng = np.random.default_rng(1100)
    t = np.cumsum(rng.uniform(0.01, 0.06, 500))
    xy = rng.normal(0, 0.2, (3, 500, 2))
    xy[rng.random((3, 500)) < 0.7] = np.nan
    for model in ("harmonic", "projective"):
        est = estimate_omega(t, xy, 0.05, NYQUIST, omega_init=3.0, model=model)  # type: ignore[arg-type]
        assert math.isfinite(est.omega) and math.isfinite(est.residual)
        assert all_finite(fit_trajectories(t, xy, est.omega, model))  # type: ignore[arg-type]


def test_bad_arguments_raise() -> None:
    xy = np.zeros((1, N, 2))
    with pytest.raises(ValueError):
        fit_trajectories(T, xy[:, :10], 1.0)
    with pytest.raises(ValueError):
        fit_trajectories(T, xy, math.nan)
    with pytest.raises(ValueError):
        fit_trajectories(T, xy, 1.0, "elliptic")  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        estimate_omega(T, xy, 2.0, 1.0)
    with pytest.raises(ValueError):
        fit_conic(np.zeros((5, 3)))


# --------------------------------------------------------------------------------------------------
# Property-based robustness
# --------------------------------------------------------------------------------------------------

coord = st.one_of(
    st.floats(-5.0, 5.0, allow_nan=False),
    st.just(math.nan),
    st.just(0.0),
)


@st.composite
def windows(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    k = draw(st.integers(0, 3))
    n = draw(st.integers(0, 12))
    dt = draw(st.lists(st.floats(1e-3, 1.0), min_size=n, max_size=n))
    t = draw(st.floats(-100.0, 100.0)) + np.cumsum(dt)
    flat = draw(st.lists(coord, min_size=2 * k * n, max_size=2 * k * n))
    xy = np.array(flat, dtype=float).reshape(k, n, 2)
    # a whole row is missing when either coordinate is
    xy[np.isnan(xy).any(axis=-1)] = np.nan
    return np.asarray(t, dtype=float), xy


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(windows(), st.floats(0.0, 50.0), st.sampled_from(["harmonic", "projective"]))
def test_random_inputs_never_raise_or_produce_nan(
    window: tuple[np.ndarray, np.ndarray], omega: float, model: str
) -> None:
    t, xy = window
    fit = fit_trajectories(t, xy, omega, model)  # type: ignore[arg-type]
    assert len(fit.status) == xy.shape[0] and fit.valid.shape == (xy.shape[0],)
    assert all_finite(fit)  # valid or not: params, predictions, tangents, residuals all finite
    for ell in fit.ellipses(only_valid=False):
        assert ell is None or all(
            math.isfinite(x) for x in (ell.x0, ell.y0, ell.a, ell.b, ell.alpha)
        )
    assert all_finite(static_fit(t, xy))
    for conic in fit_conics(xy):
        assert math.isfinite(conic.residual) and math.isfinite(conic.coverage)
    est = estimate_omega(t, xy, 0.1, 30.0, omega_init=omega or None, model=model)  # type: ignore[arg-type]
    assert math.isfinite(est.omega) and not math.isnan(est.residual)
    assert isinstance(est.status, FitStatus)


def test_single_phase_evaluation_checks_the_parameters_shape() -> None:
    with pytest.raises(ValueError, match="params"):
        trajectory_point("projective", np.zeros((2, 2, 3)), 0.0)
    with pytest.raises(ValueError, match="params"):
        trajectory_point("harmonic", np.zeros((2, 3)), 0.0)


@pytest.mark.parametrize("order", ["equal", "shuffled", "reversed"])
def test_windows_whose_times_do_not_increase_raise(order: str) -> None:
    """Equal times over a long window divided by zero in the ω search; shuffled ones gave a
    still target. NaN times stay missing samples."""
    n = 300
    t = np.arange(n) / 30.0
    xy = np.stack([np.cos(t), np.sin(t)], axis=-1)[None] * 0.05
    bad = {"equal": np.zeros(n), "shuffled": np.random.default_rng(1).permutation(t),
           "reversed": t[::-1].copy()}[order]
    for call in (lambda tt: estimate_omega(tt, xy, 0.2, 3.0),
                 lambda tt: fit_trajectories(tt, xy, 1.0), lambda tt: static_fit(tt, xy)):
        with pytest.raises(ValueError, match="t must increase"):
            call(bad)
    with_nan = t.copy()
    with_nan[5] = np.nan
    assert static_fit(with_nan, xy).n_samples[0] == n - 1
