"""World orbits fitted to viewing rays: known answers, the sums' additivity, the prior's role."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armservo.orbits import add_ray_sums, orbits_from_rays, orbits_in_camera, ray_sums


def _orbits(rng: np.random.Generator, k: int) -> np.ndarray:
    """k random 3D ellipses ``M`` (k, 3, 3) [m], radii ~5 cm, centred ~0.6 m in front."""
    M = rng.normal(scale=0.05, size=(k, 3, 3))
    M[:, :, 2] = np.array([0.05, -0.02, 0.6]) + rng.normal(scale=0.03, size=(k, 3))
    return M


def _rays(M: np.ndarray, phases: np.ndarray, positions: np.ndarray, rng: np.random.Generator
          ) -> np.ndarray:
    """Rays (k, n, 3) from ``positions`` (n, 3) to the orbit points ``M u(φ)``, each of a random
    length (a ray's length carries no information)."""
    U = np.stack([np.cos(phases), np.sin(phases), np.ones_like(phases)])
    X = np.einsum("kia,an->kni", M, U)
    return (X - positions) * rng.uniform(0.5, 3.0, size=X.shape[:2])[..., None]


def _rays_from_moving_camera(rng: np.random.Generator, M: np.ndarray, phases: np.ndarray
                             ) -> tuple[np.ndarray, np.ndarray]:
    """Camera positions (n, 3) [m] scattered by ~5 cm and their rays (k, n, 3) to the orbits
    ``M`` at ``phases`` (n,) (:func:`_rays`)."""
    positions = rng.normal(scale=0.05, size=(phases.shape[0], 3))
    return positions, _rays(M, phases, positions, rng)


def _project(M: np.ndarray, phases: np.ndarray, position: np.ndarray) -> np.ndarray:
    """Normalised images (k, n, 2) of the orbit points seen from ``position`` (camera axes = world)."""
    U = np.stack([np.cos(phases), np.sin(phases), np.ones_like(phases)])
    X = np.einsum("kia,an->kni", M, U) - position
    return X[..., :2] / X[..., 2:]


def test_the_rays_of_a_moving_camera_give_the_orbits_exactly() -> None:
    """Noise-free rays from a camera sliding 10 cm (parallax): the orbits are triangulated to
    10 µm from a prior 40 % off held at a weight of 1e-9, with samples unseen."""
    rng = np.random.default_rng(0)
    M = _orbits(rng, 5)
    phases = np.linspace(0.0, 5.0, 150)
    positions = np.stack([np.linspace(0, 0.1, 150), 0.02 * np.sin(phases), np.zeros(150)], 1)
    rays = _rays(M, phases, positions, rng)
    rays[0, :10] = np.nan  # marker 0 unseen in the first frames
    T, c = ray_sums(rays, positions, phases)
    far_prior = M * 1.4 + 0.1
    np.testing.assert_allclose(orbits_from_rays(T, c, far_prior, 1e-9), M, atol=1e-5)


def test_the_sums_add_up_over_frames() -> None:
    """A window's sums are the sums of its parts: the traces add each new frame's."""
    rng = np.random.default_rng(1)
    M = _orbits(rng, 3)
    phases = np.linspace(0.0, 3.0, 40)
    positions, rays = _rays_from_moving_camera(rng, M, phases)
    rays[1, 5] = np.nan
    whole = ray_sums(rays, positions, phases)
    first = ray_sums(rays[:, :33], positions[:33], phases[:33])
    rest = ray_sums(rays[:, 33:], positions[33:], phases[33:])
    for w, a, b in zip(whole, first, rest, strict=True):
        np.testing.assert_allclose(w, a + b, rtol=1e-12, atol=1e-12)


def test_the_sums_are_the_documented_kronecker_products_and_add_bit_for_bit() -> None:
    """``A = Σ u uᵀ ⊗ P``, ``c[a] = Σ u_a P p`` against numpy's kron, symmetric to the bit; a
    window summed in two calls (as the fold adds each new frame) is the same bits as in one."""
    rng = np.random.default_rng(7)
    M = _orbits(rng, 4)
    phases = np.linspace(0.0, 4.0, 30)
    positions, rays = _rays_from_moving_camera(rng, M, phases)
    rays[2, 4] = np.nan
    A, c = ray_sums(rays, positions, phases)
    for m in range(4):
        want_A, want_c = np.zeros((9, 9)), np.zeros((3, 3))
        for j in np.flatnonzero(np.isfinite(rays[m, :, 2])):
            r, u = rays[m, j], np.array([np.cos(phases[j]), np.sin(phases[j]), 1.0])
            P = np.eye(3) - np.outer(r, r) / (r @ r)
            want_A += np.kron(np.outer(u, u), P)
            want_c += np.outer(u, P @ positions[j])
        np.testing.assert_allclose(A[m], want_A, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(c[m], want_c, rtol=1e-12, atol=1e-12)
    assert np.array_equal(A, A.transpose(0, 2, 1))
    A2, c2 = ray_sums(rays[:, :19], positions[:19], phases[:19])
    add_ray_sums(A2, c2, rays[:, 19:], positions[19:], phases[19:])
    assert np.array_equal(A2, A) and np.array_equal(c2, c)


def test_from_a_still_camera_the_prior_sets_the_depth_and_the_rays_the_image() -> None:
    """From one camera position an orbit scaled about the camera has the same image: the rays
    leave that direction free. With a prior 30 % too far, the fold keeps the prior's depth and
    images the true orbits to 1e-6 px (f = 600 px); with a prior also off by 2 cm, to 1 px."""
    rng = np.random.default_rng(2)
    M = _orbits(rng, 4)
    phases = np.linspace(0.0, 4.0, 120)
    camera = np.zeros((120, 3))
    T, c = ray_sums(_rays(M, phases, camera, rng), camera, phases)
    image = 600 * _project(M, phases, camera[0])
    for prior, px in ((1.3 * M, 1e-6), (1.3 * M + 0.02, 1.0)):
        got = orbits_from_rays(T, c, prior, 1e-3)
        np.testing.assert_allclose(600 * _project(got, phases, camera[0]), image, atol=px)
        np.testing.assert_allclose(got[:, 2, 2], prior[:, 2, 2], rtol=0.02)  # centre depths


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 6), st.integers(1, 30), st.floats(1e-6, 1.0), st.integers(0, 2**32 - 1))
def test_markers_never_seen_keep_the_prior_and_nothing_is_non_finite(
        k: int, n: int, weight: float, seed: int) -> None:
    """Whatever is seen (here: marker 0 never; the others in a random half of the frames), the
    orbits are finite, and a marker without a ray is its prior."""
    rng = np.random.default_rng(seed)
    M = _orbits(rng, k)
    phases = rng.uniform(-10, 10, size=n)
    positions, rays = _rays_from_moving_camera(rng, M, phases)
    rays[rng.random((k, n)) < 0.5] = np.nan
    rays[0] = np.nan
    T, c = ray_sums(rays, positions, phases)
    got = orbits_from_rays(T, c, M + 0.01, weight)
    assert np.isfinite(got).all()
    np.testing.assert_allclose(got[0], M[0] + 0.01, atol=1e-9)


@pytest.mark.parametrize("n", [1, 7])
def test_one_frame_adds_two_equations_per_seen_marker(n: int) -> None:
    """Each seen sample constrains the orbit point to its ray: two equations, a rank-2 term
    of trace 2·|u|² = 4 (|u|² = cos² + sin² + 1)."""
    rng = np.random.default_rng(3)
    M = _orbits(rng, 2)
    phases = rng.uniform(0, 6, size=n)
    positions, rays = _rays_from_moving_camera(rng, M, phases)
    A, _ = ray_sums(rays, positions, phases)
    np.testing.assert_allclose(np.trace(A, axis1=1, axis2=2), 4.0 * n)
    assert np.all(np.linalg.matrix_rank(A, tol=1e-9) == min(2 * n, 9))


def test_the_solve_is_that_of_the_documented_normal_equations() -> None:
    """``(A + μI) m = c + μ prior`` with ``μ = w·tr(A)/9`` and ``m[3a + i] = M[i, a]``, against a
    dense solve; a marker whose normal matrix is not finite gets its prior."""
    rng = np.random.default_rng(4)
    M = _orbits(rng, 3)
    phases = rng.uniform(0, 6, size=25)
    positions, rays = _rays_from_moving_camera(rng, M, phases)
    A, c = ray_sums(rays, positions, phases)
    prior = M + 0.02
    got = orbits_from_rays(A, c, prior, 0.1)
    for i in range(3):
        mu = 0.1 * np.trace(A[i]) / 9.0 + 1e-12
        m = np.linalg.solve(A[i] + mu * np.eye(9), c[i].ravel() + mu * prior[i].T.ravel())
        np.testing.assert_allclose(got[i], m.reshape(3, 3).T, rtol=1e-10, atol=1e-12)
    A[1, 0, 0] = np.nan
    got = orbits_from_rays(A, c, prior, 0.1)
    np.testing.assert_array_equal(got[1], prior[1])
    assert np.isfinite(got).all()


@pytest.mark.parametrize("k", [1, 5, 64])
def test_the_solves_of_many_markers_are_each_markers_own(k: int) -> None:
    """The markers are solved side by side (the innermost loop): each gets what a solve of its
    own normal equations gives, bit for bit whatever the others hold (a dense solve's answer
    to round-off), and a marker that is not positive definite its prior."""
    rng = np.random.default_rng(k)
    M = _orbits(rng, k)
    phases = rng.uniform(0, 6, size=30)
    positions, rays = _rays_from_moving_camera(rng, M, phases)
    A, c = ray_sums(rays, positions, phases)
    prior = M + 0.01
    every = orbits_from_rays(A, c, prior, 1e-3)
    bad = A.copy()
    bad[0, 4, 4] = -1e6  # marker 0 not positive definite
    broken = orbits_from_rays(bad, c, prior, 1e-3)
    np.testing.assert_array_equal(broken[0], prior[0])
    for i in range(k):
        alone = orbits_from_rays(A[i:i + 1], c[i:i + 1], prior[i:i + 1], 1e-3)[0]
        np.testing.assert_array_equal(every[i], alone)
        if i:
            np.testing.assert_array_equal(broken[i], alone)
        mu = 1e-3 * np.trace(A[i]) / 9.0 + 1e-12
        m = np.linalg.solve(A[i] + mu * np.eye(9), c[i].ravel() + mu * prior[i].T.ravel())
        np.testing.assert_allclose(every[i], m.reshape(3, 3).T, rtol=1e-9, atol=1e-12)


def test_wrong_shapes_raise_naming_the_argument() -> None:
    """The sums and the solve are compiled loops that do not check their indices: the Python
    functions check the shapes first."""
    rng = np.random.default_rng(5)
    rays, positions, phases = rng.normal(size=(2, 4, 3)), rng.normal(size=(4, 3)), np.zeros(4)
    A, c = ray_sums(rays, positions, phases)
    with pytest.raises(ValueError, match="positions"):
        ray_sums(rays, positions[:3], phases)
    with pytest.raises(ValueError, match="phases"):
        ray_sums(rays, positions, phases[:3])
    with pytest.raises(ValueError, match="rays"):
        ray_sums(rays[..., :2], positions, phases)
    with pytest.raises(ValueError, match="A"):
        add_ray_sums(A[:1], c, rays, positions, phases)
    with pytest.raises(ValueError, match="prior"):
        orbits_from_rays(A, c, np.zeros((2, 3)), 1e-3)
    with pytest.raises(ValueError, match="c"):
        orbits_from_rays(A, c[:1], np.zeros((2, 3, 3)), 1e-3)
    with pytest.raises(ValueError, match="M"):
        orbits_in_camera(np.zeros((2, 3)), pin.SE3.Identity())


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 4), st.integers(0, 4), st.integers(1, 4), st.integers(0, 4),
       st.integers(0, 4), st.integers(0, 4))
def test_any_shapes_either_add_up_or_raise_naming_the_argument(
        k: int, n: int, dim: int, n_pos: int, n_ph: int, k_sums: int) -> None:
    """Whatever the shapes, the compiled sums either run (consistent shapes) or a ValueError
    names the argument; they never read or write outside an array."""
    rays, positions, phases = np.ones((k, n, dim)), np.ones((n_pos, 3)), np.zeros(n_ph)
    A, c = np.zeros((k_sums, 9, 9)), np.zeros((k_sums, 3, 3))
    if dim == 3 and n_pos == n and n_ph == n and k_sums == k:
        add_ray_sums(A, c, rays, positions, phases)
        assert np.isfinite(A).all() and np.isfinite(c).all()
    else:
        with pytest.raises(ValueError, match=r"^(rays|positions|phases|A) must"):
            add_ray_sums(A, c, rays, positions, phases)


def test_world_orbits_need_a_projective_fit_and_ray_sums_check_their_inputs() -> None:
    """A harmonic fit raised IndexError deep inside; a NaN phase or camera position filled the
    sums with NaN."""
    from armservo.fits import fit_trajectories
    from armservo.orbits import world_orbits

    t = np.arange(60) / 30.0
    xy = np.stack([np.cos(t), np.sin(t)], axis=-1)[None] * 0.05
    harmonic = fit_trajectories(t, xy, 1.0, "harmonic")
    with pytest.raises(ValueError, match="world_orbits needs a projective fit, got a 'harmonic'"):
        world_orbits(harmonic, pin.SE3.Identity(), 0.5, None)
    rays, positions, phases = np.ones((2, 4, 3)), np.zeros((4, 3)), np.arange(4.0)
    with pytest.raises(ValueError, match="positions"):
        ray_sums(rays, np.zeros((3, 3)), phases)
    with pytest.raises(ValueError, match="phases"):
        ray_sums(rays, positions, np.arange(5.0))
    with pytest.raises(ValueError, match="rays"):
        ray_sums(np.ones((2, 4, 2)), positions, phases)
    phases[1] = np.nan
    with pytest.raises(ValueError, match="positions and phases must be finite"):
        ray_sums(rays, positions, phases)
