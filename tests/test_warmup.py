"""``warm_up`` readies every compiled kernel the servo's step calls: after it, in a fresh process
(a kernel's compiled types are per process), other robots, marker counts, rates, backends, lost
markers and modes compile nothing more, so no compile can stall a loop that warmed up. (The QP
backends are OSQP and daqp, which the test extra installs; ProxQP comes with the bench one.)"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import textwrap

import pytest

from armservo.cli import main

_PROBE = textwrap.dedent("""
    import importlib, json, pkgutil
    import numpy as np
    from numba.core.registry import CPUDispatcher
    import armservo
    from armservo.scenario import make_scenario
    from armservo.target import grid_target
    from armservo.warmup import warm_up

    kernels = {}
    for info in pkgutil.walk_packages(armservo.__path__, "armservo."):
        if info.name == "armservo.__main__":
            continue
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if isinstance(obj, CPUDispatcher) and obj.__module__ == info.name:
                kernels[info.name + "." + name] = obj

    def types():
        return {k: sorted(map(str, d.signatures)) for k, d in kernels.items()}

    def run(robot, markers, law, mode, rate, seconds, solver):
        sc = make_scenario(robot, target=grid_target(markers), rate=rate, standoff=0.4, seed=2,
                           offset_m=(0.15, 0.25), offset_deg=(20, 45))
        servo = sc.servo(law=law, mode=mode, solver=solver)
        world = sc.world(noise_px=1.0, seed=1)
        q = sc.q_start.copy()
        for i in range(round(seconds / servo.dt)):
            t = i * servo.dt
            px = world.observe(t, q)
            if 6.0 <= t < 7.0:  # a third of the markers lost for a second
                px = px.copy()
                px[: max(1, markers // 3)] = np.nan
            q = sc.arm.integrate(q, servo.step(t, q, px).qdot, servo.dt)

    warm_up()
    before = types()
    for robot in ("ur5", "panda"):
        for markers in (4, 64):
            run(robot, markers, "phase", "continuous", 2.0, 10.0, "daqp")
    run("ur5", 16, "phase", "stop_and_go", 0.3, 12.0, "osqp")
    run("panda", 16, "on_ellipse", "continuous", 1.0, 9.0, "osqp")
    run("ur5", 4, "classic", "continuous", 0.0, 3.0, "osqp")
    after = types()
    print(json.dumps({"kernels": len(kernels), "warmed": sum(map(len, before.values())),
                      "new": {k: sorted(set(after[k]) - set(before[k])) for k in after
                              if set(after[k]) - set(before[k])}}))
""")


def test_warm_up_leaves_nothing_to_compile() -> None:
    out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True,
                         timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert report["kernels"] >= 25 and report["warmed"] >= 25  # the probe found the kernels
    assert report["new"] == {}, f"compiled after warm_up: {report['new']}"


def test_warm_up_command(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["warm-up"]) == 0
    assert re.fullmatch(r"the servo's kernels are ready: \d+\.\d s\n", capsys.readouterr().out)
