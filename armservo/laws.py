"""Error laws: each turns the observations into a task error ``e`` and its interaction matrix ``L``
(``ė = L v_c``), in the manner of ViSP's ``vpServo`` (explicit choice of feature and matrix).

Laws share one interface (:class:`ErrorLaw`) and are picked by name with :func:`make_law`.
All quantities are in normalised image coordinates (DESIGN §1).
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from armservo.interaction import point_interaction

FloatArray = NDArray[np.float64]


class LawStatus(str, enum.Enum):
    """Whether a law could produce a task this tick, and if not, why."""

    OK = "ok"
    TOO_FEW_MARKERS = "too_few_markers"
    WAITING_FOR_TRACES = "waiting_for_traces"
    STILL_TARGET = "still_target"
    ALIASED = "aliased"
    DEGENERATE = "degenerate"


@dataclass(frozen=True)
class LawInput:
    """What a law may see: the controller's observations only (DESIGN §2).

    Attributes:
        t: timestamp [s].
        xy: (k, 2) current normalised marker positions, NaN rows for unseen markers.
        desired: (k, 2) desired normalised positions.
        depth: depth estimate Ẑ [m].
        camera_pose: world <- camera at capture time, from the arm's own kinematics.
        q: joint positions at capture time [rad].
    """

    t: float
    xy: FloatArray
    desired: FloatArray
    depth: float
    camera_pose: pin.SE3
    q: FloatArray


@dataclass(frozen=True)
class LawOutput:
    """A law's task for one tick.

    Attributes:
        status: :class:`LawStatus`; only ``OK`` and ``STILL_TARGET`` carry a task.
        error: (m,) task error [-].
        L: (m, 6) interaction matrix, ``ė = L v_c``.
        features: (k, 2) normalised points the error is measured at (current points for
            ``classic``, predicted points for trajectory laws), NaN where none.
        residual: (k, 2) normalised image residual of each marker to its desired point, the
            basis of the image error in pixels; NaN where unknown.
        info: law-specific diagnostics (fitted ω, phase, ellipses...).
    """

    status: LawStatus
    error: FloatArray
    L: FloatArray
    features: FloatArray
    residual: FloatArray
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def active(self) -> bool:
        """True if the law produced a task to servo on."""
        return self.status in (LawStatus.OK, LawStatus.STILL_TARGET) and self.error.size > 0


def inactive(status: LawStatus, k: int, **info: Any) -> LawOutput:
    """A LawOutput with no task (the servo brings the arm to rest)."""
    nan = np.full((k, 2), np.nan)
    return LawOutput(status, np.zeros(0), np.zeros((0, 6)), nan, nan, dict(info))


class ErrorLaw(ABC):
    """Interface of an error law."""

    name: ClassVar[str]

    @abstractmethod
    def compute(self, inp: LawInput) -> LawOutput:
        """Error and interaction matrix from the observations of one tick."""

    def reset(self) -> None:  # noqa: B027 - stateless laws need no reset
        """Forget any state (traces, warm starts)."""


class ClassicLaw(ErrorLaw):
    """Classic point IBVS: ``e = s(t) - s*`` over the visible markers.

    Args:
        min_markers: fewer visible markers than this -> no task (3 points fix 6 DoF).
        interaction: ``"current"`` (L at s(t), Ẑ), ``"desired"`` (L at s*, Ẑ) or ``"mean"``
            (the average of both, Malis' choice).
    """

    name = "classic"

    def __init__(self, min_markers: int = 3, interaction: str = "current") -> None:
        if interaction not in ("current", "desired", "mean"):
            raise ValueError(f"interaction must be 'current', 'desired' or 'mean', got {interaction!r}")
        if int(min_markers) < 1:
            raise ValueError("min_markers must be >= 1")
        self.min_markers = int(min_markers)
        self.interaction = interaction

    def compute(self, inp: LawInput) -> LawOutput:
        seen = np.all(np.isfinite(inp.xy), axis=1)
        k = inp.xy.shape[0]
        if int(seen.sum()) < self.min_markers:
            return inactive(LawStatus.TOO_FEW_MARKERS, k, visible=int(seen.sum()))
        s, s_star = inp.xy[seen], inp.desired[seen]
        if self.interaction == "current":
            L = point_interaction(s, inp.depth)
        elif self.interaction == "desired":
            L = point_interaction(s_star, inp.depth)
        else:
            L = 0.5 * (point_interaction(s, inp.depth) + point_interaction(s_star, inp.depth))
        residual = inp.xy - inp.desired
        return LawOutput(LawStatus.OK, (s - s_star).ravel(), L, inp.xy.copy(), residual,
                         {"visible": int(seen.sum())})


LAWS: dict[str, Callable[..., ErrorLaw]] = {"classic": ClassicLaw}


def make_law(name: str | ErrorLaw, **options: Any) -> ErrorLaw:
    """Law by name (or pass an :class:`ErrorLaw` through).

    Raises:
        ValueError: unknown name (the message lists the known ones).
    """
    if isinstance(name, ErrorLaw):
        return name
    if name not in LAWS:
        raise ValueError(f"unknown law {name!r}; known laws: {', '.join(sorted(LAWS))}")
    return LAWS[name](**options)
