"""Interaction matrices (image Jacobians) of image features w.r.t. the camera twist.

Convention (DESIGN §1): camera twist ``v_c = (v, w)`` (linear first) in the camera frame, so that
``ṡ = L v_c``. For a static 3D point at depth Z imaged at normalised ``(x, y)``
(Chaumette & Hutchinson 2006, paper eq. 14)::

    L_x = [-1/Z,    0, x/Z,   x*y, -(1+x²),  y]
    L_y = [   0, -1/Z, y/Z, 1+y²,    -x*y,  -x]
"""

from __future__ import annotations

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
    """
    p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    x, y = p[:, 0], p[:, 1]
    inv_z = 1.0 / np.broadcast_to(np.asarray(depth, dtype=np.float64), x.shape)
    k = p.shape[0]
    xy_ = x * y
    L = np.empty((k, 2, 6))
    Lx, Ly = L[:, 0], L[:, 1]
    Lx[:, 0] = Ly[:, 1] = -inv_z
    Lx[:, 1] = Ly[:, 0] = 0.0
    Lx[:, 2] = x * inv_z
    Ly[:, 2] = y * inv_z
    Lx[:, 3] = xy_
    Ly[:, 3] = 1.0 + y * y
    Lx[:, 4] = -(1.0 + x * x)
    Ly[:, 4] = -xy_
    Lx[:, 5] = y
    Ly[:, 5] = -x
    return L.reshape(2 * k, 6)
