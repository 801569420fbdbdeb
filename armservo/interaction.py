"""Interaction matrices (image Jacobians) of image features w.r.t. the camera twist.

Convention (DESIGN §1): camera twist ``v_c = (v, w)`` (linear first) in the camera frame, so that
``ṡ = L v_c``. For a static 3D point at depth Z imaged at normalised ``(x, y)``
(Chaumette & Hutchinson 2006, paper eq. 14)::

    L_x = [-1/Z,    0, x/Z,   x*y, -(1+x²),  y]
    L_y = [   0, -1/Z, y/Z, 1+y²,    -x*y,  -x]
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray


def point_interaction(xy: ArrayLike, depth: ArrayLike) -> NDArray[np.float64]:
    """Stacked point interaction matrix.

    Args:
        xy: (k, 2) normalised image coordinates [-].
        depth: scalar or (k,) depth estimate(s) Z [m], > 0.

    Returns:
        (2k, 6) matrix, rows ordered ``x_1, y_1, x_2, y_2, ...``; ``ṡ = L v_c`` with
        ``v_c`` in [m/s, rad/s] and ``ṡ`` in [1/s].

    Raises:
        ValueError: xy not (k, 2), depth not a scalar or (k,), or not finite and > 0.
    """
    p = np.asarray(xy, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"xy must have shape (k, 2), got {p.shape}")
    z = np.asarray(depth, dtype=np.float64)
    if z.ndim == 0:
        if not 0.0 < float(z) < math.inf:  # (NaN fails)
            raise ValueError(f"depth must be finite and > 0 [m], got {float(z)!r}")
        inv_z = np.full(p.shape[0], 1.0 / float(z))
    else:
        if z.shape != p.shape[:1]:
            raise ValueError(f"depth must be a scalar or of shape ({p.shape[0]},), got {z.shape}")
        if not (np.all(z > 0.0) and np.all(np.isfinite(z))):
            raise ValueError("depth must be finite and > 0 [m]")
        inv_z = 1.0 / z
    L = np.empty((2 * p.shape[0], 6))
    point_rows(p, inv_z, L)
    return L


@numba.njit(cache=True, error_model="numpy")
def point_rows(xy: NDArray[np.float64], inv_z: NDArray[np.float64], L: NDArray[np.float64]) -> None:
    """The rows of :func:`point_interaction` written into ``L`` (2k, 6), given ``1/Z`` (k,);
    compiled (at these sizes numpy's per-call cost was the whole cost)."""
    for m in range(xy.shape[0]):
        x, y, iz = xy[m, 0], xy[m, 1], inv_z[m]
        r = 2 * m
        L[r, 0], L[r, 1], L[r, 2] = -iz, 0.0, x * iz
        L[r, 3], L[r, 4], L[r, 5] = x * y, -(1.0 + x * x), y
        L[r + 1, 0], L[r + 1, 1], L[r + 1, 2] = 0.0, -iz, y * iz
        L[r + 1, 3], L[r + 1, 4], L[r + 1, 5] = 1.0 + y * y, -x * y, -x
