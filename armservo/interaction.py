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
    k = p.shape[0]
    z = np.asarray(depth, dtype=np.float64)
    inv_z = 1.0 / (np.broadcast_to(z, x.shape) if z.ndim else np.full(k, z))
    xy_ = x * y
    # The 12 entries of each marker's two rows as contiguous rows of C, transposed at the end:
    # at this size numpy's per-call cost is the whole cost, and strided writes into (k, 2, 6)
    # cost more per call than contiguous ones.
    C = np.empty((12, k))
    np.negative(inv_z, out=C[0])
    C[1] = 0.0
    np.multiply(x, inv_z, out=C[2])
    C[3] = xy_
    C[4] = -(1.0 + x * x)
    C[5] = y
    C[6] = 0.0
    C[7] = C[0]
    np.multiply(y, inv_z, out=C[8])
    C[9] = 1.0 + y * y
    np.negative(xy_, out=C[10])
    np.negative(x, out=C[11])
    return C.T.reshape(2 * k, 6)
