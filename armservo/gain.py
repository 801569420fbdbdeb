"""Task gain λ adapted to the size of the error, as ViSP's ``vpAdaptiveGain``.

A constant λ asks for a camera twist proportional to the error: from far, with the depth
estimate wrong, that is a fast motion the linearised task does not describe. Measured: the
classic law on a still target, from the UR5's far start (25 cm and 27° from the goal, the
target at 0.6-0.76 m against the assumed 0.4 m, next to a wrist singularity), reached 1 m/s at
λ = 1.5/s and lost the markers within 1.4 s (with ``VisualServo(max_camera_speed=None)``; the
servo's default limit of 0.3 m/s saves that start with the constant gain too). A gain that is
high near the goal and low far from it keeps the final convergence rate and starts gently, at
the price of a slower approach from the starts the constant gain survives (measured on the
classic law from other far starts: 5-7 s instead of 3 s to 1 px):

    λ(x) = λ∞ + (λ₀ - λ∞) · exp(-λ'₀ x / (λ₀ - λ∞)),    x = ‖e‖∞

so that ``λ(0) = λ₀``, ``λ → λ∞`` for large errors and ``-dλ/dx(0) = λ'₀``. The error ``e`` is in
normalised image units (0.1 is 60 px at f = 600 px).

Not for the tumbling target as it stands: with the phase law and the defaults, 47 instead of 52
of 60 closed-loop runs (Panda and UR5, axes x, y, oblique, 0.1-2 rad/s, two seeds) converged.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike


@dataclass(frozen=True)
class AdaptiveGain:
    """λ as a function of the task error (see the module docstring).

    Attributes:
        at_zero: λ₀, the gain at zero error [1/s].
        at_infinity: λ∞, the gain for large errors [1/s], ``0 < λ∞ <= λ₀``.
        slope_at_zero: λ'₀, how fast the gain falls from λ₀ [1/s per normalised unit], > 0.

    Raises:
        ValueError: a non-finite or out-of-range parameter (the message names it).
    """

    at_zero: float = 1.5
    at_infinity: float = 0.3
    slope_at_zero: float = 27.0

    def __post_init__(self) -> None:
        for name in ("at_zero", "at_infinity", "slope_at_zero"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) \
                    or not (math.isfinite(float(value)) and float(value) > 0):
                raise ValueError(f"AdaptiveGain.{name} must be finite and > 0, got {value!r}")
        if self.at_infinity > self.at_zero:
            raise ValueError(f"AdaptiveGain.at_infinity ({self.at_infinity}) must not exceed "
                             f"at_zero ({self.at_zero})")

    def __call__(self, error: ArrayLike) -> float:
        """λ [1/s] for the task error ``e`` (m,) [-], from its finite components (λ₀ if none)."""
        e = np.abs(np.asarray(error, dtype=float))
        e = e[np.isfinite(e)]
        x = float(e.max()) if e.size else 0.0
        span = self.at_zero - self.at_infinity
        if span == 0.0:
            return self.at_zero
        return self.at_infinity + span * math.exp(-self.slope_at_zero * x / span)
