"""Common base of the laws that servo on fitted marker trajectories (paper, on_ellipse, phase).

Each frame the law records the observation in its :class:`~armservo.traces.TraceEstimator`,
fits the (ego-motion compensated) traces and, when they can be trusted, builds its task from the
fit. A still target degrades to classic IBVS on the points themselves (DESIGN §3), taken as their
window means, which average the frame noise out; untrustworthy traces (too short an arc, too few
markers, aliasing) give no task, so the servo brings the arm to rest, which keeps every stored
sample valid until the markers come back.
"""

from __future__ import annotations

from abc import abstractmethod
from typing import Any

import numpy as np

from armservo.laws.base import ErrorLaw, LawInput, LawOutput, LawStatus, inactive
from armservo.laws.classic import classic_task
from armservo.traces import TraceEstimate, TraceEstimator, TraceStatus

_HOLD = {
    TraceStatus.WAITING: LawStatus.WAITING_FOR_TRACES,
    TraceStatus.TOO_FEW: LawStatus.TOO_FEW_MARKERS,
    TraceStatus.ALIASED: LawStatus.ALIASED,
}


class TrajectoryLaw(ErrorLaw):
    """Base of trace-based laws.

    Args:
        trace_options: passed to :class:`~armservo.traces.TraceEstimator` (``model``,
            ``compensate``, ``omega_min``, ``window_revolutions``, ``min_coverage``,
            ``min_markers``, ``still_tol``, ...).
    """

    def __init__(self, **trace_options: Any) -> None:
        self.trace_options = dict(trace_options)
        self.traces: TraceEstimator | None = None

    def setup(self, k: int, fps: float) -> None:
        self.traces = TraceEstimator(k, fps, **self.trace_options)

    def _estimator(self) -> TraceEstimator:
        if self.traces is None:
            raise RuntimeError(f"law {self.name!r} used before setup(k, fps)")
        return self.traces

    def reset(self) -> None:
        if self.traces is not None:
            self.traces.reset()

    def clear_samples(self) -> None:
        if self.traces is not None:
            self.traces.clear_samples()

    def observe(self, inp: LawInput) -> None:
        self._estimator().push(inp.t, inp.xy, inp.camera_pose)

    def compute(self, inp: LawInput) -> LawOutput:
        tr = self._estimator()
        est = tr.push_and_estimate(inp.t, inp.xy, inp.camera_pose, inp.depth)
        k = inp.xy.shape[0]
        info: dict[str, Any] = {"omega": est.omega, "trace_status": est.status.value,
                                "n_frames": est.n_frames, "window_s": est.span_s,
                                "fit": est.fit, "valid": est.valid, "refitted": est.refitted,
                                "folded": est.folded,
                                # the depth the traces are compensated with [m]
                                "depth": tr.depth_scale * inp.depth}
        if est.status is TraceStatus.STILL:
            return self._still(inp, est, info)
        if est.status is not TraceStatus.OK or est.fit is None:
            return inactive(_HOLD.get(est.status, LawStatus.WAITING_FOR_TRACES), k, **info)
        return self._task(inp, est, info)

    def _still(self, inp: LawInput, est: TraceEstimate, info: dict[str, Any]) -> LawOutput:
        """Classic IBVS on the traces' mean points, else the current observations.

        The mean of a still marker's window (its samples compensated into the current camera)
        is the point with the frame noise averaged out: servoing on single noisy frames kept
        the joints chattering at ~0.1 rad/s after convergence with 0.5 px noise (0.01 rad/s on
        the means). Markers without a trusted mean use the current observation.
        """
        k = inp.xy.shape[0]
        pts = inp.xy.copy()
        if est.fit is not None:
            mean = est.fit.predict(0.0)[:, 0, :]
            pts[est.valid] = mean[est.valid]
        use = np.all(np.isfinite(pts), axis=1)
        if int(use.sum()) < self._estimator().min_markers:
            return inactive(LawStatus.TOO_FEW_MARKERS, k, **info)
        e, L = classic_task(pts[use], inp.desired[use], inp.depth)
        return LawOutput(LawStatus.STILL_TARGET, e, L, pts, pts - inp.desired, info)

    @abstractmethod
    def _task(self, inp: LawInput, est: TraceEstimate, info: dict[str, Any]) -> LawOutput:
        """The law's error and interaction matrix from a trusted trace estimate."""
