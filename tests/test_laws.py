"""Error laws: registry, the phase-aligned task against finite differences of the true projected
geometry, and the symmetry it leaves."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from armservo.fits import FitStatus, TrajectoryFit, trajectory_points
from armservo.interaction import point_interaction
from armservo.laws import LAWS, ClassicLaw, LawInput, LawStatus, make_law
from armservo.laws.phase import PhaseLaw, align_phase, phase_task
from armservo.orbits import orbits_in_camera
from armservo.traces import TraceEstimate, TraceStatus

# A rigid body of 4 markers spinning about an oblique axis through c, seen by a camera at the
# origin (camera frame = world frame at the nominal pose).
AXIS = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
CENTRE = np.array([0.03, -0.02, 0.55])
BODY = np.array([[0.08, 0.0, 0.1], [0.0, 0.08, 0.1], [-0.08, 0.0, 0.1], [0.0, -0.06, 0.12]])


def markers_at(phase: np.ndarray) -> np.ndarray:
    """(m, p, 3) world positions of the markers at spin phases (p,)."""
    R = np.array([pin.exp3(AXIS * ph) for ph in phase])  # (p, 3, 3)
    return CENTRE + np.einsum("pij,mj->mpi", R, BODY)


def true_models(pose: pin.SE3):
    """Exact images x̂(τ) (m, p, 2) of the markers seen from ``pose``, from their positions."""

    def predict(tau: np.ndarray) -> np.ndarray:
        X = (markers_at(np.atleast_1d(tau)) - pose.translation) @ pose.rotation
        return X[..., :2] / X[..., 2:3]

    return predict


def true_params(pose: pin.SE3) -> np.ndarray:
    """The markers' exact projective trajectories (m, 3, 3) seen from ``pose``: marker b moves on
    ``X(φ) = c + (b - b∥) cos φ + (a × b) sin φ + b∥`` (Rodrigues, b∥ = (a·b) a), i.e.
    ``X = M u(φ)`` with ``M = [b - b∥, a × b, c + b∥]``, imaged as ``H ∝ Rᵀ(M - p e₃ᵀ)``."""
    M = np.empty((len(BODY), 3, 3))
    for i, b in enumerate(BODY):
        par = (AXIS @ b) * AXIS
        M[i] = np.column_stack([b - par, np.cross(AXIS, b), CENTRE + par])
    return orbits_in_camera(M, pose)


def depths(pose: pin.SE3, tau: float) -> np.ndarray:
    X = (markers_at(np.array([tau]))[:, 0] - pose.translation) @ pose.rotation
    return X[:, 2]


def phase_error(pose: pin.SE3, desired: np.ndarray) -> np.ndarray:
    return phase_task("projective", true_params(pose), desired, 0.5, grid=360)[2]


@pytest.fixture(scope="module")
def desired() -> np.ndarray:
    predict = true_models(pin.SE3.Identity())
    rng = np.random.default_rng(0)
    return predict(np.array([1.1]))[:, 0, :] + rng.normal(scale=1e-5, size=(4, 2))


def test_align_phase_finds_the_known_phase() -> None:
    predict, params = true_models(pin.SE3.Identity()), true_params(pin.SE3.Identity())
    np.testing.assert_allclose(trajectory_points("projective", params, np.linspace(0, 6, 7))[0],
                               predict(np.linspace(0, 6, 7)), atol=1e-12)
    for tau0 in (0.0, 1.0, 3.0, 5.9):
        s_star = predict(np.array([tau0]))[:, 0, :]
        tau = align_phase("projective", params, s_star, grid=72)
        assert abs((tau - tau0 + math.pi) % (2 * math.pi) - math.pi) < 1e-8


def test_phase_interaction_matrix_matches_finite_differences(desired: np.ndarray) -> None:
    """With the true depths, L = (I - t̂t̂ᵀ) L_points(x̂(τ*), Z) is the Jacobian of the
    phase-aligned error w.r.t. the camera twist (τ* re-optimised at every perturbed pose).
    Exact at zero residual (envelope theorem); the 1e-5 residual here leaves ~1e-5 relative."""
    pose = pin.SE3.Identity()
    params = true_params(pose)
    tau, _x_hat, _e, _ = phase_task("projective", params, desired, 0.5, grid=360)
    _, _, _, L = phase_task("projective", params, desired, depths(pose, tau), grid=360)
    eps = 1e-6
    for i in range(6):
        xi = np.zeros(6)
        xi[i] = eps
        ep = phase_error(pose * pin.exp6(xi), desired)
        em = phase_error(pose * pin.exp6(-xi), desired)
        fd = (ep - em) / (2 * eps)
        np.testing.assert_allclose(L[:, i], fd, atol=1e-4 * max(1.0, np.abs(fd).max()))


def test_phase_matrix_null_space_is_the_orbit_about_the_spin_axis(desired: np.ndarray) -> None:
    pose = pin.SE3.Identity()
    params = true_params(pose)
    tau = phase_task("projective", params, desired, 0.5)[0]
    _, _, _, L = phase_task("projective", params, desired, depths(pose, tau))
    # camera twist of a rotation about the spin axis through the centre, in the camera frame
    v_orbit = np.concatenate([np.cross(CENTRE, AXIS), AXIS])  # v = -w x c = c x w
    assert np.linalg.norm(L @ v_orbit) < 1e-6 * np.linalg.norm(L) * np.linalg.norm(v_orbit)
    # and it is the only one: rank 5
    S = np.linalg.svd(L, compute_uv=False)
    assert S[4] > 1e-3 * S[0] and S[5] < 1e-8 * S[0]


def test_phase_matrix_with_a_depth_estimate_keeps_the_symmetry_exact(desired: np.ndarray) -> None:
    params = true_params(pin.SE3.Identity())
    _, _, _, L = phase_task("projective", params, desired, 0.4)  # wrong depth on purpose
    S = np.linalg.svd(L, compute_uv=False)
    assert S[5] < 1e-12 * S[0] and S[4] > 1e-3 * S[0]


def test_point_matrix_known_answer() -> None:
    L = point_interaction(np.array([[0.1, -0.2]]), 0.5)
    np.testing.assert_allclose(L, [[-2.0, 0, 0.2, -0.02, -1.01, -0.2],
                                   [0, -2.0, -0.4, 1.04, 0.02, -0.1]])


def test_law_registry_and_errors() -> None:
    assert set(LAWS) == {"classic", "paper", "on_ellipse", "phase"}
    for name in LAWS:
        assert make_law(name).name == name
    with pytest.raises(ValueError, match="known laws: classic, on_ellipse, paper, phase"):
        make_law("ellipse")
    with pytest.raises(ValueError, match="interaction"):
        ClassicLaw(interaction="bogus")
    law = make_law("phase")
    with pytest.raises(RuntimeError, match="setup"):
        law.compute(LawInput(0.0, np.zeros((4, 2)), np.zeros((4, 2)), 0.4, pin.SE3.Identity(),
                             np.zeros(7)))


def test_classic_law_error_and_hidden_markers() -> None:
    law = ClassicLaw()
    xy = np.array([[0.1, 0.0], [0.0, 0.1], [np.nan, np.nan], [-0.1, 0.0]])
    des = np.zeros((4, 2))
    out = law.compute(LawInput(0.0, xy, des, 0.4, pin.SE3.Identity(), np.zeros(7)))
    assert out.status is LawStatus.OK and out.error.shape == (6,) and out.L.shape == (6, 6)
    np.testing.assert_allclose(out.error, xy[[0, 1, 3]].ravel())
    xy[1] = np.nan
    out = law.compute(LawInput(0.0, xy, des, 0.4, pin.SE3.Identity(), np.zeros(7)))
    assert out.status is LawStatus.TOO_FEW_MARKERS and not out.active


def test_phase_task_checks_the_shapes() -> None:
    params = true_params(pin.SE3.Identity())
    with pytest.raises(ValueError, match="desired"):
        phase_task("projective", params, np.zeros((3, 2)), 0.5)
    with pytest.raises(ValueError, match="params"):
        align_phase("harmonic", params, np.zeros((4, 2)))


def test_phase_law_checks_the_desired_points_against_its_fit() -> None:
    """The law's own call skips phase_task's conversions, not its check of the shapes (its
    compiled loops do not check their indices)."""
    params = true_params(pin.SE3.Identity())
    k = params.shape[0]
    ones = np.ones(k)
    fit = TrajectoryFit("projective", 1.0, 0.0, params, 0 * ones, 30 * ones.astype(np.int64),
                        ones, (FitStatus.OK,) * k, ones.astype(bool))
    est = TraceEstimate(TraceStatus.OK, fit, 1.0, ones.astype(bool), 30, 1.0)
    inp = LawInput(0.0, np.zeros((k, 2)), np.zeros((k - 1, 2)), 0.4, pin.SE3.Identity(),
                   np.zeros(7))
    with pytest.raises(ValueError, match="desired"):
        PhaseLaw()._task(inp, est, {})


def _law_given(estimate: TraceEstimate, monkeypatch: pytest.MonkeyPatch, k: int = 4) -> PhaseLaw:
    """A phase law whose traces return ``estimate`` on every frame."""
    law = PhaseLaw()
    law.setup(k, 30.0)
    assert law.traces is not None
    monkeypatch.setattr(law.traces, "push_and_estimate", lambda *a, **kw: estimate)
    return law


DESIRED4 = np.array([[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1]])


def _input(xy: np.ndarray) -> LawInput:
    return LawInput(1.0, xy, DESIRED4, 0.4, pin.SE3.Identity(), np.zeros(7))


@pytest.mark.parametrize(("trace", "law_status"), [
    (TraceStatus.WAITING, LawStatus.WAITING_FOR_TRACES),
    (TraceStatus.TOO_FEW, LawStatus.TOO_FEW_MARKERS),
    (TraceStatus.ALIASED, LawStatus.ALIASED),
])
def test_a_trace_status_that_gives_no_task_is_the_laws_reason(
        monkeypatch: pytest.MonkeyPatch, trace: TraceStatus, law_status: LawStatus) -> None:
    est = TraceEstimate(trace, None, 0.0, np.zeros(4, dtype=bool), 10, 0.3)
    out = _law_given(est, monkeypatch).compute(_input(DESIRED4 + 0.01))
    assert out.status is law_status and not out.active
    assert out.info["trace_status"] == trace.value


@pytest.mark.parametrize("trusted", [2, 3])
def test_a_still_target_needs_min_markers_of_means_or_observations(
        monkeypatch: pytest.MonkeyPatch, trusted: int) -> None:
    """Classic IBVS on the still traces' means (where trusted) or the frame's points: with
    fewer usable points than ``min_markers`` (3) it holds, as the classic law does."""
    from armservo.fits import static_fit

    means = DESIRED4 + 0.02
    fit = static_fit(np.arange(5.0), np.repeat(means[:, None, :], 5, axis=1))
    valid = np.arange(4) < trusted
    est = TraceEstimate(TraceStatus.STILL, fit, 0.0, valid, 5, 4.0)
    xy = np.full((4, 2), np.nan)  # (this frame sees nothing: the means alone)
    out = _law_given(est, monkeypatch).compute(_input(xy))
    if trusted < 3:
        assert out.status is LawStatus.TOO_FEW_MARKERS and not out.active
    else:
        assert out.status is LawStatus.STILL_TARGET and out.active
        np.testing.assert_allclose(out.features[:3], means[:3])
        assert out.error.shape == (6,)  # (3 markers x 2)
