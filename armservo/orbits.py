"""Markers' orbits as 3D ellipses in the world frame: from a projective fit, back into a camera,
and fitted to the viewing rays of the samples themselves.

A marker on a body spinning at ω about a fixed axis moves on a circle; with
``u(φ) = [cos φ, sin φ, 1]ᵀ`` its world position is ``X(φ) = M u(φ)`` for a 3x3 ``M`` (centre in
the last column, two half-axes in the first two; any M is an ellipse, the affine image of the
circle, as the projective image model is any conic). The traces use M to move a fit from the
camera it was made in into another (:func:`world_orbits`, :func:`orbits_in_camera`) and, while
the camera moves between ω updates, to refine that fit with every new frame at the cost of a
9x9 solve per marker (:func:`ray_sums`, :func:`orbits_from_rays`) instead of compensating and
refitting the whole window in the image.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from armservo._validate import all_finite, check_shape
from armservo.fits import TrajectoryFit

FloatArray = NDArray[np.float64]


def reference_depths(params: FloatArray, ref_phase: float | None) -> FloatArray:
    """Homogeneous depths (k,) ``w = H[2]·[cos τ, sin τ, 1]`` of projective trajectories (k, 3, 3)
    at the reference phase τ [rad] (None: ``H[2, 2]``, the mean over the orbit)."""
    h3 = params[:, 2, :]
    if ref_phase is None:
        return h3[:, 2]
    return h3[:, 0] * math.cos(ref_phase) + h3[:, 1] * math.sin(ref_phase) + h3[:, 2]


def _rotate(R: FloatArray, M: FloatArray) -> FloatArray:
    """``R @ M[i]`` for every i (k, 3, 3), a new C-contiguous array: one (3, 3) @ (3, 3k)
    product instead of k stacked ones (the same bits, at a third of the time with 64 markers)."""
    k = M.shape[0]
    RM = R @ M.transpose(1, 0, 2).reshape(3, 3 * k)
    return np.ascontiguousarray(RM.reshape(3, k, 3).transpose(1, 0, 2))


def world_orbits(fit: TrajectoryFit, camera_pose: pin.SE3, depth: float | FloatArray,
                 ref_phase: float | None) -> FloatArray:
    """The 3D orbits (k, 3, 3) [m] of a projective fit made in camera ``camera_pose``.

    A projective trajectory ``x̃(φ) ≃ H u(φ)``, ``u = [cos φ, sin φ, 1]ᵀ``, is the image of the
    circle ``X_c(φ) = s H u(φ)`` for some scale s: its homogeneous depth ``w = H[2]·u`` is the
    marker's depth up to s. With the depth [m] (scalar or (k,)) equal to Ẑ at the reference
    phase (the phase law's τ*; None: the orbit's mean depth), ``s = Ẑ / w_ref``
    (:func:`reference_depths`), and in the world frame ``X_w(φ) = R X_c + p = M u(φ)`` with
    ``M = s R H + p e₃ᵀ`` (``u₃ = 1``).
    """
    if fit.model != "projective":
        raise ValueError(f"world_orbits needs a projective fit, got a {fit.model!r} one")
    H = np.asarray(fit.params)
    w_ref = reference_depths(H, ref_phase)
    # (a marker with no depth at the reference phase is not valid: any finite scale will do)
    scale = depth / np.where(w_ref > 1e-9, w_ref, 1.0)
    M = _rotate(np.asarray(camera_pose.rotation), H) * scale[:, None, None]
    M[:, :, 2] += np.asarray(camera_pose.translation)
    return M


def orbits_in_camera(M: FloatArray, camera_pose: pin.SE3) -> FloatArray:
    """Projective parameters (k, 3, 3) of the world orbits ``M`` (:func:`world_orbits`) seen
    from camera ``camera_pose``: ``X = Rᵀ(M u - p) = (RᵀM - Rᵀp e₃ᵀ) u``, so ``H ∝ RᵀM - Rᵀp e₃ᵀ``,
    normalised like a fit (unit Frobenius norm, ``H[2, 2] > 0``)."""
    M = np.asarray(M, dtype=float)
    check_shape(M, (None, 3, 3), "M")
    H = np.empty((M.shape[0], 3, 3))
    in_camera(M, np.asarray(camera_pose.rotation), np.asarray(camera_pose.translation), H)
    return H


@numba.njit(cache=True, error_model="numpy")
def in_camera(M: FloatArray, R: FloatArray, p: FloatArray, H: FloatArray) -> None:
    """The loops of :func:`orbits_in_camera` (camera rotation R (3, 3), position p (3,) [m]),
    into ``H`` (k, 3, 3), compiled; shapes unchecked (the caller's)."""
    for m in range(M.shape[0]):
        ss = 0.0
        for i in range(3):
            for a in range(3):
                v = R[0, i] * M[m, 0, a] + R[1, i] * M[m, 1, a] + R[2, i] * M[m, 2, a]
                if a == 2:
                    v -= R[0, i] * p[0] + R[1, i] * p[1] + R[2, i] * p[2]
                H[m, i, a] = v
                ss += v * v
        norm = math.sqrt(ss)
        if H[m, 2, 2] < 0.0:
            norm = -norm
        for i in range(3):
            for a in range(3):
                H[m, i, a] /= norm


def ray_sums(rays: FloatArray, positions: FloatArray, phases: FloatArray
             ) -> tuple[FloatArray, FloatArray]:
    """Sums of the normal equations of world orbits ``X(φ) = M u(φ)`` fitted to viewing rays.

    Sample j of a marker, seen along the world-frame ray ``r_j`` from the camera position
    ``p_j`` at phase φ_j, misses its orbit point by ``P_j (M u_j - p_j)`` [m], where
    ``P_j = I - r_j r_jᵀ / r_jᵀr_j`` keeps the part orthogonal to the ray: linear in M. The least
    squares over the samples has the normal equations ``Σ (u_j u_jᵀ ⊗ P_j) m = Σ u_j ⊗ P_j p_j``
    with ``m[3a + i] = M[i, a]``; they add up over frames, so a window's sums are updated by
    adding each new frame's (:func:`add_ray_sums`). Unseen samples (NaN rays) add nothing.

    Args:
        rays: (k, n, 3) world-frame rays ``R [x, y, 1]`` (any length) of k markers in n frames.
        positions: (n, 3) camera positions [m].
        phases: (n,) phases φ [rad].

    Returns:
        ``A`` (k, 9, 9), the normal matrices ``Σ u_a u_b P_il`` at ``[3a + i, 3b + l]``, and
        ``c`` (k, 3, 3), ``Σ u_a (P p)_i`` at ``[a, i]``: new arrays.

    Raises:
        ValueError: shapes that do not match, positions or phases not finite.
    """
    rays, positions = np.asarray(rays, dtype=float), np.asarray(positions, dtype=float)
    phases = np.asarray(phases, dtype=float)
    check_shape(rays, (None, None, 3), "rays")
    n = rays.shape[1]
    check_shape(positions, (n, 3), "positions")
    check_shape(phases, (n,), "phases")
    if not (all_finite(positions) and all_finite(phases)):
        raise ValueError("positions and phases must be finite (an unseen sample is a NaN ray)")
    k = rays.shape[0]
    A, c = np.zeros((k, 9, 9)), np.zeros((k, 3, 3))
    add_ray_sums(A, c, rays, positions, phases)
    return A, c


def add_ray_sums(A: FloatArray, c: FloatArray, rays: FloatArray, positions: FloatArray,
                 phases: FloatArray) -> None:
    """Add the sums of :func:`ray_sums` of these frames to ``A`` (k, 9, 9) and ``c`` (k, 3, 3)
    in place (a window's sums updated with the frames since)."""
    rays = np.asarray(rays, dtype=float)
    check_shape(rays, (None, None, 3), "rays")
    k, n = rays.shape[:2]
    check_shape(positions, (n, 3), "positions")
    check_shape(phases, (n,), "phases")
    check_shape(A, (k, 9, 9), "A")
    check_shape(c, (k, 3, 3), "c")
    accumulate_ray_sums(A, c, rays, np.ascontiguousarray(positions, dtype=float),
                        *cos_sin(np.asarray(phases, dtype=float)))
    mirror_lower(A)


#: The index of the distinct entry of a symmetric 3x3 (u uᵀ or P) among its six, in the order
#: (0, 0), (1, 0), (1, 1), (2, 0), (2, 1), (2, 2).
_SYM6 = np.array([[0, 1, 3], [1, 2, 4], [3, 4, 5]])


@numba.njit(cache=True, error_model="numpy")
def cos_sin(phases: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``cos φ, sin φ`` of phases (n,) [rad] by ``math``: compiled code's own (numpy's ufuncs
    may take SIMD routines, whose last bit can differ), the same bits wherever the sums of
    :func:`accumulate_ray_sums` and :func:`add_ray_sums` are added to."""
    c, s = np.empty(phases.shape[0]), np.empty(phases.shape[0])
    for j in range(phases.shape[0]):
        c[j], s[j] = math.cos(phases[j]), math.sin(phases[j])
    return c, s


@numba.njit(cache=True, error_model="numpy")
def accumulate_ray_sums(A: FloatArray, c: FloatArray, rays: FloatArray, positions: FloatArray,
                        cos_ph: FloatArray, sin_ph: FloatArray) -> None:
    """The loops of :func:`add_ray_sums` (``cos φ``, ``sin φ`` of the frames' phases given),
    compiled. Every entry of A and c is a sum over the samples of a phase monomial ``u_a u_b``
    (six distinct: c², cs, s², c, s, 1) times a term of the ray (six distinct of the symmetric
    ``P``, formed so bit for bit, ``P_il = δ_il - (r_i r_l) / rᵀr``, and three of ``P p``): a
    marker at a time, its 6 x 9 sums are a small array that each sample adds an outer product
    to (summing the 81 entries of A and 9 of c in place, a frame at a time, took 2.3x as long
    over a 64-marker window; numpy's version spent 40 µs of a 16-marker frame on allocating
    and broadcasting (9, n, k) temporaries). Only A's lower triangle (the entries ``[i, j]``,
    j <= i, that :func:`solve_orbits` reads) is read and written: :func:`mirror_lower` makes A
    whole (:func:`add_ray_sums` does). Shapes unchecked: for the traces' own arrays, every
    frame."""
    k, n = rays.shape[0], rays.shape[1]
    mono = np.empty((n, 6))
    for j in range(n):
        u0, u1 = cos_ph[j], sin_ph[j]
        mono[j, 0], mono[j, 1], mono[j, 2] = u0 * u0, u1 * u0, u1 * u1
        mono[j, 3], mono[j, 4], mono[j, 5] = u0, u1, 1.0
    acc = np.zeros((6, 9))  # [monomial, ray term]; the P p terms of c², cs, s² unused
    for m in range(k):
        for a in range(3):  # the sums so far, each from one of its places
            for b in range(a + 1):
                for i in range(3):
                    for col in range(i + 1):
                        acc[_SYM6[a, b], _SYM6[i, col]] = A[m, 3 * a + i, 3 * b + col]
            for i in range(3):
                acc[_SYM6[2, a], 6 + i] = c[m, a, i]
        for j in range(n):
            r0, r1, r2 = rays[m, j, 0], rays[m, j, 1], rays[m, j, 2]
            if r2 != r2:  # unseen (NaN)
                continue
            w = 1.0 / (r0 * r0 + r1 * r1 + r2 * r2)
            q00, q11, q22 = 1.0 - r0 * r0 * w, 1.0 - r1 * r1 * w, 1.0 - r2 * r2 * w
            q10, q20, q21 = -(r1 * r0) * w, -(r2 * r0) * w, -(r2 * r1) * w
            p0, p1, p2 = positions[j, 0], positions[j, 1], positions[j, 2]
            t6 = q00 * p0 + q10 * p1 + q20 * p2
            t7 = q10 * p0 + q11 * p1 + q21 * p2
            t8 = q20 * p0 + q21 * p1 + q22 * p2
            for a in range(6):
                u, row = mono[j, a], acc[a]
                row[0] += u * q00
                row[1] += u * q10
                row[2] += u * q11
                row[3] += u * q20
                row[4] += u * q21
                row[5] += u * q22
                row[6] += u * t6
                row[7] += u * t7
                row[8] += u * t8
        for a in range(3):
            for b in range(a + 1):
                for i in range(3):
                    for col in range(i + 1 if a == b else 3):
                        A[m, 3 * a + i, 3 * b + col] = acc[_SYM6[a, b], _SYM6[i, col]]
            for i in range(3):
                c[m, a, i] = acc[_SYM6[2, a], 6 + i]


@numba.njit(cache=True, error_model="numpy")
def mirror_lower(A: FloatArray) -> None:
    """Copy the lower triangle of each of the (k, 9, 9) matrices ``A`` to its upper one."""
    for m in range(A.shape[0]):
        for i in range(9):
            for col in range(i):
                A[m, col, i] = A[m, i, col]


def orbits_from_rays(A: FloatArray, c: FloatArray, prior: FloatArray, prior_weight: float
                     ) -> FloatArray:
    """World orbits M (k, 3, 3) [m] that best explain the rays of :func:`ray_sums` ``(A, c)``,
    held towards ``prior`` (k, 3, 3).

    Minimises ``Σ_j |P_j (M u_j - p_j)|² + μ |M - prior|²`` per marker, ``μ = prior_weight ·
    tr(A) / 9`` (each seen sample adds ``|u|²·tr P = 4`` to the trace of its normal matrix A).
    The rays fix M up to what a camera that barely moved cannot see, the depth: scaling an
    orbit about the camera leaves its image unchanged. The prior fixes that direction, and
    weighs little against the rays elsewhere. A marker without rays gets its prior. Each
    ``(A + μI) m = c + μ prior`` is solved by Cholesky (positive definite: A is a sum of
    positive semi-definite terms and μ > 0); a marker whose factorisation breaks down (not
    finite) gets its prior.
    """
    prior = np.asarray(prior, dtype=float)
    k = prior.shape[0]
    check_shape(prior, (k, 3, 3), "prior")
    check_shape(A, (k, 9, 9), "A")
    check_shape(c, (k, 3, 3), "c")
    out = np.empty_like(prior)
    solve_orbits(A, c, prior, float(prior_weight), out)
    return out


@numba.njit(cache=True, error_model="numpy")
def solve_orbits(A: FloatArray, c: FloatArray, prior: FloatArray, prior_weight: float,
                 out: FloatArray) -> None:
    """The per-marker 9x9 Cholesky solves of :func:`orbits_from_rays` into ``out`` (k, 3, 3),
    compiled. Shapes unchecked: for the traces' own arrays, every frame. The markers are the
    innermost loop (each marker's operations in the order of a solve of its own, the same
    bits), which the compiler vectorises: a third of the time of one solve after another with
    64 markers. The factor is packed (row i of its lower triangle from ``i(i+1)/2``, 45 rows
    of k) and each entry reduced in place, rows taken as views: 0.7-0.8x the time of a full
    9x9 copy reduced through a separate running sum, the same bits."""
    k = A.shape[0]
    mu = np.zeros(k)
    for m in range(k):
        for d in range(9):
            mu[m] += A[m, d, d]
    for m in range(k):
        mu[m] = prior_weight / 9.0 * mu[m] + 1e-12
    x = np.empty((9, k))  # the right-hand side, then the solution, marker last
    for a in range(3):
        for i in range(3):
            for m in range(k):
                x[3 * a + i, m] = c[m, a, i] + mu[m] * prior[m, i, a]
    L = np.empty((45, k))  # L Lᵀ = A + μI, packed lower triangle, marker last
    for i in range(9):
        for j in range(i + 1):
            for m in range(k):
                L[i * (i + 1) // 2 + j, m] = A[m, i, j]
    ok = np.ones(k, dtype=np.bool_)  # every pivot so far > 0
    for i in range(9):
        ri = i * (i + 1) // 2
        for j in range(i + 1):
            rj = j * (j + 1) // 2
            Lij = L[ri + j]
            if i == j:
                for m in range(k):
                    Lij[m] += mu[m]
            for q in range(j):
                Liq, Ljq = L[ri + q], L[rj + q]
                for m in range(k):
                    Lij[m] -= Liq[m] * Ljq[m]
            if i == j:
                for m in range(k):
                    v = Lij[m]
                    ok[m] = ok[m] and v > 0.0
                    Lij[m] = math.sqrt(v) if ok[m] else 1.0
            else:
                Ljj = L[rj + j]
                for m in range(k):
                    Lij[m] = Lij[m] / Ljj[m]
    for i in range(9):  # L y = b
        ri = i * (i + 1) // 2
        xi = x[i]
        for q in range(i):
            Liq, xq = L[ri + q], x[q]
            for m in range(k):
                xi[m] -= Liq[m] * xq[m]
        Lii = L[ri + i]
        for m in range(k):
            xi[m] = xi[m] / Lii[m]
    for i in range(8, -1, -1):  # Lᵀ m = y
        xi = x[i]
        for q in range(i + 1, 9):
            Lqi, xq = L[q * (q + 1) // 2 + i], x[q]
            for m in range(k):
                xi[m] -= Lqi[m] * xq[m]
        Lii = L[i * (i + 1) // 2 + i]
        for m in range(k):
            xi[m] = xi[m] / Lii[m]
    for m in range(k):
        for d in range(9):
            ok[m] = ok[m] and math.isfinite(x[d, m])
        for a in range(3):
            for i in range(3):
                out[m, i, a] = x[3 * a + i, m] if ok[m] else prior[m, i, a]
