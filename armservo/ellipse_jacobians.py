"""Interaction matrices of image ellipses and of the ellipse-to-point error laws.

A marker on a body spinning about a fixed axis moves on a 3D circle whose perspective image is an
ellipse ``(x0, y0, a, b, α)`` (DESIGN §3). This module gives, in normalised image coordinates and
for a camera twist ``v_c = (v, w)`` (linear first, camera frame, DESIGN §1):

* the point interaction matrix (paper eq. 14), vectorised;
* the paper's three-point approximation of the ellipse-parameter rows (eq. 12-13, with the ``L_α``
  sign corrected as in DESIGN §4);
* the paper's error (eq. 15 as printed) with its correct Jacobian, and the paper's eq. 11 as printed
  (so the size of the misprint can be measured);
* the ``on_ellipse`` residual ``ρ - 1`` (DESIGN §4.3) and its Jacobian;
* the partial derivatives of both errors w.r.t. the five ellipse parameters (chain-rule pieces);
* a measurement of the *true* ellipse-parameter Jacobian of the image of a 3D circle by central
  finite differences of the exact projective geometry, and a seeded report of how far the
  three-point approximation is from it.

Shapes: every per-marker input is an array of shape ``(k,)`` (any common broadcast shape ``(...)``
works, scalars included); outputs carry that leading shape, e.g. ``(k, 6)`` or ``(k, 2, 6)``.
Units: image quantities ``x0, y0, a, b, x*, y*`` are normalised coordinates (dimensionless, i.e.
metres per metre of depth), ``α`` in radians, depth ``Z`` in metres. A Jacobian row maps the twist
``(v [m/s], w [rad/s])`` to a parameter rate, so its first three entries are in ``1/m`` and its last
three are dimensionless (per radian).

Only numpy is used; this module imports nothing else from ``armservo``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

__all__ = [
    "PARAMETER_NAMES",
    "ApproximationReport",
    "EllipseJacobians",
    "approximation_error_report",
    "circle_image_conic",
    "circle_image_ellipse",
    "ellipse_from_conic",
    "ellipse_parameter_jacobians",
    "ellipse_parameter_jacobians_as_printed",
    "on_ellipse_error",
    "on_ellipse_error_jacobian",
    "on_ellipse_param_gradient",
    "paper_error",
    "paper_error_jacobian",
    "paper_error_jacobian_as_printed",
    "paper_error_param_gradient",
    "point_interaction_rows",
    "se3_exp",
    "true_ellipse_parameter_jacobian",
]

#: Order of the ellipse parameters in every stacked array of this module.
PARAMETER_NAMES: tuple[str, str, str, str, str] = ("x0", "y0", "a", "b", "alpha")

#: Below this ``ρ`` the direction from the ellipse centre to ``s*`` is undefined (see
#: :func:`on_ellipse_param_gradient`). Normalised units; 1e-12 is far below any pixel.
_RHO_MIN = 1e-12


def _c(t: FloatArray) -> FloatArray:
    """Per-marker scalar ``(...)`` as a column ``(..., 1)``, to scale ``(..., 6)`` rows."""
    return t[..., None]


def _f(*arrays: ArrayLike) -> list[FloatArray]:
    """Convert to float64 and broadcast to a common shape (the per-marker shape ``(...)``)."""
    return [np.asarray(b, dtype=np.float64) for b in np.broadcast_arrays(*map(np.asarray, arrays))]


# --------------------------------------------------------------------------------------------------
# Point interaction matrix


def point_interaction_rows(x: ArrayLike, y: ArrayLike, Z: ArrayLike) -> FloatArray:
    """Interaction matrix of static image points, ``ẋ = L v_c`` (paper eq. 14).

    ``L_x = [-1/Z, 0, x/Z, x·y, -(1+x²), y]``, ``L_y = [0, -1/Z, y/Z, 1+y², -x·y, -x]``.

    Args:
        x, y: normalised image coordinates, shape ``(...)``.
        Z: depth of the 3D point [m], ``> 0``, broadcastable to ``(...)``.

    Returns:
        ``(..., 2, 6)``: row 0 is ``L_x``, row 1 is ``L_y``; entries 0-2 in 1/m, 3-5 per rad.
    """
    x_, y_, Z_ = _f(x, y, Z)
    iz = 1.0 / Z_
    zero = np.zeros_like(x_)
    Lx = np.stack([-iz, zero, x_ * iz, x_ * y_, -(1.0 + x_ * x_), y_], axis=-1)
    Ly = np.stack([zero, -iz, y_ * iz, 1.0 + y_ * y_, -x_ * y_, -x_], axis=-1)
    return np.stack([Lx, Ly], axis=-2)


# --------------------------------------------------------------------------------------------------
# Three-point ellipse-parameter Jacobians (paper eq. 12-13, corrected)


@dataclass(frozen=True)
class EllipseJacobians:
    """Rows ``d(param)/dt = L_param · v_c`` of the five ellipse parameters, each ``(..., 6)``."""

    L_x0: FloatArray
    L_y0: FloatArray
    L_a: FloatArray
    L_b: FloatArray
    L_alpha: FloatArray

    def stacked(self) -> FloatArray:
        """``(..., 5, 6)`` in the order of :data:`PARAMETER_NAMES` (x0, y0, a, b, α)."""
        return np.stack([self.L_x0, self.L_y0, self.L_a, self.L_b, self.L_alpha], axis=-2)


def _three_point_jacobians(
    x0: ArrayLike,
    y0: ArrayLike,
    a: ArrayLike,
    b: ArrayLike,
    alpha: ArrayLike,
    Z: ArrayLike,
    alpha_sign: float,
) -> EllipseJacobians:
    x0_, y0_, a_, b_, al, Z_ = _f(x0, y0, a, b, alpha, Z)
    C, S = np.cos(al), np.sin(al)
    # x1: major-axis end, x2: minor-axis end. They and x0 are treated as images of fixed 3D
    # points at the one depth estimate Ẑ: that is the approximation (they are not material points).
    dx1, dy1 = a_ * C, a_ * S  # x1 - x0
    dx2, dy2 = -b_ * S, b_ * C  # x2 - x0
    L0 = point_interaction_rows(x0_, y0_, Z_)
    D1 = point_interaction_rows(x0_ + dx1, y0_ + dy1, Z_) - L0  # (L_x1 - L_x0, L_y1 - L_y0)
    D2 = point_interaction_rows(x0_ + dx2, y0_ + dy2, Z_) - L0
    # α = atan2(Δy, Δx) ⇒ dα = (-Δy dΔx + Δx dΔy)/|Δ|²; the paper prints -Δx on the 2nd term.
    L_alpha = (-_c(dy1) * D1[..., 0, :] + alpha_sign * _c(dx1) * D1[..., 1, :]) / _c(a_ * a_)
    L_a = (_c(dx1) * D1[..., 0, :] + _c(dy1) * D1[..., 1, :]) / _c(a_)
    L_b = (_c(dx2) * D2[..., 0, :] + _c(dy2) * D2[..., 1, :]) / _c(b_)
    return EllipseJacobians(
        L_x0=L0[..., 0, :], L_y0=L0[..., 1, :], L_a=L_a, L_b=L_b, L_alpha=L_alpha
    )


def ellipse_parameter_jacobians(
    x0: ArrayLike, y0: ArrayLike, a: ArrayLike, b: ArrayLike, alpha: ArrayLike, Z: ArrayLike
) -> EllipseJacobians:
    """Three-point approximation of the ellipse-parameter rows (paper eq. 12-13, corrected).

    With ``x1 = x0 + a(C, S)`` (major-axis end), ``x2 = x0 + b(-S, C)`` (minor-axis end) and the
    point matrices ``L_x0, L_x1, L_x2`` of :func:`point_interaction_rows` at depth ``Z``::

        L_α = [-(y1-y0)(L_x1-L_x0) + (x1-x0)(L_y1-L_y0)] / a²
        L_a = [ (x1-x0)(L_x1-L_x0) + (y1-y0)(L_y1-L_y0)] / a
        L_b = [ (x2-x0)(L_x2-L_x0) + (y2-y0)(L_y2-L_y0)] / b

    i.e. the exact derivatives of ``α = atan2(y1-y0, x1-x0)``, ``a = |x1-x0|``, ``b = |x2-x0|`` *if*
    ``x0, x1, x2`` were images of fixed 3D points at depth ``Z``. They are not (the centre of an
    image ellipse is not the image of the circle's centre, the axis ends are not material points),
    so this is an approximation; :func:`approximation_error_report` measures it. ``L_a`` and ``L_b``
    depend on which end of each axis is used (``α`` and ``α+π`` give different rows, as the point
    matrix is quadratic in the image position); ``L_α`` does not (the quadratic terms cancel).

    Args:
        x0, y0: ellipse centre (normalised), ``(k,)``.
        a, b: semi-axes, ``a >= b > 0`` (normalised), ``(k,)``.
        alpha: major-axis orientation [rad], ``(k,)``.
        Z: depth estimate Ẑ [m] used for all three points; scalar or ``(k,)``.

    Returns:
        :class:`EllipseJacobians` with five ``(k, 6)`` rows.
    """
    return _three_point_jacobians(x0, y0, a, b, alpha, Z, alpha_sign=+1.0)


def ellipse_parameter_jacobians_as_printed(
    x0: ArrayLike, y0: ArrayLike, a: ArrayLike, b: ArrayLike, alpha: ArrayLike, Z: ArrayLike
) -> EllipseJacobians:
    """Paper eq. 13 exactly as printed: ``L_α`` has ``-(x1-x0)`` on its second term (a sign error).

    Only ``L_alpha`` differs from :func:`ellipse_parameter_jacobians`. Kept to reproduce the paper.
    """
    return _three_point_jacobians(x0, y0, a, b, alpha, Z, alpha_sign=-1.0)


# --------------------------------------------------------------------------------------------------
# Paper error (eq. 15)


def paper_error(
    x0: ArrayLike,
    y0: ArrayLike,
    a: ArrayLike,
    b: ArrayLike,
    alpha: ArrayLike,
    xs: ArrayLike,
    ys: ArrayLike,
) -> FloatArray:
    """Paper eq. 15 as printed, ``(k, 2)``::

        e1 =  C(x0-x*)/a + S(y0-y*)/b
        e2 = -S(x0-x*)/a + C(y0-y*)/b

    Dimensionless. ``e = R(-α)·(dx/a, dy/b)`` (scale first, then rotate), so
    ``|e|² = dx²/a² + dy²/b²`` does not depend on ``α``.
    ``e`` vanishes iff ``s* = (x*, y*)`` is the ellipse *centre*, not when
    ``s*`` lies on the ellipse as the paper's text claims; ``|e| = 1`` on the *axis-aligned* ellipse
    only. Being on the ellipse needs rotate-then-scale, see :func:`on_ellipse_error`.
    """
    x0_, y0_, a_, b_, al, xs_, ys_ = _f(x0, y0, a, b, alpha, xs, ys)
    C, S = np.cos(al), np.sin(al)
    dx, dy = x0_ - xs_, y0_ - ys_
    return np.stack([C * dx / a_ + S * dy / b_, -S * dx / a_ + C * dy / b_], axis=-1)


def paper_error_param_gradient(
    x0: ArrayLike,
    y0: ArrayLike,
    a: ArrayLike,
    b: ArrayLike,
    alpha: ArrayLike,
    xs: ArrayLike,
    ys: ArrayLike,
) -> FloatArray:
    """``∂e/∂(x0, y0, a, b, α)`` of :func:`paper_error`, ``(k, 2, 5)``.

    With ``dx = x0-x*``, ``dy = y0-y*``::

        ∂e1 = [ C/a, S/b, -C·dx/a²,  -S·dy/b²,  -S·dx/a + C·dy/b ]
        ∂e2 = [-S/a, C/b,  S·dx/a²,  -C·dy/b²,  -C·dx/a - S·dy/b ]

    The α entries equal ``e2`` and ``-e1`` exactly (differentiating C→-S, S→C leaves each term's own
    ``/a`` or ``/b``), which is what DESIGN §4.2 uses. Units: 1, 1, 1, 1, 1/rad.
    """
    x0_, y0_, a_, b_, al, xs_, ys_ = _f(x0, y0, a, b, alpha, xs, ys)
    C, S = np.cos(al), np.sin(al)
    dx, dy = x0_ - xs_, y0_ - ys_
    g1 = np.stack(
        [C / a_, S / b_, -C * dx / a_**2, -S * dy / b_**2, -S * dx / a_ + C * dy / b_], -1
    )
    g2 = np.stack(
        [-S / a_, C / b_, S * dx / a_**2, -C * dy / b_**2, -C * dx / a_ - S * dy / b_], -1
    )
    return np.stack([g1, g2], axis=-2)


def _paper_jacobian(
    x0: ArrayLike,
    y0: ArrayLike,
    a: ArrayLike,
    b: ArrayLike,
    alpha: ArrayLike,
    xs: ArrayLike,
    ys: ArrayLike,
    J: EllipseJacobians,
    half: float,
) -> FloatArray:
    x0_, y0_, a_, b_, al, xs_, ys_ = _f(x0, y0, a, b, alpha, xs, ys)
    C, S = np.cos(al), np.sin(al)
    dx, dy = x0_ - xs_, y0_ - ys_
    e = paper_error(x0_, y0_, a_, b_, al, xs_, ys_)
    e1, e2 = e[..., 0], e[..., 1]
    # Written term by term as DESIGN §4.2 (and paper eq. 11) print it, not via the param gradient,
    # so the tests can check one against the other.
    L1 = (
        _c(e2) * J.L_alpha
        + _c(C / a_) * J.L_x0
        + _c(S / b_) * J.L_y0
        - _c(half * C * dx / a_**2) * J.L_a
        - _c(half * S * dy / b_**2) * J.L_b
    )
    L2 = (
        -_c(e1) * J.L_alpha
        - _c(S / a_) * J.L_x0
        + _c(C / b_) * J.L_y0
        + _c(half * S * dx / a_**2) * J.L_a
        - _c(half * C * dy / b_**2) * J.L_b
    )
    return np.stack([L1, L2], axis=-2)


def paper_error_jacobian(
    x0: ArrayLike,
    y0: ArrayLike,
    a: ArrayLike,
    b: ArrayLike,
    alpha: ArrayLike,
    xs: ArrayLike,
    ys: ArrayLike,
    Z: ArrayLike,
    *,
    jacobians: EllipseJacobians | None = None,
) -> FloatArray:
    """Correct Jacobian of :func:`paper_error` w.r.t. the camera twist, ``(k, 2, 6)``, DESIGN §4.2::

        L_e1 =  e2·L_α + (C/a)L_x0 + (S/b)L_y0 - C(x0-x*)/a²·L_a - S(y0-y*)/b²·L_b
        L_e2 = -e1·L_α - (S/a)L_x0 + (C/b)L_y0 + S(x0-x*)/a²·L_a - C(y0-y*)/b²·L_b

    ``s*`` is a fixed image point, so only the ellipse parameters move. The parameter rows are
    ``jacobians`` if given, else :func:`ellipse_parameter_jacobians` at depth ``Z`` [m].
    Units: 1/m (linear part), 1/rad (angular part).
    """
    J = jacobians if jacobians is not None else ellipse_parameter_jacobians(x0, y0, a, b, alpha, Z)
    return _paper_jacobian(x0, y0, a, b, alpha, xs, ys, J, half=1.0)


def paper_error_jacobian_as_printed(
    x0: ArrayLike,
    y0: ArrayLike,
    a: ArrayLike,
    b: ArrayLike,
    alpha: ArrayLike,
    xs: ArrayLike,
    ys: ArrayLike,
    Z: ArrayLike,
) -> FloatArray:
    """Paper eq. 11 exactly as printed, ``(k, 2, 6)``: the ``L_a``, ``L_b`` terms carry ``1/(2a²)``,
    ``1/(2b²)`` instead of ``1/a²``, ``1/b²``, and ``L_α`` comes from eq. 13 as printed (wrong sign
    on its second term, :func:`ellipse_parameter_jacobians_as_printed`). For measuring the misprint
    only.
    """
    J = ellipse_parameter_jacobians_as_printed(x0, y0, a, b, alpha, Z)
    return _paper_jacobian(x0, y0, a, b, alpha, xs, ys, J, half=0.5)


# --------------------------------------------------------------------------------------------------
# On-ellipse residual (DESIGN §4.3)


def _ellipse_frame(
    x0: ArrayLike,
    y0: ArrayLike,
    a: ArrayLike,
    b: ArrayLike,
    alpha: ArrayLike,
    xs: ArrayLike,
    ys: ArrayLike,
) -> tuple[FloatArray, ...]:
    """``s*`` in the ellipse frame: rotated offsets ``p, q``, scaled ``u = p/a, w = q/b``."""
    x0_, y0_, a_, b_, al, xs_, ys_ = _f(x0, y0, a, b, alpha, xs, ys)
    C, S = np.cos(al), np.sin(al)
    px, py = xs_ - x0_, ys_ - y0_
    p = C * px + S * py
    q = -S * px + C * py
    return p / a_, q / b_, p, q, a_, b_, C, S


def on_ellipse_error(
    x0: ArrayLike,
    y0: ArrayLike,
    a: ArrayLike,
    b: ArrayLike,
    alpha: ArrayLike,
    xs: ArrayLike,
    ys: ArrayLike,
) -> FloatArray:
    """Residual ``ρ - 1`` of ``s*`` against the ellipse, ``(k,)``, dimensionless.

    ``u = [C(x*-x0) + S(y*-y0)]/a``, ``w = [-S(x*-x0) + C(y*-y0)]/b``, ``ρ = √(u² + w²)``: zero iff
    ``s*`` lies on the ellipse, ``> 0`` outside, ``< 0`` inside, ``-1`` at the centre.
    """
    u, w, *_ = _ellipse_frame(x0, y0, a, b, alpha, xs, ys)
    return np.hypot(u, w) - 1.0


def on_ellipse_param_gradient(
    x0: ArrayLike,
    y0: ArrayLike,
    a: ArrayLike,
    b: ArrayLike,
    alpha: ArrayLike,
    xs: ArrayLike,
    ys: ArrayLike,
) -> FloatArray:
    """``∂(ρ-1)/∂(x0, y0, a, b, α)``, ``(k, 5)``.

    With ``p = C(x*-x0) + S(y*-y0)``, ``q = -S(x*-x0) + C(y*-y0)``, ``u = p/a``, ``w = q/b``::

        ∂u = [-C/a, -S/a, -u/a,  0,    q/a]
        ∂w = [ S/b, -C/b,  0,   -w/b, -p/b]
        ∂ρ = (u/ρ)·∂u + (w/ρ)·∂w

    ``(u, w)/ρ`` is a unit vector, so the gradient stays bounded as ``ρ → 0``, but its direction is
    undefined at ``ρ = 0`` (``s*`` at the ellipse centre: ``ρ`` is a cone there). For ``ρ < 1e-12``
    the row is zero, which is a valid subgradient at the apex: the law then issues no motion from
    this marker, and its residual stays ``-1`` (finite) so the degeneracy is visible to the caller.
    """
    u, w, p, q, a_, b_, C, S = _ellipse_frame(x0, y0, a, b, alpha, xs, ys)
    rho = np.hypot(u, w)
    ok = rho >= _RHO_MIN
    safe = np.where(ok, rho, 1.0)
    nu = np.where(ok, u / safe, 0.0)
    nw = np.where(ok, w / safe, 0.0)
    zero = np.zeros_like(u)
    du = np.stack([-C / a_, -S / a_, -u / a_, zero, q / a_], axis=-1)
    dw = np.stack([S / b_, -C / b_, zero, -w / b_, -p / b_], axis=-1)
    return nu[..., None] * du + nw[..., None] * dw


def on_ellipse_error_jacobian(
    x0: ArrayLike,
    y0: ArrayLike,
    a: ArrayLike,
    b: ArrayLike,
    alpha: ArrayLike,
    xs: ArrayLike,
    ys: ArrayLike,
    Z: ArrayLike,
    *,
    jacobians: EllipseJacobians | None = None,
) -> FloatArray:
    """Jacobian of :func:`on_ellipse_error` w.r.t. the camera twist, ``(k, 6)``.

    ``L_ρ = Σ_j ∂ρ/∂p_j · L_{p_j}`` over ``p = (x0, y0, a, b, α)``
    (:func:`on_ellipse_param_gradient` times the rows of ``jacobians``, default
    :func:`ellipse_parameter_jacobians` at depth ``Z`` [m]). Zero row where ``s*`` is at the ellipse
    centre (see :func:`on_ellipse_param_gradient`).
    """
    J = jacobians if jacobians is not None else ellipse_parameter_jacobians(x0, y0, a, b, alpha, Z)
    g = on_ellipse_param_gradient(x0, y0, a, b, alpha, xs, ys)
    return np.einsum("...j,...jk->...k", g, J.stacked())


# --------------------------------------------------------------------------------------------------
# Exact image of a 3D circle, and the true ellipse-parameter Jacobian


def _hat(w: FloatArray) -> FloatArray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def se3_exp(twist: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Exponential of a twist ``ξ = (v, w)`` (linear first): returns ``(R (3,3), t (3,))``.

    ``R = I + sinθ/θ [w] + (1-cosθ)/θ² [w]²``, ``t = V v`` with
    ``V = I + (1-cosθ)/θ² [w] + (θ-sinθ)/θ³ [w]²``, ``θ = |w|`` (same convention as ``pin.exp6``).
    Taylor series below θ = 1e-4 avoid 0/0.
    """
    xi = np.asarray(twist, dtype=np.float64).reshape(6)
    v, w = xi[:3], xi[3:]
    th = float(np.linalg.norm(w))
    W = _hat(w)
    W2 = W @ W
    if th < 1e-4:
        t2 = th * th
        A = 1.0 - t2 / 6.0
        B = 0.5 - t2 / 24.0
        Cc = 1.0 / 6.0 - t2 / 120.0
    else:
        A = np.sin(th) / th
        B = (1.0 - np.cos(th)) / th**2
        Cc = (th - np.sin(th)) / th**3
    R = np.eye(3) + A * W + B * W2
    V = np.eye(3) + B * W + Cc * W2
    return R, V @ v


def circle_image_conic(centre: ArrayLike, radius: float, u: ArrayLike, v: ArrayLike) -> FloatArray:
    """Conic ``Q`` (3x3, symmetric, up to scale) of the perspective image of a 3D circle.

    The circle ``P(θ) = c + r(cosθ u + sinθ v)`` (camera coordinates [m], ``u, v`` orthonormal)
    images to ``x̃ ≃ H [cosθ, sinθ, 1]ᵀ`` with ``H = [r u | r v | c]``; the unit circle is
    ``diag(1, 1, -1)``, so ``Q = H⁻ᵀ diag(1, 1, -1) H⁻¹`` and image points satisfy
    ``[x, y, 1] Q [x, y, 1]ᵀ = 0``.
    """
    H = np.column_stack(
        [radius * np.asarray(u, float), radius * np.asarray(v, float), np.asarray(centre, float)]
    )
    Hinv = np.linalg.inv(H)  # singular iff the circle's plane contains the optical centre
    Q = Hinv.T @ np.diag([1.0, 1.0, -1.0]) @ Hinv
    return 0.5 * (Q + Q.T)


def ellipse_from_conic(Q: ArrayLike) -> tuple[float, float, float, float, float]:
    """``(x0, y0, a, b, α)`` of a real ellipse given by the symmetric conic ``Q`` (any scale/sign).

    Centre ``x0 = -M⁻¹ q`` with ``M = Q[:2,:2]``, ``q = Q[:2,2]``; then ``(x-x0)ᵀ M (x-x0) = -f'``
    with ``f' = Q[2,2] + q·x0``. The eigenvalues ``λ1 <= λ2`` of ``M/(-f')`` give
    ``a = λ1^-½ >= b = λ2^-½``, and ``α`` is the angle of ``λ1``'s eigenvector, wrapped to
    ``(-π/2, π/2]`` (the axis is a line).

    Raises:
        ValueError: if ``Q`` is not a real, non-degenerate ellipse (e.g. a hyperbola when the circle
            crosses the camera's focal plane).
    """
    Qa = np.asarray(Q, dtype=np.float64)
    M, q = Qa[:2, :2], Qa[:2, 2]
    c = -np.linalg.solve(M, q)
    fp = Qa[2, 2] + q @ c
    lam, vec = np.linalg.eigh(M / -fp)
    if not (np.all(np.isfinite(lam)) and lam[0] > 0.0):
        raise ValueError(f"conic is not a real ellipse (eigenvalues {lam})")
    alpha = float(np.arctan2(vec[1, 0], vec[0, 0]))
    alpha = _wrap_half_pi(alpha)
    return float(c[0]), float(c[1]), float(lam[0] ** -0.5), float(lam[1] ** -0.5), alpha


def _wrap_half_pi(angle: float) -> float:
    """Wrap an axis angle (defined mod π) into ``(-π/2, π/2]``."""
    w = (angle + np.pi / 2.0) % np.pi - np.pi / 2.0
    return float(np.pi / 2.0) if w == -np.pi / 2.0 else float(w)


def circle_image_ellipse(
    centre: ArrayLike, radius: float, u: ArrayLike, v: ArrayLike
) -> tuple[float, float, float, float, float]:
    """Exact ``(x0, y0, a, b, α)`` of the image of a 3D circle (see :func:`circle_image_conic`)."""
    return ellipse_from_conic(circle_image_conic(centre, radius, u, v))


def true_ellipse_parameter_jacobian(
    circle_centre: ArrayLike,
    radius: float,
    u: ArrayLike,
    v: ArrayLike,
    eps: float = 1e-6,
) -> FloatArray:
    """True ``∂(x0, y0, a, b, α)/∂v_c`` of the image of a static 3D circle, ``(5, 6)``.

    Central finite differences of the exact projective image: the camera moving with twist ``ξ``
    (camera frame) for unit time has new pose ``T·exp(ξ)``, so a static point ``P`` is seen at
    ``P' = exp(ξ)⁻¹ P = exp(-ξ) P`` (and the circle's axes rotate by the same ``R``). For each twist
    component ``i`` the ellipse is recomputed at ``exp(∓eps·e_i)`` and differenced; the ``α``
    difference is wrapped into ``(-π/2, π/2]`` because an axis angle is defined mod π.

    Args:
        circle_centre: circle centre in the camera frame [m], ``(3,)``, in front of the camera.
        radius: circle radius [m].
        u, v: orthonormal in-plane axes of the circle, ``(3,)``.
        eps: step on the twist components (m or rad).

    Returns:
        ``(5, 6)``, rows in the order of :data:`PARAMETER_NAMES`. Meaningless where ``a ≈ b`` (a
        circular image: ``α`` undefined, ``a`` and ``b`` not differentiable).
    """
    c0 = np.asarray(circle_centre, dtype=np.float64)
    u0 = np.asarray(u, dtype=np.float64)
    v0 = np.asarray(v, dtype=np.float64)

    def params(xi: FloatArray) -> FloatArray:
        R, t = se3_exp(-xi)  # P' = exp(-ξ) P
        return np.array(circle_image_ellipse(R @ c0 + t, radius, R @ u0, R @ v0))

    J = np.empty((5, 6))
    for i in range(6):  # six twist components of one circle; markers are not looped over here
        d = np.zeros(6)
        d[i] = eps
        diff = params(d) - params(-d)
        diff[4] = _wrap_half_pi(float(diff[4]))
        J[:, i] = diff / (2.0 * eps)
    return J


# --------------------------------------------------------------------------------------------------
# Approximation report


@dataclass(frozen=True)
class ApproximationReport:
    """Relative errors ``‖L_approx - L_true‖ / ‖L_true‖`` of the three-point rows, per circle.

    ``relative_errors`` is ``(n, 5)`` in the order of :data:`PARAMETER_NAMES`; rows ``a, b, α`` are
    NaN for circles whose image is (nearly) circular, where they are undefined. Norms are plain
    2-norms of the 6-vector, mixing 1/m and 1/rad entries.
    """

    relative_errors: FloatArray
    depths: FloatArray  # true depth of each circle centre [m] (= Ẑ used for the approximation)
    radii: FloatArray  # [m]
    tilts_deg: FloatArray  # angle between circle normal and optical axis [deg]
    axis_ratios: FloatArray  # b/a of the exact image
    params: FloatArray  # (n, 5) exact image ellipse (x0, y0, a, b, α) of each circle
    L_true: FloatArray = field(repr=False)  # (n, 5, 6)
    L_approx: FloatArray = field(repr=False)  # (n, 5, 6)

    def median(self) -> dict[str, float]:
        """Median relative error per parameter row (NaNs ignored)."""
        return _summary(self.relative_errors, np.nanmedian)

    def max(self) -> dict[str, float]:
        """Maximum relative error per parameter row (NaNs ignored)."""
        return _summary(self.relative_errors, np.nanmax)


def _summary(err: FloatArray, fn: Callable[[FloatArray], float]) -> dict[str, float]:
    out: dict[str, float] = {}
    for j, name in enumerate(PARAMETER_NAMES):
        col = err[:, j]
        out[name] = float(fn(col)) if np.any(np.isfinite(col)) else float("nan")
    return out


def approximation_error_report(
    n: int = 50,
    seed: int = 0,
    tilt_deg: tuple[float, float] = (20.0, 70.0),
    depth: tuple[float, float] = (0.3, 0.6),
    radius: tuple[float, float] = (0.03, 0.1),
    max_offset: float = 0.2,
    eps: float = 1e-6,
    circular_tol: float = 1e-3,
) -> ApproximationReport:
    """Compare :func:`ellipse_parameter_jacobians` with :func:`true_ellipse_parameter_jacobian`.

    Seeded random circles: centre depth ``Z ~ U(depth)`` [m], image position of the centre
    ``(x, y) ~ U(±max_offset)`` (normalised), radius ``~ U(radius)`` [m], normal tilted from the
    optical axis by ``~ U(tilt_deg)`` [deg] about a random in-plane direction, random in-plane phase
    of ``u, v``. ``tilt_deg=(0, 0)`` gives fronto-parallel circles. The approximation uses the exact
    image ellipse and ``Ẑ`` = the true depth of the circle centre.

    Rows ``a, b, α`` are reported as NaN where ``1 - b/a < circular_tol`` (image nearly a circle:
    the true rows are undefined or dominated by FD noise).
    """
    rng = np.random.default_rng(seed)
    errs = np.empty((n, 5))
    Lt = np.empty((n, 5, 6))
    La = np.empty((n, 5, 6))
    P = np.empty((n, 5))
    Zs, rs, tilts, ratios = (np.empty(n) for _ in range(4))
    for i in range(n):  # one circle per sample; each needs its own FD sweep
        Z = rng.uniform(*depth)
        xy = rng.uniform(-max_offset, max_offset, size=2)
        c = Z * np.array([xy[0], xy[1], 1.0])
        r = rng.uniform(*radius)
        tilt = np.deg2rad(rng.uniform(*tilt_deg))
        phi = rng.uniform(0.0, 2.0 * np.pi)
        k_axis = np.array([np.cos(phi), np.sin(phi), 0.0])
        R_tilt, _ = se3_exp(np.concatenate([np.zeros(3), tilt * k_axis]))
        normal = R_tilt @ np.array([0.0, 0.0, 1.0])
        psi = rng.uniform(0.0, 2.0 * np.pi)
        e1 = R_tilt @ np.array([np.cos(psi), np.sin(psi), 0.0])
        e2 = np.cross(normal, e1)
        x0, y0, a, b, al = circle_image_ellipse(c, r, e1, e2)
        P[i] = (x0, y0, a, b, al)
        Lt[i] = true_ellipse_parameter_jacobian(c, r, e1, e2, eps=eps)
        La[i] = ellipse_parameter_jacobians(x0, y0, a, b, al, Z).stacked()
        errs[i] = np.linalg.norm(La[i] - Lt[i], axis=1) / np.linalg.norm(Lt[i], axis=1)
        if 1.0 - b / a < circular_tol:
            errs[i, 2:] = np.nan
        Zs[i], rs[i], tilts[i], ratios[i] = Z, r, np.rad2deg(tilt), b / a
    return ApproximationReport(
        relative_errors=errs,
        depths=Zs,
        radii=rs,
        tilts_deg=tilts,
        axis_ratios=ratios,
        params=P,
        L_true=Lt,
        L_approx=La,
    )
