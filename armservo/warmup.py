"""Compile the servo's kernels before a real-time loop (``armservo warm-up``).

The servo's per-frame and refit kernels are compiled by numba the first time each meets a new
argument type, and cached on disk for later processes (``~/.cache/armservo``: see
:mod:`armservo._numba_cache`). The
first compile of them all takes about 40 s, and it happens inside ``VisualServo.step``, most of
it on the first tick that acts on trusted traces; a kernel first met later (markers lost with
many in view, a still target) compiles then, for about a second. A loop driving a real arm
would hold its last command meanwhile. :func:`warm_up` steps short simulated episodes, every
law in both modes, markers hidden for a second and a still target, so that the kernels the step
calls have met their argument types before the loop starts; the types do not depend on the
robot, the number of markers or the camera, so a Panda episode readies a UR5's or any arm's
servo. The episodes solve their QPs with OSQP; a box QP with an active bound is also solved once
with every other installed backend, whose answers go through kernels of their own.
``tests/test_warmup.py`` checks, in a fresh process, that the benchmark's and the
sweep's kinds of runs compile nothing more after it.
"""

from __future__ import annotations

import time

import numpy as np

from armservo.laws import LAWS
from armservo.limits import VelocityBounds
from armservo.qp import QPSolver, available_solvers
from armservo.scenario import make_scenario
from armservo.target import grid_target

#: Simulated seconds of each episode: at 2 rad/s the traces are trusted after ~2.4 s, and the
#: ω updates, refits, carried and folded fits follow.
EPISODE_S = 5.0
#: The markers hidden from 3 to 4 s (a quarter of them): fits distrusted, depths from the others.
_HIDDEN = (3.0, 4.0)


def _episode(law: str, mode: str, rate: float, markers: int = 16) -> None:
    sc = make_scenario("panda", target=grid_target(markers), rate=rate, standoff=0.4, seed=1,
                       offset_m=(0.15, 0.25), offset_deg=(20, 45))
    servo = sc.servo(law=law, mode=mode)
    world = sc.world(noise_px=0.5, seed=0)
    q = sc.q_start.copy()
    for i in range(round(EPISODE_S / servo.dt)):
        t = i * servo.dt
        px = world.observe(t, q)
        if _HIDDEN[0] <= t < _HIDDEN[1]:
            px = px.copy()
            px[: markers // 4] = np.nan
        q = sc.arm.integrate(q, servo.step(t, q, px).qdot, servo.dt)


def _backends() -> None:
    """One box QP with an active bound through every installed backend but OSQP (the
    episodes'), with the arrays' types the servo passes."""
    H, g = np.eye(2), np.array([1.0, -1.0])
    bounds = VelocityBounds(np.full(2, -0.1), np.full(2, 0.1))
    for name in available_solvers():
        if name != "osqp":
            QPSolver(2, name, interior=False).solve(H, g, bounds)


def warm_up() -> float:
    """Step the episodes (see the module docstring); returns the wall time they took [s]: about
    40 s the first time after an install (compiling), 1-3 s once numba's cache holds the
    kernels."""
    t0 = time.perf_counter()
    for law in sorted(LAWS):
        for mode in ("continuous", "stop_and_go"):
            _episode(law, mode, 2.0)
    _episode("phase", "continuous", 0.0)  # a still target
    _backends()
    return time.perf_counter() - t0
