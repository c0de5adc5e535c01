"""Time scaling against an independent check: an LP margin, the largest s such that some
tensions with W T = f keep every tension and every motor torque (from eq. 6) at least s inside
its limits, evaluated on a grid of its own (not the code's 401 samples, with the instant just
before the parabolic profile's mid-edge acceleration jump) and minimized by scipy around every
grid minimum, so a peak between samples cannot hide. At the returned duration the margin stays
>= 0 everywhere; 0.1 % faster it goes negative somewhere."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import linprog, minimize_scalar

from cosim.robot import CameraRobot
from cosim.robot.time_scaling import shortest_durations
from cosim.robot.trajectory import paper_triangle, plan

ROBOT = CameraRobot.paper().replace(cable_rho=0.0456)
GRID = 600  # per smooth piece; incommensurate with the code's 401 samples per edge


def _lp_margin(robot: CameraRobot, traj, t: float) -> float:
    """Massless cables: max s with W T = f, lo + s <= T <= hi - s, the torque limits of eq. (6)
    written as tension bounds and checked again on the LP's tensions."""
    smp = traj.sample(np.array([t]))
    X, V, A = smp.position[0], smp.velocity[0], smp.acceleration[0]
    _, Ld, Ldd = robot.cable_kinematics(X, V, A)
    W = robot.structure_matrix(X)
    f = robot.required_wrench(A)
    zero = robot.motor_torques(np.zeros(4), Ld, Ldd)  # tau = A phi'' + C phi' + lever T
    lo = np.maximum(robot.T_min, (robot.tau_min - zero) / robot.lever)
    hi = np.minimum(robot.T_max, (robot.tau_max - zero) / robot.lever)
    ones = np.ones((4, 1))
    res = linprog(np.r_[np.zeros(4), -1.0],
                  A_ub=np.block([[-np.eye(4), ones], [np.eye(4), ones]]), b_ub=np.r_[-lo, hi],
                  A_eq=np.c_[W, np.zeros(3)], b_eq=f, bounds=[(None, None)] * 5)
    assert res.status == 0, res.message
    s, T = -res.fun, res.x[:4]
    if s >= 0:
        tau = robot.motor_torques(T, Ld, Ldd)
        assert np.all(tau <= robot.tau_max + 1e-6) and np.all(tau >= robot.tau_min - 1e-6)
    return s


def _worst_margin(robot: CameraRobot, a, b, method: str, T: float) -> tuple[float, float]:
    """Smallest LP margin over the edge (N) and where (s): grid, then a bounded scalar
    minimization between the neighbours of every grid minimum. The parabolic profile's two
    pieces are searched apart, the first up to just before its acceleration jump at T/2."""
    traj = plan(np.array([a, b]), [T], method)
    pieces = [(0.0, T / 2 * (1 - 1e-12)), (T / 2, T)] if method == "parabolic" else [(0.0, T)]
    best = (np.inf, 0.0)
    for p0, p1 in pieces:
        t = np.linspace(p0, p1, GRID)
        g = np.array([_lp_margin(robot, traj, x) for x in t])
        padded = np.r_[np.inf, g, np.inf]
        for k in np.flatnonzero((g <= padded[:-2]) & (g <= padded[2:])):
            best = min(best, (g[k], t[k]))
            r = minimize_scalar(lambda x: _lp_margin(robot, traj, x), method="bounded",
                                bounds=(t[max(k - 1, 0)], t[min(k + 1, GRID - 1)]),
                                options={"xatol": 1e-9 * T})
            best = min(best, (r.fun, r.x))
    return best


@pytest.mark.slow
@pytest.mark.parametrize("method", ["parabolic", "quintic", "septic"])
def test_shortest_durations_are_tight(method):
    waypoints, _ = paper_triangle()
    limits = shortest_durations(ROBOT, waypoints, method, cable_weight=False)
    for (a, b), edge in zip(itertools.pairwise(waypoints), limits, strict=True):
        assert np.isfinite(edge.duration)
        assert edge.limit in ("T_min", "T_max", "tau_min", "tau_max") and 1 <= edge.cable <= 4
        margin, where = _worst_margin(ROBOT, a, b, method, edge.duration)
        assert margin >= -1e-6, (f"{method} edge {a} -> {b}: {edge.duration:.5f} s leaves "
                                 f"{margin:.4f} N at t = {where:.5f} s")
        assert _worst_margin(ROBOT, a, b, method, 0.999 * edge.duration)[0] < 0


def test_paper_durations_are_feasible_and_none_is_not_time_scalable():
    waypoints, durations = paper_triangle()
    for rho in (0.456, 0.0456):
        robot = CameraRobot.paper().replace(cable_rho=rho)
        quintic = shortest_durations(robot, waypoints, "quintic")
        assert all(e.duration < d for e, d in zip(quintic, durations, strict=True))
    none = shortest_durations(ROBOT, waypoints, "none")
    assert all(np.isinf(e.duration) and "velocity jumps" in e.limit for e in none)


def test_torque_limit_binds_for_weak_motors():
    weak = ROBOT.replace(tau_max=np.full(4, 2.5), tau_min=np.full(4, -2.5))
    waypoints, _ = paper_triangle()
    limits = shortest_durations(weak, waypoints, "quintic", cable_weight=False)
    assert all("tau" in e.limit + e.against for e in limits)
    strong = shortest_durations(ROBOT, waypoints, "quintic", cable_weight=False)
    assert all(w.duration > s.duration for w, s in zip(limits, strong, strict=True))


def test_bad_waypoints():
    with pytest.raises(ValueError, match=r"shape \(m\+1, 3\)"):
        shortest_durations(ROBOT, np.zeros((1, 3)))
