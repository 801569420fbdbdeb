"""Feature traces of a tumbling target: ellipse fits and trajectory models (DESIGN §3).

A marker on a body spinning at a constant rate ω about a fixed axis moves on a 3D circle; seen by a
still camera its image moves on an ellipse. This module fits, for a window of observations,

1. a plain conic (:func:`fit_conic`, Halir–Flusser direct least squares, paper eq. 7-9),
2. the *harmonic* (affine) model ``x(φ) = c + A [cos φ, sin φ]ᵀ`` (exact under weak perspective),
3. the *projective* model ``x̃(φ) ≃ H [cos φ, sin φ, 1]ᵀ`` (exact for a still pinhole camera),

with the phase ``φ = ω (t - t_ref)``, and estimates the one spin rate ω shared by all markers of the
rigid body (:func:`estimate_omega`).

Conventions: image coordinates are *normalised* (``x = X/Z, y = Y/Z``), never pixels; times in
seconds, rates in rad/s, phases in rad. A window of n frames for k markers is ``t`` (n,) and ``xy``
(k, n, 2) with NaN rows where a marker was not seen (any non-finite row, or one beyond ±1e6,
counts as missing). Everything is vectorised over markers, samples and, in the ω search, over the
ω grid. Nothing here raises on bad *data* (too few samples, collinear samples, …): it reports a
:class:`FitStatus` and returns finite numbers. Only malformed *arguments* (wrong shapes,
non-finite ω, …) raise ``ValueError``.

Sample thresholds: the conic needs ≥ 5 samples, the harmonic model ≥ 4 and the projective model ≥ 5,
i.e. at least two redundant scalar equations beyond the model's degrees of freedom (harmonic: 6,
projective: 8), so that the residual says something about the fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import Literal

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from armservo._frozen import frozen
from armservo._linalg import symmetric_eigh
from armservo._validate import all_finite, check_shape

__all__ = [
    "MIN_SAMPLES",
    "ConicFit",
    "Ellipse",
    "FitStatus",
    "OmegaEstimate",
    "TrajectoryFit",
    "as_params",
    "conic_ellipses",
    "estimate_omega",
    "fit_conic",
    "fit_conics",
    "fit_trajectories",
    "fit_window",
    "point_at",
    "static_fit",
    "still_markers",
    "trajectory_point",
    "trajectory_points",
]

FloatArray = NDArray[np.float64]
Model = Literal["harmonic", "projective"]
AnyModel = Literal["harmonic", "projective", "static"]

TWO_PI = 2.0 * math.pi

#: Minimum number of valid samples per marker for each fit.
MIN_SAMPLES: dict[str, int] = {"conic": 5, "harmonic": 4, "projective": 5, "static": 1}

# Numerical tolerances (relative, dimensionless).
_RIDGE = 1e-12  # Tikhonov weight (× trace) on tiny normal matrices: never singular, bias ~1e-12
_RANK_TOL = 1e-10  # eigenvalue ratio below which a normal matrix has lost rank
_COLLINEAR_TOL = 1e-10  # minor/major variance ratio of samples below which they are collinear
_FLAT_TOL = 1e-7  # b/a below which an ellipse is a segment (same order as Ellipse.from_conic's)
_DEPTH_RATIO = 1e-3  # projective model: min/max homogeneous depth w over the orbit must exceed this
_ALIAS_FRACTION = 0.03  # ω within 3 % of omega_max is reported ALIASED
_MAX_COORD = 1e6  # |normalised coordinate| beyond this counts as missing (see _check_xy)
_MAX_GRID = 8193  # cap on the ω grid (very long windows)
_BAND_SAMPLES = 128  # frames per band of the banded search (windows longer than twice this)
_WARM_HYSTERESIS = 0.05  # keep the warm basin unless another one is > 5 % lower in mean square

# Indices of the six phase monomials m = [1, c, s, c², cs, s²] (c = cos φ, s = sin φ) that make up
# b bᵀ for the harmonic basis b = [1, c, s] and u uᵀ for the projective basis u = [c, s, 1].
_IDX_HARM = np.array([[0, 1, 2], [1, 3, 4], [2, 4, 5]])
_IDX_PROJ = np.array([[3, 4, 1], [4, 5, 2], [1, 2, 0]])


class FitStatus(str, Enum):
    """Outcome of a fit. Only ``OK`` (and ``STILL`` for a trajectory marker) is trustworthy."""

    OK = "ok"
    TOO_FEW_SAMPLES = "too_few_samples"
    SHORT_ARC = "short_arc"
    DEGENERATE = "degenerate"
    STILL = "still"
    ALIASED = "aliased"


_STATUS_CODES: tuple[FitStatus, ...] = tuple(FitStatus)


# --------------------------------------------------------------------------------------------------
# Ellipse
# --------------------------------------------------------------------------------------------------


def _wrap_half_pi(angle: float) -> float:
    """Angle modulo π, in (-π/2, π/2] (an ellipse axis has no direction)."""
    w = math.remainder(angle, math.pi)  # [-π/2, π/2]
    return math.pi / 2 if w <= -math.pi / 2 else w


@dataclass(frozen=True)
class Ellipse:
    """Ellipse ``x(θ) = x0 + R(α) [a cos θ, b sin θ]ᵀ`` in normalised image coordinates.

    ``a >= b > 0`` are the semi-axes [normalised], ``alpha`` [rad] the orientation of the major axis
    w.r.t. the image x axis, wrapped into (-π/2, π/2] on construction.
    """

    x0: float
    y0: float
    a: float
    b: float
    alpha: float

    def __post_init__(self) -> None:
        vals = [float(v) for v in (self.x0, self.y0, self.a, self.b, self.alpha)]
        if not all(math.isfinite(v) for v in vals):
            raise ValueError(f"non-finite ellipse parameters {vals}")
        if not vals[2] >= vals[3] > 0.0:
            raise ValueError(f"ellipse needs a >= b > 0, got a={vals[2]}, b={vals[3]}")
        vals[4] = _wrap_half_pi(vals[4])
        for name, v in zip(("x0", "y0", "a", "b", "alpha"), vals, strict=True):
            object.__setattr__(self, name, v)

    @property
    def center(self) -> FloatArray:
        """Centre ``(x0, y0)`` (2,)."""
        return np.array([self.x0, self.y0])

    def point(self, theta: ArrayLike) -> FloatArray:
        """Point(s) at parametric angle(s) θ [rad]: shape ``θ.shape + (2,)``."""
        th = np.asarray(theta, dtype=float)
        c, s = math.cos(self.alpha), math.sin(self.alpha)
        u, w = self.a * np.cos(th), self.b * np.sin(th)
        return np.stack([self.x0 + c * u - s * w, self.y0 + s * u + c * w], axis=-1)

    def major_end(self) -> FloatArray:
        """``x1 = x0 + a (cos α, sin α)``, end of the major semi-axis (2,)."""
        return self.point(0.0)

    def minor_end(self) -> FloatArray:
        """``x2 = x0 + b (-sin α, cos α)``, end of the minor semi-axis (2,)."""
        return self.point(math.pi / 2)

    def conic(self) -> FloatArray:
        """Symmetric 3x3 ``C`` with ``x̃ᵀ C x̃ = 0`` on the ellipse, ``x̃ = (x, y, 1)``.

        With ``M = R diag(1/a², 1/b²) Rᵀ``: ``C = [[M, -M x0], [-x0ᵀM, x0ᵀ M x0 - 1]]`` (negative
        inside, positive outside).
        """
        c, s = math.cos(self.alpha), math.sin(self.alpha)
        R = np.array([[c, -s], [s, c]])
        M = R @ np.diag([1.0 / self.a**2, 1.0 / self.b**2]) @ R.T
        x0 = self.center
        C = np.empty((3, 3))
        C[:2, :2] = M
        C[:2, 2] = C[2, :2] = -M @ x0
        C[2, 2] = x0 @ M @ x0 - 1.0
        return C

    @classmethod
    def from_conic(cls, conic: ArrayLike) -> Ellipse:
        """Ellipse of a 3x3 conic matrix (any scale or sign); ``ValueError`` if no real ellipse.

        Writing ``C = [[M, d], [dᵀ, f]]``: centre ``x0 = -M⁻¹ d``; value at the centre
        ``k = f + dᵀ x0``; the ellipse is ``(x-x0)ᵀ (M/-k) (x-x0) = 1`` which needs ``M`` definite
        and ``-k`` of the sign of ``M``. Semi-axes are ``1/√λ`` of ``M/-k``; the major axis is the
        eigenvector of the smaller eigenvalue.
        """
        C = np.asarray(conic, dtype=float)
        if C.shape != (3, 3) or not np.all(np.isfinite(C)):
            raise ValueError("conic must be a finite 3x3 matrix")
        if not np.any(C):
            raise ValueError("zero conic")
        params, ok = conic_ellipses(C[None])
        if not ok[0]:
            raise ValueError("conic is not a real ellipse (a parabola, hyperbola, line pair, "
                             "point or imaginary conic)")
        return cls(*(float(v) for v in params[0]))


def _wrap_axis_angles(angle: FloatArray) -> FloatArray:
    """:func:`_wrap_half_pi` of an array: axis angles modulo π, into (-π/2, π/2]."""
    w = np.remainder(angle + 0.5 * math.pi, math.pi) - 0.5 * math.pi  # [-π/2, π/2)
    return np.where(w <= -0.5 * math.pi, 0.5 * math.pi, w)


def conic_ellipses(conics: ArrayLike) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Ellipse parameters of k conics at once: ``(x0, y0, a, b, α)`` (k, 5) and ok (k,).

    The batched maths of :meth:`Ellipse.from_conic` (any scale or sign per conic): ok is False,
    with zero parameters, for a non-finite or zero conic, a parabola, hyperbola, line pair,
    point or imaginary conic. ``α`` is wrapped into (-π/2, π/2].
    """
    C = np.asarray(conics, dtype=float)
    if C.ndim != 3 or C.shape[1:] != (3, 3):
        raise ValueError(f"conics must have shape (k, 3, 3), got {C.shape}")
    ok = np.all(np.isfinite(C), axis=(1, 2))
    C = np.where(ok[:, None, None], C, 0.0)
    scale = np.max(np.abs(C), axis=(1, 2))
    ok &= scale > 0.0
    C = 0.5 * (C + np.swapaxes(C, 1, 2)) / np.where(ok, scale, 1.0)[:, None, None]
    # C = [[M, d], [dᵀ, f]]: centre x0 = -M⁻¹ d, value at the centre k = f + dᵀ x0; the ellipse is
    # (x-x0)ᵀ (M/-k) (x-x0) = 1, which needs M definite and -k of the sign of M.
    m00, m01, m11 = C[:, 0, 0], C[:, 0, 1], C[:, 1, 1]
    det = m00 * m11 - m01 * m01
    ok &= det > 1e-14 * np.maximum(m00 * m00 + 2.0 * m01 * m01 + m11 * m11, 1e-300)
    sign = np.where(m00 + m11 < 0.0, -1.0, 1.0)
    C = C * sign[:, None, None]
    M, d, f = C[:, :2, :2], C[:, :2, 2], C[:, 2, 2]
    c = -np.linalg.solve(np.where(ok[:, None, None], M, np.eye(2)), d[..., None])[..., 0]
    x0, y0 = c[:, 0], c[:, 1]
    dx = d[:, 0] * x0 + d[:, 1] * y0
    kc = f + dx
    ok &= -kc > 1e-14 * (np.abs(f) + np.abs(dx) + 1e-300)
    N = np.where(ok[:, None, None], M / np.where(ok, -kc, 1.0)[:, None, None], np.eye(2))
    lam, vec = np.linalg.eigh(N)
    ok &= np.all(np.isfinite(lam), axis=1) & (lam[:, 0] > 0.0)
    lam = np.where(ok[:, None], lam, 1.0)
    a = 1.0 / np.sqrt(lam[:, 0])
    b = np.clip(1.0 / np.sqrt(lam[:, 1]), 1e-300, a)
    alpha = _wrap_axis_angles(np.arctan2(vec[:, 1, 0], vec[:, 0, 0]))
    params = np.stack([x0, y0, a, b, alpha], axis=1)
    return np.where(ok[:, None], params, 0.0), ok


# --------------------------------------------------------------------------------------------------
# Shared helpers
# --------------------------------------------------------------------------------------------------


def _valid_rows(xy: ArrayLike) -> tuple[FloatArray, NDArray[np.bool_]]:
    """``xy`` as a (k, n, 2) float array (as given) and the (k, n) mask of its valid rows.

    A row is missing if a coordinate is non-finite or beyond ±1e6 (a point ~90° off the optical
    axis: no camera sees it; the bound keeps every square and moment far from overflow).
    """
    arr = np.asarray(xy, dtype=float)
    if arr.ndim != 3 or arr.shape[2] != 2:
        raise ValueError(f"xy must have shape (k, n, 2), got {arr.shape}")
    ok = np.abs(arr) <= _MAX_COORD  # also False for NaN / inf (no warning for either)
    # (the two columns combined elementwise: .all(axis=2) reduces in pairs, 8x slower at 64x190)
    return arr, ok[..., 0] & ok[..., 1]


def _zero_missing(arr: FloatArray, mask: NDArray[np.bool_]) -> FloatArray:
    """A copy of (k, n, 2) ``arr`` with the rows outside ``mask`` (k, n) set to 0."""
    out = np.array(arr, dtype=float, order="C")
    out[~mask] = 0.0  # whole rows at once: np.where on a (k, n, 1) mask iterates in pairs, 10x slower
    return out


def _check_xy(xy: ArrayLike) -> tuple[FloatArray, NDArray[np.bool_]]:
    """(k, n, 2) float array with missing rows zeroed, and the (k, n) mask of valid rows
    (see :func:`_valid_rows`)."""
    arr, mask = _valid_rows(xy)
    return _zero_missing(arr, mask), mask


def _check_window(t: ArrayLike, xy: ArrayLike) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Validated ``t`` (n,) (its finite entries increasing), ``xy`` (k, n, 2) (missing rows
    zeroed) and the (k, n) valid mask."""
    tt = np.asarray(t, dtype=float)
    if tt.ndim != 1:
        raise ValueError(f"t must have shape (n,), got {tt.shape}")
    arr, mask = _valid_rows(xy)
    if arr.shape[1] != tt.shape[0]:
        raise ValueError(f"xy has {arr.shape[1]} samples per marker but t has {tt.shape[0]}")
    t_ok = np.isfinite(tt)
    seen = tt[t_ok]
    if seen.size > 1 and not np.all(seen[1:] > seen[:-1]):
        # (a window of equal times divided by zero; shuffled ones looked like a still target)
        raise ValueError("t must increase: the finite timestamps of a window, in order, each "
                         "later than the one before")
    mask &= t_ok[None, :]
    return np.where(t_ok, tt, 0.0), _zero_missing(arr, mask), mask


def _masked_mean(xy: FloatArray, mask: NDArray[np.bool_]) -> tuple[FloatArray, NDArray[np.int64]]:
    """Per-marker mean of the valid rows (0 if none) (k, 2), and the counts (k,)."""
    n = mask.sum(axis=1)
    mean = xy.sum(axis=1) / np.maximum(n, 1)[:, None]
    return np.where(np.isfinite(mean), mean, 0.0), n


def _white(d: FloatArray, mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Markers (k,) whose centred samples ``d`` (k, n, 2) (0 where missing) look like white noise.

    Autocorrelation ``ρ_L = <d_j · d_{j+L}> / <|d_j|²>`` at lags 1..4 over the pairs of samples
    present: white noise gives |ρ_L| ~ 1/√n, while any motion of step θ per frame gives
    ``ρ_L = cos Lθ``, and one of four lags always has ``|cos Lθ| >= cos(π/5) ≈ 0.81`` (a slow
    drift ρ₁ ≈ 1, a motion at the Nyquist rate ρ₁ ≈ -1). A marker is white when every |ρ_L| <
    0.5 on at least 20 pairs per lag: its motion, if any, is below the frame noise.
    """
    k, n = mask.shape
    c0 = np.einsum("knc,knc->k", d, d) / np.maximum(np.count_nonzero(mask, axis=1), 1)
    white = c0 > 0.0
    for lag in range(1, 5):
        if not white.any():
            break  # the usual case, a moving target: decided at lag 1
        if n <= lag:
            return np.zeros(k, dtype=bool)
        npair = np.count_nonzero(mask[:, lag:] & mask[:, :-lag], axis=1)
        c = np.einsum("knc,knc->k", d[:, lag:], d[:, :-lag])  # d is 0 where missing
        white &= (npair >= 20) & (np.abs(c) < 0.5 * npair * c0)
    return white


def still_markers(xy: ArrayLike, still_tol: float) -> NDArray[np.bool_]:
    """Markers (k,) of samples (k, n, 2) [normalised] (NaN rows missing) that do not move: spread
    within ``still_tol`` (:func:`_spread_centred`) or, under more pixel noise than that, white
    noise (:func:`_white`). For samples from a still camera (see :func:`estimate_omega`)."""
    arr, mask = _check_xy(xy)
    mean, _, spread, _ = _stats(arr, mask)
    return _still(arr, mask, mean, spread, still_tol)


def _still(arr: FloatArray, mask: NDArray[np.bool_], mean: FloatArray, spread: FloatArray,
           still_tol: float, white: bool = True) -> NDArray[np.bool_]:
    """:func:`still_markers` of checked samples of that mean and spread (:func:`_stats`;
    ``white=False``: the spread test only)."""
    still = spread < still_tol
    if not white or still.all():
        return still
    return still | _white(np.where(mask[..., None], arr - mean[:, None, :], 0.0), mask)


def _coverage(phase: FloatArray, mask: NDArray[np.bool_]) -> FloatArray:
    """Phase span covered by each marker [rad] (k,): 2π minus the largest gap between sorted phases.

    ``phase`` (k, n) or (n,) broadcast to the mask. 0 for fewer than 2 samples.
    """
    p = np.mod(np.atleast_2d(phase), TWO_PI)
    out = np.empty(mask.shape[0])
    # (the callers' phases are the same for every marker: one sort serves them all)
    _coverage_into(p, np.argsort(p, axis=1), mask, out)
    return out


@numba.njit(cache=True, error_model="numpy")
def _coverage_into(p: FloatArray, order: NDArray[np.intp], mask: NDArray[np.bool_],
                   out: FloatArray) -> None:
    """:func:`_coverage` into ``out`` (k,) of the phases ``p`` (g, n) in [0, 2π), in increasing
    order ``order`` (g, n), g = 1 (shared by the k markers) or k: per marker, the largest gap
    between neighbours among its ``mask`` (k, n) samples, or across 2π; compiled (a sort and
    five reductions of (k, n) numpy arrays before)."""
    for k in range(mask.shape[0]):
        g = 0 if p.shape[0] == 1 else k
        m, first, prev, gap = 0, 0.0, 0.0, 0.0
        for i in range(p.shape[1]):
            j = order[g, i]
            if mask[k, j]:
                v = p[g, j]
                if m == 0:
                    first = v
                else:
                    gap = max(gap, v - prev)
                prev = v
                m += 1
        if m < 2:
            out[k] = 0.0
            continue
        cov = TWO_PI - max(gap, first + TWO_PI - prev)
        out[k] = min(max(cov, 0.0), TWO_PI)


def _monomials(phase: FloatArray) -> FloatArray:
    """Phase monomials ``[1, c, s, c², cs, s²]`` on a new last axis."""
    c, s = np.cos(phase), np.sin(phase)
    return np.stack([np.ones_like(c), c, s, c * c, c * s, s * s], axis=-1)


def _basis_t(c: FloatArray, s: FloatArray) -> FloatArray:
    """The varying phase monomials ``[c, s, c² - s², 2cs]`` (cos φ, sin φ, cos 2φ, sin 2φ) of
    (g, n) cosines/sines as (g, 4, n)."""
    out = np.empty((c.shape[0], 4, c.shape[1]))
    out[:, 0] = c
    out[:, 1] = s
    np.subtract(c * c, s * s, out=out[:, 2])
    np.multiply(2.0 * c, s, out=out[:, 3])
    return out


def _grid_monomials(omegas: FloatArray, t: FloatArray) -> FloatArray:
    """:func:`_basis_t` of ``φ = ω_g t_n`` laid out (g, 4, n); on a uniform ω grid by complex
    recurrence.

    ``e^{iω_g t} = e^{iω_0 t} (e^{iΔω t})^g`` by a running product (:func:`_recurrence_basis`):
    one transcendental pair per sample instead of one per (ω, sample), error ~g·1e-16. The
    (g, 4, n) layout makes the moments one GEMM with no transposed copy (see
    :class:`_Objective`). The monomials ``[1, c, s, c², cs, s²]`` of the moments are
    ``1``, these four and ``c² = (1 + cos 2φ)/2``, ``cs = sin 2φ / 2``, ``s² = (1 - cos 2φ)/2``:
    the constant's moments do not depend on ω, and the GEMM is a third shorter.
    """
    g = omegas.size
    d = float(omegas[1] - omegas[0]) if g > 1 else 0.0
    uniform = g >= 8 and bool(
        np.all(np.abs(np.diff(omegas) - d) <= 1e-12 * max(float(np.max(np.abs(omegas))), 1e-300))
    )
    if not uniform:
        ph = omegas[:, None] * t[None, :]
        return _basis_t(np.cos(ph), np.sin(ph))
    out = np.empty((g, 4, t.size))
    _recurrence_basis(np.exp(1j * omegas[0] * t), np.exp(1j * d * t), out)
    return out


@numba.njit(cache=True, error_model="numpy")
def _recurrence_basis(z0: NDArray[np.complex128], dz: NDArray[np.complex128], out: FloatArray
                      ) -> None:
    """``[c, s, c² - s², 2cs]`` of ``z_j = z0 dz^j`` (``c + i s``; z0, dz (n,)) into ``out``
    (g, 4, n), each z_j the product ``z_{j-1} dz``, as numpy's ``cumprod`` of the same factors
    forms it (to half an ulp a step: numpy's complex multiply rounds differently on some array
    lengths); compiled (a complex (g, n) cumprod and six (g, n) copies before)."""
    z = z0.copy()
    for j in range(out.shape[0]):
        for i in range(z.shape[0]):
            if j > 0:
                z[i] = z[i] * dz[i]
            c, s = z[i].real, z[i].imag
            out[j, 0, i] = c
            out[j, 1, i] = s
            out[j, 2, i] = c * c - s * s
            out[j, 3, i] = 2.0 * c * s


@numba.njit(cache=True, error_model="numpy")
def _expand_moments(m4: FloatArray, m1: FloatArray, out: FloatArray) -> None:
    """The moments (g, k, f, 6) over ``[1, c, s, c², cs, s²]`` into ``out``, from those ``m4``
    (g, 4, k, f) over :func:`_basis_t`'s ``[c, s, cos 2φ, sin 2φ]`` and ``m1`` (k, f) over the
    constant; compiled."""
    for g in range(m4.shape[0]):
        for k in range(m4.shape[2]):
            for f in range(m4.shape[3]):
                one, c2 = m1[k, f], m4[g, 2, k, f]
                out[g, k, f, 0] = one
                out[g, k, f, 1] = m4[g, 0, k, f]
                out[g, k, f, 2] = m4[g, 1, k, f]
                out[g, k, f, 3] = 0.5 * (one + c2)
                out[g, k, f, 4] = 0.5 * m4[g, 3, k, f]
                out[g, k, f, 5] = 0.5 * (one - c2)


def _moments(mono: FloatArray, F: FloatArray) -> FloatArray:
    """``Σ_n F[k,n,f] mono[g,n,m]`` -> (g, k, f, 6), one GEMM for all ω, markers and weights."""
    return np.tensordot(mono, F, axes=([1], [1])).transpose(0, 2, 3, 1)


def _ridge(A: FloatArray) -> FloatArray:
    """``A + ρ I``, ρ = 1e-12·trace(A) (+tiny): batched solves never meet an exactly singular A."""
    tr = np.trace(A, axis1=-2, axis2=-1)
    return A + (_RIDGE * tr + 1e-300)[..., None, None] * np.eye(A.shape[-1])


# --------------------------------------------------------------------------------------------------
# Conic fit (Halir–Flusser)
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ConicFit:
    """Result of :func:`fit_conic`.

    ``residual`` is the RMS Sampson distance of the samples to the conic [normalised], a first-order
    approximation of the geometric distance (``|x̃ᵀCx̃| / (2 ‖(C x̃)_{1:2}‖)``); 0 without a fit.
    ``coverage`` [rad] is the span of the samples' parametric angles on the fitted ellipse
    (2π minus the largest gap), 0 without a fit.
    """

    status: FitStatus
    ellipse: Ellipse | None
    residual: float
    coverage: float = 0.0

    @property
    def ok(self) -> bool:
        return self.status is FitStatus.OK


def _eigvecs(A: FloatArray) -> FloatArray:
    """Real parts of the eigenvectors (columns) of a batch of 3x3 matrices, never raising.

    A batch LAPACK failure (non-convergence on pathological input) is retried marker by marker;
    a marker that still fails gets the identity, which the ellipse test then rejects.
    """
    try:
        return np.real(np.linalg.eig(A)[1])
    except np.linalg.LinAlgError:
        out = np.empty_like(A)
        for i in range(A.shape[0]):
            try:
                out[i] = np.real(np.linalg.eig(A[i])[1])
            except np.linalg.LinAlgError:
                out[i] = np.eye(3)
        return out


def fit_conics(xy: ArrayLike, min_coverage: float = 0.0) -> list[ConicFit]:
    """Batched :func:`fit_conic`: ``xy`` (k, n, 2) -> k results (the linear algebra is batched).

    Halir & Flusser (1998), numerically stable form of Fitzgibbon's direct ellipse fit, on centred
    and scaled samples: with ``D1 = [x², xy, y²]``, ``D2 = [x, y, 1]``, ``S1 = D1ᵀD1``,
    ``S2 = D1ᵀD2``, ``S3 = D2ᵀD2``, the linear part is eliminated, ``a2 = T a1`` with
    ``T = -S3⁻¹S2ᵀ``, and the quadratic part solves ``C1⁻¹ M a1 = λ a1``, ``M = S1 + S2 T`` (formed
    as ``EᵀE``, ``E = D1 + D2 T``, to avoid cancellation), where
    ``C1 = [[0,0,2],[0,-1,0],[2,0,0]]`` encodes the ellipse constraint ``4ac - b² = 1``; ``a1`` is
    the eigenvector with ``4 a1₀ a1₂ - a1₁² > 0`` (exactly one exists for a non-degenerate scatter).
    The conic is then mapped back to the original coordinates.
    ``min_coverage`` [rad]: an ellipse whose samples span less is returned with status SHORT_ARC.
    """
    arr, mask = _check_xy(xy)
    k = arr.shape[0]
    if k == 0:
        return []
    mean, cnt = _masked_mean(arr, mask)
    d = np.where(mask[..., None], arr - mean[:, None, :], 0.0)
    rms = np.sqrt(np.sum(d * d, axis=(1, 2)) / np.maximum(cnt, 1))
    scale = np.where(rms > 1e-300, rms, 1.0)
    p = d / scale[:, None, None]  # centred, unit RMS radius: the scatter matrices are O(n)
    x, y = p[..., 0], p[..., 1]
    w = mask.astype(float)
    D1 = np.stack([x * x, x * y, y * y], axis=-1)
    D2 = np.stack([x, y, w], axis=-1)  # w is 1 on valid rows, so missing rows vanish everywhere
    S2 = np.einsum("kni,knj->kij", D1, D2)
    S3 = np.einsum("kni,knj->kij", D2, D2)
    # Collinear samples (circle seen edge-on): the 2x2 scatter of the centred samples is singular.
    cov = S3[:, :2, :2]
    tr = cov[:, 0, 0] + cov[:, 1, 1]
    det = cov[:, 0, 0] * cov[:, 1, 1] - cov[:, 0, 1] ** 2
    collinear = ~(det > _COLLINEAR_TOL * tr * tr)
    with np.errstate(all="ignore"):
        T = -np.linalg.solve(_ridge(S3), np.swapaxes(S2, 1, 2))
        # Schur complement S1 + S2 T = Eᵀ E with E = D1 + D2 T the residual of the linear part:
        # forming it from E (res) avoids the cancellation of S1 - S2 S3⁻¹ S2ᵀ (~1e-10 -> ~1e-16).
        res = D1 + np.einsum("kni,kij->knj", D2, T)
        M = np.einsum("kni,knj->kij", res, res)
        # Two (near-)null directions: a pencil of conics passes through the samples (e.g. only 4
        # distinct points) and the fit is not unique.
        lamM = np.linalg.eigvalsh(np.where(np.isfinite(M), M, 0.0))
        ambiguous = ~(lamM[:, 1] > _RANK_TOL * np.maximum(lamM[:, 2], 1e-300))
        Mr = np.stack([M[:, 2] / 2.0, -M[:, 1], M[:, 0] / 2.0], axis=1)  # C1⁻¹ M
        bad_in = ~np.all(np.isfinite(Mr), axis=(1, 2))
        Mr = np.where(bad_in[:, None, None], np.eye(3), Mr)
        vec = _eigvecs(Mr)
        vec = vec / np.maximum(np.linalg.norm(vec, axis=1, keepdims=True), 1e-300)
        cond = 4.0 * vec[:, 0, :] * vec[:, 2, :] - vec[:, 1, :] ** 2  # (k, 3) per eigenvector
        best = np.argmax(cond, axis=1)
        has_ellipse = np.take_along_axis(cond, best[:, None], axis=1)[:, 0] > 0.0
        a1 = np.take_along_axis(vec, best[:, None, None], axis=2)[..., 0]  # (k, 3)
        a2 = np.einsum("kij,kj->ki", T, a1)
        A, B, Cc = a1[:, 0], a1[:, 1], a1[:, 2]
        D, E, F = a2[:, 0], a2[:, 1], a2[:, 2]
        Cn = np.stack(
            [
                np.stack([A, B / 2, D / 2], -1),
                np.stack([B / 2, Cc, E / 2], -1),
                np.stack([D / 2, E / 2, F], -1),
            ],
            axis=1,
        )
        # Sampson distance in the scaled frame, times the scale = distance in normalised units.
        ph = np.concatenate([p, np.ones_like(p[..., :1])], axis=-1)
        Cx = np.einsum("kij,knj->kni", Cn, ph)
        alg = np.sum(ph * Cx, axis=-1)
        grad = 2.0 * np.hypot(Cx[..., 0], Cx[..., 1])
        samp = np.where(mask, alg / np.maximum(grad, 1e-300), 0.0)
        resid = scale * np.sqrt(np.sum(samp * samp, axis=1) / np.maximum(cnt, 1))
        # Back to normalised coordinates: x̂ = N x̃ with N = [[1/s, 0, -mx/s], [0, 1/s, -my/s], 0 0 1]
        N = np.zeros((k, 3, 3))
        N[:, 0, 0] = N[:, 1, 1] = 1.0 / scale
        N[:, :2, 2] = -mean / scale[:, None]
        N[:, 2, 2] = 1.0
        Cw = np.swapaxes(N, 1, 2) @ Cn @ N
    out: list[ConicFit] = []
    for i in range(k):  # only object construction here; the algebra above is batched
        if cnt[i] < MIN_SAMPLES["conic"]:
            out.append(ConicFit(FitStatus.TOO_FEW_SAMPLES, None, 0.0))
            continue
        if collinear[i] or ambiguous[i] or bad_in[i] or not has_ellipse[i]:
            out.append(ConicFit(FitStatus.DEGENERATE, None, 0.0))
            continue
        try:
            ell = Ellipse.from_conic(Cw[i])
        except ValueError:
            out.append(ConicFit(FitStatus.DEGENERATE, None, 0.0))
            continue
        r = float(resid[i])
        if not math.isfinite(r):
            out.append(ConicFit(FitStatus.DEGENERATE, None, 0.0))
            continue
        # parametric angle of each sample in the ellipse frame
        c, s = math.cos(ell.alpha), math.sin(ell.alpha)
        dx, dy = arr[i, mask[i], 0] - ell.x0, arr[i, mask[i], 1] - ell.y0
        theta = np.arctan2((-s * dx + c * dy) / ell.b, (c * dx + s * dy) / ell.a)
        covg = float(_coverage(theta[None, :], np.ones((1, theta.size), dtype=bool))[0])
        status = FitStatus.SHORT_ARC if covg < min_coverage else FitStatus.OK
        out.append(ConicFit(status, ell, r, covg))
    return out


def fit_conic(xy: ArrayLike, min_coverage: float = 0.0) -> ConicFit:
    """Direct least-squares ellipse fit (Halir–Flusser) of samples ``xy`` (n, 2) [normalised].

    NaN rows are ignored. Fewer than 5 valid samples -> TOO_FEW_SAMPLES; collinear samples (a circle
    seen edge-on), an ambiguous pencil of conics or a best conic that is not a real ellipse ->
    DEGENERATE. Never raises on data, never returns NaN. See :func:`fit_conics` for the maths.
    """
    arr = np.asarray(xy, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"xy must have shape (n, 2), got {arr.shape}")
    return fit_conics(arr[None], min_coverage)[0]


# --------------------------------------------------------------------------------------------------
# Trajectory models
# --------------------------------------------------------------------------------------------------


def _frozen(a: NDArray[np.generic]) -> NDArray[np.generic]:
    a.flags.writeable = False
    return a


@frozen
class TrajectoryFit:
    """Per-marker trajectory models at one spin rate (:func:`fit_trajectories`, :func:`static_fit`).

    Phase ``φ = omega (t - t_ref)`` [rad]. ``params``:

    - ``"harmonic"``/``"static"``: P (k, 2, 3), ``x(φ) = P [1, cos φ, sin φ]ᵀ``
      (static: ``P[:, :, 1:] = 0``),
    - ``"projective"``: H (k, 3, 3), ``x̃(φ) ≃ H [cos φ, sin φ, 1]ᵀ``, unit Frobenius norm,
      ``H[2, 2] > 0`` so that the homogeneous depth ``w(φ) = H[2] · [cos φ, sin φ, 1]`` is positive
      on the whole orbit.

    ``residual`` (k,) RMS reprojection error of the stored params on the samples [normalised];
    ``n_samples`` (k,); ``coverage`` (k,) phase span covered by the samples [rad];
    ``status`` k FitStatus; ``valid`` (k,) True for OK and STILL.

    Markers with TOO_FEW_SAMPLES, DEGENERATE or STILL store the *constant* model at their mean point
    (0 without samples): predictions stay finite, tangents are 0. SHORT_ARC markers keep their
    (finite, well-posed but untrustworthy) fit.
    """

    model: AnyModel
    omega: float
    t_ref: float
    params: FloatArray
    residual: FloatArray
    n_samples: NDArray[np.int64]
    coverage: FloatArray
    status: tuple[FitStatus, ...]
    valid: NDArray[np.bool_]

    @property
    def k(self) -> int:
        """Number of markers."""
        return int(self.params.shape[0])

    def phase_at(self, t: ArrayLike) -> FloatArray:
        """Phase ``ω (t - t_ref)`` [rad] at time(s) t [s]."""
        return self.omega * (np.asarray(t, dtype=float) - self.t_ref)

    def predict(self, phase: ArrayLike) -> FloatArray:
        """Image positions at phases (m,) [rad] -> (k, m, 2) [normalised]; a scalar is m = 1."""
        return self.predict_and_tangent(phase, tangent=False)[0]

    def tangent(self, phase: ArrayLike) -> FloatArray:
        """``dx/dφ`` at phases (m,) -> (k, m, 2) [normalised/rad], analytic.

        Harmonic: ``A [-sin φ, cos φ]ᵀ``. Projective, ``p = H u``, ``p' = H u'``,
        ``u' = [-sin φ, cos φ, 0]``: ``d(p₁₂/w)/dφ = (p'₁₂ w - p₁₂ w') / w²``.
        """
        return self.predict_and_tangent(phase)[1]

    def predict_and_tangent(self, phase: ArrayLike, tangent: bool = True
                            ) -> tuple[FloatArray, FloatArray]:
        """:meth:`predict` and :meth:`tangent` at phases (m,) [rad] from one evaluation: two
        (k, m, 2) arrays (the tangent is empty when ``tangent`` is False)."""
        return trajectory_points(self.model, self.params, phase, tangent)

    def ellipses(self, only_valid: bool = True) -> list[Ellipse | None]:
        """Image ellipse of each marker's orbit; None where there is none or the marker is invalid.

        Harmonic: SVD ``A = U Σ Vᵀ`` gives ``a, b = σ₁, σ₂`` along ``U``. Projective: the image of
        the unit circle ``uᵀ diag(1,1,-1) u = 0`` under H is ``H⁻ᵀ diag(1,1,-1) H⁻¹``, built from
        adj(H) ∝ H⁻¹ so that a singular H (circle seen edge-on) gives a degenerate conic (None),
        not a crash. A harmonic orbit with b/a < 1e-7 (a segment) gives None too.
        With ``only_valid=False`` SHORT_ARC markers get their (untrustworthy) ellipse too.
        """
        params, ok = self.ellipse_params(only_valid)
        return [Ellipse(*(float(v) for v in p)) if o else None
                for p, o in zip(params, ok, strict=True)]

    def ellipse_params(self, only_valid: bool = True) -> tuple[FloatArray, NDArray[np.bool_]]:
        """:meth:`ellipses` as arrays, all markers at once: ``(x0, y0, a, b, α)`` (k, 5) and a
        mask (k,) of the markers that have one (parameters 0 elsewhere)."""
        # valid = OK or STILL; a STILL marker's constant model has no ellipse and is rejected
        # by the geometry below, so no per-marker status lookup on the hot path
        usable = self.valid.copy()
        if not only_valid:
            usable |= np.array([st is FitStatus.SHORT_ARC for st in self.status], dtype=bool)
        if self.model == "static" or not usable.any():
            return np.zeros((self.k, 5)), np.zeros(self.k, dtype=bool)
        if self.model == "harmonic":
            A = self.params[:, :, 1:]
            with np.errstate(all="ignore"):
                finite = np.all(np.isfinite(A), axis=(1, 2))
                U, sv, _ = np.linalg.svd(np.where(finite[:, None, None], A, 0.0))
            ok = usable & finite & (sv[:, 1] > _FLAT_TOL * sv[:, 0])  # else a segment: edge-on
            alpha = _wrap_axis_angles(np.arctan2(U[:, 1, 0], U[:, 0, 0]))
            params = np.stack([self.params[:, 0, 0], self.params[:, 1, 0], sv[:, 0], sv[:, 1],
                               alpha], axis=1)
            return np.where(ok[:, None], params, 0.0), ok
        adj = _adj3(self.params)[0]
        with np.errstate(all="ignore"):
            conic = np.swapaxes(adj, 1, 2) @ (adj * np.array([1.0, 1.0, -1.0])[:, None])
        params, ok = conic_ellipses(conic)
        ok &= usable
        return np.where(ok[:, None], params, 0.0), ok


def trajectory_points(
    model: AnyModel, params: FloatArray, phase: ArrayLike, tangent: bool = True
) -> tuple[FloatArray, FloatArray]:
    """Positions and tangents (k, m, 2) of trajectory parameters (k, ·, 3) at phases (m,) [rad].

    The maths of :meth:`TrajectoryFit.predict` and :meth:`TrajectoryFit.tangent`, for callers
    that evaluate a fixed set of markers many times (the phase law's τ* search). The tangent is
    empty (k, 0, 2) when ``tangent`` is False.
    """
    ph = np.atleast_1d(np.asarray(phase, dtype=float))
    m = ph.size
    c, s = np.cos(ph), np.sin(ph)
    # Columns [:m]: the basis u(φ) ([cos, sin, 1] projective, [1, cos, sin] otherwise);
    # columns [m:]: its derivative u'(φ). One matmul evaluates both for every marker.
    U = np.zeros((3, 2 * m if tangent else m))
    if model == "projective":
        U[0, :m], U[1, :m], U[2, :m] = c, s, 1.0
        if tangent:
            U[0, m:], U[1, m:] = -s, c
    else:
        U[0, :m], U[1, :m], U[2, :m] = 1.0, c, s
        if tangent:
            U[1, m:], U[2, m:] = -s, c
    PU = params @ U  # (k, 3 or 2, m or 2m)
    if model != "projective":
        dx = PU[:, :, m:] if tangent else np.empty((params.shape[0], 2, 0))
        return np.swapaxes(PU[:, :, :m], 1, 2), np.swapaxes(dx, 1, 2)
    p, w = PU[:, :2, :m], PU[:, 2:3, :m]
    x = p / w
    if not tangent:
        return np.swapaxes(x, 1, 2), np.empty((params.shape[0], 0, 2))
    dx = (PU[:, :2, m:] * w - p * PU[:, 2:3, m:]) / (w * w)
    return np.swapaxes(x, 1, 2), np.swapaxes(dx, 1, 2)


def trajectory_point(model: AnyModel, params: FloatArray, phase: float
                     ) -> tuple[FloatArray, FloatArray]:
    """Position and tangent (k, 2) at one phase [rad]: :func:`trajectory_points` for m = 1,
    through the compiled :func:`point_at` (which the phase law's τ* refinement and the traces'
    check of a carried fit call directly, on arrays already checked)."""
    params = as_params(model, params)
    k = params.shape[0]
    x, d = np.empty((k, 2)), np.empty((k, 2))
    point_at(params, math.cos(phase), math.sin(phase), model == "projective", x, d)
    return x, d


def as_params(model: AnyModel, params: ArrayLike) -> FloatArray:
    """``params`` as the C-contiguous float (k, 3, 3) (projective) or (k, 2, 3) array the
    compiled evaluations take; ValueError naming ``params`` for another shape."""
    arr = np.ascontiguousarray(params, dtype=float)
    check_shape(arr, (None, 3 if model == "projective" else 2, 3), "params")
    return arr


@numba.njit(cache=True, error_model="numpy")
def point_at(params: FloatArray, c: float, s: float, projective: bool, x: FloatArray,
             d: FloatArray) -> None:
    """The loop of :func:`trajectory_point`: projective ``x = (H u)[:2] / (H u)[2]`` with
    ``u = [cos, sin, 1]`` and ``dx/dφ = ((H u')[:2] - x (H u')[2]) / (H u)[2]``,
    ``u' = [-sin, cos, 0]``; otherwise ``x = P [1, cos, sin]``."""
    for m in range(params.shape[0]):
        if projective:
            w = params[m, 2, 0] * c + params[m, 2, 1] * s + params[m, 2, 2]
            dw = params[m, 2, 1] * c - params[m, 2, 0] * s
            for i in range(2):
                xi = (params[m, i, 0] * c + params[m, i, 1] * s + params[m, i, 2]) / w
                x[m, i] = xi
                d[m, i] = (params[m, i, 1] * c - params[m, i, 0] * s - xi * dw) / w
        else:
            for i in range(2):
                x[m, i] = params[m, i, 0] + params[m, i, 1] * c + params[m, i, 2] * s
                d[m, i] = params[m, i, 2] * c - params[m, i, 1] * s


def _constant_params(model: AnyModel, mean: FloatArray) -> FloatArray:
    """Parameters of the constant trajectory x(φ) = mean, (k, 2, 3) or (k, 3, 3)."""
    k = mean.shape[0]
    if model == "projective":
        H = np.zeros((k, 3, 3))
        H[:, :2, 2] = mean
        H[:, 2, 2] = 1.0
        return H / np.linalg.norm(H, axis=(1, 2), keepdims=True)
    P = np.zeros((k, 2, 3))
    P[:, :, 0] = mean
    return P


def _adj3(A: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Adjugate and determinant of (..., 3, 3) matrices: ``A⁻¹ = adj(A) / det(A)``.

    Closed-form cofactors, fully vectorised: far cheaper than LAPACK (or np.cross) calls on
    thousands of 3x3 matrices.
    """
    a, b, c = A[..., 0, 0], A[..., 0, 1], A[..., 0, 2]
    d, e, f = A[..., 1, 0], A[..., 1, 1], A[..., 1, 2]
    g, h, i = A[..., 2, 0], A[..., 2, 1], A[..., 2, 2]
    adj = np.empty_like(A)
    adj[..., 0, 0] = e * i - f * h
    adj[..., 0, 1] = c * h - b * i
    adj[..., 0, 2] = b * f - c * e
    adj[..., 1, 0] = f * g - d * i
    adj[..., 1, 1] = a * i - c * g
    adj[..., 1, 2] = c * d - a * f
    adj[..., 2, 0] = d * h - e * g
    adj[..., 2, 1] = b * g - a * h
    adj[..., 2, 2] = a * e - b * d
    return adj, a * adj[..., 0, 0] + b * adj[..., 1, 0] + c * adj[..., 2, 0]


def _harmonic_normal(
    mono: FloatArray, xc: FloatArray, w: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Normal equations of the harmonic model for g phase sets and k markers.

    ``x_n - mean = P' b_n`` with ``b = [1, cos φ, sin φ]``: ``G = Σ w b bᵀ`` (g, k, 3, 3) and
    ``rhs = Σ w b (x - mean)ᵀ`` (g, k, 3, 2), from one BLAS product. The data are centred so that
    the residual ``Σ w‖x - mean‖² - tr(rhsᵀ G⁻¹ rhs)`` does not cancel catastrophically.
    """
    F = np.concatenate([w[..., None], xc * w[..., None]], axis=-1)  # (k, n, 3)
    mom = _moments(mono, F)  # (g, k, 3, 6)
    return mom[:, :, 0][..., _IDX_HARM], np.swapaxes(mom[:, :, 1:, :3], -1, -2)


@numba.njit(cache=True, error_model="numpy")
def _projective_scores(mom: FloatArray, weight: FloatArray, ms0: FloatArray, out: FloatArray
                       ) -> None:
    """The projective objective of g phase sets (see :class:`_Objective`) into ``out`` (g,):
    ``Σ_k weight_k λ_min,k``, or inf where that is not finite, from the moments ``mom``
    (g, k, 4, 6) of the weights ``[w, w x̂, w ŷ, w (x̂²+ŷ²)]`` of k markers' Hartley-normalised
    samples. Compiled: one loop over the (g, k) 3x3 problems (thirty numpy calls on (g, k, 3, 3)
    stacks before, twenty times slower).

    The DLT equations ``x̂ (h3·u) - h1·u = 0``, ``ŷ (h3·u) - h2·u = 0`` (u = [cos φ, sin φ, 1]) are
    linear in h1, h2 for a fixed denominator row h3: ``h1 = Q⁻¹X h3``, ``h2 = Q⁻¹Y h3`` with
    ``Q = Σ w u uᵀ`` (ridged), ``X = Σ w x̂ u uᵀ``, ``Y = Σ w ŷ u uᵀ``, ``R = Σ w (x̂²+ŷ²) u uᵀ``.
    Left is ``min h3ᵀ S h3`` with the Schur complement ``S = R - X Q⁻¹ X - Y Q⁻¹ Y``
    (symmetrised; ``Q⁻¹ = adj Q / det Q``).

    Normalisation ``h3ᵀ Q h3 = n``, i.e. mean squared homogeneous depth ``w = h3·u`` fixed, not
    ‖h3‖ = 1 or ‖H‖ = 1: the algebraic error of a sample is ``w_i e_i`` (``e_i`` its image error),
    so ``λ_min(S, Q) = min Σ w_i² e_i² / Σ w_i²`` is a depth-weighted mean squared image error. With
    ‖h3‖ = 1 the fit can make every w small (short arcs, phases near Nyquist) and the error vanish
    at wrong ω, which ruins the ω search.

    λ_min, clipped at 0, is the smallest eigenvalue of ``M = Q⁻¹S`` (similar to a symmetric
    matrix: a real spectrum) in closed form (Smith 1961): with ``m = tr M / 3``, ``B = M - m I``,
    ``p = √(tr(B²)/6)``, ``r = det(B/p)/2``, ``λ_min = m + 2p cos(acos(r)/3 + 2π/3)``; absolute
    error ~1e-16·‖M‖. Fewer than 3 distinct phases (ω at a multiple of Nyquist) make Q singular:
    h3 can put every sample at w = 0 and λ -> 0. Such a marker scores ``ms0_k``, the mean squared
    spread of its samples (the constant model's error), instead; ``λ_min(Q) >= 4 det / tr²``
    flags it without an eigensolve: ``det Q <= 1e-12 tr(Q)³``.
    """
    Q, X, Y, R = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    adj, Z, S, M = np.empty((3, 3)), np.empty((3, 6)), np.empty((3, 3)), np.empty((3, 3))
    for g in range(mom.shape[0]):
        tot = 0.0
        for k in range(mom.shape[1]):
            for i in range(3):
                for j in range(3):
                    m = _IDX_PROJ[i, j]
                    Q[i, j], X[i, j] = mom[g, k, 0, m], mom[g, k, 1, m]
                    Y[i, j], R[i, j] = mom[g, k, 2, m], mom[g, k, 3, m]
            ridge = _RIDGE * (Q[0, 0] + Q[1, 1] + Q[2, 2]) + 1e-300
            for i in range(3):
                Q[i, i] += ridge
            det = _adjugate(Q, adj)
            for i in range(3):
                for j in range(3):
                    Z[i, j] = (adj[i, 0] * X[0, j] + adj[i, 1] * X[1, j] + adj[i, 2] * X[2, j]) / det
                    Z[i, 3 + j] = (adj[i, 0] * Y[0, j] + adj[i, 1] * Y[1, j]
                                   + adj[i, 2] * Y[2, j]) / det
            for i in range(3):
                for j in range(3):
                    S[i, j] = (R[i, j] - (X[i, 0] * Z[0, j] + X[i, 1] * Z[1, j] + X[i, 2] * Z[2, j])
                               - (Y[i, 0] * Z[0, 3 + j] + Y[i, 1] * Z[1, 3 + j]
                                  + Y[i, 2] * Z[2, 3 + j]))
            for i in range(3):
                for j in range(i + 1, 3):
                    S[i, j] = S[j, i] = 0.5 * (S[i, j] + S[j, i])
            for i in range(3):
                for j in range(3):
                    M[i, j] = (adj[i, 0] * S[0, j] + adj[i, 1] * S[1, j] + adj[i, 2] * S[2, j]) / det
            lam = _sym3_eigvals(M)[0]  # (M similar to a symmetric matrix: the same formula)
            if det <= 1e-12 * (Q[0, 0] + Q[1, 1] + Q[2, 2]) ** 3:
                lam = ms0[k]
            elif lam < 0.0:
                lam = 0.0
            tot += lam * weight[k]
        out[g] = max(tot, 0.0) if math.isfinite(tot) else math.inf


@numba.njit(cache=True, error_model="numpy")
def _adjugate(A: FloatArray, adj: FloatArray) -> float:
    """The adjugate of a 3x3 matrix A into ``adj`` (``A⁻¹ = adj / det A``); returns det A."""
    a, b, c = A[0, 0], A[0, 1], A[0, 2]
    d, e, f = A[1, 0], A[1, 1], A[1, 2]
    g, h, i = A[2, 0], A[2, 1], A[2, 2]
    adj[0, 0], adj[0, 1], adj[0, 2] = e * i - f * h, c * h - b * i, b * f - c * e
    adj[1, 0], adj[1, 1], adj[1, 2] = f * g - d * i, a * i - c * g, c * d - a * f
    adj[2, 0], adj[2, 1], adj[2, 2] = d * h - e * g, b * g - a * h, a * e - b * d
    return a * adj[0, 0] + b * adj[1, 0] + c * adj[2, 0]


def _rms(err: FloatArray, mask: NDArray[np.bool_]) -> FloatArray:
    """Per-marker RMS of the point errors (k, n, 2) over valid samples (k,)."""
    sq = np.where(mask, np.sum(err * err, axis=-1), 0.0)
    return np.sqrt(np.sum(sq, axis=1) / np.maximum(mask.sum(axis=1), 1))


def _make_fit(
    model: AnyModel,
    omega: float,
    t_ref: float,
    params: FloatArray,
    residual: FloatArray,
    n_samples: NDArray[np.int64],
    coverage: FloatArray,
    codes: NDArray[np.int64],
) -> TrajectoryFit:
    status = tuple(_STATUS_CODES[c] for c in codes.tolist())
    valid = (codes == _code(FitStatus.OK)) | (codes == _code(FitStatus.STILL))
    return TrajectoryFit(
        model=model,
        omega=float(omega),
        t_ref=float(t_ref),
        params=_frozen(params),  # type: ignore[arg-type]
        residual=_frozen(residual),  # type: ignore[arg-type]
        n_samples=_frozen(n_samples.astype(np.int64)),  # type: ignore[arg-type]
        coverage=_frozen(coverage),  # type: ignore[arg-type]
        status=status,
        valid=_frozen(valid),  # type: ignore[arg-type]
    )


def _code(s: FitStatus) -> int:
    return _STATUS_CODES.index(s)


def _default_t_ref(t: FloatArray, mask: NDArray[np.bool_]) -> float:
    """Newest timestamp with a valid sample (phase 0 = now), else 0."""
    seen = mask.any(axis=0)
    return float(t[seen][-1]) if seen.any() else 0.0


def fit_trajectories(
    t: ArrayLike,
    xy: ArrayLike,
    omega: float,
    model: Model = "harmonic",
    t_ref: float | None = None,
    *,
    min_coverage: float = math.pi,
    still_tol: float = 1e-3,
) -> TrajectoryFit:
    """Fit every marker's trajectory model at spin rate ``omega`` [rad/s], all markers in one batch.

    ``t`` (n,) [s], ``xy`` (k, n, 2) [normalised] with NaN rows for missing samples; phase
    ``φ = ω (t - t_ref)`` (``t_ref`` defaults to the newest observed timestamp, so phase 0 is now).

    - harmonic: linear least squares ``x = c + A [cos φ, sin φ]ᵀ`` (3x3 normal equations).
    - projective: linear DLT ``x̂ × (Ĥ u) = 0`` on Hartley-normalised samples ``x̂ = T x̃``
      (centroid 0, mean distance √2), ``u = [cos φ, sin φ, 1]``, h1, h2 eliminated in closed form,
      the denominator row from the 3x3 generalised eigenproblem ``S h3 = λ Q h3`` (normalisation:
      mean squared homogeneous depth fixed, see :func:`_projective_scores`), then ``H = T⁻¹ Ĥ``,
      unit Frobenius norm, ``H[2,2] > 0``. Exact on the perspective image of uniform circular
      motion seen by a still camera (noise-free samples are reproduced to ~1e-12).

    Status per marker, first match wins: fewer than MIN_SAMPLES[model] samples -> TOO_FEW_SAMPLES;
    sample spread (principal RMS extent) below ``still_tol`` [normalised] -> STILL (valid,
    constant model; e.g. a marker on the spin axis; no whiteness test per marker, which would
    also pass a short, noisy arc); rank loss of the normal equations (fewer than 3 distinct
    phases, or for the projective model a non-unique h3), non-finite numbers, or a homography
    whose depth ``w`` is not positive on the whole orbit (min/max < 1e-3: the orbit would pass
    through infinity) -> DEGENERATE;
    ``coverage < min_coverage`` [rad] -> SHORT_ARC (fit kept, not valid).
    """
    if not math.isfinite(omega):
        raise ValueError(f"omega must be finite, got {omega}")
    if model not in ("harmonic", "projective"):
        raise ValueError(f"unknown model {model!r}")
    tt, arr, mask = _check_window(t, xy)
    tr = _default_t_ref(tt, mask) if t_ref is None else float(t_ref)
    if not math.isfinite(tr):
        raise ValueError("t_ref must be finite")
    return fit_window(tt, arr, mask, omega, model, tr, min_coverage, still_tol)


def fit_window(tt: FloatArray, arr: FloatArray, mask: NDArray[np.bool_], omega: float,
               model: Model, tr: float, min_coverage: float, still_tol: float) -> TrajectoryFit:
    """:func:`fit_trajectories` of a window already checked: finite times ``tt`` (n,),
    samples ``arr`` (k, n, 2) whose valid rows ``mask`` (k, n) are finite and within ±1e6
    (the others are not used), finite ``omega`` and ``tr`` (t_ref). For the traces' own
    windows (:meth:`~armservo.traces.TraceEstimator._fit_window`), which the compensation
    masks as it makes them."""
    if model == "harmonic":
        arr = np.where(mask[..., None], arr, 0.0)  # (its sums run over every row)
    k = arr.shape[0]
    phase = omega * (tt - tr)
    c, s = np.cos(phase), np.sin(phase)
    ok = np.ones(k, dtype=bool)
    with np.errstate(all="ignore"):
        if model == "harmonic":
            mean, cnt = _masked_mean(arr, mask)
            w = mask.astype(float)
            # Centred samples, zero on missing rows (arr is already 0 there: w zeroes the mean).
            d = (arr - mean[:, None, :]) * w[..., None]
            spread = _spread_centred(d, cnt)
            mono = _monomials(phase[None, :])
            G, rhs = _harmonic_normal(mono, d, w)
            G, rhs = G[0], rhs[0]
            params = np.swapaxes(np.linalg.solve(_ridge(G), rhs), 1, 2).copy()  # (k, 2, 3)
            params[:, :, 0] += mean
            lam = np.linalg.eigvalsh(G)
            ok &= lam[:, 0] > _RANK_TOL * np.maximum(lam[:, 2], 1e-300)
        else:
            mean, cnt = np.empty((k, 2)), np.empty(k, dtype=np.int64)
            spread, sigma, mom = np.empty(k), np.empty(k), np.empty((k, 4, 6))
            _projective_moments(arr, mask, c, s, mean, cnt, spread, sigma, mom)
            params, ok_p = _fit_projective(mom, sigma, mean)
            ok &= ok_p
        ok &= np.all(np.isfinite(params), axis=(1, 2))
        coverage = _coverage(phase[None, :], mask)
    few = cnt < MIN_SAMPLES[model]
    still = spread < still_tol
    # First match wins: the last assigned (np.select's answer, at less than half its cost).
    codes = np.full(k, _code(FitStatus.OK), dtype=np.int64)
    for cond, status in ((coverage < min_coverage, FitStatus.SHORT_ARC), (~ok, FitStatus.DEGENERATE),
                         (still, FitStatus.STILL), (few, FitStatus.TOO_FEW_SAMPLES)):
        codes[cond] = _code(status)
    constant = few | still | ~ok
    if constant.any():
        params = np.where(constant[:, None, None], _constant_params(model, mean), params)
    if model == "harmonic":
        residual = _rms_rows(_predict_cs(model, params, c, s), arr, mask, cnt)
        residual = np.where(np.isfinite(residual), residual, 0.0)
    else:
        residual = np.empty(k)
        _projective_residual(params, arr, mask, c, s, residual)
    return _make_fit(model, omega, tr, params, residual, cnt, coverage, codes)


@numba.njit(cache=True, error_model="numpy")
def _sym3_eigvals(A: FloatArray) -> tuple[float, float, float]:
    """The eigenvalues of a symmetric 3x3 A, ascending, in closed form (Smith 1961; also the
    smallest of :func:`_projective_scores`' ``Q⁻¹S``): ``m = tr A / 3``, ``B = A - m I``,
    ``p = √(tr(B²)/6)``, ``r = det(B/p)/2``, ``λ = m + 2p cos(acos(r)/3 + 2πj/3)``. Absolute
    error ~1e-16·‖A‖ for an eigenvalue apart from the others (near a double root, ~1e-8·‖A‖ on
    the two close ones)."""
    m = (A[0, 0] + A[1, 1] + A[2, 2]) / 3.0
    b00, b01, b02 = A[0, 0] - m, A[0, 1], A[0, 2]
    b10, b11, b12 = A[1, 0], A[1, 1] - m, A[1, 2]
    b20, b21, b22 = A[2, 0], A[2, 1], A[2, 2] - m
    b2 = (b00 * b00 + b01 * b10 + b02 * b20 + b10 * b01 + b11 * b11 + b12 * b21  # tr(B²)
          + b20 * b02 + b21 * b12 + b22 * b22)
    p = math.sqrt(max(b2, 0.0) / 6.0)
    if not p > 0.0:
        return m, m, m
    b00, b01, b02, b10, b11, b12, b20, b21, b22 = (b00 / p, b01 / p, b02 / p, b10 / p, b11 / p,
                                                   b12 / p, b20 / p, b21 / p, b22 / p)
    det = (b00 * (b11 * b22 - b12 * b21) - b01 * (b10 * b22 - b12 * b20)
           + b02 * (b10 * b21 - b11 * b20))
    r = 0.5 * det
    if r < -1.0:  # (not min/max: a NaN stays NaN)
        r = -1.0
    elif r > 1.0:
        r = 1.0
    phi = math.acos(r) / 3.0
    hi = m + 2.0 * p * math.cos(phi)
    lo = m + 2.0 * p * math.cos(phi + TWO_PI / 3.0)
    return lo, 3.0 * m - hi - lo, hi


@numba.njit(cache=True, error_model="numpy")
def _smallest_eigvec3(A: FloatArray, lam: float, out: FloatArray) -> None:
    """A unit eigenvector of the symmetric 3x3 A for its smallest eigenvalue ``lam`` into
    ``out`` (3,): the largest column of ``adj(A - λI)`` (each column is a cross product of two
    rows, orthogonal to the range), as accurate as LAPACK's while λ is apart from the others;
    otherwise (that column under 1e-4 of ‖A - λI‖², a near double root) the one of
    :func:`~armservo._linalg.symmetric_eigh`."""
    B, adj = A.copy(), np.empty((3, 3))
    nb = 0.0
    for i in range(3):
        B[i, i] -= lam
    for i in range(3):
        for j in range(3):
            nb += B[i, j] * B[i, j]
    _adjugate(B, adj)
    best, col = -1.0, 0
    for j in range(3):
        n2 = adj[0, j] * adj[0, j] + adj[1, j] * adj[1, j] + adj[2, j] * adj[2, j]
        if n2 > best:
            best, col = n2, j
    if math.isfinite(best) and best > (1e-4 * nb) ** 2 and best > 0.0:
        norm = math.sqrt(best)
        for i in range(3):
            out[i] = adj[i, col] / norm
        return
    V = symmetric_eigh(A)[1]
    for i in range(3):
        out[i] = V[i, 0]


@numba.njit(cache=True, error_model="numpy")
def _fit_projective(mom: FloatArray, sigma: FloatArray, mean: FloatArray
                    ) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Projective fit of k markers at one set of phases: params H (k, 3, 3) and rank/depth ok (k,).

    ``mom`` (k, 4, 6), ``sigma`` (k,), ``mean`` (k, 2): the moments, Hartley scales and means of
    :func:`_projective_moments`. The single-ω case of :func:`_projective_scores`, for one phase
    set and with the eigenvector: Q ridged, its rank checked (``λ_min(Q) > 1e-10 λ_max(Q)``),
    then the generalised eigenproblem ``S h3 = λ Q h3`` whitened by the Cholesky factor
    ``Q = L Lᵀ``: ``h3 = L⁻ᵀ y`` with y the eigenvector of ``L⁻¹ S L⁻ᵀ`` for its smallest λ,
    ``h1, h2 = Q⁻¹X h3, Q⁻¹Y h3``; then ``H = T⁻¹ Ĥ``, unit Frobenius norm, ``H[2,2] > 0``.
    Not ok: non-finite moments, Q or the second λ of rank lost, or an orbit through infinity
    (min/max homogeneous depth under :data:`_DEPTH_RATIO`); such a marker's params are 0 (the
    caller gives it the constant model). Compiled: one loop over the markers' 3x3 problems
    (thirty numpy calls on (k, 3, 3) stacks before, ten times slower with 64 markers)."""
    k = mom.shape[0]
    params, ok = np.zeros((k, 3, 3)), np.zeros(k, dtype=np.bool_)
    Q, X, Y, R = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    L, Li, Z, S = np.zeros((3, 3)), np.zeros((3, 3)), np.empty((3, 6)), np.empty((3, 3))
    W, H, Qi = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    y, h3 = np.empty(3), np.empty(3)
    for m in range(k):
        if not all_finite(mom[m]):
            continue  # (overflowing samples: flagged, never given to the eigensolver)
        for i in range(3):
            for j in range(3):
                c = _IDX_PROJ[i, j]
                Q[i, j], X[i, j] = mom[m, 0, c], mom[m, 1, c]
                Y[i, j], R[i, j] = mom[m, 2, c], mom[m, 3, c]
        ridge = _RIDGE * (Q[0, 0] + Q[1, 1] + Q[2, 2]) + 1e-300
        for i in range(3):
            Q[i, i] += ridge
        q0, _, q2 = _sym3_eigvals(Q)
        if not q0 > _RANK_TOL * max(q2, 1e-300):
            continue  # fewer than 3 distinct phases
        for i in range(3):  # Q = L Lᵀ, L lower triangular (Q positive definite here)
            for j in range(i + 1):
                acc = Q[i, j]
                for c in range(j):
                    acc -= L[i, c] * L[j, c]
                L[i, j] = math.sqrt(acc) if i == j else acc / L[j, j]
        for j in range(3):  # L⁻¹, lower triangular, by forward substitution
            for i in range(3):
                if i < j:
                    Li[i, j] = 0.0
                    continue
                acc = 1.0 if i == j else 0.0
                for c in range(j, i):
                    acc -= L[i, c] * Li[c, j]
                Li[i, j] = acc / L[i, i]
        for i in range(3):  # Q⁻¹ = L⁻ᵀ L⁻¹
            for c in range(3):
                acc = 0.0
                for a in range(3):
                    acc += Li[a, i] * Li[a, c]
                Qi[i, c] = acc
        for i in range(3):  # Z = Q⁻¹ [X | Y]
            for j in range(3):
                zx = zy = 0.0
                for c in range(3):
                    zx += Qi[i, c] * X[c, j]
                    zy += Qi[i, c] * Y[c, j]
                Z[i, j], Z[i, 3 + j] = zx, zy
        for i in range(3):
            for j in range(3):
                acc = R[i, j]
                for c in range(3):
                    acc -= X[i, c] * Z[c, j] + Y[i, c] * Z[c, 3 + j]
                S[i, j] = acc
        for i in range(3):
            for j in range(i + 1, 3):
                S[i, j] = S[j, i] = 0.5 * (S[i, j] + S[j, i])
        if not (all_finite(Z) and all_finite(S)):
            continue
        for i in range(3):  # W = L⁻¹ S L⁻ᵀ
            for j in range(3):
                acc = 0.0
                for a in range(3):
                    for b in range(3):
                        acc += Li[i, a] * S[a, b] * Li[j, b]
                W[i, j] = acc
        lam0, lam1, _ = _sym3_eigvals(W)
        _smallest_eigvec3(W, lam0, y)
        for i in range(3):  # h3 = L⁻ᵀ y
            h3[i] = Li[0, i] * y[0] + Li[1, i] * y[1] + Li[2, i] * y[2]
        for a in range(2):  # undo the Hartley normalisation: H = T⁻¹ Ĥ
            for i in range(3):
                acc = 0.0
                for j in range(3):
                    acc += Z[i, 3 * a + j] * h3[j]
                H[a, i] = acc / sigma[m] + mean[m, a] * h3[i]
        for i in range(3):
            H[2, i] = h3[i]
        norm = 0.0
        for i in range(3):
            for j in range(3):
                norm += H[i, j] * H[i, j]
        scale = 1.0 / max(math.sqrt(norm), 1e-300)
        if H[2, 2] < 0.0:
            scale = -scale
        for i in range(3):
            for j in range(3):
                params[m, i, j] = H[i, j] * scale
        # λ are weighted mean squared errors in Hartley units (samples at mean distance √2): a
        # second (near-)zero one means h3 is not unique.
        rho = math.hypot(params[m, 2, 0], params[m, 2, 1])
        ok[m] = lam1 > _RANK_TOL and \
            params[m, 2, 2] - rho > _DEPTH_RATIO * (params[m, 2, 2] + rho)
    return params, ok


@numba.njit(cache=True, error_model="numpy")
def _sample_stats(arr: FloatArray, mask: NDArray[np.bool_], mean: FloatArray,
                  cnt: NDArray[np.int64], spread: FloatArray, sigma: FloatArray) -> None:
    """Per marker of samples ``arr`` (k, n, 2) (read only where ``mask`` (k, n)): the count and
    mean of its samples (``cnt`` (k,), ``mean`` (k, 2), 0 if none or not finite), their spread
    (``spread`` (k,), :func:`_spread_centred`) and their Hartley scale (``sigma`` (k,): √2 over
    their mean distance to the mean, 1 if that is 0); compiled, two passes over each marker's
    samples."""
    for k in range(arr.shape[0]):
        n, sx, sy = 0, 0.0, 0.0
        for j in range(arr.shape[1]):
            if mask[k, j]:
                n += 1
                sx += arr[k, j, 0]
                sy += arr[k, j, 1]
        mx = sx / n if n and math.isfinite(sx / n) else 0.0
        my = sy / n if n and math.isfinite(sy / n) else 0.0
        cnt[k], mean[k, 0], mean[k, 1] = n, mx, my
        sxx = syy = sxy = dist = 0.0
        for j in range(arr.shape[1]):
            if mask[k, j]:
                dx, dy = arr[k, j, 0] - mx, arr[k, j, 1] - my
                sxx += dx * dx
                syy += dy * dy
                sxy += dx * dy
                dist += math.sqrt(dx * dx + dy * dy)  # (|x| <= 1e6: no overflow)
        m = max(n, 1)
        sxx, syy, sxy, dist = sxx / m, syy / m, sxy / m, dist / m
        lam = 0.5 * (sxx + syy) + math.sqrt(0.25 * (sxx - syy) ** 2 + sxy * sxy)
        spread[k] = math.sqrt(max(lam, 0.0))
        sigma[k] = math.sqrt(2.0) / dist if dist > 1e-300 else 1.0


def _stats(arr: FloatArray, mask: NDArray[np.bool_]
           ) -> tuple[FloatArray, NDArray[np.int64], FloatArray, FloatArray]:
    """:func:`_sample_stats` as new arrays: mean (k, 2), count (k,), spread (k,), sigma (k,)."""
    k = arr.shape[0]
    out = np.empty((k, 2)), np.empty(k, dtype=np.int64), np.empty(k), np.empty(k)
    # (contiguous: a decimated window's gathers are not, and one layout is one compile)
    _sample_stats(np.ascontiguousarray(arr), np.ascontiguousarray(mask), *out)
    return out


@numba.njit(cache=True, error_model="numpy")
def _hartley_weights(arr: FloatArray, mask: NDArray[np.bool_], mean: FloatArray,
                     sigma: FloatArray, F: FloatArray, ms0: FloatArray) -> None:
    """The per-sample weights of the projective objective (see :class:`_Objective`) into ``F``
    (n, 4k): ``[w, x̂, ŷ, x̂² + ŷ²]`` of marker k at columns 4k..4k+3 for the Hartley-normalised
    samples ``x̂ = σ (x - mean)`` (0 where not ``mask``), and their mean square ``ms0`` (k,);
    compiled (ten (k, n, ·) numpy passes and a transposed copy before)."""
    for k in range(arr.shape[0]):
        sig, mx, my = sigma[k], mean[k, 0], mean[k, 1]
        sq, n = 0.0, 0
        for j in range(arr.shape[1]):
            if mask[k, j]:
                x, y = sig * (arr[k, j, 0] - mx), sig * (arr[k, j, 1] - my)
                rho = x * x + y * y
                F[j, 4 * k], F[j, 4 * k + 1], F[j, 4 * k + 2], F[j, 4 * k + 3] = 1.0, x, y, rho
                sq += rho
                n += 1
            else:
                F[j, 4 * k] = F[j, 4 * k + 1] = F[j, 4 * k + 2] = F[j, 4 * k + 3] = 0.0
        ms0[k] = sq / max(n, 1)


@numba.njit(cache=True, error_model="numpy")
def _projective_moments(arr: FloatArray, mask: NDArray[np.bool_], c: FloatArray, s: FloatArray,
                        mean: FloatArray, cnt: NDArray[np.int64], spread: FloatArray,
                        sigma: FloatArray, mom: FloatArray) -> None:
    """Per marker of samples ``arr`` (k, n, 2) (read only where ``mask`` (k, n)) at phases with
    cosines and sines ``c, s`` (n,): :func:`_sample_stats` and the moments ``mom`` (k, 4, 6) of
    the weights ``[w, w x̂, w ŷ, w (x̂²+ŷ²)]`` of the normalised samples ``x̂ = σ (x - mean)``
    over the phase monomials ``[1, c, s, c², cs, s²]`` (see :func:`_projective_scores`);
    compiled, three passes over each marker's samples (a dozen (k, n, 2) numpy passes and a
    GEMM before)."""
    _sample_stats(arr, mask, mean, cnt, spread, sigma)
    for k in range(arr.shape[0]):
        n, mx, my, sig = cnt[k], mean[k, 0], mean[k, 1], sigma[k]
        # (24 scalar sums, not mom[k] itself: they stay in registers, at twice the speed)
        q1 = q2 = q3 = q4 = q5 = 0.0
        x0 = x1 = x2 = x3 = x4 = x5 = 0.0
        y0 = y1 = y2 = y3 = y4 = y5 = 0.0
        r0 = r1 = r2 = r3 = r4 = r5 = 0.0
        for j in range(arr.shape[1]):
            if mask[k, j]:
                x, y = sig * (arr[k, j, 0] - mx), sig * (arr[k, j, 1] - my)
                cj, sj = c[j], s[j]
                cc, cs, ss = cj * cj, cj * sj, sj * sj
                rho = x * x + y * y
                q1 += cj
                q2 += sj
                q3 += cc
                q4 += cs
                q5 += ss
                x0 += x
                x1 += x * cj
                x2 += x * sj
                x3 += x * cc
                x4 += x * cs
                x5 += x * ss
                y0 += y
                y1 += y * cj
                y2 += y * sj
                y3 += y * cc
                y4 += y * cs
                y5 += y * ss
                r0 += rho
                r1 += rho * cj
                r2 += rho * sj
                r3 += rho * cc
                r4 += rho * cs
                r5 += rho * ss
        mom[k, 0, 0], mom[k, 0, 1], mom[k, 0, 2] = float(n), q1, q2
        mom[k, 0, 3], mom[k, 0, 4], mom[k, 0, 5] = q3, q4, q5
        mom[k, 1, 0], mom[k, 1, 1], mom[k, 1, 2] = x0, x1, x2
        mom[k, 1, 3], mom[k, 1, 4], mom[k, 1, 5] = x3, x4, x5
        mom[k, 2, 0], mom[k, 2, 1], mom[k, 2, 2] = y0, y1, y2
        mom[k, 2, 3], mom[k, 2, 4], mom[k, 2, 5] = y3, y4, y5
        mom[k, 3, 0], mom[k, 3, 1], mom[k, 3, 2] = r0, r1, r2
        mom[k, 3, 3], mom[k, 3, 4], mom[k, 3, 5] = r3, r4, r5


@numba.njit(cache=True, error_model="numpy")
def _projective_residual(params: FloatArray, arr: FloatArray, mask: NDArray[np.bool_],
                         c: FloatArray, s: FloatArray, out: FloatArray) -> None:
    """Per marker (k,), the RMS over its ``mask`` samples ``arr`` (k, n, 2) of the miss of its
    projective trajectory ``params`` (k, 3, 3) at phases with cosines and sines ``c, s`` (n,),
    into ``out`` (0 where not finite or no sample); compiled."""
    for k in range(arr.shape[0]):
        H = params[k]
        n, sq = 0, 0.0
        for j in range(arr.shape[1]):
            if mask[k, j]:
                w = H[2, 0] * c[j] + H[2, 1] * s[j] + H[2, 2]
                ex = (H[0, 0] * c[j] + H[0, 1] * s[j] + H[0, 2]) / w - arr[k, j, 0]
                ey = (H[1, 0] * c[j] + H[1, 1] * s[j] + H[1, 2]) / w - arr[k, j, 1]
                sq += ex * ex + ey * ey
                n += 1
        r = math.sqrt(sq / max(n, 1))
        out[k] = r if math.isfinite(r) else 0.0


def _spread_centred(d: FloatArray, cnt: NDArray[np.int64]) -> FloatArray:
    """RMS extent (k,) [normalised] of centred samples ``d`` (k, n, 2), 0 on missing rows, along
    their principal axis: ``sqrt(λ_max(cov))``; noise of σ per axis gives ≈ σ, a circle of
    radius r gives r/√2."""
    n = np.maximum(cnt, 1)
    sxx = np.sum(d[..., 0] * d[..., 0], axis=1) / n
    syy = np.sum(d[..., 1] * d[..., 1], axis=1) / n
    sxy = np.sum(d[..., 0] * d[..., 1], axis=1) / n
    lam = 0.5 * (sxx + syy) + np.sqrt(0.25 * (sxx - syy) ** 2 + sxy**2)
    return np.sqrt(np.maximum(lam, 0.0))


def _predict_cs(model: AnyModel, params: FloatArray, c: FloatArray, s: FloatArray) -> FloatArray:
    """Predictions (k, 2, n) (coordinate-major) of params (k, ·, 3) at phases with cos c, sin s."""
    U = np.empty((3, c.size))
    if model == "projective":
        U[0], U[1], U[2] = c, s, 1.0
        p = params @ U
        with np.errstate(all="ignore"):
            return p[:, :2] / p[:, 2:3]
    U[0], U[1], U[2] = 1.0, c, s
    return params @ U


def _rms_rows(pred: FloatArray, arr: FloatArray, mask: NDArray[np.bool_],
              cnt: NDArray[np.int64]) -> FloatArray:
    """Per-marker RMS over the ``mask`` samples (k,) of ``pred`` (k, 2, n) - ``arr`` (k, n, 2)."""
    e = pred - np.swapaxes(arr, 1, 2)
    sq = np.where(mask, e[:, 0] ** 2 + e[:, 1] ** 2, 0.0)
    return np.sqrt(np.sum(sq, axis=1) / np.maximum(cnt, 1))


def static_fit(t: ArrayLike, xy: ArrayLike) -> TrajectoryFit:
    """Model "static": each marker's prediction is its mean observed point, tangent 0.

    For a target that does not spin (DESIGN §3: the servo degrades to classic IBVS). ω = 0,
    ``t_ref`` = newest observed timestamp, coverage 0. Status OK with ≥ 1 sample, else
    TOO_FEW_SAMPLES (prediction 0). ``residual`` = RMS distance of the samples to their mean.
    """
    tt, arr, mask = _check_window(t, xy)
    mean, cnt = _masked_mean(arr, mask)
    params = _constant_params("static", mean)
    residual = _rms(arr - mean[:, None, :], mask)
    codes = np.where(
        cnt >= MIN_SAMPLES["static"], _code(FitStatus.OK), _code(FitStatus.TOO_FEW_SAMPLES)
    ).astype(np.int64)
    return _make_fit(
        "static",
        0.0,
        _default_t_ref(tt, mask),
        params,
        residual,
        cnt,
        np.zeros(arr.shape[0]),
        codes,
    )


# --------------------------------------------------------------------------------------------------
# Spin-rate estimation
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class OmegaEstimate:
    """Result of :func:`estimate_omega`.

    ``omega`` [rad/s] (> 0; 0 when STILL; ``omega_init`` or 0 when TOO_FEW_SAMPLES);
    ``residual`` [normalised]: pooled RMS of the search objective at ``omega`` over all samples of
    the fitted markers (harmonic: image error; projective: depth-weighted image error), RMS about
    the mean point when STILL, inf when nothing could be fitted; ``status``: OK, STILL, ALIASED
    (ω within 3 % of omega_max: the true rate may be above Nyquist), SHORT_ARC (at this ω no
    marker covers ``min_coverage``: the window is too short for a trustworthy rate),
    TOO_FEW_SAMPLES;
    ``n_evaluations``: number of ω values at which the objective was evaluated.
    """

    omega: float
    residual: float
    status: FitStatus
    n_evaluations: int


class _Objective:
    """Pooled mean-square fit residual over markers as a vectorised function of ω (g,) -> (g,).

    harmonic: ``Σ_k RSS_k / N`` (image error² [normalised²]); projective:
    ``Σ_k n_k λ_min,k / σ_k² / N`` (depth-weighted image error², see :func:`_projective_scores`).
    Minimising the mean square (not its root) keeps the minimum quadratic for :func:`_refine`.
    """

    def __init__(self, t: FloatArray, arr: FloatArray, mask: NDArray[np.bool_], model: Model):
        self.model = model
        seen = mask.any(axis=0)
        self.tc = t - (np.mean(t[seen]) if seen.any() else 0.0)  # phase origin is irrelevant
        self.n_total = max(int(mask.sum()), 1)
        k, n = mask.shape
        # The per-sample weights do not depend on ω: lay them out once as (n, k·f) so that the
        # moments of every ω, marker and weight are one GEMM per call.
        if model == "harmonic":
            mean, cnt = _masked_mean(arr, mask)
            x = np.where(mask[..., None], arr - mean[:, None, :], 0.0)
            self.ss = float(np.sum(x * x))
            self.weight = np.ones(k)
            F = [mask.astype(float), x[..., 0], x[..., 1]]  # x is 0 on missing rows: x·w = x
            self.F = np.ascontiguousarray(np.stack(F, axis=-1).transpose(1, 0, 2).reshape(n, -1))
        else:
            mean, cnt, _, sigma = _stats(arr, mask)
            self.weight = cnt / sigma / sigma  # not / σ²: σ ~ 1e200 for a still marker would overflow
            self.ms0, self.F = np.empty(k), np.empty((n, 4 * k))
            _hartley_weights(np.ascontiguousarray(arr), np.ascontiguousarray(mask), mean, sigma,
                             self.F, self.ms0)
        self.n_weights = 3 if model == "harmonic" else 4
        self.F1 = self.F.sum(axis=0).reshape(k, self.n_weights)  # the constant monomial's moments
        # bound the batch: (g, 4, n) monomials and (g, k, ·, 3, 3) matrices stay cache-sized
        self.chunk = max(1, min(8192 // max(k, 1), 32768 // max(t.size, 1)))
        self.n_evaluations = 0

    def _moments(self, mono: FloatArray) -> FloatArray:
        """``Σ_n F[n, k, f] mono[g, m, n]`` over ``[1, c, s, c², cs, s²]`` -> (g, k, f, 6) from
        :func:`_grid_monomials`' (g, 4, n)."""
        g, _, n = mono.shape
        m4 = (mono.reshape(g * 4, n) @ self.F).reshape(g, 4, -1, self.n_weights)
        out = np.empty((g, m4.shape[2], self.n_weights, 6))
        _expand_moments(m4, self.F1, out)
        return out

    def __call__(self, omegas: ArrayLike) -> FloatArray:
        om = np.atleast_1d(np.asarray(omegas, dtype=float))
        self.n_evaluations += om.size
        out = np.empty(om.size)
        with np.errstate(all="ignore"):
            for i in range(0, om.size, self.chunk):  # loop over chunks only, each fully batched
                mom = self._moments(_grid_monomials(om[i : i + self.chunk], self.tc))
                if self.model == "harmonic":
                    # normal equations G = Σ w b bᵀ, rhs = Σ w b (x - mean)ᵀ, b = [1, cos, sin]
                    G, rhs = mom[:, :, 0][..., _IDX_HARM], np.swapaxes(mom[:, :, 1:, :3], -1, -2)
                    adj, det = _adj3(_ridge(G))
                    fit = np.sum(rhs * (adj @ rhs), axis=(-1, -2)) / det  # tr(rhsᵀ G⁻¹ rhs)
                    tot = self.ss - np.sum(fit, axis=1)
                    out[i : i + self.chunk] = np.where(np.isfinite(tot), np.maximum(tot, 0.0),
                                                       np.inf)
                else:
                    _projective_scores(mom, self.weight, self.ms0, out[i : i + self.chunk])
        return out / self.n_total


def _parabola(x: FloatArray, y: FloatArray) -> tuple[float, float] | None:
    """Vertex (x, y) of the parabola through 3 points, None if it is not convex."""
    s1, s2 = (y[1] - y[0]) / (x[1] - x[0]), (y[2] - y[1]) / (x[2] - x[1])
    curv = (s2 - s1) / (x[2] - x[0])  # half the second derivative
    if not (curv > 0.0 and math.isfinite(curv)):
        return None
    v = 0.5 * (x[0] + x[1]) - s1 / (2.0 * curv)
    return float(v), float(y[1] + s1 * (v - x[1]) + curv * (v - x[0]) * (v - x[1]))


def _refine(
    f: _Objective, x: FloatArray, y: FloatArray, rounds: int, n_points: int = 9
) -> tuple[float, float]:
    """Refine the discrete minimum of equispaced samples (x, y) of f -> (argmin, min).

    ``rounds`` zooms: ``n_points`` equispaced points between the best sample's neighbours (one
    batched call each; the bracket shrinks by (n_points - 1)/2 per round, safe for any unimodal
    basin), then a parabola through the best 3 and one Newton step on a 3-point stencil of spacing
    1/16 of the last one at the parabola's vertex, kept inside the last bracket: the mean-square
    objective is quadratic at its minimum, so the vertex is then accurate to ~1e-7 of the grid
    step. This is a vectorised stand-in for a bounded Brent search: ~4 calls instead of ~15 scalar
    ones, and the per-call overhead, not the number of points, is what costs. Returns the vertex
    and its predicted value (clamped to [0, best sample]) or the best sample if not convex.
    """
    for _ in range(rounds):
        i = int(np.argmin(y))
        x = np.linspace(x[max(i - 1, 0)], x[min(i + 1, x.size - 1)], n_points)
        y = f(x)
    i = int(np.argmin(y))
    best_x, best_y = float(x[i]), float(y[i])
    if x.size < 3:
        return best_x, best_y
    j = min(max(i, 1), x.size - 2)
    a, b = float(x[j - 1]), float(x[j + 1])
    vert = _parabola(x[j - 1 : j + 2], y[j - 1 : j + 2])
    if vert is None:
        return best_x, best_y
    v = min(max(vert[0], a), b)
    h = float(x[1] - x[0]) / 16.0
    xs = np.array([v - h, v, v + h])
    ys = f(xs)
    k = int(np.argmin(ys))
    if ys[k] < best_y:
        best_x, best_y = float(xs[k]), float(ys[k])
    vert = _parabola(xs, ys)
    if vert is None or not a <= vert[0] <= b:
        return best_x, best_y
    return vert[0], min(max(vert[1], 0.0), best_y)


def _grid(lo: float, hi: float, step: float) -> FloatArray:
    """Uniform grid over [lo, hi] with spacing <= step (at least 5, at most _MAX_GRID points)."""
    n = int(min(max(math.ceil((hi - lo) / step) + 1, 5), _MAX_GRID))
    return np.linspace(lo, hi, n)


def _warm_scan(init: float, step: float, lo: float, hi: float) -> tuple[FloatArray, bool]:
    """17 points over ``init ± 2 step`` (clipped to [lo, hi]) and whether a bound is interior."""
    a, b = max(lo, init - 2 * step), min(hi, init + 2 * step)
    return np.linspace(a, b, 17), a > lo


def _direct_search(
    f: _Objective, span: float, lo: float, hi: float, oversample: float, init: float | None
) -> tuple[tuple[float, float], int]:
    """Grid over [lo, hi] at step 2π/(oversample·span) on all samples, then :func:`_refine`.

    With a warm start, its 17-point scan rides in the grid's batched call; see estimate_omega.
    Returns ((ω, mean square), number of evaluations).
    """
    grid = _grid(lo, hi, TWO_PI / (oversample * span))
    step = float(grid[1] - grid[0])
    if init is None:
        return _refine(f, grid, f(grid), rounds=3), f.n_evaluations
    xs, lo_inside = _warm_scan(init, step, lo, hi)
    ms_all = f(np.concatenate([grid, xs]))
    ms_grid, ys = ms_all[: grid.size], ms_all[grid.size :]
    i = int(np.argmin(ys))
    on_edge = (i == 0 and lo_inside) or (i == 16 and xs[-1] < hi)
    far = np.abs(grid - xs[i]) > 2 * step  # grid points outside the warm minimum's basin
    rival = float(np.min(ms_grid[far], initial=math.inf))
    if not on_edge and ys[i] <= (1.0 + _WARM_HYSTERESIS) * rival:
        return _refine(f, xs, ys, rounds=2), f.n_evaluations
    return _refine(f, grid, ms_grid, rounds=3), f.n_evaluations


def _banded_search(
    f: _Objective,
    t: FloatArray,
    arr: FloatArray,
    mask: NDArray[np.bool_],
    model: Model,
    frames: NDArray[np.intp],
    lo: float,
    hi: float,
    oversample: float,
    init: float | None,
) -> tuple[tuple[float, float], int]:
    """Global search for long windows (more than 2·_BAND_SAMPLES frames) at bounded cost.

    A direct grid costs ~(grid points)·(samples) ∝ n²: 0.3 s for a 60 s window at 30 fps. Instead:

    - band A, slow rates: every m-th frame (≤ _BAND_SAMPLES of them) over the *whole* span T, grid
      step 2π/(oversample·T) up to 0.8× the decimated Nyquist frequency π/(m·Δt);
    - band B, fast rates (only if omega_max lies above band A): the last _BAND_SAMPLES frames at
      the full rate, span T_B, grid step 2π/(oversample·T_B) from half of band A's top to
      omega_max. Such rates make ≥ ~3 revolutions in T_B, so the short window suffices to find
      the basin;
    - each band's best point is then located and refined on *all* samples (band B's on a local
      grid of the full-window step across ±2 of its own steps, since the full window's basin is
      narrower), and the candidates are compared on all samples, the only fair comparison (a fast
      rate aliases in band A's decimated data, a slow one is unresolved in band B's short window).

    A warm start is a third candidate (its 17-point scan on all samples, two zooms), kept unless
    the best band candidate is more than 5 % lower in mean square.
    """
    span = float(t[frames[-1]] - t[frames[0]])
    step = TWO_PI / (oversample * span)
    m = math.ceil(frames.size / _BAND_SAMPLES)
    dt = float(np.median(np.diff(t[frames])))
    top_a = min(hi, 0.8 * math.pi / (m * dt)) if dt > 0.0 else hi
    evals = 0
    cands: list[tuple[float, float]] = []
    dec = frames[::m]
    fa = _Objective(t[dec], arr[:, dec], mask[:, dec], model)
    grid = _grid(lo, max(top_a, lo + step), step)
    i = int(np.argmin(fa(grid)))
    evals += fa.n_evaluations
    x3 = grid[max(i - 1, 0) : i + 2]
    cands.append(_refine(f, x3, f(x3), rounds=3))
    if hi > top_a:
        rec = frames[-_BAND_SAMPLES:]
        span_b = float(t[rec[-1]] - t[rec[0]])
        step_b = TWO_PI / (oversample * max(span_b, 1e-300))
        lo_b = max(lo, 0.5 * top_a)
        fb = _Objective(t[rec], arr[:, rec], mask[:, rec], model)
        grid_b = _grid(lo_b, hi, step_b)
        j = int(np.argmin(fb(grid_b)))
        evals += fb.n_evaluations
        a, b = max(lo_b, grid_b[j] - 2 * step_b), min(hi, grid_b[j] + 2 * step_b)
        xs = _grid(a, b, step)
        cands.append(_refine(f, xs, f(xs), rounds=3))
    best = min(cands, key=lambda c: c[1])
    if init is not None:
        xs, lo_inside = _warm_scan(init, step, lo, hi)
        ys = f(xs)
        i = int(np.argmin(ys))
        on_edge = (i == 0 and lo_inside) or (i == 16 and xs[-1] < hi)
        w = _refine(f, xs, ys, rounds=2)
        if not on_edge and w[1] <= (1.0 + _WARM_HYSTERESIS) * best[1]:
            best = w
    return best, evals + f.n_evaluations


def estimate_omega(
    t: ArrayLike,
    xy: ArrayLike,
    omega_min: float,
    omega_max: float,
    omega_init: float | None = None,
    model: Model = "harmonic",
    *,
    still_tol: float = 1e-3,
    min_coverage: float = math.pi,
    oversample: float = 4.0,
    local_only: bool = False,
    white_still: bool = True,
) -> OmegaEstimate:
    """Spin rate ω [rad/s] shared by all markers of a rigid body, in ``[omega_min, omega_max]``.

    ``local_only`` (with a warm start): only the 17-point scan of ``ω_init ± 2Δω`` and its
    refinement, no global check; if the scan's minimum lies on its edge the full search runs.
    For callers that track ω every frame and run the global check themselves now and then.

    Objective: pooled mean-square residual of the ``model`` fits at ω of all markers with enough
    samples (see :class:`_Objective`). Its minima have a width ~2π/T for a window span T [s], so

    - *cold* search: a uniform grid of step ``Δω = 2π/(oversample·T)`` over the interval (one
      batched evaluation of all grid points and markers), then three batched zooms and a parabolic
      Newton step around the best grid point (:func:`_refine`, a vectorised stand-in for bounded
      Brent).
    - *warm* start (``omega_init`` inside the interval): a 17-point scan of ``ω_init ± 2Δω``
      evaluated in the same batched call as the full grid. The warm basin is kept unless its scan
      minimum lies on the scan's edge or a grid point outside it (more than 2Δω away) is more than
      5 % lower in mean square; then it is refined by two zooms (one fewer than cold). So a wrong
      warm start (e.g. 2x off) is caught by the data as reliably as a cold search, and a right one
      gives continuity: with two near-equal minima the estimate does not flip between ticks.
      Why the full grid and not a coarse one: the projective objective's basin at the true ω can
      be as narrow as ~2π/(5T); a check grid of every other point (2Δω) accepted a 2x-wrong warm
      start in ~1-2 % of hard cases (k = 4, three markers hidden half the time, 1 px noise).
      Checking "only when the local residual is bad" needs an absolute notion of "bad", which the
      model error (harmonic under perspective) and the unknown noise make unreliable. The price
      is small: one batched call (the grid costs ~1-1.5 ms for k = 4, n = 90).

    - *long* windows (more than 256 frames): the direct grid costs ∝ n² (0.3 s for 60 s at 30 fps),
      so :func:`_banded_search` searches slow rates on decimated frames over the whole span and
      fast rates on the most recent 128 frames, then refines and compares both on all samples.

    Model choice: the projective model is exact, so its ω is unbiased but noise-limited (measured
    std 0.6-0.9 % on 0.6-revolution windows of 3-10 cm circles at 1-1.5 m, 0.5 px noise; median
    0.01 %, max 0.5 % at 0.3-0.6 m). The harmonic model's perspective error *biases* ω: measured
    0.5-15 % on 0.6-1 revolution windows at 0.3-0.6 m depth, shrinking with the revolutions
    covered (~0.1 % at 2) and vanishing under weak perspective; its variance is lower (~0.2 % in
    the first case).

    Only ω > 0 is searched: ω and -ω fit equally well, the direction of travel lives in A / H.
    ``omega_max`` should be Nyquist, π·fps: the residual is mirror-symmetric about it for uniform
    sampling, so a best ω within 3 % of it is reported ALIASED. If every marker with ≥ 2 samples
    spreads less than ``still_tol`` [normalised] or, with ``white_still``, is white noise
    (:func:`_white`) the target is STILL (ω = 0). Only samples seen from a still camera can be
    called white: samples compensated across large camera motions (a wrong depth) can scatter
    like noise around a moving orbit.
    """
    if not (math.isfinite(omega_min) and math.isfinite(omega_max) and 0.0 <= omega_min < omega_max):
        raise ValueError(f"need 0 <= omega_min < omega_max, got {omega_min}, {omega_max}")
    if model not in ("harmonic", "projective"):
        raise ValueError(f"unknown model {model!r}")
    if not (math.isfinite(oversample) and oversample > 0.0):
        raise ValueError("oversample must be positive")
    tt, arr, mask = _check_window(t, xy)
    fallback = float(omega_init) if omega_init is not None and math.isfinite(omega_init) else 0.0
    mean, cnt, spread, _ = _stats(arr, mask)
    moving = cnt >= 2
    if not moving.any():
        return OmegaEstimate(fallback, math.inf, FitStatus.TOO_FEW_SAMPLES, 0)
    if np.all(_still(arr, mask, mean, spread, still_tol, white_still)[moving]):
        res = _rms(arr - mean[:, None, :], mask)
        pooled = float(np.sqrt(np.sum(res**2 * cnt) / max(int(cnt.sum()), 1)))
        return OmegaEstimate(0.0, pooled, FitStatus.STILL, 0)
    use = cnt >= MIN_SAMPLES[model]
    seen = mask[use].any(axis=0)
    span = float(tt[seen].max() - tt[seen].min()) if seen.any() else 0.0
    if not use.any() or not span > 0.0:
        return OmegaEstimate(fallback, math.inf, FitStatus.TOO_FEW_SAMPLES, 0)

    f = _Objective(tt, arr[use], mask[use], model)
    frames = np.flatnonzero(seen)  # frames in which some fitted marker was seen
    warm = omega_init is not None and omega_min < fallback < omega_max
    init = fallback if warm else None
    if warm and local_only:
        step = TWO_PI / (oversample * span)
        xs, lo_inside = _warm_scan(fallback, step, omega_min, omega_max)
        ys = f(xs)
        i = int(np.argmin(ys))
        on_edge = (i == 0 and lo_inside) or (i == xs.size - 1 and xs[-1] < omega_max)
        best = _refine(f, xs, ys, rounds=2) if not on_edge else (math.nan, math.inf)
        n_eval = f.n_evaluations
    if warm and local_only and math.isfinite(best[0]):
        pass
    elif frames.size > 2 * _BAND_SAMPLES:
        best, n_eval = _banded_search(
            f, tt, arr[use], mask[use], model, frames, omega_min, omega_max, oversample, init
        )
    else:
        best, n_eval = _direct_search(f, span, omega_min, omega_max, oversample, init)
    omega, ms = best
    status = FitStatus.OK
    if omega >= (1.0 - _ALIAS_FRACTION) * omega_max:
        status = FitStatus.ALIASED
    else:
        ph = omega * (tt - tt[seen].min())
        if float(np.max(_coverage(ph[None, :], mask[use]))) < min_coverage:
            status = FitStatus.SHORT_ARC
    resid = math.sqrt(ms) if math.isfinite(ms) else math.inf
    return OmegaEstimate(omega, resid, status, n_eval)
