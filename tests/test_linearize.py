"""Linearization of the plant FMU about its initial equilibrium (analysis.design.linearize).

- at p1 the holding torques make the initial state an equilibrium, and A has no unstable
  eigenvalue (many cable modes are marginal: their damping is ~0);
- a small torque step: the linear model against the FMU's own Co-Simulation response;
- the collocated torque -> speed SISO model: no rigid winch mode (zero DC gain, positive static
  compliance), passive (Re G >= 0) and the motor inertia's 1/(A s) high-frequency asymptote.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from scipy.linalg import expm

from analysis.design.linearize import LinearPlant, linearize_plant
from cosim import Plant
from fmus import plant_fmu

MAX_NODES = 10
MOTOR_INERTIA = 7.52e-4  # kg m^2, motor[i].A (Table 1)
G = 9.81
CASES = {
    "steel-rope": {"cable.rho": 0.0456},   # a real 3 mm steel rope
    "table1-damped": {"cable.c": 20.0},    # Table 1's 0.456 kg/m, heavier cable damping
}


@cache
def _linear(case: str, n_nodes: int) -> LinearPlant:
    return linearize_plant(CASES[case], max_nodes=MAX_NODES, n_nodes=n_nodes)


@pytest.mark.parametrize("n_nodes", [5, 10])
def test_equilibrium_is_stable_or_marginal(n_nodes):
    lin = _linear("steel-rope", n_nodes)
    assert lin.A.shape == (14 + 24 * n_nodes,) * 2  # platform 6, motors 8, nodes 6 per node
    assert not any(n.startswith("energy.") for n in lin.state_names)
    assert f"cable[4].node[{n_nodes}].v[3]" in lin.state_names
    assert f"cable[1].node[{n_nodes + 1}].r[1]" not in lin.state_names
    # the statics residual: node accelerations of ~1e-6 m/s2 (1.0017e-6 at 5 nodes), so the
    # bound is relative to g
    assert np.abs(lin.dx0).max() < 1e-6 * G
    eig = lin.poles()
    assert eig.real.max() <= 1e-6 * np.abs(eig).max()
    # torque enters only the motor's own acceleration, through the motor inertia
    omega = [lin.state_names.index(f"motor[{i}].omega") for i in range(1, 5)]
    np.testing.assert_allclose(lin.B[omega], np.eye(4) / MOTOR_INERTIA, rtol=1e-6, atol=1e-6)
    assert np.abs(np.delete(lin.B, omega, axis=0)).max() < 1e-6
    sys = lin.ss()
    assert sys.input_labels[0] == "motor[1]_tau" and sys.output_labels[3] == "motor[4]_omega"


def _linear_step(lin: LinearPlant, du: np.ndarray, h: float, steps: int) -> np.ndarray:
    """Outputs of the linear model for a step ``du`` at t = 0 (exact zero-order hold)."""
    n, m = lin.B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = lin.A, lin.B
    E = expm(M * h)
    Ad, bu = E[:n, :n], E[:n, n:] @ du
    x, out = np.zeros(n), [lin.C @ np.zeros(n)]
    for _ in range(steps):
        x = Ad @ x + bu
        out.append(lin.C @ x)
    return np.array(out)


@pytest.mark.parametrize("case", list(CASES))
def test_step_response_matches_co_simulation(case):
    n_nodes, h, T, step = 10, 1e-3, 2.0, 0.02
    lin = _linear(case, n_nodes)
    du = np.array([step, 0.0, 0.0, 0.0])
    steps = round(T / h)
    with Plant({**CASES[case], "N_nodes": n_nodes}, fmu=plant_fmu(max_nodes=MAX_NODES)) as plant:
        plant.initialize()
        hold = plant.hold().copy()
        np.testing.assert_allclose(hold, lin.u0, rtol=1e-12)
        speeds = plant.real_access(["motor[1].omega", "motor[2].omega"])
        rows = [speeds.get().copy()]
        plant.tau.set(hold + du)
        for _ in range(steps):
            plant.advance(h)
            rows.append(speeds.get().copy())
    fmu = np.array(rows)
    linear = _linear_step(lin, du, h, steps)[:, :2]
    peak = np.abs(fmu).max(axis=0)
    assert peak[0] > 1.0 and peak[1] > 0.1 * peak[0]  # a real response on both motors
    mismatch = np.abs(fmu - linear).max(axis=0) / peak  # measured 0.13-1.2 %
    assert mismatch.max() < 0.02, mismatch


@pytest.mark.parametrize("case", list(CASES))
def test_siso_torque_to_speed(case):
    lin = _linear(case, 10)
    siso = lin.siso(1)

    def G1(w):
        return np.squeeze(siso.frequency_response(np.atleast_1d(w)).complex)

    # high frequency: the motor inertia alone, 1/(A s)
    w_hf = 1e4
    assert abs(G1(w_hf)) * w_hf * MOTOR_INERTIA == pytest.approx(1.0, rel=0.05)
    # low frequency: no rigid winch mode, G(s) ~ s * compliance with positive compliance
    # (more torque reels in: phi grows); it is the linear statics -[A^-1 B]_phi1,1
    compliance = -np.linalg.solve(lin.A, lin.B[:, 0])[lin.state_names.index("motor[1].phi")]
    assert compliance > 0
    assert abs(G1(0.0)) < 1e-6 * compliance
    w_lf = 1e-3
    assert (G1(w_lf) / (1j * w_lf)).real == pytest.approx(compliance, rel=1e-3)
    # collocated torque -> speed of a passive mechanism: Re G(jw) >= 0
    w = np.logspace(-2, 4, 600)
    g = G1(w)
    assert g.real.min() >= -1e-6 * np.abs(g).max()


def test_transfer_function_of_a_small_model():
    """``siso(i, tf=True)`` for massless cables (14 states) agrees with the StateSpace."""
    lin = linearize_plant(CASES["steel-rope"], max_nodes=MAX_NODES, n_nodes=0)
    w = np.logspace(-2, 4, 200)
    ss = np.squeeze(lin.siso(2).frequency_response(w).complex)
    tf = np.squeeze(lin.siso(2, tf=True).frequency_response(w).complex)
    np.testing.assert_allclose(tf, ss, rtol=1e-6)
