"""Tests of armservo.ellipse_jacobians: each Jacobian against finite differences of geometry."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armservo import ellipse_jacobians as ej
from armservo.ellipse_jacobians import (
    PARAMETER_NAMES,
    approximation_error_report,
    circle_image_conic,
    circle_image_ellipse,
    ellipse_parameter_jacobians,
    ellipse_parameter_jacobians_as_printed,
    on_ellipse_error,
    on_ellipse_error_jacobian,
    on_ellipse_param_gradient,
    paper_error,
    paper_error_jacobian,
    paper_error_jacobian_as_printed,
    paper_error_param_gradient,
    point_interaction_rows,
    se3_exp,
    true_ellipse_parameter_jacobian,
)

K = 7


def random_ellipses(seed: int, k: int = K) -> tuple[np.ndarray, ...]:
    """k random ellipses (x0, y0, a, b, α) with a >= b > 0, desired points (x*, y*), depth Ẑ [m]."""
    rng = np.random.default_rng(seed)
    x0, y0 = rng.uniform(-0.3, 0.3, (2, k))
    b = rng.uniform(0.02, 0.15, k)
    a = b + rng.uniform(0.01, 0.1, k)  # keep a > b strictly: the ellipse frame is then defined
    alpha = rng.uniform(-np.pi, np.pi, k)
    xs, ys = rng.uniform(-0.4, 0.4, (2, k))
    Z = rng.uniform(0.3, 0.6, k)
    return x0, y0, a, b, alpha, xs, ys, Z


def moved(P: np.ndarray, twist: np.ndarray) -> np.ndarray:
    """Static point(s) P (…, 3) seen from a camera moved by `twist` (camera frame): exp(-ξ)·P."""
    R, t = se3_exp(-twist)
    return P @ R.T + t


def fd_params(f, params: list[np.ndarray], h: float = 1e-6) -> np.ndarray:
    """Central differences of f(x0, y0, a, b, α) w.r.t. the 5 parameters, on the last axis."""
    cols = []
    for j in range(5):
        p_plus = [p.copy() for p in params]
        p_minus = [p.copy() for p in params]
        p_plus[j] += h
        p_minus[j] -= h
        cols.append((f(*p_plus) - f(*p_minus)) / (2 * h))
    return np.stack(cols, axis=-1)


# --------------------------------------------------------------------------------------------------
# SE3 exponential and point interaction matrix


def test_se3_exp_matches_pinocchio() -> None:
    pin = pytest.importorskip("pinocchio")
    rng = np.random.default_rng(0)
    for scale in (1.0, 1e-3, 1e-6, 0.0):
        xi = scale * rng.normal(size=6)
        M = pin.exp6(pin.Motion(xi[:3], xi[3:]))
        R, t = se3_exp(xi)
        np.testing.assert_allclose(R, M.rotation, atol=1e-14)
        np.testing.assert_allclose(t, M.translation, atol=1e-14)


def test_point_matrix_vs_finite_differences() -> None:
    rng = np.random.default_rng(1)
    P = np.column_stack([rng.uniform(-0.2, 0.2, (20, 2)), rng.uniform(0.3, 1.0, 20)])
    x, y, Z = P[:, 0] / P[:, 2], P[:, 1] / P[:, 2], P[:, 2]
    L = point_interaction_rows(x, y, Z)
    assert L.shape == (20, 2, 6)
    eps = 1e-6
    for i in range(6):
        d = np.zeros(6)
        d[i] = eps
        Pp, Pm = moved(P, d), moved(P, -d)
        fd = (Pp[:, :2] / Pp[:, 2:] - Pm[:, :2] / Pm[:, 2:]) / (2 * eps)
        np.testing.assert_allclose(L[:, :, i], fd, atol=1e-8, err_msg=f"twist component {i}")


def test_point_matrix_shapes_broadcast() -> None:
    assert point_interaction_rows(0.1, 0.2, 0.5).shape == (2, 6)
    assert point_interaction_rows(np.zeros((3, 4)), 0.0, 0.5).shape == (3, 4, 2, 6)


# --------------------------------------------------------------------------------------------------
# Three-point ellipse-parameter rows


def _three_point_params(P: np.ndarray) -> np.ndarray:
    """Eq. 12 from three image points (centre, major end, minor end): (…, 3) = (α, a, b)."""
    p = P[..., :2] / P[..., 2:]
    d1, d2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    return np.stack([np.arctan2(d1[:, 1], d1[:, 0]), np.hypot(*d1.T), np.hypot(*d2.T)], axis=-1)


def test_three_point_rows_are_exact_for_three_fixed_points() -> None:
    """The corrected eq. 13 is the exact Jacobian of eq. 12 when x0, x1, x2 are images of fixed 3D
    points at depth Ẑ (the model's assumption); the printed L_α is not."""
    x0, y0, a, b, alpha, _, _, Z = random_ellipses(2)
    C, S = np.cos(alpha), np.sin(alpha)
    pts = np.stack(
        [
            np.stack([x0, y0], -1),
            np.stack([x0 + a * C, y0 + a * S], -1),
            np.stack([x0 - b * S, y0 + b * C], -1),
        ],
        axis=1,
    )  # (k, 3, 2)
    P = np.concatenate([pts, np.ones((K, 3, 1))], axis=-1) * Z[:, None, None]  # back-project at Ẑ
    eps = 1e-6
    fd = np.empty((K, 3, 6))
    for i in range(6):
        d = np.zeros(6)
        d[i] = eps
        fd[:, :, i] = (_three_point_params(moved(P, d)) - _three_point_params(moved(P, -d))) / (
            2 * eps
        )
    J = ellipse_parameter_jacobians(x0, y0, a, b, alpha, Z)
    L0 = point_interaction_rows(x0, y0, Z)
    np.testing.assert_allclose(J.L_x0, L0[:, 0], atol=0)
    np.testing.assert_allclose(J.L_y0, L0[:, 1], atol=0)
    np.testing.assert_allclose(J.L_alpha, fd[:, 0], atol=1e-7)
    np.testing.assert_allclose(J.L_a, fd[:, 1], atol=1e-7)
    np.testing.assert_allclose(J.L_b, fd[:, 2], atol=1e-7)
    Jp = ellipse_parameter_jacobians_as_printed(x0, y0, a, b, alpha, Z)
    assert np.all(np.linalg.norm(Jp.L_alpha - fd[:, 0], axis=-1) > 0.1)
    # Only L_α is misprinted in eq. 13.
    np.testing.assert_array_equal(Jp.L_a, J.L_a)
    np.testing.assert_array_equal(Jp.L_b, J.L_b)


def test_three_point_rows_known_entries() -> None:
    """Rotation about the optical axis turns the image: dα/dw_z = -1; a = r/Z ⇒ da/dv_z = a/Z."""
    x0, y0, a, b, alpha, _, _, Z = random_ellipses(3)
    J = ellipse_parameter_jacobians(x0, y0, a, b, alpha, Z)
    np.testing.assert_allclose(J.L_alpha[:, 5], -1.0, atol=1e-15)
    np.testing.assert_allclose(J.L_a[:, 2], a / Z, rtol=1e-14)
    np.testing.assert_allclose(J.L_b[:, 2], b / Z, rtol=1e-14)
    # With one depth for all three points, lateral translation never changes a, b, α.
    for row in (J.L_a, J.L_b, J.L_alpha):
        np.testing.assert_allclose(row[:, :2], 0.0, atol=1e-15)
    assert J.stacked().shape == (K, 5, 6)
    # Using the other end of the axes (α + π): L_α is unchanged, L_a and L_b are not.
    Jf = ellipse_parameter_jacobians(x0, y0, a, b, alpha + np.pi, Z)
    np.testing.assert_allclose(Jf.L_alpha, J.L_alpha, atol=1e-14)
    assert np.all(np.linalg.norm(Jf.L_a - J.L_a, axis=-1) > 1e-3)


# --------------------------------------------------------------------------------------------------
# Parameter gradients and chain rule


@pytest.mark.parametrize("seed", [4, 5])
def test_param_gradients_vs_finite_differences(seed: int) -> None:
    x0, y0, a, b, alpha, xs, ys, _ = random_ellipses(seed)
    params = [x0, y0, a, b, alpha]
    g_paper = paper_error_param_gradient(x0, y0, a, b, alpha, xs, ys)
    assert g_paper.shape == (K, 2, 5)
    fd = fd_params(lambda *p: paper_error(*p, xs, ys), params)
    np.testing.assert_allclose(g_paper, fd, rtol=1e-6, atol=1e-7)

    g_on = on_ellipse_param_gradient(x0, y0, a, b, alpha, xs, ys)
    assert g_on.shape == (K, 5)
    fd = fd_params(lambda *p: on_ellipse_error(*p, xs, ys), params)
    np.testing.assert_allclose(g_on, fd, rtol=1e-6, atol=1e-7)


def test_paper_alpha_derivative_is_exactly_e2_and_minus_e1() -> None:
    """DESIGN §4.2 writes ∂e1/∂α = e2 and ∂e2/∂α = -e1; check it is exact, not an approximation."""
    x0, y0, a, b, alpha, xs, ys, _ = random_ellipses(6)
    e = paper_error(x0, y0, a, b, alpha, xs, ys)
    g = paper_error_param_gradient(x0, y0, a, b, alpha, xs, ys)
    np.testing.assert_allclose(g[:, 0, 4], e[:, 1], rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(g[:, 1, 4], -e[:, 0], rtol=1e-14, atol=1e-15)


def test_error_jacobians_equal_chain_rule() -> None:
    x0, y0, a, b, alpha, xs, ys, Z = random_ellipses(7)
    J = ellipse_parameter_jacobians(x0, y0, a, b, alpha, Z).stacked()
    chain = paper_error_param_gradient(x0, y0, a, b, alpha, xs, ys) @ J
    L = paper_error_jacobian(x0, y0, a, b, alpha, xs, ys, Z)
    assert L.shape == (K, 2, 6)
    np.testing.assert_allclose(L, chain, rtol=1e-12, atol=1e-13)

    chain_on = np.einsum("kj,kjm->km", on_ellipse_param_gradient(x0, y0, a, b, alpha, xs, ys), J)
    L_on = on_ellipse_error_jacobian(x0, y0, a, b, alpha, xs, ys, Z)
    assert L_on.shape == (K, 6)
    np.testing.assert_allclose(L_on, chain_on, rtol=1e-12, atol=1e-13)

    # A scalar Ẑ broadcasts to every marker; explicit jacobians are used as given.
    Lz = paper_error_jacobian(x0, y0, a, b, alpha, xs, ys, 0.45)
    Jz = ellipse_parameter_jacobians(x0, y0, a, b, alpha, 0.45)
    np.testing.assert_array_equal(
        Lz, paper_error_jacobian(x0, y0, a, b, alpha, xs, ys, 99.0, jacobians=Jz)
    )


def test_error_jacobians_vs_finite_differences_under_three_point_model() -> None:
    """End to end: move the three model points with the camera, refit (x0, y0, a, b, α) by eq. 12
    and difference the errors; the (corrected) Jacobians match, the as-printed one does not."""
    x0, y0, a, b, alpha, xs, ys, Z = random_ellipses(8)
    C, S = np.cos(alpha), np.sin(alpha)
    pts = np.stack(
        [
            np.stack([x0, y0], -1),
            np.stack([x0 + a * C, y0 + a * S], -1),
            np.stack([x0 - b * S, y0 + b * C], -1),
        ],
        axis=1,
    )
    P = np.concatenate([pts, np.ones((K, 3, 1))], axis=-1) * Z[:, None, None]

    def errors(twist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        Q = moved(P, twist)
        p = Q[..., :2] / Q[..., 2:]
        al, aa, bb = _three_point_params(Q).T
        args = (p[:, 0, 0], p[:, 0, 1], aa, bb, al, xs, ys)
        return paper_error(*args), on_ellipse_error(*args)

    eps = 1e-6
    fd_p, fd_o = np.empty((K, 2, 6)), np.empty((K, 6))
    for i in range(6):
        d = np.zeros(6)
        d[i] = eps
        (pp, op), (pm, om) = errors(d), errors(-d)
        fd_p[:, :, i] = (pp - pm) / (2 * eps)
        fd_o[:, i] = (op - om) / (2 * eps)
    np.testing.assert_allclose(
        paper_error_jacobian(x0, y0, a, b, alpha, xs, ys, Z), fd_p, atol=1e-6
    )
    np.testing.assert_allclose(
        on_ellipse_error_jacobian(x0, y0, a, b, alpha, xs, ys, Z), fd_o, atol=1e-6
    )
    printed = paper_error_jacobian_as_printed(x0, y0, a, b, alpha, xs, ys, Z)
    assert np.abs(printed - fd_p).max() > 0.1


def test_as_printed_jacobian_differs() -> None:
    """Eq. 11 as printed (1/(2a²), 1/(2b²) and eq. 13's L_α sign) on a typical case: measured
    relative difference 10.8 % overall (7.8 % on L_e1, 12.1 % on L_e2)."""
    args = (0.1, -0.05, 0.12, 0.07, 0.4, 0.2, 0.05, 0.5)  # x0, y0, a, b, α, x*, y*, Ẑ
    Lc = paper_error_jacobian(*args)
    Lp = paper_error_jacobian_as_printed(*args)
    rel = np.linalg.norm(Lp - Lc) / np.linalg.norm(Lc)
    print(f"\nas-printed eq. 11 vs correct: relative difference {rel:.3f}")
    assert 0.09 < rel < 0.13
    # With s* at the centre (e = 0) only the L_a, L_b terms with (x0-x*), (y0-y*) remain: both
    # vanish, so the misprint is invisible exactly at the paper's fixed point.
    at_centre = (0.1, -0.05, 0.12, 0.07, 0.4, 0.1, -0.05, 0.5)
    np.testing.assert_allclose(
        paper_error_jacobian_as_printed(*at_centre), paper_error_jacobian(*at_centre), atol=1e-15
    )


# --------------------------------------------------------------------------------------------------
# Error laws: zeros and signs


def test_paper_error_zero_at_centre_not_on_ellipse() -> None:
    x0, y0, a, b, alpha, _, _, _ = random_ellipses(9)
    np.testing.assert_allclose(paper_error(x0, y0, a, b, alpha, x0, y0), 0.0, atol=0)
    # s* on the ellipse (the paper's text claims e = 0 there): it is not.
    theta = np.linspace(0.0, 2 * np.pi, K, endpoint=False)
    C, S = np.cos(alpha), np.sin(alpha)
    xs = x0 + a * np.cos(theta) * C - b * np.sin(theta) * S
    ys = y0 + a * np.cos(theta) * S + b * np.sin(theta) * C
    e = paper_error(x0, y0, a, b, alpha, xs, ys)
    assert np.all(np.linalg.norm(e, axis=-1) > 0.5)
    np.testing.assert_allclose(on_ellipse_error(x0, y0, a, b, alpha, xs, ys), 0.0, atol=1e-14)
    # |e| = 1 only on the axis-aligned ellipse (eq. 15 scales before it rotates).
    xs0, ys0 = x0 + a * np.cos(theta), y0 + b * np.sin(theta)
    e0 = paper_error(x0, y0, a, b, alpha, xs0, ys0)
    np.testing.assert_allclose(np.linalg.norm(e0, axis=-1), 1.0, rtol=1e-14)


@pytest.mark.parametrize("theta", np.linspace(0.0, 2 * np.pi, 9))
def test_on_ellipse_zero_on_curve_sign_outside_inside(theta: float) -> None:
    x0, y0, a, b, alpha, _, _, _ = random_ellipses(10)
    C, S = np.cos(alpha), np.sin(alpha)
    for scale, sign in ((1.0, 0), (1.3, 1), (0.7, -1)):
        xs = x0 + scale * (a * np.cos(theta) * C - b * np.sin(theta) * S)
        ys = y0 + scale * (a * np.cos(theta) * S + b * np.sin(theta) * C)
        r = on_ellipse_error(x0, y0, a, b, alpha, xs, ys)
        np.testing.assert_allclose(r, scale - 1.0, atol=1e-13)  # ρ scales radially
        if sign:
            assert np.all(np.sign(r) == sign)


def test_on_ellipse_guard_at_centre() -> None:
    """s* at the centre: residual -1, Jacobian rows zero (subgradient of the cone apex), finite."""
    x0, y0, a, b, alpha, _, _, Z = random_ellipses(11)
    np.testing.assert_array_equal(on_ellipse_error(x0, y0, a, b, alpha, x0, y0), -1.0)
    g = on_ellipse_param_gradient(x0, y0, a, b, alpha, x0, y0)
    np.testing.assert_array_equal(g, 0.0)
    np.testing.assert_array_equal(on_ellipse_error_jacobian(x0, y0, a, b, alpha, x0, y0, Z), 0.0)
    # Just off the centre the gradient is bounded (unit direction times bounded partials).
    g_near = on_ellipse_param_gradient(x0, y0, a, b, alpha, x0 + 1e-11, y0)
    assert np.all(np.isfinite(g_near)) and np.abs(g_near[:, :2]).max() <= 1.0 / b.min() + 1e-9


# --------------------------------------------------------------------------------------------------
# Exact circle image and the true Jacobian


def _circle(c, n, r=0.05, psi=0.3):
    n = np.asarray(n, float) / np.linalg.norm(n)
    t = np.cross(n, [1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.cross(n, [0.0, 1.0, 0.0])
    t /= np.linalg.norm(t)
    u = np.cos(psi) * t + np.sin(psi) * np.cross(n, t)
    return np.asarray(c, float), r, u, np.cross(n, u)


def test_circle_image_matches_projected_points() -> None:
    c, r, u, v = _circle([0.04, -0.06, 0.45], [0.4, -0.2, 1.0], r=0.08)
    th = np.linspace(0, 2 * np.pi, 50)
    P = c + r * (np.cos(th)[:, None] * u + np.sin(th)[:, None] * v)
    p = np.column_stack([P[:, :2] / P[:, 2:], np.ones(50)])
    Q = circle_image_conic(c, r, u, v)
    np.testing.assert_allclose(np.einsum("ni,ij,nj->n", p, Q, p), 0.0, atol=1e-10)
    x0, y0, a, b, al = circle_image_ellipse(c, r, u, v)
    # Points in the ellipse frame satisfy (p/a)² + (q/b)² = 1.
    np.testing.assert_allclose(
        on_ellipse_error(x0, y0, a, b, al, p[:, 0], p[:, 1]), 0.0, atol=1e-10
    )
    assert a > b > 0 and -np.pi / 2 < al <= np.pi / 2
    # Fronto-parallel: a circle of radius r/Z centred on the projection of c.
    c, r, u, v = _circle([0.04, -0.06, 0.45], [0, 0, 1.0], r=0.08)
    x0, y0, a, b, _ = circle_image_ellipse(c, r, u, v)
    np.testing.assert_allclose(
        [x0, y0, a, b], [0.04 / 0.45, -0.06 / 0.45, 0.08 / 0.45, 0.08 / 0.45], atol=1e-12
    )


def test_true_jacobian_sanity() -> None:
    # A tiny circle is a point: its centre row is the point matrix at the circle's centre.
    c, r, u, v = _circle([0.05, 0.03, 0.5], [0.3, 0.1, 1.0], r=1e-4)
    J = true_ellipse_parameter_jacobian(c, r, u, v)
    L = point_interaction_rows(c[0] / c[2], c[1] / c[2], c[2])
    np.testing.assert_allclose(J[:2], L, atol=1e-6)
    # Rotation about the optical axis turns the ellipse by -w_z and changes nothing of its shape.
    c, r, u, v = _circle([0.05, 0.03, 0.5], [0.3, 0.1, 1.0], r=0.06)
    J = true_ellipse_parameter_jacobian(c, r, u, v)
    np.testing.assert_allclose(J[4, 5], -1.0, atol=1e-8)
    np.testing.assert_allclose(J[2:4, 5], 0.0, atol=1e-8)
    # Converged in the step: eps = 1e-6 and 1e-5 agree (truncation error O(eps²)).
    np.testing.assert_allclose(
        J, true_ellipse_parameter_jacobian(c, r, u, v, eps=1e-5), rtol=1e-6, atol=1e-7
    )


def test_true_jacobian_alpha_wraparound() -> None:
    """An ellipse whose major axis is vertical (α ≈ ±π/2) must not produce a ±π jump."""
    c, r, u, v = _circle([0.0, 0.0, 0.5], [1.0, 0.0, 1.0], r=0.06)  # tilted about y: major axis ∥ y
    al = circle_image_ellipse(c, r, u, v)[4]
    assert abs(abs(al) - np.pi / 2) < 1e-6
    J = true_ellipse_parameter_jacobian(c, r, u, v)
    assert np.abs(J[4]).max() < 10.0
    np.testing.assert_allclose(J[4, 5], -1.0, atol=1e-8)


# --------------------------------------------------------------------------------------------------
# How good is the three-point approximation?


@pytest.fixture(scope="module")
def fronto() -> ej.ApproximationReport:
    return approximation_error_report(n=40, seed=0, tilt_deg=(0.0, 0.0))


@pytest.fixture(scope="module")
def oblique() -> ej.ApproximationReport:
    return approximation_error_report(n=40, seed=0, tilt_deg=(20.0, 70.0))


def _fmt(d: dict[str, float]) -> str:
    return "  ".join(f"{k}={v:6.3f}" for k, v in d.items())


def test_three_point_approximation_fronto_parallel(fronto: ej.ApproximationReport) -> None:
    """Fronto-parallel circles (r/Z from 0.05 to 0.33): the centre rows are good, and their error
    scales as (r/Z)² (measured 0.29-0.51 × (r/Z)², median 1.1 %, max 2.8 %). The a, b, α rows are
    undefined there (the image is a circle) and reported as NaN."""
    print("\nfronto-parallel median:", _fmt(fronto.median()))
    print("fronto-parallel max:   ", _fmt(fronto.max()))
    err = fronto.relative_errors
    assert np.all(np.isnan(err[:, 2:]))
    assert fronto.max()["x0"] < 0.04 and fronto.max()["y0"] < 0.04
    assert fronto.median()["x0"] < 0.015 and fronto.median()["y0"] < 0.015
    assert np.all(err[:, :2] < 0.6 * (fronto.radii / fronto.depths)[:, None] ** 2)


def test_three_point_approximation_oblique(oblique: ej.ApproximationReport) -> None:
    """Oblique circles (tilt 20-70°): measured (seed 0, n = 40) median / max relative error
    x0 1.4 %/6.6 %, y0 1.3 %/5.6 %, a 12 %/21 %, b 72 %/102 %, α 91 %/99 %.
    The three-point model has L_a, L_b, L_α blind to lateral translation (one depth for all three
    points), while the true image shape changes with the viewing direction: b and α are essentially
    not captured. Bounds below are the measured values with margin, not requirements."""
    print("\noblique median:", _fmt(oblique.median()))
    print("oblique max:   ", _fmt(oblique.max()))
    med, mx = oblique.median(), oblique.max()
    assert not np.any(np.isnan(oblique.relative_errors))
    assert med["x0"] < 0.03 and med["y0"] < 0.03 and mx["x0"] < 0.12 and mx["y0"] < 0.12
    assert 0.05 < med["a"] < 0.2 and mx["a"] < 0.35
    assert med["b"] > 0.4 and med["alpha"] > 0.7  # characterisation: these rows are poor
    # The angular part of L_α is much better than its linear part, which is identically zero.
    La, Lt = oblique.L_approx[:, 4], oblique.L_true[:, 4]
    np.testing.assert_allclose(La[:, :3], 0.0, atol=1e-14)
    rel_ang = np.linalg.norm(La[:, 3:] - Lt[:, 3:], axis=1) / np.linalg.norm(Lt[:, 3:], axis=1)
    assert np.median(rel_ang) < 0.3
    assert list(PARAMETER_NAMES) == ["x0", "y0", "a", "b", "alpha"]


# --------------------------------------------------------------------------------------------------
# Robustness


finite = st.floats(-5.0, 5.0, allow_nan=False, allow_infinity=False)


@settings(max_examples=200, deadline=None)
@given(
    x0=finite,
    y0=finite,
    b=st.floats(1e-3, 5.0),
    extra=st.floats(0.0, 5.0),
    alpha=st.floats(-10.0, 10.0),
    xs=finite,
    ys=finite,
    Z=st.floats(0.05, 20.0),
    at_centre=st.booleans(),
)
def test_no_nan_or_inf(x0, y0, b, extra, alpha, xs, ys, Z, at_centre) -> None:
    a = b + extra
    if at_centre:
        xs, ys = x0, y0
    p = (np.array([x0]), np.array([y0]), np.array([a]), np.array([b]), np.array([alpha]))
    s = (np.array([xs]), np.array([ys]))
    outs = [
        paper_error(*p, *s),
        paper_error_param_gradient(*p, *s),
        paper_error_jacobian(*p, *s, Z),
        paper_error_jacobian_as_printed(*p, *s, Z),
        on_ellipse_error(*p, *s),
        on_ellipse_param_gradient(*p, *s),
        on_ellipse_error_jacobian(*p, *s, Z),
        ellipse_parameter_jacobians(*p, Z).stacked(),
        point_interaction_rows(x0, y0, Z),
    ]
    for out in outs:
        assert np.all(np.isfinite(out))
