"""Frequency-domain observer design against known facts and analytic boundaries."""

from __future__ import annotations

import json

import control as ct
import numpy as np
import pytest
from scipy.optimize import brentq

from analysis.cli import main
from analysis.design.qfilter import binomial_q, q_facts, q_tf
from analysis.design.robust import (
    drive_family,
    hinf_norm,
    nominal_drive,
    psi_sweep,
    robust_stability,
)
from cosim.robot import CameraRobot

ROBOT = CameraRobot.paper()
GN = nominal_drive(ROBOT)


@pytest.mark.parametrize("psi", [0.005, 0.05, 0.3])
def test_known_facts_of_q(psi):
    f = q_facts(q_tf(psi))
    assert f.peak == pytest.approx(3 * np.sqrt(3) / 4, rel=1e-6)  # 1.299
    assert f.peak_frequency * psi == pytest.approx(1 / np.sqrt(3), rel=1e-5)  # 0.577
    assert f.bandwidth_3db * psi == pytest.approx(1.6425, rel=1e-3)
    b = binomial_q(psi, 3, 2)
    np.testing.assert_allclose(b.num[0][0], q_tf(psi).num[0][0])
    np.testing.assert_allclose(b.den[0][0], q_tf(psi).den[0][0])


def test_one_minus_q_rejects_steps_and_ramps():
    """1 - Q = (psi^3 s^3 + 3 psi^2 s^2) / den: a double zero at s = 0."""
    q = q_tf(0.05)
    num, den = q.num[0][0], q.den[0][0]
    diff = np.polysub(den, num)
    assert diff[-1] == pytest.approx(0.0, abs=1e-15) and diff[-2] == pytest.approx(0, abs=1e-15)
    one_minus_q = ct.tf(diff, den)
    t = np.linspace(0, 2, 2001)
    for u in (np.ones_like(t), t):  # step and ramp
        y = ct.forced_response(one_minus_q, t, u).outputs
        assert abs(y[-1]) < 1e-4


def test_linfnorm_agrees_with_a_dense_grid():
    rng = np.random.default_rng(6)
    for _ in range(10):
        k, kc = rng.uniform(0.3, 5.0), rng.uniform(0.3, 3.0)
        gp = ct.tf([1.0], [k * ROBOT.motor_A[0], kc * ROBOT.motor_C[0]])
        res = robust_stability(gp, GN, rng.uniform(0.005, 0.5))
        assert res.hinf_norm == pytest.approx(res.hinf_grid, rel=1e-3)


def test_unstable_delta_is_reported_even_when_its_norm_is_small():
    # Gp = Gn (1 + delta) with delta = 0.3 a / (s - a): |delta(j w)| <= 0.3 but a pole at +a
    a = 50.0
    gp = GN * ct.tf([1.0, -0.7 * a], [1.0, -a])
    res = robust_stability(gp, GN, 0.05)
    assert not res.delta_stable and not res.robustly_stable
    assert res.hinf_norm < 1.0  # the L-inf norm alone would have passed it


def test_inertia_mismatch_flips_at_the_analytic_boundary():
    """Gp = 1/(k A s + C): |Delta Q| -> |1 - k|/k * max|Q| = 1 gives k = 0.565 and 4.34."""
    psi = 0.05

    def margin(k: float) -> float:
        gp = ct.tf([1.0], [k * ROBOT.motor_A[0], ROBOT.motor_C[0]])
        return robust_stability(gp, GN, psi).hinf_norm - 1.0

    peak = 3 * np.sqrt(3) / 4
    low, high = brentq(margin, 0.3, 0.9), brentq(margin, 2.0, 8.0)
    assert low == pytest.approx(peak / (1 + peak), rel=2e-3)  # 0.565
    assert high == pytest.approx(peak / (peak - 1), rel=2e-3)  # 4.34
    assert robust_stability(ct.tf([1.0], [0.9 * low * ROBOT.motor_A[0], ROBOT.motor_C[0]]),
                            GN, psi).robustly_stable is False


@pytest.mark.slow
def test_psi_sweep_of_the_parametric_family():
    sweep = psi_sweep(drive_family(ROBOT), GN, np.logspace(-3, 0, 31), 1e-3)
    low, high = sweep["psi_range_s"]
    assert 2e-3 <= low < 0.01 and 0.05 < high < 0.5
    assert sweep["recommended_psi_s"] >= 5e-3
    gains = np.array(sweep["noise_to_torque_gain_Nms"])
    assert np.all(np.diff(gains) < 0)  # noise amplification grows as psi shrinks
    assert gains[0] / gains[-1] > 100
    norm, _, grid = hinf_norm(ct.minreal(q_tf(0.01) / GN, verbose=False))
    assert norm == pytest.approx(grid, rel=1e-3)


@pytest.mark.slow
def test_dob_design_command_writes_the_report(tmp_path):
    assert main(["dob-design", "--no-fmu", "--out", str(tmp_path), "--psi", "0.005", "0.05",
                 "0.3"]) == 0
    data = json.loads((tmp_path / "dob.json").read_text())
    for key in ("psi_s", "hinf_norm_DeltaQ", "robustly_stable", "psi_range_s",
                "recommended_psi_s"):
        assert key in data
    assert data["robustly_stable"] == [True, True, False]
    assert {"delta_q.png", "bode_q.png", "psi_sweep.png"} <= {p.name for p in tmp_path.iterdir()}
    assert main(["dob-design", "--no-fmu", "--psi", "-1", "--out", str(tmp_path)]) == 2


@pytest.mark.slow
def test_fmu_linearized_drive_fails_the_small_gain_test_at_every_psi(tmp_path):
    """The paper's loop (eq. 10 and its observer). Pinned: with the cables and platform on the
    winch (the plant FMU linearized at p1, 0.0456 kg/m) |Delta| is large at the lightly damped
    cable resonances, so the sufficient condition ||Delta Q||inf < 1 holds for no psi, while the
    real closed loop at psi = 0.3 s runs stably (tests/test_closed_loop.py): the small-gain test
    is very conservative here."""
    from analysis.design.dob_design import dob_design
    from cosim.loop import LoopOptions

    paper = {"controller": "paper", "observer": "dob"}
    report = dob_design(tmp_path, psis=[0.01, 0.05, 0.1, 0.3, 1.0],
                        options=LoopOptions(cable_density=0.0456, **paper))
    assert not any(report["robustly_stable"]) and report["psi_range_small_gain_s"] is None
    assert min(report["hinf_norm_DeltaQ"]) > 1.0
    assert report["psi_range_parametric_s"] is not None
    # the exact eigenvalue check of the same loop: unstable at 0.01 s, stable from 0.05 s
    # (from 0.3 s while the plant's swing was undamped), as the closed-loop runs show (slack
    # chatter at 0.01 s, tests/test_closed_loop.py)
    assert report["eigen_stable"] == [False, True, True, True, True]
    assert report["psi_range_eigen_s"] == [0.05, 1.0]
    # the sampled full loop (PD closed) at p1, p2, p3: the PD loop alone grows slowly
    # (about 0.1 1/s near 3 rad/s), so the full-loop small-gain condition cannot hold; the
    # observer removes that growth only between the two ends of psi
    assert len(report["operating_points"]) == 3
    assert report["pd_loop_growth_rate_1_s"] > 0.05
    assert report["full_loop_small_gain_holds"] is False
    full = report["full_loop_growth_rate_1_s"]
    assert full[2] > 0.1 and full[4] > 0.05 and full[3] < 0.01
    assert report["recommended_psi_s"] == 0.3
    heavy = dob_design(tmp_path / "heavy", psis=[0.1, 0.3, 1.0], options=LoopOptions(**paper),
                       poses=np.array([[10.0, 10.0, 5.0]]))
    # Table 1's cables: the observer loop is stable from 0.1 s since the swing is damped (it
    # was from 1.0 s only); with the PD closed only 0.3 s decays at p1 (-8e-4 1/s, against
    # 0.15 1/s at 0.1 s and 0.016 1/s at 1.0 s)
    assert heavy["eigen_stable"] == [True, True, True]
    assert heavy["recommended_psi_s"] == 0.3 and heavy["psi_range_s"] == [0.3, 0.3]
