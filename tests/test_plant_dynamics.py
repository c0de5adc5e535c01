"""Dynamics of the plant FMU against independent references.

- energy: damping and friction off, a torque profile that reels the winches by metres: the
  model's energy minus motor work stays constant within 0.1 % of the energy exchanged;
- Co-Simulation (fixed-step RK4) against Model Exchange under fmpy's CVode (rtol 1e-8) for the
  same open-loop torque history: platform paths within 1 mm over 20 s;
- convergence in the internal step and in N_nodes after a torque step;
- FMU state get/set and serialization give bit-identical continuations.
"""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import simulate_fmu

from cosim import Plant
from cosim.loop.plant import per_axis, per_cable
from fmus import plant_fmu
from tests.conftest import run_torques

NO_DAMPING = {"cable.c": 0.0, "cable.zeta_t": 0.0, "cable.C_d": 0.0,
              **{f"motor[{i}].C": 0.0 for i in range(1, 5)}}
POSITION = per_axis("platform.r[{k}]")


def _wobble(t: float) -> np.ndarray:
    """Opposite torques on the two diagonals: moves the platform and reels every winch."""
    return np.array([0.5, -0.3, -0.5, 0.3]) * np.sin(2 * np.pi * 0.3 * t)


@pytest.mark.parametrize("n_nodes", [0, 10])
def test_energy_minus_motor_work_is_conserved_without_damping(make_plant, n_nodes):
    plant = make_plant({"N_nodes": n_nodes, **NO_DAMPING})
    rec = ["energy.balance", "energy.mechanical", "energy.motor_work", "energy.dissipated",
           *per_cable("cable[{i}].L0")]
    out = run_torques(plant, 10.0, _wobble, rec)
    balance, mech, work, dissipated, L0 = out[:, 0], out[:, 1], out[:, 2], out[:, 3], out[:, 4:]
    exchanged = np.abs(mech - mech[0]).max()
    assert exchanged > 50.0, "the profile must move real energy through the system"
    assert np.abs(L0 - L0[0]).max() > 0.5, "the winches must reel (node masses change)"
    assert np.abs(dissipated).max() == 0.0
    np.testing.assert_allclose(balance, mech - work, rtol=0, atol=1e-9 * abs(mech[0]))
    assert np.abs(balance - balance[0]).max() <= 1e-3 * exchanged


def test_dissipation_closes_the_energy_balance_with_damping(make_plant):
    plant = make_plant({"N_nodes": 10, "cable.c": 20.0})
    out = run_torques(plant, 5.0, _wobble, ["energy.balance", "energy.dissipated",
                                            "energy.mechanical"])
    assert out[-1, 1] > 1.0  # damping and friction dissipate
    assert np.abs(out[:, 0] - out[0, 0]).max() <= 1e-3 * out[-1, 1]


@pytest.mark.slow
def test_co_simulation_matches_model_exchange_under_cvode():
    """Same piecewise-constant torque history (changes every 0.1 s, marked as input events for
    fmpy, so CVode restarts exactly there); the platform travels metres in 20 s."""
    n_nodes, T, t_hold, h = 10, 20.0, 0.1, 1e-3
    path = plant_fmu(max_nodes=n_nodes)  # same physics, a state vector CVode can afford
    params = {"N_nodes": n_nodes}
    with Plant(params, fmu=path) as plant:
        plant.initialize()
        hold = plant.hold().copy()
        t_breaks = np.arange(round(T / t_hold)) * t_hold  # = b * t_hold exactly
        amp = np.array([0.4, -0.25, 0.35, -0.3])
        levels = hold + amp * (np.sin(2 * np.pi * 0.25 * t_breaks)
                               * np.minimum(t_breaks / 2, 1))[:, None]
        cs = [plant.r.get().copy()]
        for level in levels:
            plant.tau.set(level)
            for _ in range(round(t_hold / h)):
                plant.advance(h)
            cs.append(plant.r.get().copy())
    cs = np.array(cs)
    rows = []  # a jump is two rows at bit-identical times, or fmpy sees a steep ramp
    for b, level in enumerate(levels):
        rows += [(b * t_hold, *level), ((b + 1) * t_hold, *level)]
    signal = np.array(rows, dtype=[("time", float)] + [(n, float) for n in per_cable(
        "motor[{i}].tau")])
    me = simulate_fmu(str(path), fmi_type="ModelExchange", solver="CVode",
                      relative_tolerance=1e-8, start_values=params, input=signal,
                      output=POSITION, output_interval=t_hold, stop_time=T)
    # events are recorded twice; take the last sample at each break time
    me_at = np.array([np.stack([me[n] for n in POSITION], axis=1)[
        np.nonzero(np.isclose(me["time"], t))[0][-1]] for t in np.append(t_breaks, T)])
    assert np.linalg.norm(cs - cs[0], axis=1).max() > 2.0
    assert np.linalg.norm(cs - me_at, axis=1).max() < 1e-3


def test_default_fmu_runs_in_model_exchange():
    """The default binary (50 node slots) integrates under CVode too."""
    res = simulate_fmu(str(plant_fmu()), fmi_type="ModelExchange", solver="CVode",
                       start_values={"N_nodes": 0, **dict(zip(per_cable("motor[{i}].tau"),
                                                              [1.6, 0.6, 0.6, 0.8],
                                                              strict=True))},
                       output=POSITION, stop_time=0.5, output_interval=0.05)
    assert np.isfinite(res["platform.r[3]"]).all()
    assert res["platform.r[3]"][-1] != res["platform.r[3]"][0]


def _after_step(make_plant, params):
    plant = make_plant(params)
    return run_torques(plant, 5.0, lambda t: np.array([0.2, 0.0, 0.0, 0.0]), POSITION)[-1]


def test_converged_in_internal_step_and_in_nodes(make_plant):
    base = _after_step(make_plant, {"N_nodes": 10, "h_internal": 1e-3})
    half = _after_step(make_plant, {"N_nodes": 10, "h_internal": 5e-4})
    finer = _after_step(make_plant, {"N_nodes": 20})
    assert np.linalg.norm(base - [10, 10, 5]) > 1.0  # the step moves the platform by metres
    assert np.linalg.norm(base - half) < 1e-2
    assert np.linalg.norm(base - finer) < 1e-2


def test_automatic_step_follows_the_stiffest_mode(make_plant):
    heavy = make_plant({"N_nodes": 10})
    light = make_plant({"N_nodes": 10, "cable.rho": 0.0456})
    for p in (heavy, light):
        p.hold()
        p.advance(1e-3)
    h_heavy, h_light = heavy.get(["solver.h"])[0], light.get(["solver.h"])[0]
    # 10x lighter nodes: sqrt(10) faster modes, so the step shrinks (1 ms -> 0.5 ms here)
    assert h_light < h_heavy <= 1e-3


def test_fmu_state_rollback_and_serialization_are_exact(make_plant):
    plant = make_plant({"N_nodes": 5})
    plant.hold()
    for _ in range(200):
        plant.advance(1e-3)
    state, t0 = plant.get_state()
    pushed = plant.tau.get() + 0.3
    plant.tau.set(pushed)
    for _ in range(300):
        plant.advance(1e-3)
    first = plant.r.get().copy()
    assert np.linalg.norm(first - [10, 10, 5]) > 1e-3
    fmu = plant._fmu
    blob = fmu.serializeFMUstate(state)
    restored = fmu.deSerializeFMUstate(blob)
    plant.set_state(restored, t0)  # inputs are part of the FMU state
    plant.tau.set(pushed)
    for _ in range(300):
        plant.advance(1e-3)
    assert np.array_equal(first, plant.r.get())
    fmu.freeFMUstate(state)
    fmu.freeFMUstate(restored)
