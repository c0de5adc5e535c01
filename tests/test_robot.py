"""Robot model and tension distribution against independent references: finite differences for
the kinematics, a QP and LPs (scipy) for the tension distribution, the plant FMU for the
heavy-cable correction."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog, minimize

from cosim import Plant
from cosim.robot import CameraRobot, InfeasibleWrench
from fmus.table import defaults

ROBOT = CameraRobot.paper()
RNG = np.random.default_rng(2026)


def _random_poses(n: int) -> np.ndarray:
    return RNG.uniform([3.0, 3.0, 1.0], [37.0, 27.0, 20.0], size=(n, 3))


def test_paper_robot_is_table1_from_the_fmu_table():
    d = defaults()
    assert ROBOT.mass == d["platform.m"] == 25.0
    np.testing.assert_array_equal(ROBOT.pulleys[2], [40.0, 30.0, 24.0])
    assert ROBOT.cable_rho == 0.456 and ROBOT.T_min == 10.0 and ROBOT.T_max == 3000.0
    assert ROBOT.EA == pytest.approx(2.8e10 * np.pi * 0.003 ** 2 / 4)
    back = CameraRobot.from_fmu_parameters(ROBOT.fmu_parameters())
    assert back.fmu_parameters() == ROBOT.fmu_parameters()
    with pytest.raises(KeyError, match="not FMU parameters"):
        CameraRobot.from_fmu_parameters({"platform.mass": 1.0})


def test_kinematics_against_finite_differences():
    X = _random_poses(50)
    L, U = ROBOT.inverse_kinematics(X)
    np.testing.assert_allclose(np.linalg.norm(U, axis=2), 1.0)
    np.testing.assert_allclose(L, np.linalg.norm(ROBOT.pulleys[None] - X[:, None], axis=2))
    J = ROBOT.length_jacobian(X)
    eps = 1e-6
    for k in range(3):
        dX = np.zeros(3)
        dX[k] = eps
        fd = (ROBOT.inverse_kinematics(X + dX)[0] - ROBOT.inverse_kinematics(X - dX)[0]) / (2 * eps)
        np.testing.assert_allclose(J[..., k], fd, atol=1e-8)
    W = ROBOT.structure_matrix(X)
    h = ROBOT.null_vector(X)
    np.testing.assert_allclose(np.einsum("nki,ni->nk", W, h), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(h, axis=1), 1.0)
    assert np.all(h[:, 0] > 0)
    # this suspended robot: h has mixed signs (+, -, +, -)
    assert np.all(np.sign(h) == [1, -1, 1, -1])


def test_cable_rates_against_finite_differences_along_a_path():
    t = np.linspace(0.0, 2.0, 2001)
    X = np.stack([10 + 3 * np.sin(t), 12 + t ** 2, 6 + np.cos(2 * t)], axis=1)
    V = np.stack([3 * np.cos(t), 2 * t, -2 * np.sin(2 * t)], axis=1)
    A = np.stack([-3 * np.sin(t), 2 + 0 * t, -4 * np.cos(2 * t)], axis=1)
    L, Ld, Ldd = ROBOT.cable_kinematics(X, V, A)
    dt = t[1] - t[0]
    np.testing.assert_allclose(Ld[1:-1], (L[2:] - L[:-2]) / (2 * dt), atol=1e-5)
    np.testing.assert_allclose(Ldd[1:-1], (L[2:] - 2 * L[1:-1] + L[:-2]) / dt ** 2, atol=1e-4)


def _qp(W: np.ndarray, f: np.ndarray, target: np.ndarray, lo: float, hi: float):
    """min ||T - target||^2 s.t. W T = f, lo <= T <= hi (SLSQP from a feasible LP point, on
    tensions scaled to order 1)."""
    s = max(np.abs(f).max(), 1.0)
    x0 = linprog(np.zeros(4), A_eq=W, b_eq=f, bounds=[(lo, hi)] * 4).x / s
    g = target / s
    res = minimize(lambda T: np.sum((T - g) ** 2), x0=x0, jac=lambda T: 2 * (T - g),
                   method="SLSQP", bounds=[(lo / s, hi / s)] * 4,
                   constraints=[{"type": "eq", "fun": lambda T: W @ T - f / s,
                                 "jac": lambda T: W}],
                   options={"ftol": 1e-15, "maxiter": 1000})
    res.x = res.x * s
    return res


def _random_feasible_cases(n: int):
    """Random poses and wrenches (accelerations up to 4 m/s^2) that an LP says are feasible."""
    out = []
    while len(out) < n:
        X = _random_poses(1)[0]
        f = ROBOT.required_wrench(RNG.uniform(-4, 4, 3))
        W = ROBOT.structure_matrix(X)
        lp = linprog(np.zeros(4), A_eq=W, b_eq=f, bounds=[(ROBOT.T_min, ROBOT.T_max)] * 4)
        if lp.status == 0:
            out.append((X, f, W))
    return out


CASES = _random_feasible_cases(500)


@pytest.mark.slow
def test_min_norm_and_closest_agree_with_a_qp_on_500_random_cases():
    worst = 0.0
    for X, f, W in CASES:
        d = ROBOT.distribute_tensions(X, f)
        ref = _qp(W, f, np.zeros(4), ROBOT.T_min, ROBOT.T_max)
        assert ref.success
        worst = max(worst, np.abs(d.tensions - ref.x).max() / np.abs(ref.x).max())
        prev = RNG.uniform(0, 400, 4)
        c = ROBOT.distribute_tensions(X, f, method="closest", previous=prev)
        ref_c = _qp(W, f, prev, ROBOT.T_min, ROBOT.T_max)
        np.testing.assert_allclose(c.tensions, ref_c.x, rtol=1e-5, atol=1e-4)
        np.testing.assert_allclose(W @ d.tensions, f, atol=1e-8)
    assert worst < 1e-6


def test_interval_ends_agree_with_linear_programs():
    for X, f, W in CASES[:100]:
        d = ROBOT.distribute_tensions(X, f, method="centred")
        h = d.null_vector
        ends = [linprog(s * h, A_eq=W, b_eq=f, bounds=[(ROBOT.T_min, ROBOT.T_max)] * 4).fun * s
                for s in (1, -1)]
        np.testing.assert_allclose(d.interval, ends, atol=1e-6)
        assert d.lam == pytest.approx(np.mean(ends), abs=1e-6)


def test_batched_equals_single_pose():
    X = np.array([c[0] for c in CASES[:200]])
    f = np.array([c[1] for c in CASES[:200]])
    batch = ROBOT.distribute_tensions(X, f)
    for n in range(0, 200, 7):
        one = ROBOT.distribute_tensions(X[n], f[n])
        np.testing.assert_allclose(one.tensions, batch.tensions[n], rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(one.interval, batch.interval[n], rtol=1e-12, atol=1e-9)


def test_single_pose_with_cable_weight_and_limits_equals_the_batch():
    """The one-pose path (Cramer's rule and cofactors on floats) against the batched one (LU
    solve and determinants), with the heavy-cable correction, per-cable limits and "closest",
    including poses whose wrench is infeasible (not raised: the least-violating choice)."""
    heavy = ROBOT.replace(cable_rho=0.456)
    X = _random_poses(40)
    f = np.array([heavy.required_wrench(a) for a in RNG.uniform(-6, 6, (40, 3))])
    prev, limits = RNG.uniform(0, 800, (40, 4)), (RNG.uniform(5, 60, 4), 900.0)
    batch = heavy.distribute_tensions(X, f, "closest", prev, limits, cable_weight=True,
                                      raise_on_infeasible=False)
    assert 0 < batch.feasible.sum() < 40
    for n in range(40):
        one = heavy.distribute_tensions(X[n], f[n], "closest", prev[n], limits,
                                        cable_weight=True, raise_on_infeasible=False)
        assert one.feasible == batch.feasible[n]
        scale = 1 + np.abs(batch.tensions[n]).max()
        np.testing.assert_allclose(one.tensions, batch.tensions[n], rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(one.interval, batch.interval[n], rtol=1e-12, atol=1e-9)


def test_single_pose_results_are_remembered_safely():
    """The last pose's chords and null vector are remembered (a controller asks for them
    several times per step): alternating poses still get their own values, equal to a batch
    of one (the null vector: the one-pose cofactors against the batch's LU determinants, to a
    few ulp), and changing a returned array does not change the next answer."""
    X = _random_poses(3)
    fresh = CameraRobot.paper()
    for x in (X[0], X[1], X[0], X[0], X[2]):
        L, U = fresh.inverse_kinematics(x)
        Lb, Ub = ROBOT.inverse_kinematics(x[None])
        assert np.array_equal(L, Lb[0]) and np.array_equal(U, Ub[0])
        np.testing.assert_allclose(fresh.null_vector(x), ROBOT.null_vector(x[None])[0],
                                   rtol=0, atol=4 * np.finfo(float).eps)
        L[:] = -1.0
        fresh.null_vector(x)[:] = 0.0
    assert np.array_equal(fresh.inverse_kinematics(X[2])[0], ROBOT.inverse_kinematics(X[2:])[0][0])
    assert np.all(fresh.null_vector(X[2]) != 0.0)


@pytest.mark.parametrize(("acceleration", "limit"), [
    ((0.0, 0.0, -12.0), "T_min"),   # falling faster than gravity needs a push
    ((0.0, 0.0, 300.0), "T_max"),   # 30 g upward
])
def test_infeasible_wrench_names_pose_wrench_and_cable(acceleration, limit):
    X = np.array([20.0, 15.0, 8.0])
    f = ROBOT.required_wrench(np.array(acceleration))
    W = ROBOT.structure_matrix(X)
    assert linprog(np.zeros(4), A_eq=W, b_eq=f,
                   bounds=[(ROBOT.T_min, ROBOT.T_max)] * 4).status == 2  # the LP agrees
    with pytest.raises(InfeasibleWrench, match=limit) as err:
        ROBOT.distribute_tensions(X, f)
    assert "X = [20.0, 15.0, 8.0]" in str(err.value) and "wrench" in str(err.value)
    assert 1 <= err.value.cable <= 4
    batch = np.array([[20.0, 15.0, 8.0], [10.0, 10.0, 5.0]])
    with pytest.raises(InfeasibleWrench, match="pose 0 of the batch"):
        ROBOT.distribute_tensions(batch, np.stack([f, ROBOT.required_wrench()]))
    soft = ROBOT.distribute_tensions(batch, np.stack([f, ROBOT.required_wrench()]),
                                     raise_on_infeasible=False)
    assert soft.feasible.tolist() == [False, True]


def test_static_motor_torque_is_the_tension_lever():
    d = ROBOT.distribute_tensions(ROBOT.start)
    tau = ROBOT.motor_torques(d.tensions, np.zeros(4), np.zeros(4))
    np.testing.assert_allclose(tau, ROBOT.lever * d.tensions)


def _line_residual(T0: np.ndarray, h: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Relative distance, cable by cable, of tensions T from the line T0 + lambda h (h unit):
    independent of where on the line either side chose to be."""
    r = T - T0 - ((T - T0) @ h) * h
    return np.abs(r) / T


def _most_robust_lambda(robot: CameraRobot, d, delta: np.ndarray) -> float:
    """The FMU's tension_split = 0.5 criterion (variables.toml) applied to the robot's line: the
    lambda with the largest smallest margin to T_min at the platform end, T_max and the motor
    torques at the pulley end (margins in N, linear in lambda), by an LP in (lambda, s)."""
    T0, h = d.minimum_norm, d.null_vector
    a = np.r_[T0 - delta - robot.T_min, robot.T_max - T0 - delta,
              robot.tau_max / robot.lever - T0 - delta, T0 + delta - robot.tau_min / robot.lever]
    b = np.r_[h, -h, -h, h]  # margin_k = a_k + b_k lambda >= s
    res = linprog([0.0, -1.0], A_ub=np.c_[-b, np.ones(16)], b_ub=a, bounds=[(None, None)] * 2)
    assert res.status == 0 and -res.fun > 0, res.message
    return float(res.x[0])


@pytest.mark.parametrize(("rho", "tolerance"), [(0.0456, 0.01), (0.456, 0.23)])
def test_cable_weight_correction_against_the_plant_fmu(rho, tolerance):
    """The parabolic correction against the FMU's exact heavy chains (N = 20) at p1: within
    1 % for a real steel rope and 23 % for Table 1's cables that sag 6-7 m (measured: 0.68 % and
    22.1 %, the platform end of the two slackest cables); massless statics are off by far more.

    Nothing is copied from the FMU into the robot's choice: (1) the FMU's platform-end tensions
    + delta and pulley-end tensions - delta lie on the robot's line T0 + lambda h, whatever
    lambda; (2) the robot's own most robust point (the FMU's documented tension_split = 0.5
    criterion, solved by an LP on the robot's model) gives the FMU's tensions at split 0.5."""
    robot = ROBOT.replace(cable_rho=rho)
    with Plant({"cable.rho": rho, "N_nodes": 20, "tension_split": 0.5}) as plant:
        plant.initialize()
        eq = plant.equilibrium()
    platform, pulley = eq["T_platform"], eq["T_pulley"]
    delta = robot.cable_weight_offsets(robot.start)
    heavy = robot.distribute_tensions(robot.start, cable_weight=True)
    T0, h = heavy.minimum_norm, heavy.null_vector
    err_platform = _line_residual(T0 - delta, h, platform)
    err_pulley = _line_residual(T0 + delta, h, pulley)
    assert err_platform.max() < tolerance and err_pulley.max() < tolerance

    T = T0 + _most_robust_lambda(robot, heavy, delta) * h
    assert heavy.interval[0] <= (T - T0) @ h <= heavy.interval[1]
    np.testing.assert_allclose(T - delta, platform, rtol=tolerance)
    np.testing.assert_allclose(T + delta, pulley, rtol=tolerance)

    light = robot.distribute_tensions(robot.start)
    light_platform = _line_residual(light.minimum_norm, light.null_vector, platform)
    light_pulley = _line_residual(light.minimum_norm, light.null_vector, pulley)
    assert light_platform.max() > 2 * err_platform.max()
    assert light_pulley.max() > 2 * err_pulley.max()
    lam_light = _most_robust_lambda(robot, light, np.zeros(4))
    T_light = light.minimum_norm + lam_light * light.null_vector
    assert np.abs(T_light / platform - 1).max() > 2 * np.abs((T - delta) / platform - 1).max()


def test_bad_arguments():
    with pytest.raises(ValueError, match="unknown tension method 'qp'"):
        ROBOT.distribute_tensions(ROBOT.start, method="qp")
    with pytest.raises(ValueError, match="needs the previous tensions"):
        ROBOT.distribute_tensions(ROBOT.start, method="closest")
    with pytest.raises(ValueError, match="3 coordinates"):
        ROBOT.distribute_tensions(np.zeros((5, 2)))


def test_one_pose_kernel_refuses_wrong_sizes_and_survives_bad_numbers():
    """The compiled one-pose functions name a wrong vector length instead of reading past it,
    and a pose on a pulley or NaN gives NaN or an infeasible mark, never a crash."""
    with pytest.raises(ValueError, match="platform position needs 3 values"):
        ROBOT.pose([1.0, 2.0])
    with pytest.raises(ValueError, match="wrench needs 3 values"):
        ROBOT.distribute_pose(ROBOT.start, [0.0, 245.0])
    with pytest.raises(ValueError, match="previous tensions needs 4 values"):
        ROBOT.distribute_pose(ROBOT.start, None, "closest", [1.0, 2.0])
    on_pulley = ROBOT.pose(ROBOT.pulleys[0])
    assert all(np.isnan(v) for v in on_pulley.h)
    bad = ROBOT.distribute_pose([np.nan, 1.0, 1.0])
    assert not bad.feasible and bad.lam == 0.0
