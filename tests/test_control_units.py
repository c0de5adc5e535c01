"""Controller, observer and estimator pieces against independent references: python-control's
Tustin discretization, the analytic step response of Q, robot statics, inverse kinematics and
the plant FMU's heavy-cable equilibrium."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from cosim import Plant
from cosim.control.estimation import WinchEstimator
from cosim.control.feedforward import FeedForwardController, critical_gains
from cosim.control.filters import DiscreteFilter, q_filter, q_over_gn, tustin
from cosim.control.observer import DisturbanceObserver
from cosim.control.observer_stability import sampled_observer_radius, smallest_stable_psi
from cosim.robot import CameraRobot

ROBOT = CameraRobot.paper()


@pytest.mark.parametrize("psi", [0.01, 0.05, 0.2])
def test_tustin_filters_match_python_control(psi):
    h = 1e-3
    for num, den in (q_filter(psi), q_over_gn(psi, 7.52e-4, 1.88e-4)):
        b, a = tustin(num, den, h)
        ref = ct.c2d(ct.tf(num, den), h, "tustin")
        np.testing.assert_allclose(b, ref.num[0][0] / ref.den[0][0][0], rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(a, ref.den[0][0] / ref.den[0][0][0], rtol=1e-10, atol=1e-14)


def test_q_filter_step_response_and_dc_gain():
    """Q = (3 psi s + 1)/(psi s + 1)^3: with x = t/psi its unit step response is
    1 - exp(-x) (1 + x - x^2) (partial fractions 1/s - 1/(s+1) - 1/(s+1)^2 + 2/(s+1)^3)."""
    psi, h = 0.05, 1e-3
    f = DiscreteFilter(*tustin(*q_filter(psi), h), 1)
    # Tustin averages the input over each step: its samples sit half a step late
    t = (np.arange(0, 500) + 0.5) * h
    y = np.array([f(np.array([1.0]))[0] for _ in t])
    tau = t / psi
    exact = 1 - np.exp(-tau) * (1 + tau - tau ** 2)
    assert np.abs(y - exact).max() < 5e-4
    assert y.max() > 1.0  # this Q overshoots (its |Q| peaks above 1)
    for _ in range(1500):  # 2 s = 40 psi: the DC gain is 1
        last = f(np.array([1.0]))[0]
    assert abs(last - 1) < 1e-8
    with pytest.raises(ValueError, match="positive time constant"):
        q_filter(0.0)


def test_filter_starts_in_steady_state():
    f = DiscreteFilter(*tustin(*q_filter(0.05), 1e-3), 3, initial=np.array([1.0, -2.0, 5.0]))
    for _ in range(5):
        np.testing.assert_allclose(f(np.array([1.0, -2.0, 5.0])), [1.0, -2.0, 5.0], rtol=1e-9)


def _observer(psi: float = 0.05, project: bool = True, enabled: bool = True
              ) -> DisturbanceObserver:
    obs = DisturbanceObserver(psi=psi, project=project, enabled=enabled)  # Table 1, 1 ms
    obs.initialize(0.0)
    return obs


def test_observer_estimates_a_load_deviation_and_projects_out_the_null_space():
    """A drive at rest (omega = 0) whose cable pulls 1 N m more than the feed-forward assumed:
    u - lever T_cmd = -(extra load); the estimate converges to it within a few psi. (Open
    loop: the compensation is not applied, or with no drive dynamics it would integrate.)"""
    obs = _observer(project=False, enabled=False)
    T_cmd = np.array([300.0, 100.0, 120.0, 140.0])
    extra = np.array([1.0, -0.5, 0.25, 0.0])  # N m the feed-forward misses
    tau1 = ROBOT.lever * T_cmd - extra  # the torque that balances the true load at rest
    values = {**{f"T_cmd[{i}]": T_cmd[i - 1] for i in range(1, 5)},
              **{f"tau1[{i}]": tau1[i - 1] for i in range(1, 5)},
              **{f"omega[{i}]": 0.0 for i in range(1, 5)},
              **{f"X[{k}]": ROBOT.start[k - 1] for k in range(1, 4)}}
    obs.set(values)
    d = []
    for n in range(2000):  # 40 psi
        obs.do_step(n * 1e-3, 1e-3)
        obs.set({f"tau1[{i}]": tau1[i - 1] for i in range(1, 5)})
        d.append([obs.values[f"d_hat[{i}]"] for i in range(1, 5)])
    d = np.array(d)
    np.testing.assert_allclose(d[-1], -extra, atol=1e-6)
    projected = _observer(project=True, enabled=False)
    projected.set(values)
    for n in range(400):
        projected.do_step(n * 1e-3, 1e-3)
    h = ROBOT.null_vector(ROBOT.start)
    d_hat = np.array([projected.values[f"d_hat[{i}]"] for i in range(1, 5)])
    projected.enabled = True
    projected.do_step(0.4, 1e-3)
    tau2 = np.array([projected.values[f"tau2[{i}]"] for i in range(1, 5)])
    assert abs(h @ tau2) < 1e-9 and abs(h @ d_hat) > 0.1


@pytest.mark.parametrize(("k", "psi"), [(0.8, 5e-4), (0.5, 5e-4), (0.3, 1e-3), (1.25, 0.3)])
def test_sampled_observer_radius_matches_python_control(k, psi):
    """The observer's own loop (ZOH drive, Tustin Q on the last torque, Tustin Q/Gn on the
    speed) against python-control's discrete feedback of the same blocks."""
    import control as ct

    from cosim.control.filters import q_filter, q_over_gn, tustin

    h, A, C = 1e-3, ROBOT.motor_A[0], ROBOT.motor_C[0]
    qd = ct.ss(ct.tf(*tustin(*q_filter(psi), h), dt=h))
    fd = ct.ss(ct.tf(*tustin(*q_over_gn(psi, A, C), h), dt=h))
    gd = ct.ss(ct.c2d(ct.tf([1.0], [k * A, C]), h, "zoh"))
    delay = ct.ss(ct.tf([1.0], [1.0, 0.0], dt=h))
    loop = ct.feedback(1, fd * gd - qd * delay)
    expected = np.abs(np.linalg.eigvals(ct.ss(loop).A)).max()
    assert sampled_observer_radius(psi, h, k * A, C, A, C) == pytest.approx(expected, rel=1e-8)


def test_observer_refuses_a_psi_that_makes_it_unstable():
    psi_min = smallest_stable_psi(1e-3, ROBOT)
    assert 3e-4 < psi_min < 1e-3  # about half a step at 1 ms
    with pytest.raises(ValueError, match=r"makes the observer unstable .* use psi >= "):
        DisturbanceObserver(psi=0.9 * psi_min)  # the default context: 1 ms
    DisturbanceObserver(psi=1.1 * psi_min)
    # the threshold scales with the step
    assert smallest_stable_psi(1e-2, ROBOT) == pytest.approx(10 * psi_min, rel=0.05)


def test_controller_at_rest_commands_the_static_tensions():
    ctrl = FeedForwardController(cable_weight=False)  # Table 1 at p1, no plant equilibrium
    ctrl.initialize(0.0)
    X = ROBOT.start
    ctrl.set({**{f"X_d[{k}]": X[k - 1] for k in range(1, 4)},
              **{f"X[{k}]": X[k - 1] for k in range(1, 4)}})
    ctrl.do_step(0.0, 1e-3)
    tau = np.array([ctrl.values[f"tau[{i}]"] for i in range(1, 5)])
    T = ROBOT.distribute_tensions(X, method="closest", previous=np.zeros(4)).tensions
    np.testing.assert_allclose(tau, ROBOT.lever * T, rtol=1e-12)
    Kp, Kd = critical_gains(3.0)
    assert (Kp, Kd) == (9.0, 6.0)


def test_winch_estimate_inverts_kinematics_and_sag_awareness_helps():
    X = np.array([18.0, 12.0, 7.0])
    L, _ = ROBOT.inverse_kinematics(X)
    est = WinchEstimator(ROBOT.replace(cable_rho=0.0), L0_start=L, sag_aware=False,
                         iterations=8)
    Xe, _ = est.estimate(np.zeros(4), np.zeros(4), None)
    np.testing.assert_allclose(Xe, X, atol=1e-9)
    # Table 1's heavy cables at p1: straight-cable FK is off by metres, sag-aware by much less
    with Plant({"N_nodes": 20}) as plant:
        plant.initialize()
        eq = plant.equilibrium()
    errors = {}
    for sag in (False, True):
        e = WinchEstimator(ROBOT, eq["L0"], sag_aware=sag, iterations=20)
        Xe, _ = e.estimate(np.zeros(4), np.zeros(4), eq["T_pulley"])
        errors[sag] = float(np.linalg.norm(Xe - ROBOT.start))
    # measured: 2.4 m straight, 0.86 m sag-aware (the parabolic sag is crude at 6-7 m sag)
    assert errors[False] > 1.0 and errors[True] < errors[False] / 2
