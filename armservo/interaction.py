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
    L = np.zeros((k, 2, 6))
    L[:, 0, 0] = -inv_z
    L[:, 0, 2] = x * inv_z
    L[:, 0, 3] = x * y
    L[:, 0, 4] = -(1.0 + x * x)
    L[:, 0, 5] = y
    L[:, 1, 1] = -inv_z
    L[:, 1, 2] = y * inv_z
    L[:, 1, 3] = 1.0 + y * y
    L[:, 1, 4] = -x * y
    L[:, 1, 5] = -x
    return L.reshape(2 * k, 6)
