"""The visual servo loop: per camera frame, observations -> error law -> QP -> joint velocity.

``VisualServo.step(t, q, pixels)`` sees only what a real eye-in-hand system has (DESIGN §2): a
timestamp, the joint positions and the pixel positions of the markers (NaN rows when unseen).
It composes the law's interaction matrix with the camera Jacobian, ``J = L J_c(q)``, and solves

    min ½‖J q̇ + λe‖² + ½μ‖q̇‖² + ½ε‖N(q̇ - q̇_posture)‖²   s.t.  lb <= q̇ <= ub

(DESIGN §5), where the bounds come from :mod:`armservo.limits` and the posture term, weighted
through the task's null space ``N`` (``½ε‖N(q̇ - q̇_posture)‖²``), pulls the redundant motion
toward the home posture without slowing or biasing the task. A tick whose camera twist would
exceed ``max_camera_speed`` (or ``max_camera_rate``) is solved with λ scaled down to meet it.
Whenever it cannot act (too few markers, untrustworthy traces, a failed QP, bad data) it returns
the admissible command closest to zero: the arm decelerates to rest within its limits.
"""

from __future__ import annotations

import enum
import math
from dataclasses import field
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from armservo._frozen import frozen
from armservo._linalg import DPOSV, numpy_sum, posv
from armservo._validate import all_finite, as_points, as_vector, count, nonnegative, positive
from armservo.arm import Arm
from armservo.camera import Camera
from armservo.gain import AdaptiveGain
from armservo.laws import (
    LAWS,
    ErrorLaw,
    LawInput,
    LawOutput,
    LawStatus,
    keeps_traces,
    law_option_names,
    make_law,
)
from armservo.laws.trajectory import TrajectoryLaw
from armservo.limits import JointLimits, VelocityBounds
from armservo.qp import QPSolver, QPStatus, check_cost_shapes, interaction_cost_into

FloatArray = NDArray[np.float64]

#: Stop-and-go: the shortest observation at rest per cycle [s] (``observe_frames``' default).
OBSERVE_S = 4.0


class ServoStatus(str, enum.Enum):
    """What the servo did this tick."""

    #: Servoing on the law's task.
    OK = "ok"
    #: Target seen as still: servoing as classic IBVS on the points themselves.
    STILL_TARGET = "still_target"
    #: The law had no task (see ``law_status``): decelerating to rest.
    HOLD = "hold"
    #: Stop-and-go: holding still while collecting a window of samples.
    OBSERVING = "observing"
    #: The QP failed: decelerating to rest.
    QP_FAILED = "qp_failed"
    #: Timestamp not finite or not after the previous one: frame ignored, decelerating.
    BAD_TIMESTAMP = "bad_timestamp"
    #: Joint positions not finite: frame ignored, decelerating from the last good posture.
    BAD_JOINTS = "bad_joints"


@frozen
class ServoOutput:
    """Result of one :meth:`VisualServo.step`.

    Attributes:
        t: timestamp of the frame [s].
        qdot: joint velocity to hold until the next frame (nv,) [rad/s]; always finite and
            within the position, velocity and acceleration bounds.
        status: :class:`ServoStatus`.
        law_status: the law's own :class:`~armservo.laws.LawStatus`.
        error: task error (m,) [-] (normalised units), empty when the law had no task.
        image_error_px: RMS over markers of the image residual to the desired points [px]
            (NaN when unknown).
        n_visible: markers seen in this frame.
        camera_twist: commanded camera twist ``J_c q̇`` (6,) [m/s, rad/s] in the camera frame.
        features_px: (k, 2) the points the law servoes on [px] (NaN where none).
        qp_detail: the QP backend's status text ("" when no QP was solved).
        info: law diagnostics.
        speed_scale: the fraction of the gain λ (and of the posture pull) used this tick, in
            (0, 1]: below 1 when the camera speed limits bound (``VisualServo(
            max_camera_speed=...)``).
    """

    t: float
    qdot: FloatArray
    status: ServoStatus
    law_status: LawStatus
    error: FloatArray
    image_error_px: float
    n_visible: int
    camera_twist: FloatArray
    features_px: FloatArray
    qp_detail: str = ""
    info: dict[str, Any] = field(default_factory=dict)
    speed_scale: float = 1.0


#: The frame periods [s] the servo takes: a camera of 1 kHz to 1 Hz (the traces keep a buffer
#: of frames: at 1 ns a frame it would not fit in memory).
DT_RANGE = (1e-3, 1.0)


class VisualServo:
    """Image-based visual servo of an eye-in-hand arm.

    Args:
        arm: the arm (kinematics and limits).
        camera: intrinsics of the eye-in-hand camera.
        desired_pixels: (k, 2) desired marker positions [px], finite.
        depth: depth estimate Ẑ [m] used in the interaction matrices (the standoff of the
            desired view); the controller never reads true depth.
        law: error law name (see :data:`armservo.laws.LAWS`: ``classic``, ``paper``,
            ``on_ellipse``, ``phase``) or an :class:`ErrorLaw`.
        dt: camera frame period [s], in :data:`DT_RANGE`; the command is held for dt.
        mode: ``"continuous"`` (fit every frame on the ego-motion compensated window) or
            ``"stop_and_go"`` (the paper's Algorithm 1: come to rest, observe at least
            ``observe_frames`` frames until the traces can be trusted, fit, move on that fit
            for ``move_frames`` frames, repeat).
        observe_frames: stop-and-go: the fewest frames observed at rest per cycle (default
            :data:`OBSERVE_S` worth for the laws that keep traces, 120 at 30 fps; 1 s for the
            classic law, which fits nothing). Each cycle observes at least that, and
            until the traces are trusted (0.75 rev at the rate found). At 2 rad/s 0.75 rev is
            2.4 s, over which a face's markers seen a fifth of each turn gave ~16 samples each:
            with 1-2 px of noise, fits of those short arcs moved the arm by 5-35 mm per cycle,
            even from the goal. With 4 s (1.3 rev there; slower rates need 0.75 rev longer than
            that and are unchanged) 85 instead of 56 of 96 phase/stop-and-go runs at 2 rad/s
            converged (``armservo sweep --robots panda,ur5 --axes x,y,z,oblique --rates 2
            --noise 0,1,2 --offsets near,far --seeds 2 --laws phase --modes stop_and_go``; 31
            gained, 2 lost), final pose error median 1.4 instead of 2.4 mm; 30 frames (1 s) was
            the default before.
        move_frames: stop-and-go: frames moved on each fit's task, which is held fixed while
            moving (the paper's "move the camera with t_c"). Default ``round(1/(λ dt))``:
            holding the ``q̇`` that asks ``ė = -λe`` for 1/λ seconds cancels the error to first
            order, where a longer move overshoots by ``λT - 1`` (30 frames at λ = 1.5 halved
            the error per cycle, changing its sign) and a shorter one undershoots.
        solver: ``"osqp"`` or any installed qpsolvers backend name.
        gain: λ [1/s], the exponential decay rate asked of the error; or an
            :class:`~armservo.gain.AdaptiveGain`, λ as a function of ‖e‖∞ (high near the goal,
            low far from it).
        damping: μ, Levenberg-Marquardt damping of the QP [-].
        posture_weight: ε, weight of the pull to the home posture, which acts in the task's
            null space only [-].
        posture_gain: rate of that pull [1/s].
        position_margin: kept from the joint position limits [rad].
        velocity_scale: fraction of the joint velocity limits the servo may use.
        max_camera_speed: the most linear camera speed [m/s] the task may ask for, or None.
            When the QP's unconstrained minimiser (the task without the joint bounds) would
            move the camera faster, the QP's linear term, λ and the posture pull, is scaled
            down for that tick (``ServoOutput.speed_scale``), which scales that minimiser to
            this speed exactly, and the QP is solved with it within the bounds: the same
            image-space direction, slower. (The bounds may hold the camera faster for a few
            ticks while the arm decelerates within its acceleration limits.) It
            bounds how far the camera moves within a window of traces, which the ego-motion
            compensation re-projects with an estimated depth: uncapped, far starts (25 cm,
            27° off) first moved the UR5's camera at 0.5-1 m/s, and a window compensated
            across half a metre of motion sent the ω estimate from 1.0 to 0.6 rad/s.
        max_camera_rate: the same for the camera's angular speed [rad/s], or None.
        law_options: passed to the law's constructor (with a law given by name; a law
            already built takes none). In stop-and-go mode a trace law given by name defaults
            to ``compensate=False, settled_window_revolutions=0`` (the camera is still while
            it observes); a law instance keeps its own options.

    Raises:
        ValueError / TypeError: wrong shapes, non-finite desired pixels, bad numbers, unknown
            law or solver; the message names the argument.
    """

    def __init__(
        self,
        arm: Arm,
        camera: Camera,
        desired_pixels: ArrayLike,
        depth: float = 0.4,
        law: str | ErrorLaw = "phase",
        dt: float = 1.0 / 30.0,
        solver: str = "osqp",
        *,
        mode: str = "continuous",
        observe_frames: int | None = None,
        move_frames: int | None = None,
        gain: float | AdaptiveGain = 1.5,
        damping: float = 1e-6,
        posture_weight: float = 1.0,
        posture_gain: float = 1.0,
        position_margin: float = 0.02,
        velocity_scale: float = 1.0,
        max_camera_speed: float | None = 0.3,
        max_camera_rate: float | None = None,
        **law_options: Any,
    ) -> None:
        if not isinstance(arm, Arm):
            raise TypeError(f"arm must be an armservo.Arm, got {type(arm).__name__}")
        if not isinstance(camera, Camera):
            raise TypeError(f"camera must be an armservo.Camera, got {type(camera).__name__}")
        desired = as_points(desired_pixels, 2, "desired_pixels", allow_nan=False)
        if desired.shape[0] == 0:
            raise ValueError("desired_pixels must hold at least one marker")
        outside = np.flatnonzero((desired[:, 0] < 0) | (desired[:, 0] >= camera.width)
                                 | (desired[:, 1] < 0) | (desired[:, 1] >= camera.height))
        if outside.size:
            raise ValueError(f"desired_pixels of markers {outside.tolist()} lie outside the "
                             f"{camera.width}x{camera.height} px image: the camera could not see "
                             "them there")
        self.arm = arm
        self.camera = camera
        self.desired_pixels = desired
        self.desired = camera.to_normalized(desired)
        self.k = desired.shape[0]
        self._nq = arm.nq
        self.depth = positive(depth, "depth")
        self.dt = positive(dt, "dt")
        if not DT_RANGE[0] <= self.dt <= DT_RANGE[1]:
            raise ValueError(f"dt must lie in [{DT_RANGE[0]:g}, {DT_RANGE[1]:g}] s (a camera of "
                             f"1 Hz to 1 kHz), got {self.dt:g}")
        self.gain: float | AdaptiveGain = gain if isinstance(gain, AdaptiveGain) \
            else positive(gain, "gain")
        self.damping = nonnegative(damping, "damping")
        self.posture_weight = nonnegative(posture_weight, "posture_weight")
        self.posture_gain = nonnegative(posture_gain, "posture_gain")
        if mode not in ("continuous", "stop_and_go"):
            raise ValueError(f"mode must be 'continuous' or 'stop_and_go', got {mode!r}")
        if observe_frames is not None:
            observe_frames = count(observe_frames, "observe_frames")
        self.mode = mode
        self.move_frames = None if move_frames is None else count(move_frames, "move_frames")
        if mode == "stop_and_go" and isinstance(law, str) and keeps_traces(law):
            # The camera is still while observing: nothing to compensate. Each cycle fits its
            # own observation, on the last window_revolutions of it, as the paper's Algorithm 1
            # fits the window it observed (a settled window made no difference there: 81
            # instead of 82 of 128 stop-and-go runs with the phase law, 31 instead of 32 with
            # on_ellipse).
            law_options.setdefault("compensate", False)
            law_options.setdefault("settled_window_revolutions", 0.0)
        if isinstance(law, str) and law in LAWS:
            unknown = sorted(set(law_options) - law_option_names(law))
            if unknown:
                raise TypeError(f"VisualServo got unexpected keyword arguments {unknown}: neither "
                                f"its own nor options of the {law} law (law_option_names)")
        self.law = make_law(law, **law_options)
        if observe_frames is None:  # the traces need the time; a law without them only rest
            observe_frames = round((OBSERVE_S if isinstance(self.law, TrajectoryLaw) else 1.0)
                                   / self.dt)
        self.observe_frames = int(observe_frames)
        self.law.setup(self.k, 1.0 / self.dt)
        self.limits = JointLimits(arm.q_min, arm.q_max, arm.v_max, arm.a_max,
                                  position_margin=position_margin, velocity_scale=velocity_scale)
        self.qp = QPSolver(arm.nv, solver)
        self.max_camera_speed = None if max_camera_speed is None \
            else positive(max_camera_speed, "max_camera_speed")
        self.max_camera_rate = None if max_camera_rate is None \
            else positive(max_camera_rate, "max_camera_rate")
        self._capped = self.max_camera_speed is not None or self.max_camera_rate is not None
        self._caps: tuple[float, float] = (
            math.inf if self.max_camera_speed is None else self.max_camera_speed,
            math.inf if self.max_camera_rate is None else self.max_camera_rate)
        # What the compiled pixel kernels take (Camera.to_normalized / to_pixels without
        # re-validating arrays this class has already checked): the image's middle and how far
        # from it a pixel is absurd (twice the image size) [px], then the intrinsics.
        w, h = float(camera.width), float(camera.height)
        self._camera_box = (0.5 * w, 0.5 * h, 2.0 * w, 2.0 * h, float(camera.fx),
                            float(camera.fy), float(camera.cx), float(camera.cy))
        self.reset()

    def reset(self) -> None:
        """Forget the previous command, timestamps and the law's state."""
        self._qdot_prev = np.zeros(self.arm.nv)
        self._t_prev = -math.inf
        self._q_prev: FloatArray | None = None
        self._phase = "observe"  # stop-and-go state: "observe" or "move"
        self._collected = -1  # frames collected at rest in this observe phase; -1: not at rest yet
        self._moved = 0
        self._move_for = 0  # frames the current move lasts
        self._move_task: LawOutput | None = None
        self.law.reset()
        self.qp.reset()

    @property
    def last_command(self) -> FloatArray:
        """The command returned by the previous step [rad/s]."""
        return self._qdot_prev.copy()

    def _clean_pixels(self, pixels: ArrayLike) -> tuple[FloatArray, int]:
        """The (k, 2) pixels normalised (``Camera.to_normalized``), unusable rows NaN, and the
        number of usable rows."""
        p = as_points(pixels, 2, "pixels", rows=self.k)
        xy = np.empty((self.k, 2))
        return xy, _clean(p, *self._camera_box, xy)

    def _hold(self, t: float, q: FloatArray | None, status: ServoStatus, n_visible: int
              ) -> ServoOutput:
        """A frame the law cannot use: decelerate toward rest within the limits."""
        if q is None:  # no good frame since the reset: no command was given, the arm is at rest
            qdot = np.zeros(self.arm.nv)
        else:
            qdot = self.limits.bounds(q, self._qdot_prev, self.dt).rest_command()
        return self._finish(t, q, qdot, status, None, n_visible)

    def _finish(self, t: float, q: FloatArray | None, qdot: FloatArray, status: ServoStatus,
                law: LawOutput | None, n_visible: int, detail: str = "",
                Jc: FloatArray | None = None, speed_scale: float = 1.0) -> ServoOutput:
        self._qdot_prev = qdot
        if Jc is None and q is not None:
            Jc = self.arm.camera_jacobian(q)
        if law is None:
            twist = Jc @ qdot if Jc is not None else np.zeros(6)
            return ServoOutput(t, qdot, status, LawStatus.NOT_RUN, np.zeros(0), math.nan,
                               n_visible, twist, np.full((self.k, 2), np.nan), detail)
        assert Jc is not None  # (a law ran: the posture was known)
        features_px, twist = np.empty((self.k, 2)), np.empty(6)
        img_err = _image_outputs(law.residual, law.features, *self._camera_box[4:], features_px,
                                 Jc, qdot, twist)
        return ServoOutput(t, qdot, status, law.status, law.error, img_err, n_visible, twist,
                           features_px, detail, law.info, speed_scale)

    def step(self, t: float, q: ArrayLike, pixels: ArrayLike) -> ServoOutput:
        """One camera frame.

        Args:
            t: capture timestamp [s], increasing.
            q: joint positions at capture (nq,) [rad].
            pixels: (k, 2) marker positions [px], NaN rows for unseen markers.

        Returns:
            :class:`ServoOutput`; ``out.qdot`` is the joint velocity to hold for ``dt``.

        Raises:
            ValueError / TypeError: wrong shapes or types (API misuse). Bad *values* (NaN
                joints, bad timestamps, NaN/inf pixels) are not errors: they give a status.
        """
        q_arr = as_vector(q, self._nq, "q", finite=False).copy()
        xy, n_visible = self._clean_pixels(pixels)
        try:
            t = float(t)
        except (TypeError, ValueError):
            raise TypeError(f"t must be a number, got {t!r}") from None
        if not all_finite(q_arr):
            return self._hold(t, self._q_prev, ServoStatus.BAD_JOINTS, n_visible)
        if not math.isfinite(t) or t <= self._t_prev:
            return self._hold(t, q_arr, ServoStatus.BAD_TIMESTAMP, n_visible)
        self._t_prev = t
        self._q_prev = q_arr.copy()

        pose, Jc = self.arm._camera_kinematics(q_arr)  # (q_arr checked above)
        inp = LawInput(t, xy, self.desired, self.depth, pose, q_arr)
        bounds = self.limits._bounds(q_arr, self._qdot_prev, self.dt)  # (checked arrays)
        if self.mode == "stop_and_go":
            law = self._stop_and_go_task(inp)
            if law is None:
                return self._finish(t, q_arr, bounds.rest_command(), ServoStatus.OBSERVING,
                                    self._move_task, n_visible, Jc=Jc)
        else:
            law = self.law.compute(inp)
        if not law.active:
            return self._finish(t, q_arr, bounds.rest_command(), ServoStatus.HOLD, law,
                                n_visible, Jc=Jc)
        gain = self.gain(law.error) if isinstance(self.gain, AdaptiveGain) else self.gain
        L, e, q_home = law.L, law.error, self.arm.q_home
        check_cost_shapes(L, Jc, e, q_home, q_arr)
        n = q_home.shape[0]
        H, g, free = np.empty((n, n)), np.empty(n), np.empty(n)
        solved, scale = _cost_and_minimiser(L, Jc, e, float(gain), self.damping,
                                            self.posture_weight, self.posture_gain, q_home,
                                            q_arr, self._capped, *self._caps, DPOSV, H, g, free)
        res = self.qp.solve(H, g, bounds, unconstrained=free if solved else None)
        if res.status is not QPStatus.SOLVED:
            return self._finish(t, q_arr, res.qdot, ServoStatus.QP_FAILED, law, n_visible,
                                res.detail, Jc=Jc, speed_scale=scale)
        status = ServoStatus.STILL_TARGET if law.status is LawStatus.STILL_TARGET else ServoStatus.OK
        return self._finish(t, q_arr, res.qdot, status, law, n_visible, res.detail, Jc=Jc,
                            speed_scale=scale)

    def _speed_scale(self, twist: FloatArray) -> float:
        """The factor in (0, 1] that brings the camera twist (6,) [m/s, rad/s] within
        ``max_camera_speed`` and ``max_camera_rate`` (1: within them already)."""
        return _twist_scale(np.asarray(twist, dtype=float), *self._caps)

    def _stop_and_go_task(self, inp: LawInput) -> LawOutput | None:
        """The paper's Algorithm 1: the task to move on, or None while observing at rest."""
        if self._phase == "move":
            self._moved += 1
            if self._moved <= self._move_for and self._move_task is not None:
                return self._move_task
            # (the move's task is spent: observing ticks report none, not its stale error)
            self._phase, self._collected, self._move_task = "observe", -1, None
        at_rest = bool(np.all(self._qdot_prev == 0.0))
        if not at_rest:
            return None  # still decelerating: samples would not form an ellipse
        if self._collected < 0:
            self.law.clear_samples()
            self._collected = 0
        self._collected += 1
        if self._collected < self.observe_frames:
            self.law.observe(inp)
            return None
        task = self.law.compute(inp)
        if not task.active:
            if task.status is LawStatus.WAITING_FOR_TRACES:
                self._move_task = task
                return None  # keep observing until the arc suffices
            return task
        self._phase, self._moved, self._move_task = "move", 1, task
        if self.move_frames is not None:
            self._move_for = self.move_frames
        else:
            gain = self.gain(task.error) if isinstance(self.gain, AdaptiveGain) else self.gain
            self._move_for = max(1, round(1.0 / (gain * self.dt)))
        return task

    def bounds(self, q: ArrayLike) -> VelocityBounds:
        """The velocity bounds the next step would use at posture q (for inspection)."""
        return self.limits.bounds(self.arm.check_q(q), self._qdot_prev, self.dt)


@numba.njit(cache=True, error_model="numpy")
def _clean(p: FloatArray, mx: float, my: float, reach_x: float, reach_y: float, fx: float,
           fy: float, cx: float, cy: float, xy: FloatArray) -> int:
    """The pixels ``p`` (k, 2) normalised into ``xy`` (``(p - c) / f``), with NaN rows for
    those that are non-finite or absurd (over ``reach`` from the image's middle ``m``): unseen
    markers, never data. Returns the rows kept. Compiled."""
    n = 0
    for m in range(p.shape[0]):
        # (|p - middle| <= reach is False for NaN and inf too)
        if abs(p[m, 0] - mx) <= reach_x and abs(p[m, 1] - my) <= reach_y:
            n += 1
            xy[m, 0] = (p[m, 0] - cx) / fx
            xy[m, 1] = (p[m, 1] - cy) / fy
        else:
            xy[m, 0] = xy[m, 1] = np.nan
    return n


@numba.njit(cache=True, error_model="numpy")
def _cost_and_minimiser(L: FloatArray, Jc: FloatArray, e: FloatArray, gain: float,
                        damping: float, posture_weight: float, posture_gain: float,
                        q_home: FloatArray, q: FloatArray, capped: bool, speed_cap: float,
                        rate_cap: float, dposv: int, H: FloatArray, g: FloatArray,
                        free: FloatArray) -> tuple[bool, float]:
    """The QP's cost ``H, g`` (:func:`~armservo.qp.interaction_cost`) and its unconstrained
    minimiser ``free = -H⁻¹g`` into ``H, g, free``, slowed to the camera speed caps [m/s, rad/s]
    when ``capped``: returns whether H could be factorised (else ``free`` is meaningless) and
    the fraction of λ kept (1: not slowed). Compiled in one call (five before)."""
    interaction_cost_into(L, Jc, e, gain, damping, posture_weight, posture_gain, q_home, q,
                          H, g)
    if not posv(H, -g, free, dposv):
        return False, 1.0
    scale = 1.0
    if capped:
        # The speed the task asks for is that of the unconstrained minimiser (the QP's answer
        # when no bound is active): an acceleration-bounded answer would hide it.
        scale = _twist_scale(Jc @ free, speed_cap, rate_cap)
        if scale < 1.0:
            # Slow the task (and the posture pull with it) rather than clip the command: the
            # same image-space direction, at a speed the compensation can follow, solved
            # within the joint bounds. Scaling g scales the minimiser exactly.
            g *= scale
            free *= scale
    return True, scale


@numba.njit(cache=True, error_model="numpy")
def _twist_scale(twist: FloatArray, speed_cap: float, rate_cap: float) -> float:
    """The factor in (0, 1] that brings the camera twist (6,) [m/s, rad/s] within the speed
    and rate caps [m/s, rad/s] (inf: none; 1: within them already); compiled."""
    scale = 1.0
    for cap, part in ((speed_cap, twist[:3]), (rate_cap, twist[3:])):
        norm = math.sqrt(np.dot(part, part))
        if norm > cap:
            scale = min(scale, cap / norm)
    return scale


@numba.njit(cache=True, error_model="numpy")
def _image_outputs(residual: FloatArray, features: FloatArray, fx: float, fy: float, cx: float,
                   cy: float, features_px: FloatArray, Jc: FloatArray, qdot: FloatArray,
                   twist: FloatArray) -> float:
    """The RMS image error [px] of the markers with a finite residual (k, 2) [normalised] (NaN
    if none), the law's ``features`` (k, 2) in pixels into ``features_px`` and the camera twist
    ``Jc q̇`` (6,) into ``twist``; compiled (eight numpy calls before, whose sum it reproduces
    bit for bit). ValueError for arrays that are not (k, 2) like ``features_px`` (a law's,
    unchecked before)."""
    if features.shape != features_px.shape or residual.shape != features_px.shape:
        raise ValueError("a law's features and residual must have shape (k, 2)")
    for i in range(6):
        acc = 0.0
        for j in range(qdot.shape[0]):
            acc += Jc[i, j] * qdot[j]
        twist[i] = acc
    for m in range(features.shape[0]):
        features_px[m, 0] = features[m, 0] * fx + cx
        features_px[m, 1] = features[m, 1] * fy + cy
    sq = np.empty(residual.shape[0])
    n = 0
    for m in range(residual.shape[0]):
        rx, ry = residual[m, 0] * fx, residual[m, 1] * fy
        v = rx * rx + ry * ry
        if np.isfinite(v):  # a marker with a known residual
            sq[n] = v
            n += 1
    return math.sqrt(numpy_sum(sq, n) / n) if n else math.nan
