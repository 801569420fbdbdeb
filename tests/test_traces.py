"""Feature traces: ring buffer, ego-motion compensation, trace trust and the ω estimate."""

from __future__ import annotations

import math
import re
from types import SimpleNamespace
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

import armservo.orbits as orbits_mod
import armservo.traces as traces_mod
from armservo.fits import TrajectoryFit, fit_trajectories, trajectory_points
from armservo.traces import TraceBuffer, TraceEstimator, TraceStatus

FPS = 30.0


def project(P_world: np.ndarray, pose: pin.SE3) -> np.ndarray:
    """Normalised image of world points seen from camera pose (world <- camera)."""
    X = (P_world - pose.translation) @ pose.rotation
    return X[:, :2] / X[:, 2:3]


def circle_points(t: np.ndarray, rate: float, radius: float = 0.08, depth: float = 0.5,
                  tilt: float = 0.6, stack: float = 0.01) -> np.ndarray:
    """(n, k=3, 3) world points of 3 markers on circles about a tilted axis, camera at origin;
    marker i's circle is ``i * stack`` [m] along the axis from the first."""
    axis = np.array([0.0, math.sin(tilt), math.cos(tilt)])
    u = np.cross(axis, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    c = np.array([0.02, -0.01, depth])
    offs = np.array([0.0, 2.1, 4.0])
    ph = rate * t[:, None] + offs[None, :]
    return (c + radius * (np.cos(ph)[..., None] * u + np.sin(ph)[..., None] * v)
            + stack * np.arange(3)[None, :, None] * axis)


def test_ring_buffer_keeps_the_newest_frames_in_order() -> None:
    buf = TraceBuffer(2, capacity=5)
    for i in range(8):
        buf.push(float(i), np.full((2, 2), float(i)), pin.SE3.Identity())
    assert len(buf) == 5
    np.testing.assert_array_equal(buf.times(), [3, 4, 5, 6, 7])
    np.testing.assert_array_equal(buf.times(2), [6, 7])
    assert buf.raw().shape == (2, 5, 2) and buf.raw()[0, -1, 0] == 7.0
    buf.clear()
    assert len(buf) == 0
    with pytest.raises(ValueError):
        TraceBuffer(2, capacity=1)


def test_compensation_is_exact_with_the_true_depth() -> None:
    """A static point seen from moving cameras lands where the current camera sees it."""
    rng = np.random.default_rng(0)
    P = np.array([[0.05, -0.02, 0.6], [-0.04, 0.03, 0.6]])  # same depth in the first camera
    buf = TraceBuffer(2, capacity=50)
    poses = []
    for i in range(20):
        # small motions keep the depth close to 0.6 for every camera: use pure rotations
        pose = pin.SE3(pin.exp3(rng.normal(scale=0.05, size=3)), np.zeros(3))
        poses.append(pose)
        buf.push(float(i), project(P, pose), pose)
    now = poses[-1]
    depth = np.array([(P - p.translation) @ p.rotation for p in poses])[:, :, 2].T  # (k, n)
    comp = buf.compensated(now, depth)
    np.testing.assert_allclose(comp, np.repeat(project(P, now)[:, None, :], 20, axis=1),
                               atol=1e-12)


def test_compensating_some_markers_gives_their_rows_of_the_whole_window() -> None:
    """``compensated(..., markers=idx)`` is exactly ``compensated(...)[idx]`` (scalar and
    per-sample depths), and ``seen_counts`` counts the frames each marker was seen in."""
    rng = np.random.default_rng(4)
    buf = TraceBuffer(10, 50)
    seen = np.zeros(10, dtype=int)
    for i in range(60):  # wraps around the ring
        xy = rng.normal(scale=0.1, size=(10, 2))
        hidden = rng.random(10) < 0.3
        xy[hidden] = np.nan
        if i >= 10:  # the 50 frames kept
            seen += ~hidden
        buf.push(i / 30, xy, pin.SE3(pin.exp3(rng.normal(scale=0.1, size=3)), rng.normal(scale=0.05, size=3)))
    np.testing.assert_array_equal(buf.seen_counts(), seen)
    newest = buf.raw(10)[..., 0]
    np.testing.assert_array_equal(buf.seen_counts(10), np.count_nonzero(~np.isnan(newest), axis=1))
    pose = pin.SE3(pin.exp3(np.array([0.05, -0.02, 0.1])), np.array([0.01, 0.02, -0.03]))
    idx = np.array([1, 4, 5, 9])
    for depth in (0.4, 0.4 + 0.05 * rng.random((10, 30))):
        whole = buf.compensated(pose, depth, 30)
        part = buf.compensated(pose, depth if np.ndim(depth) == 0 else depth[idx], 30, idx)
        np.testing.assert_array_equal(part, whole[idx])


def test_compensation_depths_of_another_shape_raise() -> None:
    """A depth per frame (n,), or per sample of another window, is no depth of these samples."""
    buf = TraceBuffer(3, capacity=10)
    for i in range(6):
        buf.push(float(i), np.zeros((3, 2)), pin.SE3.Identity())
    for depth in (np.ones(6), np.ones((3, 5)), np.ones((3, 6, 1))):
        with pytest.raises(ValueError, match="depth must have shape"):
            buf.compensated(pin.SE3.Identity(), depth)
    assert buf.compensated(pin.SE3.Identity(), np.ones((3, 6))).shape == (3, 6, 2)


def test_compensation_error_vanishes_when_the_camera_stands_still() -> None:
    P = np.array([[0.05, -0.02, 0.5], [-0.04, 0.03, 0.7]])
    pose = pin.SE3(np.eye(3), np.array([0.01, 0.0, 0.0]))
    buf = TraceBuffer(2, capacity=10)
    for i in range(5):
        buf.push(float(i), project(P, pose), pose)
    # a wrong depth estimate does not matter for samples taken from the current pose
    np.testing.assert_allclose(buf.compensated(pose, 0.3), buf.raw(), atol=1e-14)


def test_estimator_waits_then_trusts_a_spinning_target() -> None:
    rate = 0.8
    est = TraceEstimator(3, FPS)
    cam = pin.SE3.Identity()
    statuses = []
    t = np.arange(0, 12.0, 1 / FPS)
    pts = circle_points(t, rate)
    rng = np.random.default_rng(1)
    for i, ti in enumerate(t):
        est.push(ti, project(pts[i], cam) + rng.normal(scale=0.5 / 600, size=(3, 2)), cam)
        statuses.append(est.estimate(cam, 0.5).status)
    assert statuses[0] is TraceStatus.WAITING
    first_ok = statuses.index(TraceStatus.OK)
    # not before the window spans min_revolutions of a turn
    assert t[first_ok] >= 0.75 * 2 * math.pi / rate - 0.1
    assert all(s is TraceStatus.OK for s in statuses[first_ok:])
    final = est.estimate(cam, 0.5)
    assert abs(final.omega - rate) < 0.01 * rate
    assert final.fit is not None and final.valid.all()
    # the projective fit predicts the next positions
    pred = final.fit.predict(final.fit.phase_at(np.array([t[-1] + 0.5])))[:, 0, :]
    true = project(circle_points(np.array([t[-1] + 0.5]), rate)[0], cam)
    assert np.max(np.abs(pred - true)) < 3e-3


def test_estimator_reports_a_still_target() -> None:
    est = TraceEstimator(3, FPS)
    cam = pin.SE3.Identity()
    pts = circle_points(np.zeros(1), 0.0)[0]
    rng = np.random.default_rng(2)
    out = None
    for i in range(90):
        est.push(i / FPS, project(pts, cam) + rng.normal(scale=0.3 / 600, size=(3, 2)), cam)
        out = est.estimate(cam, 0.5)
    assert out is not None and out.status is TraceStatus.STILL and out.omega == 0.0
    np.testing.assert_allclose(out.fit.predict(0.0)[:, 0, :], project(pts, cam), atol=1e-3)


@pytest.mark.parametrize(("rms", "stays"), [(1.5, True), (4.0, False)])
def test_a_still_target_stays_still_through_a_wobble_under_twice_the_tolerance(
        rms: float, stays: bool) -> None:
    """Hysteresis: found still, a target leaves "still" only on twice the spread that entering
    it allows (``still_tol``), so that a slow wobble of the estimate (not white: the whiteness
    test does not pass it) does not toggle it; a larger one does leave it."""
    est = TraceEstimator(3, FPS)
    cam = pin.SE3.Identity()
    pts = project(circle_points(np.zeros(1), 0.0)[0], cam)
    statuses = []
    for i in range(240):
        t = i / FPS
        # a 0.5 Hz wobble along x of RMS rms x still_tol, after 90 frames at rest
        wobble = 0.0 if i < 90 else rms * est.still_tol * math.sqrt(2) * math.sin(math.pi * t)
        est.push(t, pts + np.array([wobble, 0.0]), cam)
        statuses.append(est.estimate(cam, 0.5).status)
    assert statuses[89] is TraceStatus.STILL
    assert all(s is TraceStatus.STILL for s in statuses[89:]) is stays, statuses[89:]


def test_estimator_flags_motion_at_the_nyquist_limit() -> None:
    est = TraceEstimator(3, FPS)
    cam = pin.SE3.Identity()
    rate = 0.995 * math.pi * FPS  # just below Nyquist: indistinguishable from aliasing
    t = np.arange(0, 4.0, 1 / FPS)
    pts = circle_points(t, rate)
    seen = set()
    for i, ti in enumerate(t):
        est.push(ti, project(pts[i], cam), cam)
        seen.add(est.estimate(cam, 0.5).status)
    assert TraceStatus.ALIASED in seen and TraceStatus.OK not in seen


def test_estimator_with_all_markers_hidden_keeps_waiting() -> None:
    est = TraceEstimator(3, FPS)
    cam = pin.SE3.Identity()
    for i in range(120):
        est.push(i / FPS, np.full((3, 2), np.nan), cam)
        out = est.estimate(cam, 0.5)
        assert out.status in (TraceStatus.WAITING, TraceStatus.TOO_FEW)
        assert out.fit is None or np.all(np.isfinite(out.fit.params))


def test_bad_estimator_options_raise() -> None:
    with pytest.raises(ValueError, match="model"):
        TraceEstimator(3, FPS, model="conic")
    with pytest.raises(ValueError):
        TraceEstimator(3, 0.0)


def test_before_omega_is_trusted_the_search_runs_every_update_period(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The untrusted search over the whole growing history runs every ``omega_update_s``
    (0.2 s: every 6th frame at 30 fps), not every frame; the estimate in between is the last
    one, with the frame count kept current."""
    import armservo.traces as traces

    calls: list[int] = []
    real = traces.estimate_omega

    def counting(t: np.ndarray, *a: object, **k: object) -> object:
        calls.append(len(t))
        return real(t, *a, **k)  # type: ignore[arg-type]

    monkeypatch.setattr(traces, "estimate_omega", counting)
    rate = 0.8
    est = TraceEstimator(3, FPS)
    cam = pin.SE3.Identity()
    t = np.arange(0, 4.0, 1 / FPS)  # 0.5 rev: never trusted
    pts = circle_points(t, rate)
    out = []
    for i, ti in enumerate(t):
        est.push(ti, project(pts[i], cam), cam)
        out.append(est.estimate(cam, 0.5))
    assert all(o.status is TraceStatus.WAITING for o in out)
    assert [o.n_frames for o in out] == list(range(1, len(t) + 1))
    np.testing.assert_allclose([o.span_s for o in out[est.min_frames:]],
                               t[est.min_frames:] - t[0], atol=1e-12)
    searching = len(t) - est.min_frames
    assert searching / 6 - 1 <= len(calls) <= searching / 6 + 1
    assert np.all(np.diff(calls) == 6)



def test_omega_search_uses_the_best_seen_markers_only(monkeypatch: pytest.MonkeyPatch) -> None:
    """6 markers (two copies of the 3 circles, one copy half hidden), omega_markers=3: the search
    sees the 3 fully observed markers, and ω is still right."""
    rate = 0.8
    # (fits on one revolution: the still camera's settled window would make the fits' windows
    # as long as the search's, which tells them apart below)
    est = TraceEstimator(6, FPS, omega_markers=3, settled_window_revolutions=1.0)
    cam = pin.SE3.Identity()
    t = np.arange(0, 10.0, 1 / FPS)
    pts = circle_points(t, rate)
    rows: list[int] = []
    real = traces_mod.estimate_omega

    def spy(t_: np.ndarray, xy: np.ndarray, *a, **k):  # type: ignore[no-untyped-def]
        rows.append(xy.shape[0])
        assert np.all(np.isfinite(xy[:, -1]))  # the hidden copies are not among them
        return real(t_, xy, *a, **k)

    monkeypatch.setattr(traces_mod, "estimate_omega", spy)
    compensated: list[int] = []  # markers per compensation over the ω search's window, ω known
    real_comp = TraceBuffer._compensated  # (what every compensation of the traces calls)

    def spy_comp(self: TraceBuffer, pose: pin.SE3, depth: object, last: int | None,
                 markers: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        out, mask = real_comp(self, pose, depth, last, markers)  # type: ignore[arg-type]
        if est._omega is not None and \
                out.shape[1] > 1.2 * est._frames_for(est._omega, est.window_revolutions):
            compensated.append(out.shape[0])  # more frames than a fit takes: the ω search's
        return out, mask

    monkeypatch.setattr(TraceBuffer, "_compensated", spy_comp)
    rng = np.random.default_rng(3)
    for i, ti in enumerate(t):
        xy = project(pts[i], cam)
        both = np.vstack([xy, xy + 0.01]) + rng.normal(scale=0.5 / 600, size=(6, 2))
        if i % 2:
            both[3:] = np.nan  # the copies are seen every other frame
        est.push(ti, both, cam)
        out = est.estimate(cam, 0.5)
    assert rows and set(rows) == {3}
    # only those markers are compensated over the search's window (the fits compensate all 6
    # over their shorter one)
    assert compensated and set(compensated) == {3}
    assert out.status is TraceStatus.OK and abs(out.omega - rate) < 0.01 * rate
    with pytest.raises(ValueError, match="omega_markers"):
        TraceEstimator(3, FPS, omega_markers=0)


def _orbit_fit(pose: pin.SE3, rate: float = 0.8) -> tuple[np.ndarray, TrajectoryFit]:
    """Noise-free projective fit, seen from ``pose``, of the markers of :func:`circle_points`."""
    t = np.arange(0.0, 8.0, 1 / FPS)
    pts = circle_points(t, rate)
    xy = np.stack([project(p, pose) for p in pts], axis=1)  # (k, n, 2)
    return t, fit_trajectories(t, xy, rate, "projective", t_ref=float(t[-1]))


def test_a_fit_carried_into_another_camera_is_exact_with_the_true_depth() -> None:
    """world_orbits + orbits_in_camera: the orbits seen from a camera that moved (5 cm, 0.2 rad)
    are the exact images of the 3D circles when the depth at the reference phase is right."""
    pose_a = pin.SE3(pin.exp3(np.array([0.05, -0.1, 0.02])), np.array([0.01, 0.02, -0.03]))
    pose_b = pin.SE3(pin.exp3(np.array([-0.1, 0.15, 0.05])), np.array([0.04, -0.02, 0.02]))
    t, fit = _orbit_fit(pose_a)
    assert fit.valid.all()
    ref = 1.0  # phase at which the depth is given
    t_ref = fit.t_ref + ref / fit.omega
    P_ref = circle_points(np.array([t_ref]), fit.omega)[0]
    depth = ((P_ref - pose_a.translation) @ pose_a.rotation)[:, 2]
    M = orbits_mod.world_orbits(fit, pose_a, depth, ref)
    H = orbits_mod.orbits_in_camera(M, pose_b)
    phases = fit.phase_at(t[::10])
    got = trajectory_points("projective", H, phases, tangent=False)[0]
    want = np.stack([project(p, pose_b) for p in circle_points(t[::10], fit.omega)], axis=1)
    np.testing.assert_allclose(got, want, atol=1e-9)
    # the same normalisation as a fit: unit Frobenius norm, positive H[2, 2]
    np.testing.assert_allclose(np.linalg.norm(H, axis=(1, 2)), 1.0)
    assert np.all(H[:, 2, 2] > 0)
    # M is the world orbit itself: M u(φ) is the marker's 3D position
    u = np.array([math.cos(ref), math.sin(ref), 1.0])
    np.testing.assert_allclose(M @ u, P_ref, atol=1e-9)


def test_a_fit_carried_back_to_its_own_camera_is_unchanged_whatever_the_depth() -> None:
    pose = pin.SE3(pin.exp3(np.array([0.05, -0.1, 0.02])), np.array([0.01, 0.02, -0.03]))
    _, fit = _orbit_fit(pose)
    for depth, ref in ((0.2, None), (1.5, 2.0)):
        H = orbits_mod.orbits_in_camera(orbits_mod.world_orbits(fit, pose, depth, ref), pose)
        np.testing.assert_allclose(H, fit.params, atol=1e-12)


def test_a_refit_pins_the_depth_at_the_reference_orientation_of_the_body() -> None:
    """The phase law sets τ* on each estimate's fit, whose phase origin a refit moves to its
    newest frame: the carried orbits of each refit must have the depth Ẑ at the body's
    reference orientation (here the one at t* = 3 s), not at τ* read in the new fit's phases,
    which at 2 rad/s is 0.4 rad later (the orbits' depth there was off by up to 4.4 %)."""
    rate, Zhat, t_star = 2.0, 0.5, 3.0
    t = np.arange(0, 12.0, 1 / FPS)
    pts = circle_points(t, rate, tilt=1.0)
    est = TraceEstimator(3, FPS, depth_search=False)
    cam = pin.SE3.Identity()
    worst, checked = 0.0, 0
    for i, ti in enumerate(t):
        e = est.push_and_estimate(ti, project(pts[i], cam), cam, Zhat)
        if e.status is not TraceStatus.OK:
            continue
        assert e.fit is not None
        if e.refitted and est._carried is not None and ti > 6.0:
            phase = e.fit.omega * (t_star - e.fit.t_ref)
            X = est._carried.orbits @ np.array([math.cos(phase), math.sin(phase), 1.0])
            worst, checked = max(worst, float(np.max(np.abs(X[:, 2] / Zhat - 1.0)))), checked + 1
        est.set_reference_phase(e.fit.omega * (t_star - e.fit.t_ref))  # (as the phase law)
    assert checked >= 20
    assert worst < 1e-6, f"carried orbits' depth at the reference {100 * worst:.2f} % off Ẑ"


@pytest.mark.parametrize(("old", "new", "phase", "expected"), [
    ((1.0, 2.0), (1.0, 2.2), 0.5, 0.3),  # t* = 2.5 s
    ((2.0, 5.0), (1.9, 5.2), 6.0, 1.9 * 2.8),  # t* = 8 s, the rate refined
    ((1.0, 0.0), (1.0, 1.0), 0.5, 2 * math.pi - 0.5),  # t* = 0.5 s, before the new origin
    ((0.0, 1.0), (1.0, 1.2), 1.2, 1.2),  # no rate to tell the time by: kept
])
def test_rephasing_keeps_the_time_of_the_reference(old: tuple[float, float],
                                                    new: tuple[float, float], phase: float,
                                                    expected: float) -> None:
    """(ω [rad/s], t_ref [s]) of the old and the new fit: the new phase means the same time."""
    got = traces_mod._rephased(phase, SimpleNamespace(omega=old[0], t_ref=old[1]),  # type: ignore[arg-type]
                               SimpleNamespace(omega=new[0], t_ref=new[1]))  # type: ignore[arg-type]
    assert math.isclose(got, expected, abs_tol=1e-12)


def test_between_omega_updates_the_fit_is_carried_and_matches_a_refit() -> None:
    """A camera moving at 1 cm/s toward a spinning target: with ``carry`` the estimator refits
    every ω update (0.2 s) and carries the fit in between; the carried orbits agree with a
    refit of the same window (carry=False) to a fraction of a pixel."""
    rate = 0.8
    t = np.arange(0, 16.0, 1 / FPS)
    pts = circle_points(t, rate)
    carry, refit = TraceEstimator(3, FPS, carry=True), TraceEstimator(3, FPS, carry=False)
    refitted, worst = [], 0.0
    for i, ti in enumerate(t):
        cam = pin.SE3(pin.exp3(np.array([0.0, 0.01 * ti, 0.0])),
                      np.array([0.0, 0.0, 0.01 * max(ti - 8.0, 0.0)]))
        xy = project(pts[i], cam)
        carry.push(ti, xy, cam)
        refit.push(ti, xy, cam)
        ea, eb = carry.estimate(cam, 0.5), refit.estimate(cam, 0.5)
        assert ea.status is eb.status
        assert eb.refitted
        if ea.status is not TraceStatus.OK or ti < 8.0:
            continue
        refitted.append(ea.refitted)
        assert ea.fit is not None and eb.fit is not None
        # (the carried fit keeps the phase origin t_ref of its refit: compare at equal times)
        times = ti + np.linspace(0.0, 2 * math.pi / rate, 12)
        pa, pb = ea.fit.predict(ea.fit.phase_at(times)), eb.fit.predict(eb.fit.phase_at(times))
        worst = max(worst, float(np.max(np.abs(pa - pb))))
    assert len(refitted) == 240
    # one refit per ω update (6 frames at 30 fps), carried in between
    assert 35 <= sum(refitted) <= 45 and sum(refitted) < len(refitted) / 5
    assert worst * 600 < 0.5, f"carried orbits {worst * 600:.3f} px from a refit"


def test_a_window_taken_while_approaching_along_the_axis_is_compensated_exactly() -> None:
    """A camera approaching the target along its optical axis at 2 cm/s (16 cm per turn): each
    past sample is compensated with its depth along its *own* capture ray, so with the true
    Ẑ the window lands on the current camera's orbits and so does the fit. With the depth the
    fit's profile gives from the current camera (the samples' old depths), the fit was 14 px
    off."""
    rate = 0.8
    t = np.arange(0, 16.0, 1 / FPS)
    pts = circle_points(t, rate, tilt=0.9, stack=0.0)  # one circle: one Ẑ is every marker's
    est = TraceEstimator(3, FPS)
    checked, worst = 0, 0.0
    for i, ti in enumerate(t):
        cam = pin.SE3(np.eye(3), np.array([0.0, 0.0, -0.02 * (t[-1] - ti)]))
        est.push(ti, project(pts[i], cam), cam)
        est_i = est.estimate(cam, 0.5 - cam.translation[2])  # the orbits' centre depth
        if ti < 12.0:
            continue
        assert est_i.status is TraceStatus.OK and est_i.fit is not None
        times = ti + np.linspace(0.0, 2 * math.pi / rate, 12)
        pred = est_i.fit.predict(est_i.fit.phase_at(times))
        true = np.stack([project(p, cam) for p in circle_points(times, rate, tilt=0.9, stack=0.0)],
                        axis=1)
        worst = max(worst, float(np.max(np.abs(pred - true))))
        checked += 1
    assert checked == 120
    assert abs(est_i.omega - rate) < 1e-3 * rate
    assert worst * 600 < 1.0, f"fit {worst * 600:.2f} px from the current camera's orbits"
    # the depths of some markers (the ω search's) are those rows of every marker's depths
    tw, idx = est.buffer.times(), np.array([0, 2])
    whole = est._depths(tw, 0.5, None)
    assert isinstance(whole, np.ndarray)
    np.testing.assert_array_equal(est._depths(tw, 0.5, idx), whole[idx])


def test_without_fold_a_camera_moving_farther_than_carry_radius_gets_a_refit_every_frame(
) -> None:
    rate = 0.8
    t = np.arange(0, 9.0, 1 / FPS)
    pts = circle_points(t, rate)
    est = TraceEstimator(3, FPS, carry=True, carry_radius=0.005, fold=False)
    still, moving = [], []
    for i, ti in enumerate(t):
        # 20 cm/s from 8 s on: 6.7 mm per frame, more than carry_radius
        cam = pin.SE3(np.eye(3), np.array([0.2 * max(ti - 8.0, 0.0), 0.0, 0.0]))
        est.push(ti, project(pts[i], cam), cam)
        e = est.estimate(cam, 0.5)
        if e.status is TraceStatus.OK:
            (moving if ti > 8.0 else still).append(e.refitted)
    assert len(still) > 60 and sum(still) < len(still) / 4  # carried while still
    assert len(moving) == 29 and all(moving)


def _fast_sideways(depth: float = 0.5, **options: object
                   ) -> tuple[list[tuple[bool, bool, float, float, bool]], TraceEstimator]:
    """The camera slides sideways at 20 cm/s from 8 s (6.7 mm per frame, farther than
    carry_radius) past 3 markers at 0.45-0.55 m, 0.5 px of noise, Ẑ = ``depth`` [m]. Per frame
    from 8 s: refitted, folded, the worst miss [px] of the true orbits, over the next revolution
    seen from the current camera, by the estimate's fit and by a refit of every frame
    (``carry=False``, the same ``depth_search``), and whether the fold's ray sums are ready
    (checked against sums made afresh); the estimator."""
    rate = 0.8
    t = np.arange(0, 9.0, 1 / FPS)
    pts = circle_points(t, rate)
    rng = np.random.default_rng(5)
    est = TraceEstimator(3, FPS, **options)  # type: ignore[arg-type]
    ref = TraceEstimator(3, FPS, carry=False,
                         depth_search=bool(options.get("depth_search", True)))
    out = []
    for i, ti in enumerate(t):
        cam = pin.SE3(np.eye(3), np.array([0.2 * max(ti - 8.0, 0.0), 0.0, 0.0]))
        xy = project(pts[i], cam) + rng.normal(scale=0.5 / 600, size=(3, 2))
        est.push(ti, xy, cam)
        ref.push(ti, xy, cam)
        e, r = est.estimate(cam, depth), ref.estimate(cam, depth)
        if ti <= 8.0 or e.status is not TraceStatus.OK:
            continue
        assert e.fit is not None and r.fit is not None
        if est._sums is not None:
            # the sums, kept up to date frame by frame (and made at a refit while folding), are
            # those of the whole window at the carried fit's rate and phase origin (A's lower
            # triangle: all that is kept up to date, and all that the fold's solve reads)
            assert est._carried is not None and est._carried.estimate.fit is not None
            n, f = est._sums.frames, est._carried.estimate.fit
            assert n == e.n_frames
            rays, positions = est.buffer.rays(n)
            want_A, want_c = orbits_mod.ray_sums(rays, positions,
                                                 f.omega * (est.buffer.times(n) - f.t_ref))
            np.testing.assert_allclose(np.tril(est._sums.A), np.tril(want_A), rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(est._sums.c, want_c, rtol=1e-9, atol=1e-9)
        times = ti + np.linspace(0.0, 2 * math.pi / rate, 12)
        true = np.stack([project(p, cam) for p in circle_points(times, rate)], axis=1)
        miss = [600 * float(np.max(np.abs(f.predict(f.phase_at(times)) - true)))
                for f in (e.fit, r.fit)]
        out.append((e.refitted, e.folded, *miss, est._sums is not None))
    return out, est


def test_a_camera_moving_fast_folds_the_new_frames_into_the_carried_fit() -> None:
    """Where the carried fit is refused (the camera 6.7 mm per frame from where it was made),
    the fold refits its orbits in 3D to the rays of its window and of the frames since: only
    the ω updates refit in the image. The rays stay where they were seen from, so the folded
    fits follow the true orbits better than refits of samples compensated with the rough Ẑ
    (which miss them by ever more as the camera moves: 8 px after 18 cm)."""
    ticks, est = _fast_sideways()
    assert len(ticks) == 29
    folded = [(fold, ref) for refitted, is_folded, fold, ref, _ in ticks if not refitted]
    assert all(is_folded for refitted, is_folded, *_ in ticks if not refitted)
    assert len(folded) >= 22, ticks  # 5 of every 6 frames
    # the refits while folding sum their window at once, for the next frame's fold
    assert any(refitted and summed for refitted, _, _, _, summed in ticks)
    est.clear_samples()  # forgets the sums with the samples (as reset does)
    assert est._sums is None and est._carried is None and not est._folding
    fold, ref = np.array(folded).T
    assert fold.max() < 4.0 and ref.max() > 6.0, (fold.max(), ref.max())
    assert np.median(fold) < 0.6 * np.median(ref), (np.median(fold), np.median(ref))
    # the window is no longer in the buffer: refit (a buffer of one window, no room for more)
    ticks, _ = _fast_sideways(max_window_s=236 / FPS)
    assert len(ticks) == 29 and all(refitted and not f for refitted, f, *_ in ticks)


def test_a_fold_that_misses_the_newest_frame_less_than_the_last_refit_did_is_kept() -> None:
    """With Ẑ 20 % too far (0.6 m for markers at 0.45-0.55 m, the depth search off) the refits
    of the compensated window miss their own newest frame by 4-22 px as the camera slides by,
    more than ``carry_innovation`` (3 px), and the folds by less, but by more than 3 px too:
    with the fixed bound nearly every frame refits. A fold that misses the newest frame by no
    more than the last refit missed its own (up to ``carry_innovation_max``, 9 px) is kept: a
    third of the refits, and the fits follow the true orbits better. With the true Ẑ the folds
    miss by under 3 px: nothing changes."""
    fixed, _ = _fast_sideways(0.6, depth_search=False, carry_innovation_max=None)
    kept, _ = _fast_sideways(0.6, depth_search=False)
    assert len(fixed) == len(kept) == 29
    assert sum(r for r, *_ in fixed) >= 25
    assert sum(r for r, *_ in kept) <= 10
    assert all(f for r, f, *_ in kept if not r)
    miss_fixed, miss_kept = (np.median([m for _, _, m, *_ in ticks]) for ticks in (fixed, kept))
    assert miss_kept < 0.7 * miss_fixed, (miss_kept, miss_fixed)
    # with the true Ẑ every fold is within carry_innovation: the same fits either way
    a, _ = _fast_sideways(carry_innovation_max=None)
    b, _ = _fast_sideways()
    assert a == b


@pytest.mark.parametrize("bad", [math.inf, math.nan])
def test_a_bad_carry_innovation_max_is_rejected(bad: float) -> None:
    with pytest.raises(ValueError, match="carry_innovation_max must be finite or None"):
        TraceEstimator(3, FPS, carry_innovation_max=bad)


def test_frames_that_see_nothing_are_refitted_not_carried() -> None:
    """A carried fit would stay trusted forever once the markers are gone: blind frames refit,
    so the window's samples age out (DESIGN §3)."""
    rate = 0.8
    t = np.arange(0, 10.0, 1 / FPS)
    pts = circle_points(t, rate)
    est = TraceEstimator(3, FPS, carry=True)
    cam = pin.SE3.Identity()
    blind = []
    for i, ti in enumerate(t):
        xy = project(pts[i], cam) if ti < 9.0 else np.full((3, 2), np.nan)
        est.push(ti, xy, cam)
        e = est.estimate(cam, 0.5)
        if ti >= 9.0:
            blind.append(e.refitted)
    assert len(blind) == 30 and all(blind)


def test_a_carried_fit_that_does_not_explain_the_newest_frame_is_refitted() -> None:
    """Innovation check: between ω updates the carried fit predicts where each marker is now
    (phase ω (t - t_ref)); a frame 10 px away from that prediction gets a refit, and so does a
    frame seeing a marker the carried fit does not trust."""
    rate = 0.8
    t = np.arange(0, 10.0, 1 / FPS)
    pts = circle_points(t, rate)
    cam = pin.SE3.Identity()
    for gate, expect in ((0.005, True), (None, False)):
        est = TraceEstimator(3, FPS, carry=True, carry_innovation=gate)
        jumped, clean = [], []
        prev_refit, prev_bad, turn = True, False, 0
        for i, ti in enumerate(t):
            xy = project(pts[i], cam)
            # the frame after a refit (an ω update carries nothing), every other time
            bad = False
            if ti >= 8.0 and prev_refit and not prev_bad:
                turn += 1
                bad = turn % 2 == 0
            if bad:
                xy = xy + 10.0 / 600.0  # every marker 10 px off (a wrong detection)
            est.push(ti, xy, cam)
            e = est.estimate(cam, 0.5)
            prev_refit, prev_bad = e.refitted, bad
            if ti >= 8.0 and e.status is TraceStatus.OK:
                (jumped if bad else clean).append(e.refitted)
        assert len(jumped) >= 4 and all(r is expect for r in jumped)
        assert sum(clean) < len(clean) / 2  # still carried when the frame agrees
    # a marker seen for the first time is not in the carried fit: refit until it is trusted
    t = np.arange(0, 13.0, 1 / FPS)
    pts4 = np.concatenate([circle_points(t, rate), circle_points(t + 1.0, rate)[:, :1]], axis=1)
    est = TraceEstimator(4, FPS, carry=True)
    appeared = []
    for i, ti in enumerate(t):
        xy = project(pts4[i], cam)
        if ti < 9.0:
            xy[3] = np.nan
        est.push(ti, xy, cam)
        e = est.estimate(cam, 0.5)
        if ti >= 9.0 and e.status is TraceStatus.OK:
            appeared.append((e.refitted, bool(e.valid[3])))
    untrusted = [r for r, v in appeared if not v]
    trusted = [r for r, v in appeared if v]
    assert len(untrusted) > 30 and all(untrusted)
    assert len(trusted) > 30 and sum(trusted) < len(trusted) / 2


@pytest.mark.parametrize("options", [{"carry_innovation": 0.0}, {"carry_innovation": -1e-3},
                                     {"carry_radius": -0.01}])
def test_bad_carry_options_are_rejected(options: dict[str, float]) -> None:
    with pytest.raises(ValueError, match="carry_radius must be >= 0 and carry_innovation > 0"):
        TraceEstimator(3, FPS, **options)  # type: ignore[arg-type]


@pytest.mark.parametrize("bad", [0.0, -1.0, math.inf, math.nan])
def test_a_bad_fold_prior_is_rejected(bad: float) -> None:
    with pytest.raises(ValueError, match="fold_prior must be finite and > 0"):
        TraceEstimator(3, FPS, fold_prior=bad)
    assert not TraceEstimator(3, FPS, carry=False).fold  # the fold refines a carried fit


def _many(residual: list[float], n: int = 8) -> list[float]:
    """``residual`` after n trusted markers of residual 1e-3 [normalised] (a body median)."""
    return [1e-3] * n + residual


@pytest.mark.parametrize(("residual", "valid", "expected"), [
    # a fit 20x the median and above the floor: an outlier
    (_many([2e-2]), [1] * 9, [0] * 8 + [1]),
    # the median is taken over the trusted markers only (9e-2 not trusted, not counted)
    (_many([9e-2, 2e-2]), [1] * 8 + [0, 1], [0] * 9 + [1]),
    # 40x a near-exact median, yet under the floor (3 px at f = 600 px): no outlier
    ([1e-4] * 8 + [4e-3], [1] * 9, [0] * 9),
    # under 5x the median: none
    (_many([4.9e-3]), [1] * 9, [0] * 9),
    # fewer than _BODY_MARKERS trusted markers: no body to judge by
    (_many([5e-2], n=6), [1] * 7, [0] * 7),
])
def test_outlier_fits_are_those_far_above_the_trusted_median(
        residual: list[float], valid: list[int], expected: list[int]) -> None:
    assert traces_mod._BODY_MARKERS == 8
    got = traces_mod._outliers(np.array(residual), np.array(valid, dtype=bool))
    np.testing.assert_array_equal(got, np.array(expected, dtype=bool))


def _twelve(t: np.ndarray, rate: float, **kwargs: float) -> np.ndarray:
    """(n, 12, 3) world points: four sets of :func:`circle_points`, a quarter turn apart, on
    circles of 5-8 cm."""
    return np.concatenate([circle_points(t + j * math.pi / (2 * rate), rate,
                                         radius=0.08 - 0.01 * j, **kwargs)
                           for j in range(4)], axis=1)


def test_a_marker_whose_fit_misses_its_samples_is_not_trusted() -> None:
    """Twelve markers of one spinning body seen by a still camera; one marker's image jumps by
    18 px RMS from frame to frame (a wrong track). Its fit covers the whole orbit, so the fit
    itself calls it OK; the estimator does not trust it (its residual is ~35x the others'),
    and records it untrusted for the next compensation's depths (``_fit_prev``). Seen every
    frame, it does not make every frame a refit: the fit is still carried between ω updates
    (the innovation is judged on the trusted markers)."""
    rate = 0.8
    t = np.arange(0, 10.0, 1 / FPS)
    pts = _twelve(t, rate)
    est = TraceEstimator(12, FPS)
    cam = pin.SE3.Identity()
    rng = np.random.default_rng(3)
    refitted = []
    for i, ti in enumerate(t):
        xy = project(pts[i], cam) + rng.normal(scale=0.5 / 600, size=(12, 2))
        xy[11] += rng.normal(scale=0.03, size=2)
        est.push(ti, xy, cam)
        out = est.estimate(cam, 0.5)
        refitted.append(out.refitted)
    assert sum(refitted[-60:]) <= 12  # the ω updates (every 6 frames), not 60
    assert out.status is TraceStatus.OK and out.fit is not None
    assert out.fit.valid.all()  # the fit's own verdict: every arc covered
    assert out.fit.residual[11] > 20 * np.median(out.fit.residual[:11])
    np.testing.assert_array_equal(out.valid, [True] * 11 + [False])
    assert est._fit_prev is not None
    np.testing.assert_array_equal(est._fit_prev[2], out.valid)


def test_an_untrusted_marker_takes_the_trusted_markers_depth_in_each_frame() -> None:
    """A camera approaching along its optical axis at 2 cm/s, markers on circles facing it:
    every marker is at the same depth in each frame, 0.5 m + the camera's distance back then.
    A marker without a trusted orbit gets, per sample, the median orbit depth of the trusted
    markers in that frame, i.e. its true depth; Ẑ (the depth now) was 16 cm off for the
    oldest samples of the window. With fewer than 8 trusted markers it keeps Ẑ."""
    rate = 0.8
    t = np.arange(0, 12.0, 1 / FPS)
    pts = _twelve(t, rate, tilt=0.0, stack=0.0)
    est = TraceEstimator(12, FPS)

    def camera(ti: float) -> pin.SE3:
        return pin.SE3(np.eye(3), np.array([0.0, 0.0, -0.02 * (t[-1] - ti)]))

    for i, ti in enumerate(t):
        est.push(ti, project(pts[i], camera(ti)), camera(ti))
        out = est.estimate(camera(ti), 0.5)
    assert out.status is TraceStatus.OK and out.valid.all()
    assert est._fit_prev is not None
    fit, pose, _ = est._fit_prev
    tw = est.buffer.times(out.n_frames)
    # (the orbits are at depth Ẑ = 0.5 m from the camera of the last refit, up to 5 frames ago)
    true = 0.5 + float(pose.translation[2]) + 0.02 * (t[-1] - tw)
    trusted = est._depths(tw, 0.5)
    assert isinstance(trusted, np.ndarray)
    np.testing.assert_allclose(trusted, np.broadcast_to(true, trusted.shape), atol=2e-3)
    lost = np.zeros(12, dtype=bool)
    lost[[3, 11]] = True  # 10 trusted
    est._fit_prev = fit, pose, ~lost
    depths = est._depths(tw, 0.5)
    assert isinstance(depths, np.ndarray)
    np.testing.assert_array_equal(depths[~lost], trusted[~lost])
    for m in (3, 11):
        np.testing.assert_array_equal(depths[m], np.median(trusted[~lost], axis=0))
        np.testing.assert_allclose(depths[m], true, atol=2e-3)
    assert float(np.max(true)) - 0.5 > 0.15  # what Ẑ would have been off by
    lost[:5] = True  # 7 trusted: too few to stand for the body; the lost keep Ẑ
    est._fit_prev = fit, pose, ~lost
    depths = est._depths(tw, 0.5)
    assert isinstance(depths, np.ndarray)
    np.testing.assert_array_equal(depths[~lost], trusted[~lost])
    np.testing.assert_allclose(depths[lost], 0.5)


def _settling_run(seed: int = 4, **options: float) -> tuple[list[int], TrajectoryFit]:
    """3 markers at 0.8 rad/s (1 rev = 236 frames) with 1 px of noise; the camera stands still,
    moves 3 cm between 10 and 10.5 s, then stands still until 30 s. The frames each frame's fit
    used (0 until trusted), by frame, and the last fit."""
    rate = 0.8
    t = np.arange(0, 30.0, 1 / FPS)
    pts = circle_points(t, rate)
    rng = np.random.default_rng(seed)
    est = TraceEstimator(3, FPS, carry=False, **options)  # type: ignore[arg-type]
    frames = []
    for i, ti in enumerate(t):
        cam = pin.SE3(np.eye(3), np.array([0.06 * min(max(ti - 10.0, 0.0), 0.5), 0.0, 0.0]))
        est.push(ti, project(pts[i], cam) + rng.normal(scale=1 / 600, size=(3, 2)), cam)
        e = est.estimate(cam, 0.5)
        frames.append(e.n_frames if e.status is TraceStatus.OK else 0)
    assert e.fit is not None
    return frames, e.fit


def test_a_settled_camera_fits_the_frames_since_it_stopped() -> None:
    rev = math.ceil(2 * math.pi / 0.8 * FPS)  # 236
    frames, _ = _settling_run()
    # still since the start: all of the history, more than one revolution
    assert frames[270] == 271  # at 9 s
    # 1.5 s after the move: the frames since are fewer than a revolution, which is the window
    assert frames[360] == rev
    # at the end: the 590 frames since the camera came within settled_radius (1 cm) of where it
    # stopped, at 10.33 s (under the 3-revolution cap, 707)
    assert frames[-1] == 590
    short, _ = _settling_run(settled_window_revolutions=1.0)
    assert {short[270], short[360], short[-1]} == {rev}


def test_a_settled_window_averages_the_pixel_noise_out() -> None:
    """Over the last 6 s, RMS error of the last fit against the true traces: 2.5 times the
    samples should give 0.63 times the error; three seeds gave 0.60 (0.51-0.70)."""
    tt = np.arange(24.0, 30.0, 0.1)
    cam = pin.SE3(np.eye(3), np.array([0.03, 0.0, 0.0]))
    true = np.stack([project(p, cam) for p in circle_points(tt, 0.8)], axis=1)
    err = {}
    for revs in (3.0, 1.0):
        sq = 0.0
        for seed in range(3):
            fit = _settling_run(seed, settled_window_revolutions=revs)[1]
            sq += float(np.mean((fit.predict(fit.phase_at(tt)) - true) ** 2))
        err[revs] = math.sqrt(sq / 3)
    assert err[3.0] < 0.8 * err[1.0], {r: e * 600 for r, e in err.items()}  # [px]


@pytest.mark.parametrize("name, bad, rule", [
    ("settled_window_revolutions", -1.0, ">= 0"), ("settled_window_revolutions", math.inf, ">= 0"),
    ("settled_radius", -1e-3, ">= 0"), ("settled_radius", math.nan, ">= 0"),
    ("min_window_s", -1.0, ">= 0"), ("window_revolutions", math.inf, "> 0"),
    ("omega_window_revolutions", 0.0, "> 0"), ("max_window_s", math.nan, "> 0"),
    ("omega_update_s", 0.0, "> 0"), ("global_search_s", math.inf, "> 0"),
    ("omega_min", -0.1, "> 0"), ("depth_step", 1.0, "> 1"), ("depth_step", math.inf, "> 1")])
def test_bad_window_options_are_rejected_naming_them(name: str, bad: float, rule: str) -> None:
    with pytest.raises(ValueError, match=re.escape(f"{name} must be finite and {rule}, got {bad!r}")):
        TraceEstimator(3, FPS, **{name: bad})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^fps must be finite and > 0"):
        TraceEstimator(3, math.inf)


def _depth_run(search: bool, true_depth: float = 0.6, guess: float = 0.4
               ) -> tuple[TraceEstimator, list[TraceStatus], list[float]]:
    """3 markers at 1 rad/s about 0.6 m away, 0.5 px of noise, compensated with Ẑ = 0.4 m: the
    camera stands still while ω is found (0.75 rev, 4.7 s), then moves sideways at 4 cm/s from
    6 to 10 s and back until 14 s. The estimator and, every frame from 8 s, the status and the
    fit's miss of the true newest image [px] (NaN without a fit)."""
    rate = 1.0
    t = np.arange(0, 14.0, 1 / FPS)
    pts = circle_points(t, rate, depth=true_depth)
    rng = np.random.default_rng(2)
    est = TraceEstimator(3, FPS, depth_search=search)
    statuses, miss = [], []
    for i, ti in enumerate(t):
        x = 0.04 * (min(max(ti - 6.0, 0.0), 4.0) - max(ti - 10.0, 0.0))
        cam = pin.SE3(np.eye(3), np.array([x, 0.0, 0.0]))
        true = project(pts[i], cam)
        est.push(ti, true + rng.normal(scale=0.5 / 600, size=(3, 2)), cam)
        e = est.estimate(cam, guess)
        if ti >= 8.0:
            statuses.append(e.status)
            d = e.fit.predict(e.fit.phase_at(ti))[:, 0] - true if e.fit is not None else np.nan
            miss.append(600 * float(np.sqrt(np.mean(d ** 2))))
    return est, statuses, miss


def test_the_depth_search_finds_the_depth_from_a_moving_camera() -> None:
    """Ẑ (0.4 m) is 2/3 of the true depth; while the camera moves, the search brings the
    compensation's depth to the markers' (mean orbit depths 0.60-0.62 m) within a second, and
    the fits, of samples compensated with it, explain the newest frame to the pixel noise.
    Without it the samples compensated with 0.4 m stray ever farther as the camera moves (fit
    residuals 6-190 px), and one marker after another is distrusted."""
    est, statuses, miss = _depth_run(search=True)
    assert 0.58 < 0.4 * est.depth_scale < 0.64, est.depth_scale
    assert set(statuses) == {TraceStatus.OK} and np.median(miss) < 1.0, np.median(miss)
    fixed, statuses_fixed, miss_fixed = _depth_run(search=False)
    assert fixed.depth_scale == 1.0
    assert TraceStatus.TOO_FEW in statuses_fixed and np.nanmedian(miss_fixed) > 5.0
    est.reset()
    assert est.depth_scale == 1.0


def test_the_depth_search_judges_on_the_markers_seen_most_and_fits_them_all() -> None:
    """With more than 16 markers the three scales are judged on the 16 seen most (the four
    markers hidden in every other frame are left out), and only the scale kept is fitted with
    every marker; the depth is found as with few markers (0.6 m, Ẑ = 0.4 m)."""
    k, rate = 20, 1.0
    t = np.arange(0, 12.0, 1 / FPS)
    axis = np.array([0.0, math.sin(0.6), math.cos(0.6)])
    u = np.cross(axis, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    ph = rate * t[:, None] + np.linspace(0.0, 2 * np.pi, k, endpoint=False)[None, :]
    radius = np.linspace(0.04, 0.09, k)[None, :, None]
    pts = np.array([0.02, -0.01, 0.6]) + radius * (np.cos(ph)[..., None] * u
                                                  + np.sin(ph)[..., None] * v)
    rng = np.random.default_rng(4)
    est = TraceEstimator(k, FPS)
    searches: list[list[Any]] = []  # the markers of each fit of each search
    inside = [False]
    fit_window, search_depth = est._fit_window, est._search_depth

    def spy_fit(*args: Any) -> Any:
        if inside[0]:
            searches[-1].append(args[4] if len(args) > 4 else None)
        return fit_window(*args)

    def spy_search(*args: Any) -> Any:
        searches.append([])
        inside[0] = True
        try:
            return search_depth(*args)
        finally:
            inside[0] = False

    est._fit_window, est._search_depth = spy_fit, spy_search  # type: ignore[method-assign]
    for i, ti in enumerate(t):
        x = 0.04 * (min(max(ti - 6.0, 0.0), 4.0) - max(ti - 10.0, 0.0))
        cam = pin.SE3(np.eye(3), np.array([x, 0.0, 0.0]))
        xy = project(pts[i], cam) + rng.normal(scale=0.5 / 600, size=(k, 2))
        if i % 2:
            xy[:4] = np.nan
        est.push(ti, xy, cam)
        est.estimate(cam, 0.4)
    assert len(searches) >= 5
    for calls in searches:
        assert len(calls) == 4 and calls[3] is None
        for markers in calls[:3]:
            assert markers is not None
            np.testing.assert_array_equal(markers, np.arange(4, k))
    assert 0.58 < 0.4 * est.depth_scale < 0.64, est.depth_scale


def test_the_depth_search_leaves_the_depth_where_the_camera_did_not_move() -> None:
    """From a still camera the depth is not observable: every compensated window is the raw one
    (and in stop-and-go servoing, which does not compensate, the search is off)."""
    t = np.arange(0, 10.0, 1 / FPS)
    pts = circle_points(t, 1.0, depth=0.6)
    rng = np.random.default_rng(3)
    est = TraceEstimator(3, FPS)
    cam = pin.SE3(np.eye(3), np.array([0.01, 0.0, 0.0]))
    for i, ti in enumerate(t):
        est.push(ti, project(pts[i], cam) + rng.normal(scale=1 / 600, size=(3, 2)), cam)
        assert est.estimate(cam, 0.4).status in (TraceStatus.WAITING, TraceStatus.OK)
    assert est.depth_scale == 1.0
    assert TraceEstimator(3, FPS).depth_search and not TraceEstimator(3, FPS, compensate=False).depth_search


def _same_estimates(a: traces_mod.TraceEstimate, b: traces_mod.TraceEstimate) -> None:
    assert (a.status, a.omega, a.n_frames, a.span_s, a.refitted, a.folded) == \
        (b.status, b.omega, b.n_frames, b.span_s, b.refitted, b.folded)
    np.testing.assert_array_equal(a.valid, b.valid)
    assert (a.fit is None) == (b.fit is None)
    if a.fit is not None and b.fit is not None:
        assert (a.fit.model, a.fit.omega, a.fit.t_ref) == (b.fit.model, b.fit.omega, b.fit.t_ref)
        for x, y in ((a.fit.params, b.fit.params), (a.fit.residual, b.fit.residual),
                     (a.fit.valid, b.fit.valid)):
            np.testing.assert_array_equal(x, y)
        assert not a.fit.params.flags.writeable


@pytest.mark.parametrize("stream", ["sideways", "sideways_no_gate", "sideways_jumps", "blind",
                                    "jumps", "appearing", "no_fold"])
def test_push_and_estimate_is_push_then_estimate_bit_for_bit(
        stream: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """:meth:`TraceEstimator.push_and_estimate`, which writes the frame in the carried fit's
    compiled judge (no push), gives the estimates push and estimate give, bit for bit, on
    streams that carry, fold, refuse folds, sum a fold's window first, go blind, jump off the
    carried fit and show a marker the fit does not have (each verdict seen)."""
    verdicts: list[int] = []
    kernel = traces_mod._carry_frame

    def counting(*args: object) -> int:
        verdicts.append(kernel(*args))
        return verdicts[-1]

    monkeypatch.setattr(traces_mod, "_carry_frame", counting)
    rate = 0.8
    t = np.arange(0, 11.0, 1 / FPS)
    k = 4 if stream == "appearing" else 3
    pts = circle_points(t, rate)
    if k == 4:
        pts = np.concatenate([pts, circle_points(t + 1.0, rate)[:, :1]], axis=1)
    options: dict[str, object] = {"carry_innovation": None} if stream == "sideways_no_gate" \
        else {"fold": False} if stream == "no_fold" else {}
    one, two = (TraceEstimator(k, FPS, **options) for _ in range(2))  # type: ignore[arg-type]
    rng = np.random.default_rng(7)
    for i, ti in enumerate(t):
        moving = stream in ("sideways", "sideways_no_gate", "sideways_jumps", "no_fold")
        cam = pin.SE3(np.eye(3), np.array([0.2 * max(ti - 8.0, 0.0) if moving else 0.0,
                                           0.01 * ti, 0.0]))
        xy = project(pts[i], cam) + rng.normal(scale=0.5 / 600, size=(k, 2))
        if stream == "blind" and 9.05 <= ti < 9.5:
            xy[:] = np.nan
        if stream in ("jumps", "sideways_jumps") and ti >= 8.0 and i % 7 == 0:
            xy = xy + 10.0 / 600.0
        if stream == "appearing" and ti < 9.0:
            xy[3] = np.nan
        a = one.push_and_estimate(ti, xy, cam, 0.5)
        two.push(ti, xy, cam)
        _same_estimates(a, two.estimate(cam, 0.5))
    np.testing.assert_array_equal(one.buffer.raw(), two.buffer.raw())
    assert one._pushes == two._pushes and len(one.buffer) == len(two.buffer)
    seen = set(verdicts)
    assert traces_mod._CARRIED in seen
    if stream in ("sideways", "sideways_no_gate", "sideways_jumps"):
        # (the first fold after the camera starts moving sums its window first)
        assert {traces_mod._FOLDED, traces_mod._NEEDS_SUMS} <= seen
    if stream == "sideways_jumps":  # a fold that does not explain its frame
        assert traces_mod._FOLD_REFUSED in seen
    if stream in ("jumps", "appearing", "no_fold"):
        assert seen - {traces_mod._CARRIED}, seen  # frames it refused
