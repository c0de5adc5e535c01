"""Drive friction of the plant FMU (``motor[i].tau_coulomb``, ``motor.omega_coulomb``) against
independent references.

The rotor balance is ``A alpha = tau - C omega - tau_c tanh(omega/omega_c) + (cable terms)``.
With massless cables (``N_nodes = 0``) a slack cable adds nothing, so a motor that has paid out
its cable spins as a free rotor whose speed has a closed form under Coulomb friction alone and
a scipy reference with viscous friction too:

- free rotor, Coulomb only: speed against the closed form of ``A w' = -tau_c tanh(w/w_c)``,
  deceleration ``tau_c/A`` at speeds far above ``w_c``, the friction torque's sign and size, the
  friction work equal to the rotor's lost kinetic energy;
- free rotor, viscous and Coulomb: speed against scipy's Radau at rtol 1e-10;
- taut cables, friction on every motor: ``energy.dissipated`` equals the quadrature of
  ``tau_friction * omega`` from the outputs, and ``energy.balance`` stays constant;
- at rest nothing changes (holding torques bit for bit), and ``tau_coulomb = 0`` leaves every
  output bit for bit whatever ``omega_coulomb``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import read_model_description
from scipy.integrate import solve_ivp

from cosim.loop.plant import per_cable
from fmus import table
from tests.conftest import run_torques
from tests.test_plant_dynamics import NO_DAMPING

A = table.defaults()["motor[1].A"]  # rotor inertia, Table 1: 7.52e-4 kg m2
TAU_MIN = table.defaults()["motor[1].tau_min"]
FREE = ["motor[1].omega", "motor[1].alpha", "motor[1].tau_friction", "motor[1].tau_applied",
        "cable[1].T_pulley", "energy.dissipated", "energy.balance"]


def _free_rotor(make_plant, params: dict, unreel: float = 0.03, coast: float = 0.27,
                h: float = 1e-3):
    """Motor 1 pays out its cable at tau_min for ``unreel`` seconds (the cable goes slack within
    15 ms), then coasts with zero torque; the other motors hold. Returns the time after the
    unreel phase, the records of that phase and those of the coast (first row: its start)."""
    plant = make_plant({"N_nodes": 0, **params})
    hold = plant.hold().copy()
    access = plant.real_access(FREE)
    phases = []
    for torque, seconds in ((TAU_MIN, unreel), (0.0, coast)):
        rows, slack = [access.get().copy()], []
        for _ in range(round(seconds / h)):
            plant.tau.set([torque, *hold[1:]])
            plant.advance(h)
            rows.append(access.get().copy())
            slack.append(plant.get(["cable[1].slack"])[0])
        phases.append((np.array(rows), np.array(slack)))
    (drive, _), (coast_rows, coast_slack) = phases
    # the cable stays slack: the rotor is free (no tension, so no cable terms in its balance)
    assert coast_slack.all() and np.all(coast_rows[:, 4] == 0.0)
    t = np.arange(len(coast_rows)) * h
    return drive, t, coast_rows


def _coulomb_closed_form(w0: float, t: np.ndarray, tau_c: float, w_c: float) -> np.ndarray:
    """Speed of A w' = -tau_c tanh(w/w_c): sinh(w/w_c) = sinh(w0/w_c) exp(-t tau_c/(A w_c)),
    evaluated in logarithms (w0/w_c is in the thousands)."""
    x0 = abs(w0) / w_c
    log_sinh0 = x0 - math.log(2.0) + math.log1p(-math.exp(-2.0 * x0))
    y = np.maximum(log_sinh0 - t * tau_c / (A * w_c), -300.0)  # log sinh(|w|/w_c)
    return math.copysign(1.0, w0) * w_c * (y + np.log1p(np.sqrt(1.0 + np.exp(-2.0 * y))))


def test_coulomb_friction_alone_decelerates_a_free_rotor_as_the_closed_form(make_plant):
    tau_c, w_c = 2.0, 0.1
    drive, t, rows = _free_rotor(make_plant, {**NO_DAMPING, "motor[1].tau_coulomb": tau_c,
                                              "motor.omega_coulomb": w_c})
    omega, w0 = rows[:, 0], rows[0, 0]
    alpha, friction, applied = rows[1:, 1], rows[1:, 2], rows[1:, 3]  # row 0: still tau_min
    assert w0 < -2000 * w_c  # paying out fast: tanh(w/w_c) = -1 to the last bit
    # paying out under tau_min once slack: friction opposes the motion, alpha = (tau_min + tau_c)/A
    slack_drive = drive[-5:]
    np.testing.assert_allclose(slack_drive[:, 1], (TAU_MIN + tau_c) / A, rtol=1e-12)
    # coasting: the deceleration tau_c/A = 2660 rad/s2 and the friction torque -tau_c
    fast = np.abs(omega[1:]) > 20 * w_c
    assert fast.sum() > 150
    np.testing.assert_allclose(alpha[fast], tau_c / A, rtol=1e-12)
    np.testing.assert_allclose(friction[fast], -tau_c, rtol=1e-12)
    assert np.all(applied == 0.0)
    # the rotor's balance from the outputs: A alpha = tau_applied - tau_friction (cable slack)
    np.testing.assert_allclose(A * alpha, applied - friction, rtol=1e-12, atol=1e-12)
    # the speed against the closed form, through the stop (|w0| A / tau_c = 0.214 s) to rest
    reference = _coulomb_closed_form(w0, t, tau_c, w_c)
    assert np.abs(omega - reference).max() < 1e-5 * w_c
    t_stop = abs(w0) * A / tau_c
    assert 0.15 < t_stop < t[-1] - 0.03
    assert np.all(np.abs(omega[t > t_stop + 0.01]) < 1e-6)
    # the friction work is the rotor's lost kinetic energy (nothing else dissipates here)
    dissipated = rows[:, 5] - rows[0, 5]
    np.testing.assert_allclose(dissipated, 0.5 * A * (w0**2 - omega**2), rtol=1e-9, atol=1e-9)
    assert dissipated[-1] > 100.0
    balance = np.concatenate([drive[:, 6], rows[:, 6]])
    assert np.abs(balance - balance[0]).max() < 1e-7 * dissipated[-1]


@pytest.mark.slow
def test_viscous_and_coulomb_friction_of_a_free_rotor_match_scipy(make_plant):
    """Away from the stop the FMU agrees to 1e-12 of the speed; the stop's fast transient (time
    constant A w_c / tau_c) is resolved by the automatic step to 0.2 % of w_c, and the error is
    RK4's: a 4x finer h_internal takes it down by over 100x."""
    C, tau_c, w_c = table.defaults()["motor[1].C"], 1.8, 1.0  # Table 1's viscous friction
    errors = []
    for h_internal in (0.0, 1e-4):
        params = {"cable.c": 0.0, "motor[1].C": C, "motor[1].tau_coulomb": tau_c,
                  "motor.omega_coulomb": w_c, "h_internal": h_internal}
        _, t, rows = _free_rotor(make_plant, params)
        omega, friction = rows[:, 0], rows[:, 2]
        ref = solve_ivp(lambda _, w: -(C * w + tau_c * np.tanh(w / w_c)) / A, (0.0, t[-1]),
                        [omega[0]], method="Radau", t_eval=t, rtol=1e-12, atol=1e-12).y[0]
        assert omega[0] < -500.0 and abs(omega[-1]) < 1e-6  # from 500+ rad/s to rest
        # the viscous part matters: at the start it is 6 % of the Coulomb torque
        assert abs(C * omega[0]) > 0.05 * tau_c
        fast = np.abs(ref) > 10 * w_c
        assert fast.sum() > 200
        assert np.abs(omega - ref)[fast].max() < 1e-12 * abs(omega[0])
        errors.append(np.abs(omega - ref).max())
        # the output torque: C w + tau_c tanh(w/w_c), its sign along w
        np.testing.assert_allclose(friction, C * ref + tau_c * np.tanh(ref / w_c),
                                   rtol=1e-9, atol=2e-3 * tau_c)
    assert errors[0] < 2e-3 * w_c
    assert errors[1] < 1e-2 * errors[0]


def _wobble(t: float) -> np.ndarray:
    """Opposite torques on the two diagonals: moves the platform and reels every winch."""
    return np.array([0.5, -0.3, -0.5, 0.3]) * np.sin(2 * np.pi * 0.3 * t)


@pytest.mark.parametrize("n_nodes", [0, 10])
def test_friction_work_is_counted_in_dissipated_and_the_balance_holds(make_plant, n_nodes):
    """Damping off, Coulomb friction on every motor: all dissipation is friction work."""
    tau_c, h = 0.3, 1e-3
    plant = make_plant({"N_nodes": n_nodes, **NO_DAMPING,
                        **dict.fromkeys(per_cable("motor[{i}].tau_coulomb"), tau_c)})
    omega, tau_f = per_cable("motor[{i}].omega"), per_cable("motor[{i}].tau_friction")
    out = run_torques(plant, 8.0, _wobble, ["energy.balance", "energy.dissipated",
                                            "energy.mechanical", *omega, *tau_f], h)
    balance, dissipated, mech = out[:, 0], out[:, 1], out[:, 2]
    w, f = out[:, 3:7], out[:, 7:11]
    assert np.abs(w).max() > 50 * 0.1  # well beyond omega_coulomb: the full Coulomb torque
    assert np.abs(mech - mech[0]).max() > 20.0  # and the platform moves (44 J exchanged)
    assert np.all(f * w >= 0.0)  # the friction torque is along the speed: it only takes energy
    power = (f * w).sum(axis=1)
    quadrature = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * h)])
    assert dissipated[-1] > 5.0
    # measured: 1e-4 J of 140-170 J (the trapezoid's error), drift 2.5e-7 J
    assert np.abs(dissipated - quadrature).max() < 1e-5 * dissipated[-1]
    assert np.abs(balance - balance[0]).max() < 1e-7 * dissipated[-1]


def test_friction_leaves_the_rest_state_and_a_zero_torque_changes_no_bit(make_plant, plant_path):
    md = read_model_description(str(plant_path))
    outputs = [v.name for v in md.modelVariables if v.type == "Real"
               and v.causality == "output"]
    hold = per_cable("motor[{i}].tau_hold")
    base = {"N_nodes": 3, "cable.rho": 0.0456, "cable.c": 20.0}
    runs = {}
    for key, extra in {"default": {},
                       "zero": {**dict.fromkeys(per_cable("motor[{i}].tau_coulomb"), 0.0),
                                "motor.omega_coulomb": 1e-6},
                       "friction": dict.fromkeys(per_cable("motor[{i}].tau_coulomb"), 0.5)
                       }.items():
        plant = make_plant({**base, **extra})
        at_rest = np.array(plant.get(outputs))
        runs[key] = at_rest, run_torques(plant, 1.0, _wobble, outputs)
    # holding torques and every output at rest: friction is zero at zero speed (tanh(0) = 0)
    for key in ("zero", "friction"):
        assert np.array_equal(runs[key][0], runs["default"][0])
    assert np.array_equal(np.array(make_plant(base).get(hold)),
                          runs["friction"][0][[outputs.index(n) for n in hold]])
    # tau_coulomb = 0: every output bit for bit, the automatic step included
    assert np.array_equal(runs["zero"][1].view(np.uint64), runs["default"][1].view(np.uint64))
    assert not np.array_equal(runs["friction"][1], runs["default"][1])
    # and the friction torque is then the viscous C omega alone
    C = table.defaults()["motor[1].C"]
    w = runs["default"][1][:, [outputs.index(n) for n in per_cable("motor[{i}].omega")]]
    f = runs["default"][1][:, [outputs.index(n) for n in per_cable("motor[{i}].tau_friction")]]
    assert np.abs(w).max() > 1.0
    assert np.array_equal(f, C * w)
