"""Time scaling against an independent check: at 1 % above the shortest duration an LP finds
tensions that keep every tension and every motor torque (computed from eq. 6) within limits at
every sample; at 1 % below, some sample has none."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import linprog

from cosim.robot import CameraRobot
from cosim.robot.time_scaling import shortest_durations
from cosim.robot.trajectory import paper_triangle, plan

ROBOT = CameraRobot.paper().replace(cable_rho=0.0456)


def _lp_feasible_everywhere(robot: CameraRobot, a, b, method: str, T: float) -> bool:
    """Massless-cable check (cable weight off) sample by sample with explicit torques."""
    traj = plan(np.array([a, b]), [T], method)
    smp = traj.sample(np.linspace(0, T, 401))
    _, Ld, Ldd = robot.cable_kinematics(smp.position, smp.velocity, smp.acceleration)
    for n in range(len(smp.t)):
        W = robot.structure_matrix(smp.position[n])
        f = robot.required_wrench(smp.acceleration[n])
        # torque limits as tension bounds via eq. (6): tau = A phi'' + C phi' + lever T
        zero = robot.motor_torques(np.zeros(4), Ld[n], Ldd[n])
        lo = np.maximum(robot.T_min, (robot.tau_min - zero) / robot.lever)
        hi = np.minimum(robot.T_max, (robot.tau_max - zero) / robot.lever)
        if np.any(lo > hi):
            return False
        res = linprog(np.zeros(4), A_eq=W, b_eq=f, bounds=list(zip(lo, hi, strict=True)))
        if res.status != 0:
            return False
        tau = robot.motor_torques(res.x, Ld[n], Ldd[n])
        assert np.all(tau <= robot.tau_max + 1e-6) and np.all(tau >= robot.tau_min - 1e-6)
    return True


@pytest.mark.parametrize("method", ["parabolic", "quintic", "septic"])
def test_shortest_durations_are_tight(method):
    waypoints, _ = paper_triangle()
    limits = shortest_durations(ROBOT, waypoints, method, cable_weight=False)
    for (a, b), edge in zip(itertools.pairwise(waypoints), limits, strict=True):
        assert np.isfinite(edge.duration)
        assert edge.limit in ("T_min", "T_max", "tau_min", "tau_max") and 1 <= edge.cable <= 4
        assert _lp_feasible_everywhere(ROBOT, a, b, method, 1.01 * edge.duration)
        assert not _lp_feasible_everywhere(ROBOT, a, b, method, 0.99 * edge.duration)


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
