"""Feature traces: per-marker sliding windows of observations, ego-motion compensation, and the
trajectory estimate (shared spin rate ω plus one trajectory model per marker) built on them.

DESIGN §3. Each frame stores ``(t, x_i, camera pose)``; the pose comes from the arm's own forward
kinematics at capture time, which the controller is allowed to know. A trace is an ellipse only
for a still camera, so before fitting every stored observation is re-expressed in the *current*
camera frame (ego-motion compensation): back-projected at the depth estimate Ẑ from the camera
pose of its capture, ``X_w = R_j Ẑ [x, y, 1]ᵀ + p_j``, and projected into the current camera,
``X_c = R_nowᵀ (X_w - p_now)``. As the camera slows down the correction vanishes, so the fixed
point is unbiased even with a rough Ẑ.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace
from typing import Literal, NamedTuple

import numba
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from armservo._frozen import frozen
from armservo._validate import check_shape, count
from armservo.fits import (
    _MAX_COORD,
    FitStatus,
    OmegaEstimate,
    TrajectoryFit,
    estimate_omega,
    fit_trajectories,
    fit_window,
    point_at,
    static_fit,
    still_markers,
)
from armservo.orbits import (
    accumulate_ray_sums,
    cos_sin,
    in_camera,
    ray_sums,
    solve_orbits,
    world_orbits,
)

FloatArray = NDArray[np.float64]

#: A sample's depth is taken from the fit's 3D orbit only where the orbit point at the sample's
#: phase lies within this fraction of its depth from the sample's own capture ray (0.2: about
#: 11°, 120 px at f = 600 px); farther, the orbit does not explain that sample (a bad or aliased
#: fit, a wrong phase) and its projection on the ray is no depth at all (it gave -0.14 to 16 m
#: on the UR5 runs). Measured on the sweep's 48 phase runs: 0.02 converged 35, 0.1 41, 0.2 and
#: 0.4 42 (40 without orbit depths); presumably a tight test puts profile depths next to orbit
#: depths in one window.
_RAY_TOL = 0.2

#: With at least this many trusted markers, their fits' residuals and orbit depths describe
#: the body well enough to judge the others by (:func:`_outliers`, and the depth of an
#: untrusted marker in :meth:`TraceEstimator._depths`). With fewer (4 markers: the tests, the
#: sweep) neither rule applies: tried there, both together made runs converge sooner when they
#: did (41 of the 54 of 144 sweep runs whose time changed) but gained 5 runs and lost 8, one of
#: them a published acceptance run (the UR5 about x stalled after a single gated refit).
_BODY_MARKERS = 8
#: A marker whose fit misses its own samples by more than this many times the median RMS
#: residual of the trusted markers (and by more than :data:`_OUTLIER_FLOOR`) is not trusted.
#: One rigid body seen by one camera gives every marker the same noise and model error, so
#: such a marker's fit is wrong, not its data. It mattered with 64 markers: two markers with
#: tiny traces near the spin axis (a 30 px ellipse) got fits 40-1200 px off their samples,
#: kept by the law for 12 s; their orbits then gave absurd compensation depths (0.06-1.1 m for
#: Ẑ = 0.4 m) that kept the next fits as wrong.
_OUTLIER_FACTOR = 5.0
#: [normalised] 3 px at f = 600 px: below it no fit is an outlier (a window of near-exact
#: fits has a tiny median).
_OUTLIER_FLOOR = 0.005


def _rephased(phase: float, old: TrajectoryFit, new: TrajectoryFit) -> float:
    """The phase [rad] of fit ``new`` at which the body is where it is at ``phase`` of fit
    ``old``: each fit's phase is ``ω (t - t_ref)``, so both mean the time ``t* = t_ref,old +
    phase / ω_old`` (``phase`` itself if ``old`` has no rate)."""
    if not old.omega > 0:
        return phase
    return (new.omega * (old.t_ref + phase / old.omega - new.t_ref)) % (2.0 * math.pi)


def _outliers(residual: FloatArray, valid: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """The valid markers (k,) whose residual [normalised] marks their fit as wrong (see
    :data:`_OUTLIER_FACTOR`); none with fewer than :data:`_BODY_MARKERS` valid markers."""
    if int(np.count_nonzero(valid)) < _BODY_MARKERS:
        return np.zeros_like(valid)
    limit = max(_OUTLIER_FLOOR, _OUTLIER_FACTOR * float(np.median(residual[valid])))
    return valid & (residual > limit)


#: Depth search (``TraceEstimator(depth_search=True)``): the relative fit improvement a
#: neighbouring scale must bring to be taken, the smallest step, and the range of the scale.
_DEPTH_GAIN = 0.01
_DEPTH_MIN_STEP = 1.02
_DEPTH_RANGE = (0.25, 4.0)
#: The depth search judges the scales on at most this many markers, those seen most: as many
#: as the 16-marker runs judge it on (three fits of 64 markers were 1.8 ms of a 64-marker
#: refit's 3 ms). Phase/continuous runs (``armservo sweep --laws phase --modes continuous``):
#: with 64 markers (``--markers 64 --samples 96 --sample-seed 13``) 90 of 96 converged, as
#: when all 64 judged it (4 gained, 4 lost: these runs are chaotic, 88 with all 64 and this
#: version's other changes); judged on the ω search's 8, the 16-marker runs converged 125 of
#: 128 instead of 128 (``--markers 16 --samples 32 --sample-seed 3`` and ``--samples 96
#: --sample-seed 7``; the three lost were far starts).
_DEPTH_MARKERS = 16


class TraceBuffer:
    """Ring buffer of the last ``capacity`` frames: timestamps, normalised points, camera poses.

    Every frame is written twice, at slots ``i`` and ``i + capacity`` of arrays twice as long,
    so that the newest n frames are always one contiguous slice, oldest first: windows are
    views, never gathers. Each observation is also stored as its viewing ray in the world frame,
    ``R_j [x, y, 1]ᵀ``, computed once at capture, so that ego-motion compensation of a window
    takes each sample's ray as it is (the compiled ``_compensate``) instead of one pose product
    per sample.

    Args:
        k: number of markers.
        capacity: frames kept at most.
    """

    def __init__(self, k: int, capacity: int) -> None:
        if capacity < 2:
            raise ValueError("capacity must be >= 2 frames")
        self.k = int(k)
        self.capacity = int(capacity)
        c2 = 2 * self.capacity
        self._t = np.zeros(c2)
        self._xy = np.full((self.k, c2, 2), np.nan)  # marker-major: the fits reduce over samples
        self._ray = np.full((self.k, c2, 3), np.nan)  # world-frame ray R_j [x, y, 1] per sample
        self._p = np.zeros((c2, 3))
        self._n = 0
        self._head = 0  # next slot to write, in [0, capacity)
        self._newest_seen = False  # whether the newest frame saw a marker

    def __len__(self) -> int:
        return self._n

    def clear(self) -> None:
        """Forget every stored frame."""
        self._n = 0
        self._head = 0

    def push(self, t: float, xy: FloatArray, camera_pose: pin.SE3) -> None:
        """Store one frame: time [s], (k, 2) normalised points (NaN rows unseen), world <- camera."""
        xy = np.asarray(xy, dtype=float)
        if xy.shape != (self.k, 2):
            raise ValueError(f"xy must have shape ({self.k}, 2), got {xy.shape}")
        self._advance(_store(self._t, self._xy, self._ray, self._p, self._head, self.capacity,
                             float(t), xy, np.asarray(camera_pose.rotation),
                             np.asarray(camera_pose.translation)))

    def _advance(self, seen: bool) -> None:
        """Make the frame written at the head slots (:func:`_store`) the newest; ``seen``: whether
        it saw a marker. (Until then the frame may be written there again: a push not
        advanced is undone by the next.)"""
        self._newest_seen = seen
        self._head = (self._head + 1) % self.capacity
        self._n = min(self._n + 1, self.capacity)

    def _slice(self, last: int | None) -> slice:
        """Slots of the newest ``last`` frames (default all), oldest first, as one slice."""
        n = self._n if last is None else max(min(int(last), self._n), 0)
        end = self._head + self.capacity
        return slice(end - n, end)

    def distances(self, position: FloatArray, last: int | None = None) -> FloatArray:
        """Distance [m] of each stored camera position (n,), oldest first, to ``position``."""
        return np.linalg.norm(self._p[self._slice(last)] - np.asarray(position), axis=1)

    def rays(self, last: int | None = None, markers: NDArray[np.intp] | None = None
             ) -> tuple[FloatArray, FloatArray]:
        """Capture rays ``R [x, y, 1]`` in the world frame (k, n, 3) (``markers``: those rows
        only) and camera positions (n, 3) [m] of the newest ``last`` frames (views)."""
        s = self._slice(last)
        return (self._ray[:, s] if markers is None else self._ray[markers, s]), self._p[s]

    def times(self, last: int | None = None) -> FloatArray:
        """Timestamps (n,) oldest first, of the newest ``last`` frames (default all)."""
        return self._t[self._slice(last)].copy()

    def raw(self, last: int | None = None) -> FloatArray:
        """Stored points (k, n, 2) as observed, oldest first."""
        return self._xy[:, self._slice(last)].copy()

    def newest(self) -> tuple[float, FloatArray]:
        """Time [s] and points (k, 2) of the newest frame, as observed (a view; NaN rows
        unseen). Only for a non-empty buffer."""
        i = self._head + self.capacity - 1
        return float(self._t[i]), self._xy[:, i]

    def seen_counts(self, last: int | None = None) -> NDArray[np.int64]:
        """Frames (k,) in which each marker was seen, over the newest ``last`` frames."""
        x = self._xy[:, self._slice(last), 0]
        return np.count_nonzero(x == x, axis=1)  # NaN != NaN: unseen rows

    def newest_seen(self) -> bool:
        """True if some marker was seen in the newest frame (False when empty)."""
        return self._n > 0 and self._newest_seen

    def compensated(self, camera_pose: pin.SE3, depth: float | FloatArray,
                    last: int | None = None, markers: NDArray[np.intp] | None = None
                    ) -> FloatArray:
        """Stored points re-expressed in the camera frame ``camera_pose`` (k, n, 2).

        Each point is back-projected at its depth [m] (a scalar, or (k, n) per sample) from its
        own capture pose and projected into ``camera_pose``. Points that would land behind the
        camera become NaN. ``markers``: only those rows (m,), in that order (``depth`` then
        (m, n) when per sample).
        """
        return self._compensated(camera_pose, depth, last, markers)[0]

    def _compensated(self, camera_pose: pin.SE3, depth: float | FloatArray, last: int | None,
                     markers: NDArray[np.intp] | None) -> tuple[FloatArray, NDArray[np.bool_]]:
        """:meth:`compensated` and the mask of the samples a fit takes (see :func:`_compensate`)."""
        s = self._slice(last)
        ray = self._ray[:, s] if markers is None else self._ray[markers, s]
        Z = np.asarray(depth, dtype=float)
        if Z.ndim:
            check_shape(Z, ray.shape[:2], "depth")
        out, mask = np.empty((*ray.shape[:2], 2)), np.empty(ray.shape[:2], dtype=bool)
        _compensate(ray, np.broadcast_to(Z, ray.shape[:2]), self._p[s],
                    np.asarray(camera_pose.translation), np.asarray(camera_pose.rotation), out,
                    mask)
        return out, mask


@numba.njit(cache=True, error_model="numpy")
def _compensate(rays: FloatArray, Z: FloatArray, positions: FloatArray, p: FloatArray,
                R: FloatArray, out: FloatArray, mask: NDArray[np.bool_]) -> None:
    """Samples (k, n) seen along world rays ``r`` (k, n, 3) from positions ``p_j`` (n, 3) [m],
    at depths Z (k, n) [m], projected into the camera (R, p) (world <- camera) into ``out``
    (k, n, 2): ``X = Rᵀ(Z r + p_j - p)``, ``out = X[:2] / X[2]``, NaN behind the camera
    (``X[2] <= 1e-6``) and for unseen samples (NaN rays); ``mask`` (k, n): the samples a fit
    takes (:func:`~armservo.fits.fit_window`: in front and within ±1e6). Compiled (six
    (k, n, 3) numpy passes and a GEMM before)."""
    for j in range(rays.shape[1]):
        d0, d1, d2 = positions[j, 0] - p[0], positions[j, 1] - p[1], positions[j, 2] - p[2]
        for k in range(rays.shape[0]):
            z = Z[k, j]
            w0 = rays[k, j, 0] * z + d0
            w1 = rays[k, j, 1] * z + d1
            w2 = rays[k, j, 2] * z + d2
            depth = w0 * R[0, 2] + w1 * R[1, 2] + w2 * R[2, 2]
            if depth > 1e-6:
                x = (w0 * R[0, 0] + w1 * R[1, 0] + w2 * R[2, 0]) / depth
                y = (w0 * R[0, 1] + w1 * R[1, 1] + w2 * R[2, 1]) / depth
                out[k, j, 0], out[k, j, 1] = x, y
                mask[k, j] = abs(x) <= _MAX_COORD and abs(y) <= _MAX_COORD
            else:  # behind the camera, or an unseen sample (NaN)
                out[k, j, 0] = out[k, j, 1] = np.nan
                mask[k, j] = False


@numba.njit(cache=True, error_model="numpy")
def _sample_depths(H: FloatArray, valid: NDArray[np.bool_], R0: FloatArray, p0: FloatArray,
                   depth: float, has_ref: bool, ref_c: float, ref_s: float, omega: float,
                   t_ref: float, t: FloatArray, rays: FloatArray, positions: FloatArray,
                   Z: FloatArray) -> None:
    """The depths (m, n) [m] of :meth:`TraceEstimator._depths` into Z, compiled (a dozen numpy
    passes over (m, n) arrays and three kernels before): m markers' projective fits ``H``
    (m, 3, 3), made in the camera (R0, p0) (world <- camera), ``valid`` (m,); their samples at
    times ``t`` (n,) [s], seen along the world rays (m, n, 3) from ``positions`` (n, 3).

    Per marker, ``w(φ) = H[2]·u`` with ``u = [cos φ, sin φ, 1]``, ``φ = ω (t - t_ref)``, and
    ``w_ref`` that at the reference phase (``[ref_c, ref_s]``: its cosine and sine; without
    ``has_ref`` ``H[2, 2]``, the mean over the orbit). The world orbit is
    ``X(φ) = M u``, ``M = s R0 H + p0 e₃ᵀ``, ``s = depth / w_ref`` (:func:`world_orbits`).
    A sample's depth is the projection ``z = (X - p_j)·r / r·r`` of its orbit point on its ray
    where the marker is valid, z > 5 cm and the point lies within :data:`_RAY_TOL` · z of the
    ray; else the depth profile ``depth · clip(w / w_ref, 0.25, 4)`` (``depth`` where the
    marker is not valid or ``w_ref <= 1e-9``). With at least :data:`_BODY_MARKERS` valid
    markers, an invalid one takes, in each frame, the median of the orbit depths taken there
    (if any)."""
    k, n = rays.shape[0], rays.shape[1]
    c, s = np.empty(n), np.empty(n)
    for j in range(n):
        ph = omega * (t[j] - t_ref)
        c[j], s[j] = math.cos(ph), math.sin(ph)
    ok = np.zeros((k, n), dtype=np.bool_)
    M = np.empty((3, 3))
    tol2 = _RAY_TOL * _RAY_TOL
    n_valid = 0
    for m in range(k):
        h = H[m]
        w_ref = h[2, 0] * ref_c + h[2, 1] * ref_s + h[2, 2] if has_ref else h[2, 2]
        profile = valid[m] and w_ref > 1e-9
        scale = depth / (w_ref if w_ref > 1e-9 else 1.0)
        for i in range(3):
            for a in range(3):
                M[i, a] = scale * (R0[i, 0] * h[0, a] + R0[i, 1] * h[1, a] + R0[i, 2] * h[2, a])
            M[i, 2] += p0[i]
        n_valid += valid[m]
        for j in range(n):
            base = depth
            if profile:
                ratio = (h[2, 0] * c[j] + h[2, 1] * s[j] + h[2, 2]) / w_ref
                if ratio < 0.25:  # (a bad fit must not send samples to absurd depths)
                    ratio = 0.25
                elif ratio > 4.0:
                    ratio = 4.0
                base = depth * ratio
            dr = rr = dd = 0.0
            for a in range(3):
                d = M[a, 0] * c[j] + M[a, 1] * s[j] + M[a, 2] - positions[j, a]
                r = rays[m, j, a]
                dr += d * r
                rr += r * r
                dd += d * d
            z = dr / rr  # (|r| >= 1: its third coordinate is 1; NaN for an unseen sample)
            ok[m, j] = valid[m] and z > 0.05 and dd - dr * z <= tol2 * z * z
            Z[m, j] = z if ok[m, j] else base
    if n_valid < _BODY_MARKERS or n_valid == k:
        return
    buf = np.empty(k)
    for j in range(n):
        got = 0
        for m in range(k):
            if ok[m, j]:
                buf[got] = Z[m, j]
                got += 1
        if got:
            median = _median_inplace(buf, got)
            for m in range(k):
                if not valid[m]:
                    Z[m, j] = median


@numba.njit(cache=True, error_model="numpy")
def _median_inplace(buf: FloatArray, m: int) -> float:
    """The median of the finite ``buf[:m]`` (m >= 1), reordering them: ``np.median`` bit for
    bit, by quickselect (Hoare's partition, median-of-three pivot) instead of a sort: ten times
    faster on 64 depths (``np.nanmedian`` over a 64-marker window's frames took 0.7 ms). The
    middle one put in place, the smaller before it; for an even m the lower middle is the
    largest of those."""
    h, lo, hi = m // 2, 0, m - 1
    while lo < hi:
        a, b, c = buf[lo], buf[(lo + hi) // 2], buf[hi]
        pivot = max(min(a, b), min(max(a, b), c))
        i, k = lo, hi
        while i <= k:
            while buf[i] < pivot:
                i += 1
            while buf[k] > pivot:
                k -= 1
            if i <= k:
                buf[i], buf[k] = buf[k], buf[i]
                i += 1
                k -= 1
        if h <= k:
            hi = k
        elif h >= i:
            lo = i
        else:  # buf[k + 1 : i] all equal the pivot, buf[h] among them
            break
    if m % 2:
        return buf[h]
    lower = buf[0]
    for i in range(1, h):
        lower = max(lower, buf[i])
    return (lower + buf[h]) / 2.0


@numba.njit(cache=True, error_model="numpy")
def _sees_a_marker(xy: FloatArray) -> bool:
    """Whether a frame's points (k, 2) hold a finite row (a marker seen); compiled."""
    for m in range(xy.shape[0]):  # noqa: SIM110 - numba compiles no generator into any()
        if np.isfinite(xy[m, 0]) and np.isfinite(xy[m, 1]):
            return True
    return False


@numba.njit(cache=True, error_model="numpy")
def _store(times: FloatArray, xys: FloatArray, rays: FloatArray, positions: FloatArray, i: int,
           capacity: int, t: float, xy: FloatArray, R: FloatArray, p: FloatArray) -> bool:
    """One frame into slots i and i + capacity of the buffer's arrays, with its world-frame
    rays ``R [x, y, 1]ᵀ = x R[:, 0] + y R[:, 1] + R[:, 2]`` (NaN rows stay NaN); compiled.
    Returns whether a marker was seen (a row of finite points)."""
    seen = _sees_a_marker(xy)
    for j in (i, i + capacity):
        times[j] = t
        for a in range(3):
            positions[j, a] = p[a]
        for m in range(xy.shape[0]):
            x, y = xy[m, 0], xy[m, 1]
            xys[m, j, 0], xys[m, j, 1] = x, y
            for a in range(3):
                rays[m, j, a] = x * R[a, 0] + y * R[a, 1] + R[a, 2]
    return seen


@numba.njit(cache=True, error_model="numpy")
def _misses(params: FloatArray, projective: bool, c: float, s: float, xy: FloatArray,
            fitted: NDArray[np.bool_], trusted: NDArray[np.bool_]) -> tuple[int, float]:
    """How a fit at phase φ (``c, s = cos φ, sin φ``) explains a frame ``xy`` (k, 2) (NaN rows
    unseen): -1 if a marker seen is not ``fitted``; else the number of ``trusted`` markers
    seen and the sum of their squared misses [normalised units²]; compiled."""
    x, d = np.empty((xy.shape[0], 2)), np.empty((xy.shape[0], 2))
    point_at(params, c, s, projective, x, d)
    n, sq = 0, 0.0
    for m in range(xy.shape[0]):
        if xy[m, 0] != xy[m, 0]:  # unseen
            continue
        if not fitted[m]:
            return -1, 0.0
        if trusted[m]:
            n += 1
            sq += (x[m, 0] - xy[m, 0]) ** 2 + (x[m, 1] - xy[m, 1]) ** 2
    return n, sq


def _rms(n: int, sq: float) -> float:
    """The RMS of ``n`` squared misses summing to ``sq`` (:func:`_misses`; 0 if none)."""
    return math.sqrt(sq / n) if n > 0 else 0.0


@numba.njit(cache=True, error_model="numpy")
def _pose_gap(R0: FloatArray, p0: FloatArray, R: FloatArray, p: FloatArray, depth: float
              ) -> float:
    """How far [m] camera (R, p) is from camera (R0, p0) for points at ``depth`` [m]: the
    distance between them plus ``depth`` times the angle between them (from the trace of
    R0ᵀ R: cheaper than log3, precise enough here); compiled."""
    dp = p - p0
    c = 0.5 * (np.dot(R0.ravel(), R.ravel()) - 1.0)
    return math.sqrt(np.dot(dp, dp)) + depth * math.acos(min(max(c, -1.0), 1.0))


@numba.njit(cache=True, error_model="numpy")
def _carry_view(M: FloatArray, R0: FloatArray, p0: FloatArray, depth: float, radius: float,
                R: FloatArray, p: FloatArray, projective: bool, c: float, s: float,
                xy: FloatArray, fitted: NDArray[np.bool_], trusted: NDArray[np.bool_],
                H: FloatArray) -> tuple[bool, int, float]:
    """A carried fit's world orbits ``M`` (k, 3, 3), made from the camera (R0, p0) with the
    depth estimate ``depth`` [m]: whether the camera (R, p) is within ``radius`` [m] of it
    (:func:`_pose_gap`), and if so the orbits seen from it into ``H``
    (:func:`~armservo.orbits.orbits_in_camera`) and how they explain the frame ``xy`` at phase
    φ (``c, s = cos φ, sin φ``), as :func:`_misses`; compiled in one call."""
    if _pose_gap(R0, p0, R, p, depth) > radius:
        return False, 0, 0.0
    in_camera(M, R, p, H)
    n, sq = _misses(H, projective, c, s, xy, fitted, trusted)
    return True, n, sq


@numba.njit(cache=True, error_model="numpy")
def _fold_view(A: FloatArray, rhs: FloatArray, prior: FloatArray, prior_weight: float,
               R: FloatArray, p: FloatArray, projective: bool, c: float, s: float,
               xy: FloatArray, fitted: NDArray[np.bool_], trusted: NDArray[np.bool_],
               H: FloatArray) -> tuple[int, float]:
    """The world orbits that explain the rays of the sums ``A, rhs``
    (:func:`~armservo.orbits.orbits_from_rays`, held towards ``prior`` (k, 3, 3)) seen from the
    camera (R, p) into ``H``, and how they explain the frame ``xy`` at phase φ, as
    :func:`_misses`; compiled in one call."""
    M = np.empty_like(prior)
    solve_orbits(A, rhs, prior, prior_weight, M)
    in_camera(M, R, p, H)
    return _misses(H, projective, c, s, xy, fitted, trusted)


#: :func:`_carry_frame`'s verdicts: the frame is not for the carried fit (nothing changed but
#: the frame written at its slots); the carried fit explains it; the fold does; the fold does
#: not (its sums now hold the frames up to this one); a fold is to be tried whose window has no
#: sums yet.
_NOT_CARRIED, _CARRIED, _FOLDED, _FOLD_REFUSED, _NEEDS_SUMS = range(5)


@numba.njit(cache=True, error_model="numpy")
def _carry_frame(write: bool, t: float, xy: FloatArray, R: FloatArray, p: FloatArray,
                 times: FloatArray, xys: FloatArray, rays: FloatArray, positions: FloatArray,
                 slot: int, capacity: int, stored: int, M: FloatArray, R0: FloatArray,
                 p0: FloatArray, depth: float, radius: float, judged: bool, bound: float,
                 omega: float, t_ref: float, projective: bool, fitted: NDArray[np.bool_],
                 trusted: NDArray[np.bool_], fold: bool, frames: int, A: FloatArray,
                 rhs: FloatArray, summed: int, prior_weight: float, H: FloatArray) -> int:
    """The newest frame (time t [s], points xy (k, 2), camera rotation R and position p [m]),
    judged for a carried fit in one compiled call (:meth:`TraceEstimator._carried_estimate`):
    written at the buffer's slot ``slot`` first if ``write`` (:func:`_store`; ``stored``
    frames once it is in), then explained by the carried fit's world orbits ``M`` seen from the
    camera, if it is within ``radius`` of where the fit was made (R0, p0; ``depth`` [m]), or
    else by the fold, into ``H``; ``judged``: ``carry_innovation`` is set, ``bound`` the
    carried fit's. Returns a verdict (:data:`_CARRIED`...). ``frames``: the carried fit's window
    and every frame since; ``A, rhs``: their ray sums, over ``summed`` frames (-1: none yet), to
    which the frames since are added."""
    seen = _sees_a_marker(xy)
    if write:
        _store(times, xys, rays, positions, slot, capacity, t, xy, R, p)
    if not seen:
        return _NOT_CARRIED  # (a frame seeing nothing refits)
    phase = omega * (t - t_ref)
    c, s = math.cos(phase), math.sin(phase)
    near, n, sq = _carry_view(M, R0, p0, depth, radius, R, p, projective, c, s, xy, fitted,
                              trusted, H)
    if near and _explained(n, sq, judged, bound):
        return _CARRIED
    if not fold or frames > stored:
        return _NOT_CARRIED
    if summed < 0:
        return _NEEDS_SUMS
    new = frames - summed
    if new > 0:
        end = (slot + 1) % capacity + capacity  # (the newest frames, oldest first)
        cos_ph, sin_ph = cos_sin(omega * (times[end - new:end] - t_ref))
        accumulate_ray_sums(A, rhs, rays[:, end - new:end], positions[end - new:end], cos_ph,
                            sin_ph)
    n, sq = _fold_view(A, rhs, M, prior_weight, R, p, projective, c, s, xy, fitted, trusted, H)
    return _FOLDED if _explained(n, sq, judged, bound) else _FOLD_REFUSED


@numba.njit(cache=True, error_model="numpy")
def _explained(n: int, sq: float, judged: bool, bound: float) -> bool:
    """True if a carried fit explains the newest frame, from its miss of it (``n``, ``sq``:
    :func:`_misses`): its fit covers every marker seen now (a marker that came into view may be
    trusted by a refit), and, if ``judged`` (``carry_innovation`` set), its prediction at the
    frame's phase ``ω (t - t_ref)`` lies within ``bound`` RMS of the trusted markers seen
    (``carry_innovation``, or the carried refit's own miss of its newest frame where that was
    larger, up to ``carry_innovation_max``). A marker whose fit the estimator distrusts
    (:func:`_outliers`) waits for the next ω update's refit: its window, not a refit, is what
    is wrong, and refitting every frame for it cost 26 of 300 goal ticks with 64 markers.
    Compiled."""
    if n < 0:
        return False
    if not judged:
        return True
    return n > 0 and math.sqrt(sq / n) <= bound


class TraceStatus(str, enum.Enum):
    """Whether the traces can be trusted this frame."""

    OK = "ok"
    #: Not enough frames or phase coverage yet (or no longer): wait at rest.
    WAITING = "waiting"
    #: No measurable motion: a still target (use the points themselves).
    STILL = "still"
    #: The best rate sits at the Nyquist limit π·fps: the motion may alias.
    ALIASED = "aliased"
    #: Too few markers have a trustworthy fit.
    TOO_FEW = "too_few"


@frozen
class TraceEstimate:
    """The traces' state for one frame.

    Attributes:
        status: :class:`TraceStatus`.
        fit: the trajectory fit (compensated into the current camera), or None.
        omega: estimated spin rate [rad/s]: 0 when still or unknown; on an estimate that is not
            OK it may be the search's candidate, not yet trusted.
        valid: (k,) markers whose fit is trusted.
        n_frames: frames used.
        span_s: time spanned by the frames used [s].
        refitted: True if the trajectories were fitted on this frame's window; False if the
            last fit was carried into the current camera (see ``TraceEstimator(carry=...)``).
        folded: True if the carried fit was refitted in 3D to the rays of its window and of the
            frames since (see ``TraceEstimator(fold=...)``).
    """

    status: TraceStatus
    fit: TrajectoryFit | None
    omega: float
    valid: NDArray[np.bool_]
    n_frames: int
    span_s: float
    refitted: bool = True
    folded: bool = False


class _Carried(NamedTuple):
    """The last trusted fit, kept to be carried: its world orbits (:func:`world_orbits`), its
    estimate (``refitted=False``), and the camera pose and depth estimate [m] it was made with."""

    orbits: FloatArray
    estimate: TraceEstimate
    rotation: FloatArray  # the camera pose it was made in: world <- camera rotation (3, 3)
    position: FloatArray  # and position (3,) [m]
    depth: float
    pushes: int  # frames pushed when it was made: its window is then the newest n_frames
    bound: float  # the RMS miss of the newest frame its carries may have [normalised]


@dataclass(slots=True)
class _RaySums:
    """The carried fit's window and the frames since, as :func:`ray_sums`, over ``frames``
    (added to in place as frames come, by :func:`accumulate_ray_sums`: then only A's lower
    triangle, all that the fold's solve reads, is up to date)."""

    A: FloatArray
    c: FloatArray
    frames: int


#: The ray sums of no marker: what :func:`_carry_frame` takes when there are none yet.
_NO_SUMS = _RaySums(np.zeros((0, 9, 9)), np.zeros((0, 3, 3)), -1)


class TraceEstimator:
    """Keeps the traces of k markers and fits them every frame.

    Args:
        k: number of markers.
        fps: camera frame rate [Hz]; sets the Nyquist bound ω < π·fps.
        model: ``"projective"`` (exact for a still camera) or ``"harmonic"``.
        compensate: re-express stored samples in the current camera (continuous servoing).
        omega_min: smallest spin rate searched [rad/s].
        window_revolutions: phase span of the window the trajectories are fitted on [rev].
        omega_window_revolutions: phase span of the window ω is estimated on [rev].
        max_window_s: the most history kept [s] (also the slowest rate usable: 1 rev in it).
        min_coverage: phase span a marker's samples must cover to be trusted [rad].
        min_markers: trusted markers needed.
        still_tol: sample spread below which a marker does not move [normalised].
        min_still_s: time a target must be seen not moving before it is declared still [s].
        min_window_s: the shortest window fitted [s].
        still_radius: once the target is found still, it is re-examined for motion only while
            the camera stays within this distance [m] over ``min_still_s``.
        min_revolutions: the first ω is trusted once the window spans this many revolutions.
        omega_update_s: period of the local ω refinement [s]; in between ω is held.
        omega_markers: the ω search uses at most this many markers, those with the most samples
            in its window (one rigid body has one ω; more markers cost time, not accuracy that
            matters: beyond ~8 the search time grows and its p99 exceeds a 30 fps frame).
        global_search_s: period of the full-band ω search; in between ω is tracked locally [s].
        depth_from_fit: compensate with per-sample depths from the projective fit's depth profile
            (scaled to Ẑ at the reference phase) instead of one Ẑ for all.
        carry: between ω updates (every ``omega_update_s``), carry the last trusted fit into
            the current camera instead of refitting the window: the fit's orbits in 3D (its
            depth profile at the scale of the compensation, :func:`world_orbits`) seen from
            the camera where it is now (:func:`~armservo.orbits.orbits_in_camera`). That is the
            compensation of the fitted model rather than of every sample, with the same
            depths: a few 3x3 products instead of a fit. Used with the projective model, compensation and
            ``depth_from_fit`` (the depths it needs), on frames that see a marker; otherwise
            every frame is refitted. The carried fit must also explain the frame
            (``carry_innovation``). On by default; False refits every frame.
        carry_radius: the fit is carried only while the camera stays this close to where it
            was made: ``|Δp| + Ẑ·|Δθ|`` [m], the most a point at depth Ẑ moved. Farther, the
            frames since are folded into it (``fold``), or without the fold every frame is
            refitted. Without the fold and with the innovation check (3 px), 2 cm carried a few
            more approach frames (6-27 % instead of 1-20 % on the tumbling runs) but, single
            runs being chaotic, converged later on the Panda about y (51 s instead of 25 s) and
            oblique (37 s instead of 25 s) and lost a sweep run that refitting wins.
        carry_innovation: the most the carried fit's prediction of the newest frame (at its phase
            ``ω (t - t_ref)``) may differ from the trusted markers seen, RMS [normalised; 0.005 is
            3 px at f = 600 px], for the fit to be carried; farther, the frame is refitted. A
            frame that sees a marker the carried fit does not cover (its fit not valid: new in
            view, a short arc) is refitted too. None: no check. Without it, fits were carried that
            no longer explained the images by 10-90 px: in fast approaches (where the refits miss
            the newest frame by as much) and with ω at a harmonic (at 2ω the carried phase drifts
            ~1.5 px per frame), which slowed the Panda about x (27-61 s instead of 22 s), left the
            law comparison's 15 s run at 13 mm and the edge-on satellite at 4.3 mm / 0.55°; with
            it all three are back at their refit figures. At the goal the innovation is the pixel
            noise and model error (median 0.8 px with 0.5 px noise). Phase/continuous sweep of 48
            runs (``armservo sweep --samples 48 --seeds 1 --draw random --laws phase --modes
            continuous``): 40 successes with 3 px (2 gained, none lost against never carrying,
            38), 41 without the check (4 gained, 1 lost); 8 px also gave 39-41 but left
            ``on_ellipse`` about y moving. The differences are slow runs ending near the time
            limit, which this sweep does not separate.
        carry_innovation_max: the bound of the ``carry_innovation`` check grows, up to this
            [normalised; 0.015 is 9 px at f = 600 px], to the last refit's own RMS miss of its
            newest frame, when that was larger: a carried or folded fit that misses the newest
            frame by no more than the refit missed its own is kept, since a refit would do no
            better. Where the compensation's depth is wrong (a fast approach from a far start,
            before the depth search has found the scale) the refits of the compensated window
            miss the frame they end on by several pixels, the folds, which triangulate the rays
            and compensate nothing, less: on the bench's UR5 approaches (16 and 64 markers) the
            folds missed the newest frame by 3.5-10.6 px where the refits that replaced them
            missed it by 3.5-14 px, and 24 of 100 ticks refitted; with the bound 5 and 7 do.
            The cap keeps a refit that is merely bad (markers at the edge of visibility, 50-90
            px off) from letting folds as bad through (uncapped, folds 11-45 px off were kept
            after such refits). Phase/continuous runs (the README's Status): 191 instead of 192
            of 208 converged with 9 px, 190 with 6 px. None or ``carry_innovation``: the fixed
            bound.
        settled_window_revolutions: the trajectories are fitted on up to this many revolutions
            [rev] of the frames over which the camera stayed within ``settled_radius`` [m] of
            where it is now (at least ``window_revolutions`` in any case): samples from a
            camera that barely moved carry little compensation error, and a longer window
            averages more pixel noise out, as at the goal. Values up to ``window_revolutions``
            (0, as stop-and-go servoing sets it) turn it off. At the goal with 2 px of noise at
            2 rad/s (one revolution is 94 frames) the one-revolution fits left the camera
            wandering 1-9 mm about the pose: on 64 phase/continuous runs at 1-2 rad/s and 1-2 px
            (both robots, four axes, near and far) 3 revolutions within 1 cm converged 60
            instead of 52 (none lost) and halved the final pose error (median 2.0 -> 1.0 mm, p90
            7.7 -> 3.5 mm); within 5 mm 56, within 2 mm (the goal's wander) 52; within 2 cm or
            5 revolutions 60 too. At 0.3 rad/s (32 runs) the same 27 converged, ending at a
            median 0.73 instead of 2.26 mm.
        settled_radius: see ``settled_window_revolutions`` [m].
        depth_search: at every ω update, estimate the depth the stored samples are compensated
            with (:attr:`depth_scale` x Ẑ) from the images: the window is fitted with the scale at
            ``1 / depth_step``, 1 and ``depth_step`` times the current one, and the scale whose
            compensated samples the trajectories explain best is kept (a pattern search: the step
            shrinks towards 1.02 while the current scale wins, grows back to ``depth_step`` when a
            neighbour wins by more than 1 %). One body has one depth scale: the three fits are
            of the 16 markers seen most (:data:`_DEPTH_MARKERS`), and only the scale kept is
            fitted with every marker. Samples taken from a camera that moved are
            compensated wrongly by a wrong depth, so the fit's residual tells the depth where the
            camera moved; where it did not, the three fits are alike and the scale stays. Nor is
            it searched while the camera stays within ``settled_radius`` over the window (at the
            goal: there two more fits of the settled window at every ω update put the 64-marker
            goal ticks' p90 at 14.9 ms instead of 9.9 ms, ``armservo bench`` minutes apart). Ẑ
            (the standoff of the desired view) is the true depth only at the goal: from the far
            starts the target is at 0.6-0.76 m, and the UR5's approach refits missed their own
            newest frame by 7.3 px (median; p90 27 px) against 0.9 px with the true depth
            (``armservo bench``'s approach case, 4 markers); with the search 1.7 px (p90 9.7). It
            costs two more compensated fits per ω update while the camera moves (approach p90
            1.7-1.9x). Phase/continuous runs (``armservo sweep ... --laws phase --modes
            continuous``): 16 far starts at 0.1 rad/s (``--rates 0.1 --noise 1 --offsets far
            --seeds 2``) 12 converged instead of 9 (none lost); the default sweep's 48 all either
            way; 64 at 1-2 rad/s (``--rates 1,2 --noise 1,2 --offsets near,far --seeds 1``) 59
            instead of 60 (3 gained, 4 lost); on_ellipse/continuous, whose fixed points form a
            family, 15 of the 48 instead of 20 (3 gained, 8 lost). Uncapped
            (``max_camera_speed=None``), the UR5 16-marker far start kept ω within 1.00-1.09
            instead of 0.77-1.15 rad/s and converged at 8.3 instead of 13.0 s. Continuous servoing
            only (it needs compensation).
        depth_step: the largest step of that search (> 1).
        fold: when the carried fit is refused (the camera farther than ``carry_radius`` from
            where it was made, or its prediction of the newest frame off by more than
            ``carry_innovation``), fold the frames since into it instead of refitting the
            window: its world orbits are refitted, in 3D, to the viewing rays of its window's
            samples and of every frame since (:func:`~armservo.orbits.orbits_from_rays`: a 9x9
            solve per marker on sums that each frame adds to), held towards the carried orbits
            by ``fold_prior``, and seen from the current camera; the result must explain the
            newest frame like a carried fit. The samples are not re-compensated with a depth:
            each ray stays where it was seen from, so a moving camera costs the fold nothing,
            and one that moved even triangulates the orbits. Only with ``carry``.
        fold_prior: the weight of the carried orbits in the fold [-], relative to the rays:
            ``μ = fold_prior · tr(A) / 9 = fold_prior · 4n / 9`` per entry of M for n samples
            seen (0.08 for one revolution at 1 rad/s), what fixes the depth where the camera did
            not move. > 0. With 1e-4 more folds explained their frame (the bench's UR5
            approaches: 74 and 61 of 100 and 96 ticks folded instead of 65 and 52) but 57
            instead of 59 of 64 phase/continuous runs at 1-2 rad/s converged (all four lost
            from the UR5's far start of seed 1); with 1e-2, 47 of the default sweep's 48.
    """

    def __init__(
        self,
        k: int,
        fps: float,
        *,
        model: Literal["projective", "harmonic"] = "projective",
        compensate: bool = True,
        omega_min: float = 0.05,
        window_revolutions: float = 1.0,
        omega_window_revolutions: float = 2.5,
        max_window_s: float = 60.0,
        min_coverage: float = 0.55 * math.pi,
        min_markers: int = 3,
        still_tol: float = 2e-3,
        min_still_s: float = 2.0,
        min_window_s: float = 2.0,
        still_radius: float = 0.002,
        min_revolutions: float = 0.75,
        omega_update_s: float = 0.2,
        omega_markers: int = 8,
        global_search_s: float = 2.0,
        depth_from_fit: bool = True,
        carry: bool = True,
        carry_radius: float = 0.005,
        carry_innovation: float | None = 0.005,
        carry_innovation_max: float | None = 0.015,
        settled_window_revolutions: float = 3.0,
        settled_radius: float = 0.01,
        depth_search: bool = True,
        depth_step: float = 1.25,
        fold: bool = True,
        fold_prior: float = 1e-3,
    ) -> None:
        if model not in ("projective", "harmonic"):
            raise ValueError(f"model must be 'projective' or 'harmonic', got {model!r}")
        # (math.ceil and round of these size the buffer and the windows: inf or NaN would raise
        # deep inside, at the first fit)
        positive = {"fps": fps, "omega_min": omega_min, "window_revolutions": window_revolutions,
                    "omega_window_revolutions": omega_window_revolutions,
                    "max_window_s": max_window_s, "omega_update_s": omega_update_s,
                    "global_search_s": global_search_s}
        for name, v in positive.items():
            if not 0 < v < math.inf:
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        non_negative = {"min_window_s": min_window_s, "settled_radius": settled_radius,
                        "settled_window_revolutions": settled_window_revolutions}
        for name, v in non_negative.items():
            if not 0 <= v < math.inf:
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        self.k = int(k)
        self.fps = float(fps)
        self.model = model
        self.compensate = bool(compensate)
        self.omega_min = float(omega_min)
        self.omega_max = math.pi * self.fps
        self.window_revolutions = float(window_revolutions)
        self.omega_window_revolutions = max(float(omega_window_revolutions), self.window_revolutions)
        self.min_coverage = float(min_coverage)
        self.min_markers = count(min_markers, "min_markers")
        if self.min_markers > self.k:
            raise ValueError(f"min_markers ({self.min_markers}) exceeds the {self.k} markers: no "
                             "fit could ever be trusted")
        self.still_tol = float(still_tol)
        self.min_still_s = float(min_still_s)
        self.min_frames = max(5, math.ceil(min_window_s * self.fps))
        self.still_radius = float(still_radius)
        self.min_revolutions = float(min_revolutions)
        if int(omega_markers) < 1:
            raise ValueError(f"omega_markers must be >= 1, got {omega_markers}")
        self.omega_markers = int(omega_markers)
        self.global_every = max(1, round(global_search_s / omega_update_s))
        self.local_every = max(1, round(omega_update_s * self.fps))
        self._since_global = 0
        self._since_local = 0
        self.buffer = TraceBuffer(self.k, max(2, math.ceil(max_window_s * self.fps)))
        self.depth_from_fit = bool(depth_from_fit)
        self.carry = bool(carry) and self.compensate and self.depth_from_fit \
            and model == "projective"
        self.carry_radius = float(carry_radius)
        self.carry_innovation = None if carry_innovation is None else float(carry_innovation)
        if carry_innovation_max is not None and not float(carry_innovation_max) < math.inf:
            raise ValueError(f"carry_innovation_max must be finite or None, got "
                             f"{carry_innovation_max!r}")
        self.carry_innovation_max = None if carry_innovation_max is None \
            or self.carry_innovation is None else float(carry_innovation_max)
        if not (self.carry_radius >= 0 and (self.carry_innovation is None
                                            or self.carry_innovation > 0)):
            raise ValueError(f"carry_radius must be >= 0 and carry_innovation > 0 or None, got "
                             f"{carry_radius!r} and {carry_innovation!r}")
        self.settled_window_revolutions = float(settled_window_revolutions)
        self.settled_radius = float(settled_radius)
        if not 1 < depth_step < math.inf:
            raise ValueError(f"depth_step must be finite and > 1, got {depth_step!r}")
        self.depth_search = bool(depth_search) and self.compensate
        self.depth_step = float(depth_step)
        if not 0 < fold_prior < math.inf:
            raise ValueError(f"fold_prior must be finite and > 0, got {fold_prior!r}")
        self.fold = bool(fold) and self.carry
        self.fold_prior = float(fold_prior)
        self._pushes = 0  # frames pushed since the buffer was last cleared
        self._sums: _RaySums | None = None
        self._folding = False  # the last fit carried between ω updates was folded
        self.depth_scale = 1.0  # Ẑ's factor: the compensation's depth is depth_scale x Ẑ
        self._depth_step = self.depth_step
        self._carried: _Carried | None = None
        self._omega: float | None = None
        self._omega_hint: float | None = None
        self._still = False
        # the last trusted fit, the camera it was made in, and the markers it trusted
        self._fit_prev: tuple[TrajectoryFit, pin.SE3, NDArray[np.bool_]] | None = None
        self._ref_phase: float | None = None
        self._pending: TraceEstimate | None = None  # last untrusted estimate, before ω is known
        self._since_search = 0

    def reset(self) -> None:
        """Forget all samples and the rate estimate."""
        self.buffer.clear()
        self._pending = None
        self._omega = None
        self._omega_hint = None
        self._still = False
        self._fit_prev = None
        self._ref_phase = None
        self._carried = None
        self._sums = None
        self._pushes = 0
        self._folding = False
        self.depth_scale, self._depth_step = 1.0, self.depth_step

    def clear_samples(self) -> None:
        """Forget the samples; the rate estimate becomes a mere hint for the next search, so the
        new window must again span ``min_revolutions`` before ω is trusted."""
        self.buffer.clear()
        self._fit_prev = None
        self._ref_phase = None  # (a phase of the fit just forgotten)
        self._carried = None
        self._sums = None
        self._pushes = 0
        self._folding = False
        self._pending = None
        if self._omega is not None:
            self._omega_hint = self._omega
        self._omega = None

    def push(self, t: float, xy: FloatArray, camera_pose: pin.SE3) -> None:
        """Record one frame (normalised points, NaN rows unseen)."""
        self.buffer.push(t, xy, camera_pose)
        self._pushes += 1

    def set_reference_phase(self, phase: float | None) -> None:
        """Phase [rad] of the last fit at which the markers' depth is the estimate Ẑ (the phase
        law's τ*: the desired view); None: Ẑ is the mean depth over each orbit. A refit, whose
        phase origin is its newest frame, takes it over at the same orientation of the body
        (:func:`_rephased`)."""
        self._ref_phase = phase

    def _depths(self, t: FloatArray, depth: float, markers: NDArray[np.intp] | None = None
                ) -> float | FloatArray:
        """Per-sample depths (k, n) [m] for compensation at times ``t`` (the newest ``t.size``
        frames), each along the sample's own capture ray, from the last projective fit;
        ``markers``: those rows only.

        The fit's orbits, scaled so that the depth in the camera it was made in is Ẑ at the
        reference phase, are 3D circles ``X(φ) = M u(φ)`` (:func:`world_orbits`). A sample
        captured at phase φ from the camera at ``p`` with ray ``r = R [x, y, 1]`` lies at
        ``p + Z r``; its depth is the projection ``Z = (X(φ) - p)·r / r·r`` of the orbit point on
        that ray: exact with the true Ẑ, from whatever camera the sample was taken. (The depth
        the fit gives in its own camera is wrong by the camera's displacement along the ray:
        with the camera approaching at 2 cm/s it put the fit 14 px off.)

        Where the orbit does not explain the sample (a bad or aliased fit, a wrong phase), its
        point lies off the ray and the projection is no depth at all; there, beyond
        :data:`_RAY_TOL` · Z from the ray or nearer than 5 cm, the sample keeps the fit's depth
        profile in its own camera: the homogeneous depth ``w(φ) = H[2]·[cos φ, sin φ, 1]`` of a
        projective trajectory is proportional to the marker's depth, so, scaled to Ẑ at the
        reference phase, it gets the depth profile of an oblique orbit right (markers nearer and
        farther than Ẑ), which a single Ẑ gets wrong by the orbit's whole depth range; clipped
        to 0.25-4 Ẑ. A marker the last fit does not trust (new in view, or its fit an outlier)
        would take Ẑ, the depth in the fit's camera, wrong by the camera's motion since the
        sample (150 px off after a 25 cm approach); the trusted markers' orbit depths say where
        the body was seen from in each frame, so it takes their median there, if there are
        :data:`_BODY_MARKERS` of them (with ``markers``: among those rows). All in one compiled
        call (:func:`_sample_depths`).
        """
        if not self.depth_from_fit or self._fit_prev is None:
            return depth
        fit, fit_pose, valid = self._fit_prev
        if fit.model != "projective":
            return depth
        params = fit.params
        if markers is not None:
            params, valid = params[markers], valid[markers]
        ref = self._ref_phase
        ray, p = self.buffer.rays(t.size, markers)  # the window: the newest t.size frames
        Z = np.empty(ray.shape[:2])
        _sample_depths(params, valid, np.asarray(fit_pose.rotation),
                       np.asarray(fit_pose.translation), float(depth), ref is not None,
                       0.0 if ref is None else math.cos(ref), 0.0 if ref is None else math.sin(ref),
                       fit.omega, fit.t_ref, t, ray, p, Z)
        return Z

    def _window(self, camera_pose: pin.SE3, depth: float, last: int | None,
                markers: NDArray[np.intp] | None = None) -> tuple[FloatArray, FloatArray]:
        """Times (n,) and samples (k, n, 2) of the newest ``last`` frames, compensated into
        ``camera_pose`` when compensating; ``markers``: only those rows."""
        t, xy, _ = self._masked_window(camera_pose, depth, last, markers)
        return t, xy

    def _masked_window(self, camera_pose: pin.SE3, depth: float, last: int | None,
                       markers: NDArray[np.intp] | None
                       ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_] | None]:
        """:meth:`_window` and, when compensating, the mask of the samples a fit takes (see
        :func:`_compensate`); None: the raw samples, unchecked."""
        t = self.buffer.times(last)
        if not self.compensate:
            xy = self.buffer.raw(last)
            return t, xy if markers is None else xy[markers], None
        xy, mask = self.buffer._compensated(camera_pose, self._depths(t, depth, markers), last,
                                            markers)
        return t, xy, mask

    def _fit_window(self, camera_pose: pin.SE3, depth: float, last: int, omega: float,
                    markers: NDArray[np.intp] | None = None) -> tuple[FloatArray, TrajectoryFit]:
        """The times (n,) of the newest ``last`` frames and the trajectories fitted to them at
        rate ``omega`` [rad/s], phase 0 at the newest (as :meth:`_window` then
        :func:`fit_trajectories`, without checking a window the compensation made)."""
        t, xy, mask = self._masked_window(camera_pose, depth, last, markers)
        if mask is None:
            return t, fit_trajectories(t, xy, omega, self.model, t_ref=float(t[-1]),
                                       min_coverage=self.min_coverage, still_tol=self.still_tol)
        return t, fit_window(t, xy, mask, omega, self.model, float(t[-1]), self.min_coverage,
                             self.still_tol)

    def _frames_for(self, omega: float, revolutions: float) -> int:
        """Frames covering ``revolutions`` at rate ``omega`` [rad/s], at least ``min_window_s``."""
        rev = revolutions * 2 * math.pi / omega * self.fps
        return max(math.ceil(rev), self.min_frames)

    def _still_check(self, camera_pose: pin.SE3, depth: float) -> TraceEstimate | None:
        """Once a target was found still, keep it so while the camera moves (compensation with
        a rough Ẑ would fake motion); re-examine it over the last ``min_still_s`` whenever the
        camera has stayed within ``still_radius`` of where it is. None: it moves after all."""
        last = min(len(self.buffer), max(5, math.ceil(self.min_still_s * self.fps)))
        t, xy = self._window(camera_pose, depth, last)
        fit = static_fit(t, xy)
        if not self._camera_stayed(camera_pose, last):
            return TraceEstimate(TraceStatus.STILL, fit, 0.0, fit.valid.copy(), len(t),
                                 float(t[-1] - t[0]))
        # Hysteresis: leaving "still" takes twice the motion that entering it allows, so that
        # the noise on a spread estimate does not toggle it (a target that starts spinning
        # moves far more).
        if np.all(still_markers(xy, 2.0 * self.still_tol)):
            return TraceEstimate(TraceStatus.STILL, fit, 0.0, fit.valid.copy(), len(t),
                                 float(t[-1] - t[0]))
        self._still = False
        return None

    def push_and_estimate(self, t: float, xy: FloatArray, camera_pose: pin.SE3, depth: float
                          ) -> TraceEstimate:
        """:meth:`push` then :meth:`estimate`. A frame that the carried fit explains, or the
        fold (see ``carry`` and ``fold``), which at the goal is nearly every frame, takes one
        compiled call (the same estimate)."""
        est = self._push_carried(t, xy, camera_pose)
        if est is not None:
            return est
        self.push(t, xy, camera_pose)
        return self.estimate(camera_pose, depth)

    def _push_carried(self, t: float, xy: FloatArray, camera_pose: pin.SE3
                      ) -> TraceEstimate | None:
        """The frame pushed and the carried or folded estimate of :meth:`estimate`, if the frame
        is one it would carry or fold, in one compiled call (:meth:`_carried_estimate`); else
        None, the frame not pushed (the fold's sums may hold it: the fold that :meth:`estimate`
        then tries adds nothing twice)."""
        carried, buf = self._carried, self.buffer
        if carried is None or not self._omega or self._still or self._pending is not None \
                or self._since_local + 1 >= self.local_every \
                or min(buf._n + 1, buf.capacity) < self.min_frames:
            return None
        xy = np.asarray(xy, dtype=float)
        if xy.shape != (self.k, 2):
            return None  # (push names the culprit)
        est = self._carried_estimate(carried, float(t), xy, camera_pose, write=True)
        if est is None:
            return None
        buf._advance(True)
        self._pushes += 1
        self._since_search = 0
        self._since_local += 1
        return est

    def estimate(self, camera_pose: pin.SE3, depth: float) -> TraceEstimate:
        """Fit the traces as seen from ``camera_pose`` (the current camera); ``depth`` is Ẑ [m],
        which the compensation takes times :attr:`depth_scale` (see ``depth_search``).

        Until ω is trusted, the search over the whole (growing) history runs every
        ``omega_update_s`` only, as once ω is known: between searches the last untrusted
        estimate stands. Trust comes from the span observed, which a frame barely changes,
        and a search every frame made a slow target's first revolution cost O(history²).
        """
        if self._pending is not None and self._since_search + 1 < self.local_every:
            self._since_search += 1
            t = self.buffer.times()  # until ω is known the window is the whole history
            return replace(self._pending, n_frames=len(t), span_s=float(t[-1] - t[0]))
        self._since_search = 0
        est = self._estimate(camera_pose, depth * self.depth_scale)
        self._pending = est if self._omega is None and not self._still and \
            est.status is not TraceStatus.OK else None
        return est

    def _settled_frames(self, camera_pose: pin.SE3, omega: float) -> int:
        """The newest frames, up to ``settled_window_revolutions`` at ``omega``, over which the
        camera stayed within ``settled_radius`` of where it is now (0 when the settled window is
        no longer than ``window_revolutions``)."""
        if self.settled_window_revolutions <= self.window_revolutions:
            return 0
        cap = min(self._frames_for(omega, self.settled_window_revolutions), len(self.buffer))
        away = np.flatnonzero(self.buffer.distances(camera_pose.translation, cap)
                              > self.settled_radius)
        return cap - (int(away[-1]) + 1 if away.size else 0)

    def _camera_stayed(self, camera_pose: pin.SE3, last: int, radius: float | None = None
                       ) -> bool:
        """True if the camera stayed within ``radius`` [m] (default ``still_radius``: the
        samples are then as good as uncompensated) of where it is over the newest ``last``
        frames."""
        return float(np.max(self.buffer.distances(camera_pose.translation, last))) \
            <= (self.still_radius if radius is None else radius)

    def _most_seen(self, last: int | None, count: int) -> NDArray[np.intp] | None:
        """The ``count`` markers (sorted indices) seen in the most of the newest ``last``
        frames; None when there are no more markers than that (all of them)."""
        if self.k <= count:
            return None
        seen = self.buffer.seen_counts(last)
        return np.sort(np.argsort(-seen, kind="stable")[:count])

    def _no_markers(self) -> NDArray[np.bool_]:
        """(k,) False: the ``valid`` of an estimate that trusts no marker."""
        return np.zeros(self.k, dtype=bool)

    def _estimate(self, camera_pose: pin.SE3, depth: float) -> TraceEstimate:
        n = len(self.buffer)
        if n < self.min_frames:
            return TraceEstimate(TraceStatus.WAITING, None, 0.0, self._no_markers(), n, 0.0)
        if self._still:
            still = self._still_check(camera_pose, depth)
            if still is not None:
                return still
        # ω is estimated on a long window (several passes of each marker pin down the period,
        # even for markers seen half a turn only), the trajectories on a short one (less
        # compensation error while the camera moves). Before ω is known, use all the history.
        fresh = self.buffer.newest_seen()
        self._since_local += 1
        carried, self._carried = self._carried, None  # kept only by a trusted refit
        if self._omega and fresh and carried is not None and self._since_local < self.local_every:
            self._carried = carried
            t_new, xy_new = self.buffer.newest()
            est_c = self._carried_estimate(carried, t_new, np.ascontiguousarray(xy_new),
                                           camera_pose, write=False)
            if est_c is not None:
                return est_c
            self._carried = None  # refit below; a trusted refit makes a new one
        last = self._frames_for(self._omega, self.omega_window_revolutions) if self._omega else None
        xy: FloatArray | None
        if self._omega and (not fresh or self._since_local < self.local_every):
            # (a frame seeing nothing refits: the window's samples then age out, and with
            # them the trust in the traces, as they must when the markers are gone for good)
            # ω of a rigid body is constant: between updates (and when nothing new was seen)
            # keep it and only refit the trajectories. The long window is only needed by the
            # ω search: here its times alone give n_frames and span.
            t, xy = self.buffer.times(last), None
            est = OmegaEstimate(self._omega, 0.0, FitStatus.OK, 0)
        else:
            # Only the ω search's markers are compensated over its long window: with many
            # markers, compensating them all cost as much as the search.
            subset = self._most_seen(last, self.omega_markers)
            t, xy_omega = self._window(camera_pose, depth, last, subset)
            xy = xy_omega if subset is None else None  # all markers: below, when needed
            self._since_local = 0
            # Track ω locally every frame; search the whole band now and then (and at once
            # when the local minimum leaves its bracket), which catches a wrong warm start.
            # The projective model is exact for the (compensated) still-camera image of
            # circular motion; the harmonic one biases ω by several % under perspective.
            self._since_global += 1
            local = self._omega is not None and self._since_global < self.global_every
            # Whiteness tells a still target under pixel noise only in samples from a camera
            # that stood still (compensation with a wrong depth scatters them too).
            at_rest = self._camera_stayed(camera_pose, len(t))
            est = estimate_omega(t, xy_omega, self.omega_min, self.omega_max,
                                 self._omega if self._omega is not None else self._omega_hint,
                                 model=self.model, still_tol=self.still_tol,
                                 min_coverage=self.min_coverage, local_only=local,
                                 white_still=at_rest)
            if not local:
                self._since_global = 0
        span = float(t[-1] - t[0])
        if est.status is FitStatus.STILL:
            if xy is None:  # only the ω search reports STILL: its window, every marker
                t, xy = self._window(camera_pose, depth, last)
            # Still means: seen, well, for a while. Count the frames in which enough markers
            # were seen; a target that was seen spinning must be watched for half a turn, since
            # near a face's visibility edge a marker barely moves in the image.
            well_seen = np.sum(np.all(np.isfinite(xy), axis=2), axis=0) >= self.min_markers
            needed = max(self.min_still_s, math.pi / self._omega_hint if self._omega_hint else 0.0)
            if np.count_nonzero(well_seen) < 0.8 * needed * self.fps:
                return TraceEstimate(TraceStatus.WAITING, None, 0.0, self._no_markers(), len(t),
                                     span)
            self._still = True
            fit = static_fit(t, xy)
            return TraceEstimate(TraceStatus.STILL, fit, 0.0, fit.valid.copy(), len(t), span)
        if est.status is FitStatus.ALIASED:
            return TraceEstimate(TraceStatus.ALIASED, None, est.omega, self._no_markers(), len(t),
                                 span)
        if est.status is FitStatus.TOO_FEW_SAMPLES or not math.isfinite(est.omega) or est.omega <= 0:
            return TraceEstimate(TraceStatus.WAITING, None, 0.0, self._no_markers(), len(t), span)
        omega = est.omega
        if self._omega is None:
            if xy is None:  # no ω yet: the search ran on this window; every marker
                t, xy = self._window(camera_pose, depth, last)
            # An arc of a circle fits many rates: trust ω only once the window spans enough of
            # a revolution at that rate, or at the earlier trusted rate if slower (a short
            # window can favour a wrong, faster rate that would pass the test by itself).
            slowest = min(omega, self._omega_hint) if self._omega_hint else omega
            seen = np.flatnonzero(np.any(np.all(np.isfinite(xy), axis=2), axis=0))
            # time over which something was seen: frames seeing nothing do not count
            observed = float(t[seen[-1]] - t[seen[0]]) if seen.size > 1 else 0.0
            if observed * slowest < 2 * math.pi * self.min_revolutions:
                return TraceEstimate(TraceStatus.WAITING, None, omega, self._no_markers(), len(t),
                                     span)
        need = self._frames_for(omega, self.window_revolutions)
        # Shorter than the window at hand, or settled over more of the buffer than it holds (the
        # ω search's window, or the history): take that many frames.
        settled = self._settled_frames(camera_pose, omega)
        frames = max(need, settled)
        # The depth is observable only in samples from a camera that moved, and matters only
        # there: once the camera has settled over the window (the goal), the scale is kept.
        if self.depth_search and self._since_local == 0 and self._omega is not None \
                and not self._camera_stayed(camera_pose, min(frames, len(self.buffer)),
                                            self.settled_radius):
            t, fit, depth = self._search_depth(camera_pose, depth, frames, omega)
            span = float(t[-1] - t[0])
        else:
            if need < len(t) or len(t) < min(settled, len(self.buffer)):
                t, fit = self._fit_window(camera_pose, depth, frames, omega)
                span = float(t[-1] - t[0])
            elif xy is None:
                t, fit = self._fit_window(camera_pose, depth, len(t), omega)
            else:  # (the ω search's window: every marker)
                fit = fit_trajectories(t, xy, omega, self.model, t_ref=float(t[-1]),
                                       min_coverage=self.min_coverage, still_tol=self.still_tol)
        valid = fit.valid & ~_outliers(fit.residual, fit.valid)
        if int(valid.sum()) < self.min_markers:
            covered = float(np.max(fit.coverage)) if fit.coverage.size else 0.0
            status = TraceStatus.WAITING if covered < self.min_coverage else TraceStatus.TOO_FEW
            return TraceEstimate(status, fit, omega, valid, len(t), span)
        # Only a rate that gave trusted fits becomes the warm start and sizes the window: a
        # rate from a short, early window must not lock the estimator onto its own window.
        self._omega = omega
        if self._ref_phase is not None and self._fit_prev is not None:
            self._ref_phase = _rephased(self._ref_phase, self._fit_prev[0], fit)
        self._fit_prev = fit, camera_pose.copy(), valid
        if self.carry:
            kept = TraceEstimate(TraceStatus.OK, fit, omega, valid, len(t), span, refitted=False)
            bound = self.carry_innovation or 0.0  # (None: no check, the bound unused)
            if self.carry_innovation_max is not None:  # this refit's own miss, capped
                bound = max(bound, min(self._miss(kept)[1], self.carry_innovation_max))
            self._carried = _Carried(world_orbits(fit, camera_pose, depth, self._ref_phase),
                                     kept, np.array(camera_pose.rotation),
                                     np.array(camera_pose.translation), depth, self._pushes,
                                     bound)
            self._sums = None
            if self._folding:
                # (the camera moves: the next frame will be folded in. Summing the window now,
                # on a tick that refits anyway, keeps the next one as cheap as the folds after)
                self._update_sums(len(t))
        return TraceEstimate(TraceStatus.OK, fit, omega, valid, len(t), span)

    def _search_depth(self, camera_pose: pin.SE3, depth: float, frames: int, omega: float
                      ) -> tuple[FloatArray, TrajectoryFit, float]:
        """One step of the depth search (see ``depth_search``) on the newest ``frames``: the
        times, the fit and the depth [m] of the scale kept."""
        step = self._depth_step
        # One body has one depth scale: judge it on the markers seen most (all of them when
        # there are no more), and fit every marker only at the scale kept.
        subset = self._most_seen(frames, _DEPTH_MARKERS)
        tried = []
        for factor in (1.0, 1.0 / step, step):
            t, fit = self._fit_window(camera_pose, depth * factor, frames, omega, subset)
            tried.append((factor, fit))
        # the markers every fit trusts, each weighing the same in the comparison
        use = np.logical_and.reduce([f.valid & ~_outliers(f.residual, f.valid) for _, f in tried])
        best = 0
        if int(np.count_nonzero(use)) >= self.min_markers:
            res = [float(np.mean(f.residual[use] ** 2)) for _, f in tried]
            best = int(np.argmin(res))
            if best == 0 or res[best] > (1.0 - _DEPTH_GAIN) * res[0]:
                self._depth_step = max(_DEPTH_MIN_STEP, math.sqrt(step))
                best = 0
            else:
                self._depth_step = min(self.depth_step, step * step)
            scale = min(max(self.depth_scale * tried[best][0], _DEPTH_RANGE[0]), _DEPTH_RANGE[1])
            if scale != self.depth_scale * tried[best][0]:
                best = 0  # clipped: that fit's depth is not the scale's
            else:
                self.depth_scale = scale
        factor, fit = tried[best]
        if subset is not None:
            t, fit = self._fit_window(camera_pose, depth * factor, frames, omega)
        return t, fit, depth * factor

    def _miss(self, est: TraceEstimate) -> tuple[int, float]:
        """How the estimate's fit predicts the newest frame: -1 if a marker seen is not fitted,
        else the number of trusted markers seen; and their RMS miss [normalised] (0 if none)."""
        fit = est.fit
        assert fit is not None
        xy, c, s = self._newest_at(fit)
        n, sq = _misses(fit.params, fit.model == "projective", c, s, xy, fit.valid, est.valid)
        return n, _rms(n, sq)

    def _newest_at(self, fit: TrajectoryFit) -> tuple[FloatArray, float, float]:
        """The newest frame's points (k, 2) and ``cos φ, sin φ`` of the fit's phase then."""
        t, xy = self.buffer.newest()
        phase = fit.omega * (t - fit.t_ref)
        return xy, math.cos(phase), math.sin(phase)

    def _carried_estimate(self, carried: _Carried, t: float, xy: FloatArray,
                          camera_pose: pin.SE3, write: bool) -> TraceEstimate | None:
        """The carried fit seen from the camera (see ``carry``), or else with the frames since
        folded in (see ``fold``), if it explains the newest frame (time t [s], points xy (k, 2)):
        :func:`_carry_frame`, which writes the frame into the buffer first if ``write`` (not
        advanced: the caller's); None if neither explains it (or the carried fit's window is no
        longer in the buffer)."""
        est = carried.estimate
        f = est.fit
        assert f is not None
        buf = self.buffer
        # the frame's slot and the frames pushed and stored, with it
        slot = buf._head if write else (buf._head - 1) % buf.capacity
        pushes = self._pushes + write
        stored = min(buf._n + 1, buf.capacity) if write else buf._n
        frames = est.n_frames + pushes - carried.pushes  # its window, and every frame since
        H = np.empty(carried.orbits.shape)
        verdict = _NEEDS_SUMS
        while verdict == _NEEDS_SUMS:
            sums = self._sums or _NO_SUMS
            verdict = _carry_frame(
                write, t, xy, np.asarray(camera_pose.rotation),
                np.asarray(camera_pose.translation), buf._t, buf._xy, buf._ray, buf._p, slot,
                buf.capacity, stored, carried.orbits, carried.rotation, carried.position,
                carried.depth, self.carry_radius, self.carry_innovation is not None,
                carried.bound, f.omega, f.t_ref, f.model == "projective", f.valid, est.valid,
                self.fold, frames, sums.A, sums.c, sums.frames, self.fold_prior, H)
            if verdict == _NEEDS_SUMS:
                if write:
                    return None  # (summed from the buffer, with the frame in: push, estimate)
                self._update_sums(frames)
        if verdict in (_FOLDED, _FOLD_REFUSED):
            assert self._sums is not None
            self._sums.frames = frames
        if verdict == _CARRIED:
            self._folding = False
            return self._seen(est, H, est.n_frames, est.span_s, folded=False)
        if verdict == _FOLDED:
            self._folding = True
            return self._seen(est, H, frames, t - (f.t_ref - est.span_s), folded=True)
        return None

    @staticmethod
    def _seen(est: TraceEstimate, H: FloatArray, n_frames: int, span_s: float, folded: bool
              ) -> TraceEstimate:
        """The carried estimate ``est`` with its fit's parameters replaced by ``H`` (k, 3, 3),
        the projective fit of its world orbits seen from the camera (the carried fit's rate,
        phase origin, residuals and trust)."""
        f = est.fit
        assert f is not None
        H.flags.writeable = False  # like every fit's arrays
        # (the constructors directly: dataclasses.replace costs as much as the carry itself)
        fit = TrajectoryFit(f.model, f.omega, f.t_ref, H, f.residual, f.n_samples, f.coverage,
                            f.status, f.valid)
        return TraceEstimate(est.status, fit, est.omega, est.valid, n_frames, span_s,
                             refitted=False, folded=folded)

    def _update_sums(self, frames: int) -> None:
        """The ray sums (:func:`~armservo.orbits.ray_sums`) of the newest ``frames``, at the
        carried fit's rate and phase origin: the first call after a refit sums them all, the
        later ones add the frames since."""
        assert self._carried is not None
        f = self._carried.estimate.fit
        assert f is not None
        rays, positions = self.buffer.rays(frames - (0 if self._sums is None else self._sums.frames))
        phases = f.omega * (self.buffer.times(positions.shape[0]) - f.t_ref)
        if self._sums is None:
            self._sums = _RaySums(*ray_sums(rays, positions, phases), frames)
        else:  # (the arrays are the estimator's own: added to in place)
            accumulate_ray_sums(self._sums.A, self._sums.c, rays, positions, *cos_sin(phases))
            self._sums.frames = frames
