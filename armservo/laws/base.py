"""The error-law interface: observations in, task error ``e`` and interaction matrix ``L`` out
(``ė = L v_c``), in normalised image coordinates (DESIGN §1)."""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from dataclasses import field
from typing import Any, ClassVar

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from armservo._frozen import frozen

FloatArray = NDArray[np.float64]


class LawStatus(str, enum.Enum):
    """Whether a law could produce a task this tick, and if not, why."""

    OK = "ok"
    #: The law computed no task this frame: a bad timestamp or joints, or stop-and-go observing
    #: at rest (``ServoStatus.OBSERVING``) before its traces are due.
    NOT_RUN = "not_run"
    TOO_FEW_MARKERS = "too_few_markers"
    WAITING_FOR_TRACES = "waiting_for_traces"
    STILL_TARGET = "still_target"
    ALIASED = "aliased"
    DEGENERATE = "degenerate"


@frozen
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


@frozen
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
    """Interface of an error law.

    The servo calls :meth:`setup` once, then per frame either :meth:`compute` (record the frame
    and produce a task) or, while holding still to collect samples (stop-and-go), :meth:`observe`.
    """

    name: ClassVar[str]

    def setup(self, k: int, fps: float) -> None:  # noqa: B027 - optional hook
        """Called once by the servo with the number of markers and the frame rate [Hz]."""

    def observe(self, inp: LawInput) -> None:  # noqa: B027 - stateless laws keep nothing
        """Record a frame without producing a task."""

    @abstractmethod
    def compute(self, inp: LawInput) -> LawOutput:
        """Record the frame, then error and interaction matrix from the observations."""

    def reset(self) -> None:  # noqa: B027 - stateless laws need no reset
        """Forget any state (traces, warm starts)."""

    def clear_samples(self) -> None:  # noqa: B027 - stateless laws keep no samples
        """Forget stored samples but keep warm starts (stop-and-go, after the arm moved)."""
