"""Joint limits turned into velocity bounds for one control tick (DESIGN §5).

For a tick of length ``dt`` the joint velocity ``q̇`` must satisfy, per joint:

- velocity: ``-v_max <= q̇ <= v_max``;
- position: ``γ (q_min + m - q)/dt <= q̇ <= γ (q_max - m - q)/dt`` (margin m, gain γ <= 1), and
  no faster toward a limit than a stop within the remaining distance d allows at the
  acceleration limit a, for a zero-order-hold command:
  ``q̇ <= a·dt·(-1/2 + sqrt(1/4 + 2d'/(a·dt²)))`` with ``d' = d - a·dt²/8`` (the discrete
  braking bound of a zero-order-hold staircase: holding it on one tick leaves ``q̇ - a·dt``
  admissible on the next; the a·dt²/8 covers speeds between whole multiples of a·dt);
- acceleration: ``q̇_prev - a·dt <= q̇ <= q̇_prev + a·dt``.

The bounds are built so that ``lb <= ub`` always. A joint outside its position limits gets an
upper (or lower) bound that only lets it move back. When the acceleration interval does not
meet the position/velocity interval (the arm comes in too fast), the command is the hardest
deceleration the acceleration limit allows: acceleration limits are never exceeded.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from armservo._frozen import frozen
from armservo._validate import as_vector, nonnegative, positive

FloatArray = NDArray[np.float64]


@frozen
class VelocityBounds:
    """Per-joint bounds for the next command [rad/s]; ``lb <= ub`` elementwise."""

    lb: FloatArray
    ub: FloatArray

    def clip(self, qdot: ArrayLike) -> FloatArray:
        """Project a velocity onto the bounds."""
        # min(max(.)) is np.clip's definition, without its per-call dispatch overhead
        return np.minimum(np.maximum(np.asarray(qdot, dtype=float), self.lb), self.ub)

    def rest_command(self) -> FloatArray:
        """The admissible velocity closest to zero: the arm decelerates to rest."""
        return self.clip(np.zeros_like(self.lb))


class JointLimits:
    """Position, velocity and acceleration limits of an arm, as a velocity-bound generator.

    Args:
        q_min, q_max: position limits (n,) [rad].
        v_max: velocity limits (n,) [rad/s].
        a_max: acceleration limits (n,) [rad/s²].
        position_margin: distance kept from the position limits [rad], finite and >= 0
            (capped at a quarter of each joint's range).
        position_gain: γ in (0, 1]: fraction of the remaining distance one tick may cover.
        velocity_scale: fraction of ``v_max`` the servo may use, in (0, 1].

    Raises:
        ValueError / TypeError: limits of different shapes, not finite (``q_min``, ``q_max``)
            or not > 0 (``v_max``, ``a_max``), or a parameter out of its range; the message
            names it.
    """

    def __init__(
        self,
        q_min: ArrayLike,
        q_max: ArrayLike,
        v_max: ArrayLike,
        a_max: ArrayLike,
        *,
        position_margin: float = 0.02,
        position_gain: float = 0.5,
        velocity_scale: float = 1.0,
    ) -> None:
        scale = positive(velocity_scale, "velocity_scale")
        gain = positive(position_gain, "position_gain")
        if scale > 1:
            raise ValueError(f"velocity_scale must be in (0, 1], got {velocity_scale!r}")
        if gain > 1:
            raise ValueError(f"position_gain must be in (0, 1], got {position_gain!r}")
        margin = nonnegative(position_margin, "position_margin")
        self.q_min = np.asarray(q_min, dtype=float)
        if self.q_min.ndim != 1 or self.q_min.size == 0:
            raise ValueError(f"q_min must be a vector (n,) of joint limits, got shape "
                             f"{self.q_min.shape}")
        self.q_max = np.asarray(q_max, dtype=float)
        self.v_max = np.asarray(v_max, dtype=float) * scale
        self.a_max = np.asarray(a_max, dtype=float)
        n = self.q_min.shape
        if not (self.q_max.shape == self.v_max.shape == self.a_max.shape == n):
            raise ValueError("q_min, q_max, v_max and a_max must have the same shape")
        if not (np.all(np.isfinite(self.q_min)) and np.all(np.isfinite(self.q_max))):
            raise ValueError("q_min and q_max must be finite")
        if np.any(self.q_max < self.q_min):
            raise ValueError("q_max must be >= q_min")
        if not (np.all(self.v_max > 0) and np.all(self.a_max > 0)):
            raise ValueError("velocity and acceleration limits must be > 0")
        # A margin larger than half the range would invert the interval: cap it.
        self.margin = np.minimum(margin, 0.25 * (self.q_max - self.q_min))
        self.gain = gain
        self._hi = self.q_max - self.margin  # the limits the margin leaves [rad]
        self._lo = self.q_min + self.margin

    def bounds(self, q: ArrayLike, qdot_prev: ArrayLike, dt: float) -> VelocityBounds:
        """Velocity bounds for the next tick.

        Args:
            q: joint positions (n,) [rad].
            qdot_prev: the command applied over the last tick (n,) [rad/s].
            dt: tick length [s].

        Raises:
            ValueError / TypeError: q or qdot_prev not finite (n,) vectors, dt not finite > 0.
        """
        n = self.q_min.shape[0]
        return self._bounds(as_vector(q, n, "q"), as_vector(qdot_prev, n, "qdot_prev"),
                            positive(dt, "dt"))

    def _bounds(self, q: FloatArray, qdot_prev: FloatArray, dt: float) -> VelocityBounds:
        """:meth:`bounds` of float arrays of the joints' shape (checked by the caller: the
        servo, every frame)."""
        n = self.q_min.shape[0]
        lb, ub = np.empty(n), np.empty(n)
        _bounds(q, qdot_prev, self._lo, self._hi, self.v_max, self.a_max, self.gain, dt, lb, ub)
        return VelocityBounds(lb, ub)


@numba.njit(cache=True, error_model="numpy")
def within_bounds(x: FloatArray, lb: FloatArray, ub: FloatArray) -> bool:
    """``(x >= lb).all() and (x <= ub).all()`` for float (n,) arrays (False for NaN or another
    shape), compiled: numpy's two comparisons and reductions cost several µs a tick."""
    if x.shape != lb.shape or x.shape != ub.shape:
        return False
    for j in range(x.shape[0]):  # noqa: SIM110 - numba compiles no generator into all()
        if not (lb[j] <= x[j] <= ub[j]):  # (NaN fails)
            return False
    return True


@numba.njit(cache=True, error_model="numpy")
def is_box(lb: FloatArray, ub: FloatArray) -> bool:
    """Whether float (n,) arrays ``lb, ub`` are finite with ``lb <= ub`` (a box a command can
    lie in), compiled."""
    for j in range(lb.shape[0]):  # noqa: SIM110 - numba compiles no generator into all()
        if not (-math.inf < lb[j] <= ub[j] < math.inf):  # (NaN fails)
            return False
    return True


@numba.njit(cache=True, error_model="numpy")
def _bounds(q: FloatArray, qd: FloatArray, lo: FloatArray, hi: FloatArray, v: FloatArray,
            a: FloatArray, gain: float, dt: float, lb: FloatArray, ub: FloatArray) -> None:
    """The per-joint arithmetic of :meth:`JointLimits.bounds` (see the module docstring),
    compiled: a dozen numpy calls on 6-7 joints cost 13 µs a tick."""
    for j in range(q.shape[0]):
        adt = a[j] * dt
        # distance to the upper limit (side 0), then to the lower one (side 1)
        lim_hi = lim_lo = 0.0
        for side in range(2):
            d = hi[j] - q[j] if side == 0 else q[j] - lo[j]
            lim = gain * d / dt
            if d > 0:
                # Largest speed toward a limit d away that still stops in time: v²/2a + v·dt/2
                # is the stopping distance for v a whole multiple of a·dt; in between the
                # staircase needs up to a·dt²/8 more, kept in reserve.
                brake = adt * (math.sqrt(0.25 + 2.0 * max(d - 0.125 * adt * dt, 0.0) / (adt * dt))
                               - 0.5)
                lim = min(lim, brake)
            if side == 0:
                lim_hi = lim
            else:
                lim_lo = lim
        u = min(max(lim_hi, -v[j]), v[j])
        low = min(max(-lim_lo, -v[j]), v[j])
        if low > u:
            low = u = 0.5 * (low + u)
        la, ua = qd[j] - adt, qd[j] + adt
        if la > u:  # coming in too fast: decelerate as hard as allowed toward the safe set
            lb[j] = ub[j] = la
        elif ua < low:
            lb[j] = ub[j] = ua
        else:
            lb[j], ub[j] = max(low, la), min(u, ua)
