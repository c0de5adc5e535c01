"""The plant's own chain statics from Python (cosim.robot.cable_statics, libcablestatics) against
independent references:

- Irvine's elastic catenary (tests/reference/irvine.py): end tensions, sag and the unstretched
  length converge to it at second order in 1/N;
- the FMU's own initialization (same C code, through the FMI glue and its rhs): L0, tensions,
  sag, holding torques and node positions at tension_split 0.5 (the most robust point), 0 and 1;
- analytic force balance at the platform; the null direction and dL0/dlam by finite differences;
- massless cables (N = 0) against rigid statics (CameraRobot.distribute_tensions) with the
  max-min point found independently (scipy);
- the interval ends (margin 0, infeasible just outside) and the best point (a maximum);
- warm start (along the paper's triangle at 1 kHz) against cold start;
- rates along a moving reference against a direct difference of solves along the trajectory;
- bad input: a clear InfeasibleStatics / ValueError naming pose and reason, never a crash (also
  under AddressSanitizer and UndefinedBehaviorSanitizer in a subprocess).
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import null_space
from scipy.optimize import brentq, minimize_scalar

from cosim.loop.plant import per_axis, per_cable
from cosim.robot import CameraRobot
from cosim.robot.cable_statics import CableStatics, InfeasibleStatics, StaticsSolution
from cosim.robot.trajectory import paper_triangle, plan
from fmus import build_dir, statics_library
from fmus.build.sources import PHYSICS_DIR, STATICS_SOURCES, c_sources
from tests.reference.irvine import elastic_catenary

ROBOT = CameraRobot.paper()
P1 = ROBOT.start.copy()
POSES = [P1, np.array([30.0, 25.0, 10.0]), np.array([20.0, 20.0, 6.0])]
RHOS = (0.456, 0.0456)


def robot(rho: float = 0.456, **changes) -> CameraRobot:
    return ROBOT.replace(cable_rho=rho, **changes)


def weight_vector(r: CameraRobot) -> np.ndarray:
    return np.array([0.0, 0.0, -r.mass * r.gravity])


# ------------------------------------------------------------------ the library itself

def test_library_is_built_once_and_the_fmu_compiles_the_same_source():
    lib = statics_library()
    assert lib.exists() and lib.parent == build_dir()
    stamp = lib.with_name(lib.name + ".digest")
    before = (lib.stat().st_mtime_ns, stamp.read_text())
    assert statics_library() == lib
    assert (lib.stat().st_mtime_ns, stamp.read_text()) == before  # cached, not rebuilt
    # one source of truth: the FMU's model.c has no statics of its own, it calls the statics'
    # files, the library's own
    model = (PHYSICS_DIR / "model.c").read_text()
    assert "chain_residual" not in model and "solve_mu" not in model
    assert '#include "statics.h"' in model and "cs_find_interval(" in model
    assert {p.name for p in STATICS_SOURCES} <= set(c_sources(2)) & set(c_sources(3))


def test_solution_fields_and_units():
    eq = CableStatics(robot(), 10).solve(P1)
    assert isinstance(eq, StaticsSolution)
    for name in ("L0", "T_platform", "T_pulley", "T_low", "weight", "sag", "tau_hold",
                 "null_direction"):
        assert getattr(eq, name).shape == (4,), name
    assert eq.u_platform.shape == eq.u_pulley.shape == (4, 3)
    np.testing.assert_allclose(np.linalg.norm(eq.u_platform, axis=1), 1.0, rtol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(eq.u_pulley, axis=1), 1.0, rtol=1e-14)
    np.testing.assert_allclose(eq.weight, ROBOT.cable_rho * ROBOT.gravity * eq.L0, rtol=1e-14)
    assert np.all(eq.u_pulley[:, 2] < 0)  # from the pulley down into the span
    assert eq.feasible and eq.margin > 0 and 0 <= eq.limiting < 4
    # the holding torque is the drum load: (r_w/n) T_pulley to within the strain
    strain = eq.T_pulley / ROBOT.EA
    assert np.all(np.abs(eq.tau_hold / (ROBOT.lever * eq.T_pulley) - 1) <= strain)
    with pytest.raises(AttributeError):
        eq.lam = 1.0  # frozen


# ------------------------------------------------------------------ Irvine's catenary

def _catenary(r: CameraRobot, P: np.ndarray, i: int, L0: float):
    A = r.pulleys[i]
    span, rise = float(np.hypot(*(A[:2] - P[:2]))), float(A[2] - P[2])
    return span, rise, elastic_catenary(span, rise, L0, r.EA, r.cable_rho * r.gravity)


@pytest.mark.slow
def test_converges_to_irvine_catenary_at_second_order():
    """For the library's L0, Irvine's end tensions and sag; for the library's H, Irvine's L0."""
    r, P = robot(), POSES[2]
    errors = []
    for n in (10, 20, 40, 80, 160):
        eq = CableStatics(r, n).solve(P, lam=0.0)
        worst = np.zeros(4)
        for i in range(4):
            span, rise, cat = _catenary(r, P, i, eq.L0[i])
            L0_for_H = brentq(lambda L, span=span, rise=rise, H=eq.H[i]: elastic_catenary(
                span, rise, L, r.EA, r.cable_rho * r.gravity).H - H,
                0.9 * eq.L0[i], 1.1 * eq.L0[i], xtol=1e-13)
            worst = np.maximum(worst, [abs(eq.T_platform[i] / cat.T_a - 1),
                                       abs(eq.T_pulley[i] / cat.T_b - 1),
                                       abs(eq.sag[i] / cat.sag - 1),
                                       abs(L0_for_H / eq.L0[i] - 1)])
        errors.append(worst)
    errors = np.array(errors)
    # measured: 4.5e-3, 3.2e-3, 4.3e-3, 2.3e-4 at N = 10; 2.1e-5, 1.5e-5, 2.0e-5, 1.1e-6 at 160
    assert np.all(errors[-1] < [3e-5, 3e-5, 3e-5, 2e-6])
    ratios = errors[:-1] / errors[1:]
    # second order: 4 per halving of the segment (the sag, sampled at the nodes, less regular)
    assert np.all(ratios[:, [0, 1, 3]] > 3.5) and np.all(ratios[:, 2] > 3.0), ratios
    assert errors[0].max() > 1e-3, "Table 1's cables at N = 10 are visibly discrete"


@pytest.mark.parametrize("rho", RHOS)
def test_sag_is_metres_for_table1_cables(rho):
    eq = CableStatics(robot(rho), 10).solve(P1)
    assert (eq.sag.max() > 4.0) == (rho == 0.456)


# ------------------------------------------------------------------ the FMU's own initialization

FMU_CASES = [(n, rho, i) for n in (0, 5, 10, 20) for rho in RHOS for i in range(3)
             if not (n == 0 and rho != RHOS[0])]


@pytest.mark.parametrize(("n", "rho", "pose"), FMU_CASES)
def test_most_robust_point_is_the_fmus_initialization(make_plant, n, rho, pose):
    X = POSES[pose]
    plant = make_plant({"N_nodes": n, "cable.rho": rho,
                        **dict(zip(per_axis("platform.r_start[{k}]"), X, strict=True))})
    fmu = plant.equilibrium()
    statics = CableStatics(robot(rho), n)
    eq = statics.solve(X)  # lam=None: the most robust point = tension_split 0.5
    assert eq.lam == pytest.approx(statics.interval(X)[1], abs=1e-9)
    # the FMU reads its tensions off its node positions and its holding torques off its
    # equations of motion (zero motor acceleration at rest): measured agreement <= 2e-11
    for key in ("L0", "T_platform", "T_pulley", "T_low", "tau_hold"):
        np.testing.assert_allclose(getattr(eq, key), fmu[key], rtol=1e-9, err_msg=key)
    np.testing.assert_allclose(eq.sag, fmu["sag"], rtol=1e-9, atol=1e-12)
    nodes = np.array(plant.get([f"cable[{i}].node[{j}].r[{k}]" for i in range(1, 5)
                                for j in range(1, n + 1) for k in range(1, 4)]))
    np.testing.assert_allclose(statics.node_positions().ravel(), nodes, rtol=0, atol=1e-10)


@pytest.mark.parametrize(("split", "end"), [(0.0, 0), (1.0, 2), (0.25, None)])
def test_tension_split_maps_the_interval_like_the_fmu(make_plant, split, end):
    X, rho = POSES[1], 0.0456
    plant = make_plant({"N_nodes": 10, "cable.rho": rho, "tension_split": split,
                        **dict(zip(per_axis("platform.r_start[{k}]"), X, strict=True))})
    statics = CableStatics(robot(rho), 10)
    lo, best, hi = statics.interval(X)
    lam = (lo, best, hi)[end] if end is not None else lo + 2 * split * (best - lo)
    eq = statics.solve(X, lam=lam)
    fmu = plant.equilibrium()
    for key in ("L0", "T_platform", "T_pulley", "tau_hold"):
        np.testing.assert_allclose(getattr(eq, key), fmu[key], rtol=1e-9, err_msg=key)


# ------------------------------------------------------------------ analytic checks

@pytest.mark.parametrize("n", [0, 1, 5, 10, 30])
@pytest.mark.parametrize("rho", RHOS)
def test_force_balance_at_the_platform(n, rho):
    r = robot(rho)
    statics = CableStatics(r, n)
    rng = np.random.default_rng(n)
    for X in POSES:
        for force in (np.zeros(3), np.array([40.0, -25.0, 30.0]), -r.mass * rng.normal(0, 1, 3)):
            lo, best, hi = statics.interval(X, force)
            for lam in (None, lo, 0.5 * (lo + best), hi):
                eq = statics.solve(X, force, lam)
                total = eq.force_on_platform + force + weight_vector(r)
                assert np.abs(total).max() < 1e-9 * r.mass * r.gravity, total


def test_null_direction_and_length_slopes_are_the_family_tangent():
    statics = CableStatics(robot(), 10)
    best = statics.interval(P1)[1]
    eq = statics.solve(P1, lam=best)
    for h in (1e-2, 1e-3):  # central differences: error ~ h^2 (measured 1e-10 at 1e-2 N)
        up, down = statics.solve(P1, lam=best + h), statics.solve(P1, lam=best - h)
        np.testing.assert_allclose(eq.null_direction,
                                   (up.T_platform - down.T_platform) / (2 * h), atol=1e-8)
        np.testing.assert_allclose(eq.dL0_dlam, (up.L0 - down.L0) / (2 * h), atol=1e-9)
        np.testing.assert_allclose(eq.dT_pulley_dlam, (up.T_pulley - down.T_pulley) / (2 * h),
                                   atol=1e-8)
        # moving along the family leaves the platform force as it is
        np.testing.assert_allclose(up.force_on_platform, eq.force_on_platform, atol=1e-9)


def _rigid(X: np.ndarray, r: CameraRobot) -> tuple[np.ndarray, np.ndarray]:
    """Massless rigid statics: W T = m g up, T = T0 + t h (scipy, not the robot's code)."""
    e = r.pulleys - X
    W = (e / np.linalg.norm(e, axis=1, keepdims=True)).T
    T0 = np.linalg.pinv(W) @ -weight_vector(r)
    h = null_space(W)[:, 0]
    return T0, h if h[0] > 0 else -h


@pytest.mark.parametrize("pose", range(3))
def test_massless_cables_are_rigid_statics(pose):
    """N = 0: tensions T0 + t h with the interval of CameraRobot.distribute_tensions under the
    same limits, and the max-min point found independently."""
    X, r = POSES[pose], robot()
    statics = CableStatics(r, 0)
    lo, best, hi = statics.interval(X)
    # the drum load of a straight elastic cable: tau = (r_w/n) (T + T^2 / (2 EA))
    EA, rwn = r.EA, r.lever[0]
    T_tau = brentq(lambda T: rwn * (T + T * T / (2 * EA)) - r.tau_max[0], 0.0, r.T_max)
    upper = min(r.T_max, T_tau)
    ref = r.distribute_tensions(X, limits=(r.T_min, upper))
    T0, h = _rigid(X, r)
    for lam, t_ref in ((lo, ref.interval[0]), (hi, ref.interval[1])):
        eq = statics.solve(X, lam=lam)
        np.testing.assert_allclose(eq.T_platform, eq.T_pulley, rtol=1e-13)
        np.testing.assert_allclose(eq.T_platform, ref.minimum_norm + t_ref * ref.null_vector,
                                   rtol=1e-7)
        # the elastic cable is stretched by T/EA
        L = np.linalg.norm(r.pulleys - X, axis=1)
        np.testing.assert_allclose(eq.L0 * (1 + eq.T_platform / EA), L, rtol=1e-12)
        np.testing.assert_allclose(eq.tau_hold, rwn * (eq.T_platform
                                                       + eq.T_platform ** 2 / (2 * EA)),
                                   rtol=1e-12)

    def neg_margin(t: float) -> float:
        T = T0 + t * h
        tau = rwn * (T + T * T / (2 * EA))
        return -min(np.min(T - r.T_min), np.min(r.T_max - T),
                    np.min((r.tau_max - tau) / rwn), np.min((tau - r.tau_min) / rwn))

    t_best = minimize_scalar(neg_margin, bounds=tuple(ref.interval), method="bounded",
                             options={"xatol": 1e-10}).x
    eq = statics.solve(X)
    np.testing.assert_allclose(eq.T_platform, T0 + t_best * h, rtol=1e-6)
    assert eq.margin == pytest.approx(-neg_margin(t_best), rel=1e-8)
    assert eq.lam == pytest.approx(best, abs=1e-9)


@pytest.mark.parametrize("n", [0, 10])
@pytest.mark.parametrize("rho", RHOS)
def test_interval_ends_have_zero_margin_and_best_is_a_maximum(n, rho):
    r = robot(rho)
    statics = CableStatics(r, n)
    scale = r.mass * r.gravity + 4 * r.cable_rho * r.gravity * 40
    for X in POSES:
        lo, best, hi = statics.interval(X)
        assert lo < best < hi
        for lam, side in ((lo, -1), (hi, 1)):
            eq = statics.solve(X, lam=lam)
            assert eq.feasible and 0 <= eq.margin < 1e-8 * scale
            step = 1e-6 * (hi - lo)
            outside = statics.solve(X, lam=lam + side * step)
            assert not outside.feasible and outside.margin < 0
        top = statics.solve(X, lam=best).margin
        for d in (1e-6, 1e-3, 0.1):
            for lam in (best - d * (best - lo), best + d * (hi - best)):
                assert statics.solve(X, lam=lam).margin <= top + 1e-9


# ------------------------------------------------------------------ warm and cold

def _triangle(step: float = 1e-3):
    waypoints, durations = paper_triangle()
    traj = plan(waypoints, durations, "quintic")
    return traj, traj.sample(np.arange(0.0, durations.sum(), step))


@pytest.mark.parametrize("n", [0, 10])
@pytest.mark.parametrize("rho", RHOS)
def test_warm_start_along_the_triangle_equals_cold_start(n, rho):
    r = robot(rho)
    _, s = _triangle()
    warm, cold = CableStatics(r, n), CableStatics(r, n)
    forces = -r.mass * s.acceleration
    for k in range(len(s.t)):
        eq = warm.solve(s.position[k], forces[k])  # every pose at 1 kHz, warm
        if k % 2000 == 0:
            for lam in (None, eq.lam + 7.0):
                cold.reset()
                c = cold.solve(s.position[k], forces[k], lam)
                w = warm.solve(s.position[k], forces[k], lam)
                np.testing.assert_allclose(w.L0, c.L0, rtol=0, atol=1e-10)
                np.testing.assert_allclose(w.T_pulley, c.T_pulley, rtol=1e-9)
                assert w.lam == pytest.approx(c.lam, abs=1e-7)
            warm.solve(s.position[k], forces[k])
    assert warm.last_interval["cold"] is False  # the path never needed a search from scratch


@pytest.mark.parametrize("rho", [0.0456, 0.456])
def test_regulate_is_interval_clamp_and_solve(rho):
    """regulate() (one call, the interval's ends only near them) against the same step from
    interval(), the clamp and solve() on a second instance, along the triangle at 1 kHz with a
    rate that both tracks the best point and rides the limit (every 50th pose)."""
    r = robot(rho)
    _, s = _triangle()
    fast, slow = CableStatics(r, 10), CableStatics(r, 10)
    forces = -r.mass * s.acceleration
    lam = fast.interval(s.position[0], forces[0])[1]
    slow.interval(s.position[0], forces[0])
    for k in range(0, len(s.t), 50):
        step = 0.5 if k % 100 else 5.0
        out = fast.regulate(s.position[k], forces[k], lam, step, local=True)
        lo, best, hi = slow.interval(s.position[k], forces[k])
        ref = slow.solve(s.position[k], forces[k], min(max(lam + min(max(best - lam, -step),
                                                                     step), lo), hi))
        assert out.lam == pytest.approx(ref.lam, rel=1e-12, abs=1e-9)
        np.testing.assert_allclose(out.T_platform, ref.T_platform, rtol=1e-11)
        np.testing.assert_allclose(out.T_pulley, ref.T_pulley, rtol=1e-11)
        np.testing.assert_allclose(out.null_direction, ref.null_direction, rtol=1e-9, atol=1e-12)
        lam = out.lam


def test_regulate_holds_and_keeps_the_last_feasible_interval():
    """A force no tensions within the limits give: None, quickly (no cold scan), and the next
    feasible pose is found from the last interval; a fallback force is tried second."""
    r = robot()
    statics = CableStatics(r, 10)
    X = np.array([10.0, 10.0, 5.0])
    lam = statics.interval(X)[1]
    up = np.array([0.0, 0.0, 2000.0])  # lifts platform and cables: no taut equilibrium
    assert statics.regulate(X, up, lam, 0.5, local=True) is None
    assert statics.last_interval["cold"] is False
    back = statics.regulate(X, np.zeros(3), lam, 0.5, local=True)
    assert back is not None and back.lam == pytest.approx(lam, abs=1e-9)
    fallback = statics.regulate(X, up, lam, 0.5, fallback=np.zeros(3), local=True)
    np.testing.assert_allclose(fallback.T_platform, back.T_platform, rtol=1e-12)
    with pytest.raises(ValueError, match="X must have 3 components"):
        statics.regulate([1.0, 2.0], np.zeros(3), lam, 0.5)


def test_rates_match_a_direct_difference_along_the_trajectory():
    """rates() on the local Taylor path against solves on the trajectory itself (F = -m a)."""
    r = robot()
    statics = CableStatics(r, 10)
    traj, _ = _triangle()
    for t in (1.3, 5.0, 12.2):
        s = traj.sample(np.array([t]))
        X, V, A, J = s.position[0], s.velocity[0], s.acceleration[0], s.jerk[0]
        d = 1e-5  # the snap (jerk of a polynomial, differenced)
        snap = np.diff(traj.sample(np.array([t - d, t + d])).jerk, axis=0)[0] / (2 * d)
        for lam in (None, 3.0):
            rates = statics.rates(X, V, A, -r.mass * A, lam, dt=1e-3, force_rate=-r.mass * J,
                                  force_accel=-r.mass * snap)
            for h, rtol, atol in ((1e-3, 1e-6, 1e-6), (1e-4, 1e-4, 5e-3)):
                p = traj.sample(np.array([t - h, t, t + h]))
                L0 = [statics.solve(p.position[k], -r.mass * p.acceleration[k], lam).L0
                      for k in range(3)]
                np.testing.assert_allclose(rates.solution.L0, L0[1], rtol=0, atol=1e-10)
                np.testing.assert_allclose(rates.L0_dot, (L0[2] - L0[0]) / (2 * h),
                                           rtol=rtol, atol=1e-8)
                np.testing.assert_allclose(rates.L0_ddot, (L0[2] - 2 * L0[1] + L0[0]) / h ** 2,
                                           rtol=rtol, atol=atol)
            # without the force's second derivative d2L0/dt2 is visibly off (where snap != 0)
            short = statics.rates(X, V, A, -r.mass * A, lam, dt=1e-3, force_rate=-r.mass * J)
            np.testing.assert_allclose(short.L0_dot, rates.L0_dot, rtol=1e-6, atol=1e-9)
    # the warm start is left at the pose itself
    eq = statics.solve(X, -r.mass * A, 3.0)
    np.testing.assert_allclose(eq.L0, rates.solution.L0, atol=1e-10)


# ------------------------------------------------------------------ bad input

def test_the_hull_is_open_and_its_diagonals_inside():
    """The centre of the pulleys' rectangle lies on both diagonals (on an edge of every triangle
    of three pulleys) and is inside; a point on the hull's boundary is not."""
    r = robot()
    statics = CableStatics(r, 10)
    centre = [*np.mean(r.pulleys[:, :2], axis=0), 5.0]
    eq = statics.solve(centre)
    assert np.all(eq.T_low > 0)
    on_edge = [*np.mean(r.pulleys[:2, :2], axis=0), 5.0]  # midway between pulleys 1 and 2
    with pytest.raises(InfeasibleStatics, match="outside the horizontal hull"):
        statics.solve(on_edge)


def test_bad_poses_and_forces_raise_a_clear_error():
    statics = CableStatics(robot(), 10)
    with pytest.raises(InfeasibleStatics, match=r"X = \[50\.0, 10\.0, 5\.0\].*outside the "
                       "horizontal hull") as err:
        statics.solve([50.0, 10.0, 5.0])
    assert err.value.status == "outside hull"
    with pytest.raises(InfeasibleStatics, match=r"not below every pulley.*pulley 1") as err:
        statics.solve([10.0, 10.0, 30.0])
    assert err.value.cable == 1
    with pytest.raises(InfeasibleStatics, match="no equilibrium with taut cables") as err:
        statics.solve(P1, force=[0.0, 0.0, 5e3])  # lifts the platform: cables would push
    assert err.value.status == "no taut equilibrium"
    with pytest.raises(InfeasibleStatics, match=r"within the limits .* cable 1 has holding "
                       r"torque above motor.tau_max by \d+"):
        statics.interval(P1, force=[0.0, 0.0, -3e3])
    worst = statics.solve(P1, force=[0.0, 0.0, -3e3])  # lam=None: the least violating point
    assert not worst.feasible and worst.limit == "holding torque above motor.tau_max"
    assert worst.margin == pytest.approx(-349.2, abs=0.1) and worst.limiting == 0
    moving = statics.rates(P1, np.zeros(3), force=[0.0, 0.0, -3e3])
    np.testing.assert_allclose(moving.solution.L0, worst.L0, atol=1e-10)
    assert not moving.solution.feasible and np.all(np.abs(moving.L0_dot) < 1e-6)
    with pytest.raises(InfeasibleStatics, match="no equilibrium with taut cables"):
        statics.solve(P1, force=[1e3, 0.0, 0.0])  # the sideways pull would lift the platform
    with pytest.raises(InfeasibleStatics, match="no equilibrium within the limits") as err:
        statics.interval(P1, force=[0.0, 0.0, -1e4])
    assert err.value.margin < 0 and err.value.reason.startswith(("tension", "holding"))
    for X in ([np.nan, 1.0, 1.0], [np.inf, 10.0, 5.0]):
        with pytest.raises(InfeasibleStatics, match="non-finite input"):
            statics.solve(X)
    with pytest.raises(InfeasibleStatics, match="non-finite input"):
        statics.solve(P1, force=[0.0, np.nan, 0.0])
    with pytest.raises(InfeasibleStatics, match="non-finite input"):
        statics.solve(P1, lam=math.inf)
    with pytest.raises(ValueError, match="X must have 3 components"):
        statics.solve([1.0, 2.0])
    with pytest.raises(ValueError, match="dt = 0"):
        statics.rates(P1, np.zeros(3), dt=0.0)
    # a lambda far outside the interval: solved if the chains are taut there, else an error
    lo = statics.interval(P1)[0]
    eq = statics.solve(P1, lam=lo - 10.0)
    assert not eq.feasible
    with pytest.raises(InfeasibleStatics, match="taut cables at X"):
        statics.solve(P1, lam=1e7)
    # none of this spoiled the warm start
    cold = CableStatics(robot(), 10)
    np.testing.assert_allclose(statics.solve(P1).L0, cold.solve(P1).L0, atol=1e-10)


def test_bad_robot_data_is_named():
    for changes, text in (({"mass": -1.0}, "platform mass m = -1"),
                          ({"T_min": 5e3}, "T_min = 5000 must be below T_max"),
                          ({"cable_rho": math.nan}, "cable density rho = nan"),
                          ({"tau_min": np.full(4, 20.0)}, "motor 1: tau_min = 20")):
        with pytest.raises(ValueError, match=text):
            CableStatics(ROBOT.replace(**changes), 10)
    for n, text in ((-1, "n_nodes = -1 is outside"), (10**6, "n_nodes = 1000000 is outside")):
        with pytest.raises(ValueError, match=text):
            CableStatics(ROBOT, n)
    with pytest.raises(TypeError, match="n_nodes must be an integer"):
        CableStatics(ROBOT, 2.5)


_FUZZ = textwrap.dedent("""
    import numpy as np
    from cosim.robot import CameraRobot
    from cosim.robot.cable_statics import CableStatics, InfeasibleStatics
    rng = np.random.default_rng(7)
    special = [0.0, -0.0, 1e300, -1e300, np.inf, -np.inf, np.nan, 5e-324, 1e-12]
    def value(scale):
        return rng.choice(special) if rng.random() < 0.15 else rng.normal(0, scale)
    calls = errors = 0
    for n in (0, 3, 10):
        for rho in (0.456, 0.0456):
            s = CableStatics(CameraRobot.paper().replace(cable_rho=rho), n)
            for _ in range(150):
                X = [20 + value(8), 15 + value(6), 8 + value(4)]
                F = [value(100), value(100), value(300)]
                lam = None if rng.random() < 0.4 else value(500)
                calls += 1
                try:
                    what = rng.integers(4)
                    if what == 0:
                        s.solve(X, F, lam)
                    elif what == 1:
                        s.interval(X, F)
                    elif what == 2:
                        s.regulate(X, F, value(500), abs(value(1)), F, bool(rng.random() < 0.5))
                    else:
                        s.rates(X, [value(1)] * 3, [value(1)] * 3, F, lam, 1e-3)
                except InfeasibleStatics:
                    errors += 1
    print("fuzz", calls, errors)
""")


def _run_fuzz(env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", _FUZZ], capture_output=True, text=True,
                          timeout=600, env=env, cwd=Path(__file__).parents[1])


@pytest.mark.slow
def test_random_input_never_crashes():
    run = _run_fuzz({**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])})
    assert run.returncode == 0, run.stderr[-3000:]
    calls, errors = map(int, run.stdout.split()[1:3])
    assert calls == 900 and 0 < errors < calls


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
def test_random_input_under_sanitizers():
    """The same fuzz with the library built with ASan + UBSan (every finding fatal), loaded
    into a Python whose process has the ASan runtime preloaded."""
    from fmus.harness import SANITIZE_FLAGS, sanitized_python_env

    lib = statics_library(extra_flags=SANITIZE_FLAGS, tag="asan")
    env = sanitized_python_env("CABLECAM_STATICS_LIBRARY", lib)
    if env is None:
        pytest.skip("no libasan runtime")
    run = _run_fuzz(env)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "runtime error" not in run.stderr and "AddressSanitizer" not in run.stderr
    assert run.stdout.startswith("fuzz 900")
    # and the sanitizer is really on in that process: a node buffer too small must abort
    overflow = textwrap.dedent("""
        import ctypes
        from cosim.robot import CameraRobot
        from cosim.robot.cable_statics import CableStatics
        s = CableStatics(CameraRobot.paper(), 10)
        s.solve([10.0, 10.0, 5.0])
        small = (ctypes.c_double * 3)()
        s._lib.cs_node_positions(s._r, s._s, 0, small)
    """)
    bad = subprocess.run([sys.executable, "-c", overflow], capture_output=True, text=True,
                         timeout=120, env=env, cwd=Path(__file__).parents[1])
    assert bad.returncode != 0 and "AddressSanitizer" in bad.stderr, bad.stderr[-2000:]


def test_holding_torques_hold_the_plant(make_plant):
    """The library's tau_hold applied to the FMU started at the same equilibrium keeps it."""
    X = POSES[1]
    plant = make_plant({"N_nodes": 10, **dict(zip(per_axis("platform.r_start[{k}]"), X,
                                                   strict=True))})
    eq = CableStatics(robot(), 10).solve(X)
    plant.tau.set(eq.tau_hold)
    for _ in range(500):
        plant.advance(1e-3)
    assert np.linalg.norm(np.array(plant.r.get()) - X) < 1e-3
    np.testing.assert_allclose(plant.get(per_cable("motor[{i}].tau_hold")), eq.tau_hold,
                               rtol=1e-9)
