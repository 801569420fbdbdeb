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

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from armservo.fits import TrajectoryFit

FloatArray = NDArray[np.float64]

_EYE9 = np.eye(9)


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
    Rt = np.asarray(camera_pose.rotation).T
    H = _rotate(Rt, M)
    H[:, :, 2] -= Rt @ np.asarray(camera_pose.translation)
    norm = np.sqrt(np.einsum("kij,kij->k", H, H))
    H /= np.where(H[:, 2, 2] < 0.0, -norm, norm)[:, None, None]
    return H


def ray_sums(rays: FloatArray, positions: FloatArray, phases: FloatArray
             ) -> tuple[FloatArray, FloatArray]:
    """Sums of the normal equations of world orbits ``X(φ) = M u(φ)`` fitted to viewing rays.

    Sample j of a marker, seen along the world-frame ray ``r_j`` from the camera position
    ``p_j`` at phase φ_j, misses its orbit point by ``P_j (M u_j - p_j)`` [m], where
    ``P_j = I - r_j r_jᵀ / r_jᵀr_j`` keeps the part orthogonal to the ray: linear in M. The least
    squares over the samples has the normal equations ``Σ (u_j u_jᵀ ⊗ P_j) m = Σ u_j ⊗ P_j p_j``
    with ``m[(a, i)] = M[i, a]``; they add up over frames, so a window's sums are updated by
    adding each new frame's. Unseen samples (NaN rays) add nothing.

    Args:
        rays: (k, n, 3) world-frame rays ``R [x, y, 1]`` (any length) of k markers in n frames.
        positions: (n, 3) camera positions [m].
        phases: (n,) phases φ [rad].

    Returns:
        ``T`` (k, 9, 9) holding ``Σ u_a u_b P_il`` at ``[(a, b), (i, l)]`` (the layout the sum
        is made in; :func:`orbits_from_rays` reorders it) and ``c`` (k, 3, 3) holding
        ``Σ u_a (P p)_i`` at ``[a, i]``.
    """
    k, n, _ = rays.shape
    # coordinate-major (3, n, k) layouts: numpy's loops then run over n·k contiguous values,
    # not over 3-vectors (several times faster), and each sum over the frames is a product
    seen = rays[..., 2].T == rays[..., 2].T  # (n, k), not NaN
    r = np.where(seen, rays.transpose(2, 1, 0), 0.0)
    w = seen / np.where(seen, np.einsum("ink,ink->nk", r, r), 1.0)  # 1 / r·r, 0 unseen
    U = np.ones((3, n))
    np.cos(phases, out=U[0])
    np.sin(phases, out=U[1])
    uu = (U[:, None, :] * U[None, :, :]).reshape(9, n)
    # P = I - r rᵀ / r·r; the identity's part is the seen frames' u uᵀ on the (i, i) entries
    rr = (r[:, None] * (r * w)[None, :]).reshape(9, n, k)
    T = np.matmul(uu, rr)  # (9 (i, l), 9 (a, b), k)
    np.negative(T, out=T)
    T[::4] += uu @ seen.astype(float)  # rows 0, 4, 8: (i, l) = (0, 0), (1, 1), (2, 2)
    rp = np.einsum("ink,ni->nk", r, positions)
    Pp = seen * positions.T[:, :, None] - r * (rp * w)  # (3, n, k)
    return T.transpose(2, 1, 0), np.matmul(U, Pp).transpose(2, 1, 0)


def orbits_from_rays(T: FloatArray, c: FloatArray, prior: FloatArray, prior_weight: float
                     ) -> FloatArray:
    """World orbits M (k, 3, 3) [m] that best explain the rays of :func:`ray_sums` ``(T, c)``,
    held towards ``prior`` (k, 3, 3).

    Minimises ``Σ_j |P_j (M u_j - p_j)|² + μ |M - prior|²`` per marker, ``μ = prior_weight ·
    tr(A) / 9`` (A the normal matrix; each seen sample adds ``|u|²·tr P = 4`` to its trace).
    The rays fix M up to what a camera that barely moved cannot see, the depth: scaling an
    orbit about the camera leaves its image unchanged. The prior fixes that direction, and
    weighs little against the rays elsewhere. A marker without rays gets its prior.
    """
    k = T.shape[0]
    A = T.reshape(k, 3, 3, 3, 3).transpose(0, 1, 3, 2, 4).reshape(k, 9, 9)
    mu = prior_weight / 9.0 * np.trace(A, axis1=1, axis2=2) + 1e-12
    rhs = c.reshape(k, 9) + mu[:, None] * prior.transpose(0, 2, 1).reshape(k, 9)
    m = np.linalg.solve(A + mu[:, None, None] * _EYE9, rhs[..., None])[..., 0]
    return np.ascontiguousarray(m.reshape(k, 3, 3).transpose(0, 2, 1))
