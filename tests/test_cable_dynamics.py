"""The heavy-cable controller's cable model in C (cosim.robot.cable_dynamics on
libcabledynamics) against an independent path to the same physics: the plant FMU itself through
fmpy's Model Exchange interface, evaluated at the kernel's state and its chosen lengths."""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from cosim.engine.fmu_slave import FmuSlave
from cosim.robot import CameraRobot
from cosim.robot.cable_dynamics import CableDynamics, CableDynamicsError
from fmus import dynamics_library, plant_fmu

NODES = 10
X_DOT = np.array([0.8, -0.5, 0.3])   # m/s
X_DDOT = np.array([0.6, 0.4, -0.5])  # m/s2


def _unpack(state: np.ndarray, n: int) -> dict[str, np.ndarray]:
    """The kernel's state vector (cd_save's layout) by part."""
    platform = state[:6].reshape(3, 2)
    cables = state[6:-3].reshape(4, 2 + 6 * n + 2)  # the last 3: the transverse pull
    nodes = cables[:, 2:2 + 6 * n].reshape(4, n, 3, 2)
    return {"r": platform[:, 0], "v": platform[:, 1], "node_r": nodes[..., 0],
            "node_v": nodes[..., 1]}


@pytest.mark.parametrize("rho", [0.0456, 0.456])
def test_a_step_gives_the_plant_fmu_the_reference_acceleration(rho):
    """One sub-step per call: the lengths the kernel chooses, put into the plant FMU (Model
    Exchange, fmpy) with the kernel's nodes and the platform on the reference, give the
    reference's platform acceleration up to the kernel's residual (measured 8e-5 m/s2 light,
    5e-5 Table 1, on 0.6 m/s2), and the FMU's own pulley tensions, drum loads and node
    accelerations are the kernel's."""
    robot = CameraRobot.paper().replace(cable_rho=rho)
    model = CableDynamics(robot, NODES, substeps=1)
    fmu = FmuSlave(plant_fmu(max_nodes=NODES), name="reference", interface="me",
                   parameters={**robot.fmu_parameters(), "N_nodes": NODES})
    try:
        fmu.initialize(0.0, None)
        np.testing.assert_array_equal(model.start(),
                                      fmu.get([f"cable[{i}].L0" for i in range(1, 5)]))
        index = {name: j for j, name in enumerate(fmu.state_names())}
        target = model.end_tensions()
        h = 1e-3
        for n in range(40):  # leave rest: the nodes swing behind the platform
            t = n * h
            X = robot.start + X_DOT * t + 0.5 * X_DDOT * t * t
            V = X_DOT + X_DDOT * t
            before = _unpack(model.save(), NODES)
            step = model.advance(X, V, X_DDOT, target, h)
        after = _unpack(model.save(), NODES)
        x = fmu.continuous_states()
        for k in range(3):
            x[index[f"platform.r[{k + 1}]"]] = X[k]
            x[index[f"platform.v[{k + 1}]"]] = V[k]
        for i in range(4):
            x[index[f"motor[{i + 1}].phi"]] = step.phi[i]
            x[index[f"motor[{i + 1}].omega"]] = step.omega[i]
            for j in range(NODES):
                for k in range(3):
                    x[index[f"cable[{i + 1}].node[{j + 1}].r[{k + 1}]"]] = before["node_r"][i, j, k]
                    x[index[f"cable[{i + 1}].node[{j + 1}].v[{k + 1}]"]] = before["node_v"][i, j, k]
        fmu.set_continuous_states(x)
        dx = fmu.derivatives()
        a = np.array([dx[index[f"platform.v[{k + 1}]"]] for k in range(3)])
        # the mismatch is the kernel's residual (its platform mass and mass rate lag one
        # sub-step behind the lengths it chooses): small, and the FMU's own
        assert np.abs(a - X_DDOT).max() == pytest.approx(step.residual, rel=1e-9, abs=1e-13)
        assert step.residual < 1e-3
        T_pulley = np.array(fmu.get([f"cable[{i}].T_pulley" for i in range(1, 5)]))
        np.testing.assert_allclose(step.T_pulley, T_pulley, rtol=1e-12)
        alpha = np.array([dx[index[f"motor[{i}].omega"]] for i in range(1, 5)])
        load = -(robot.motor_A * alpha + robot.motor_C * step.omega) / robot.lever
        np.testing.assert_allclose(step.load, load, rtol=1e-12)
        node_a = np.array([[[dx[index[f"cable[{i}].node[{j}].v[{k}]"]] for k in (1, 2, 3)]
                            for j in range(1, NODES + 1)] for i in range(1, 5)])
        np.testing.assert_allclose(after["node_v"], before["node_v"] + h * node_a, rtol=1e-12,
                                   atol=1e-12)
        np.testing.assert_allclose(after["node_r"], before["node_r"] + h * after["node_v"],
                                   rtol=1e-12)
    finally:
        model.close()
        fmu.close()


def test_restore_repeats_a_step_and_a_failing_step_keeps_the_state():
    robot = CameraRobot.paper()
    model = CableDynamics(robot, 4)
    try:
        model.start()
        target = model.end_tensions()
        args = (robot.start, X_DOT, X_DDOT, target, 1e-3)
        saved = model.save()
        first = model.advance(*args)
        model.restore(saved)
        again = model.advance(*args)
        for name in ("phi", "omega", "tau", "load", "T_pulley"):
            np.testing.assert_array_equal(getattr(first, name), getattr(again, name))
        state = model.save()
        with pytest.raises(CableDynamicsError, match="not finite"):
            model.advance(np.array([np.nan, 0.0, 0.0]), X_DOT, X_DDOT, target, 1e-3)
        with pytest.raises(CableDynamicsError, match="h = "):
            model.advance(*args[:4], 0.0)
        np.testing.assert_array_equal(model.save(), state)
        with pytest.raises(ValueError, match="values"):
            model.restore(state[:-1])
    finally:
        model.close()
        model.close()  # idempotent


def test_bad_parameters_are_refused_by_name():
    with pytest.raises(ValueError, match=r"platform\.m = -1 must be positive"):
        CableDynamics(CameraRobot.paper().replace(mass=-1.0), 4)
    with pytest.raises(ValueError, match="at least one node"):
        CableDynamics(CameraRobot.paper(), 0)
    model = CableDynamics(CameraRobot.paper().replace(T_min=5000.0), 4)
    with pytest.raises(CableDynamicsError, match=r"cable\.T_min = 5000 must be below"):
        model.start()
    model.close()


_FUZZ = textwrap.dedent("""
    import numpy as np
    from cosim.robot import CameraRobot
    from cosim.robot.cable_dynamics import CableDynamics, CableDynamicsError
    rng = np.random.default_rng(7)
    special = [np.nan, np.inf, -np.inf, 0.0, -0.0, 1e300, -1e300, 5e-324]
    def value(scale):
        return rng.choice(special) if rng.random() < 0.1 else rng.normal(0, scale)
    calls = errors = 0
    for n, rho in ((1, 0.456), (10, 0.0456)):
        model = CableDynamics(CameraRobot.paper().replace(cable_rho=rho), n)
        model.start()
        saved = model.save()
        for _ in range(150):
            X = [10 + value(3), 10 + value(3), 5 + value(2)]
            try:
                calls += 1
                model.advance(X, [value(2)] * 3, [value(5)] * 3, [value(300)] * 4,
                              abs(value(1e-3)))
            except CableDynamicsError:
                errors += 1
                model.restore(saved)
    # the controller's whole step on random element inputs (cd_control_step)
    from cosim.robot import CableStatics
    from cosim.robot.cable_dynamics import ControlStep
    robot = CameraRobot.paper().replace(cable_rho=0.0456)
    model, statics = CableDynamics(robot, 3), CableStatics(robot, 3)
    model.start()
    start = np.asarray(robot.start, dtype=float)
    sol = statics.solve(start)
    ins, outs = np.zeros(23), np.zeros(19)
    at_in = dict(X_d=0, V_d=3, A_d=6, X=9, V=12, phi=15, omega=19)
    at_out = dict(tau=0, T_cmd=4, X_est=8, T_null=11, T_model=15)
    kernel = ControlStep(model, statics, ins, outs, at_in, at_out, mass=30.0,
                         tension_rate=500.0, Kp_w=[1.0, 2.0, 3.0, 4.0], Kd_w=0.1,
                         velocity_jump=0.05, correction_bandwidth=0.5,
                         target_offset=np.zeros(4), lam=sol.lam, T_platform=sol.T_platform,
                         null_direction=sol.null_direction)
    saved = kernel.save()
    steps = refused = 0
    for _ in range(150):
        ins[:] = [value(1) for _ in range(23)]
        ins[0:3] += start
        try:
            steps += 1
            refused += not kernel.step(abs(value(1e-3)))
        except CableDynamicsError:
            kernel.restore(saved)
    print("fuzz", calls, errors, steps, refused)
""")


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
def test_random_input_never_crashes_under_sanitizers():
    """Random and non-finite references, targets and steps into the kernel built with ASan +
    UBSan (every finding fatal): each call returns or raises CableDynamicsError; the same for
    the controller's whole step (ControlStep) on random element inputs."""
    from fmus.harness import SANITIZE_FLAGS, sanitized_python_env

    lib = dynamics_library(extra_flags=SANITIZE_FLAGS, tag="asan")
    env = sanitized_python_env("CABLECAM_DYNAMICS_LIBRARY", lib)
    if env is None:
        pytest.skip("no libasan runtime")
    run = subprocess.run([sys.executable, "-c", _FUZZ], capture_output=True, text=True,
                         timeout=600, env=env, cwd=Path(__file__).parents[1])
    assert run.returncode == 0, run.stderr[-3000:]
    assert "runtime error" not in run.stderr and "AddressSanitizer" not in run.stderr
    calls, errors, steps, refused = map(int, run.stdout.split()[1:5])
    assert calls == 300 and 0 < errors < calls and steps == 150 and 0 < refused < steps
