"""Bad input to the plant FMU: every case returns fmi2Error with a message naming what is wrong
(checked through fmpy), and nothing crashes or turns the outputs into NaN."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
from fmpy import simulate_fmu

from cosim import FmuError
from cosim.loop.plant import per_axis

R_START = per_axis("platform.r_start[{k}]")

BAD_PARAMETERS = [
    ({"platform.m": -1.0}, "platform.m = -1 must be positive"),
    ({"platform.m": 0.0}, "platform.m = 0 must be positive"),
    ({"motor[2].A": 0.0}, "motor[2].A = 0 must be positive"),
    ({"cable.E": -2.8e10}, "cable.E = -2.8e+10 must be positive"),
    ({"cable.d": 0.0}, "cable.d = 0 must be positive"),
    ({"cable.rho": -0.1}, "cable.rho = -0.1 is outside its range"),
    ({"cable.c": float("nan")}, "cable.c = nan is not a finite number"),
    ({"N_nodes": 51}, "N_nodes = 51 is outside 0..50"),
    ({"N_nodes": -1}, "N_nodes = -1 is outside 0..50"),
    ({"tension_split": 1.5}, "tension_split = 1.5 is outside its range [0, 1]"),
    ({"cable.rho": 0.0, "N_nodes": 5}, "lumped nodes need mass"),
    ({"cable.T_min": 3000.0, "cable.T_max": 100.0}, "must be below cable.T_max"),
    ({"motor[3].tau_min": 5.0, "motor[3].tau_max": 1.0}, "motor[3].tau_min = 5 must be below"),
    (dict(zip(R_START, (50.0, 10.0, 5.0), strict=True)), "outside the horizontal hull"),
    (dict(zip(R_START, (10.0, 10.0, 30.0), strict=True)), "must lie below pulley"),
    ({"cable.T_min": 800.0}, "no static equilibrium with feasible tensions"),
    ({"motor[1].tau_max": 2.0}, "holding torque above motor.tau_max"),
    ({"motor[1].tau": float("inf")}, "motor[1].tau = inf is not a finite number"),
    ({"motor[2].tau_coulomb": -0.1}, "motor[2].tau_coulomb = -0.1 is outside its range"),
    ({"motor.omega_coulomb": 0.0}, "motor.omega_coulomb = 0 must be positive"),
]


@pytest.mark.parametrize(("parameters", "message"), BAD_PARAMETERS,
                         ids=[m for _, m in BAD_PARAMETERS])
def test_invalid_parameters_return_error_with_message(make_plant, parameters, message):
    plant = make_plant(parameters, initialize=False)
    with pytest.raises(FmuError, match="returned error") as err:
        plant.initialize()
    assert message in str(err.value)
    assert any(status == "error" for status, _, _ in plant.log)


def test_divergence_stops_the_step_with_time_and_keeps_outputs_finite(make_plant):
    plant = make_plant({"N_nodes": 10, "h_internal": 0.02})  # far beyond RK4's limit (~4 ms)
    plant.tau.set(plant.hold() + 0.5)
    with pytest.raises(FmuError, match=r"diverged .* at t = ") as err:
        for _ in range(500):
            plant.advance(0.02)
    assert "h_internal" in str(err.value)
    outputs = plant.get(["platform.r[1]", "platform.v[3]", "cable[1].T_platform",
                         "energy.mechanical"])
    assert np.all(np.isfinite(outputs))


def test_internal_steps_per_do_step_are_capped(make_plant):
    """1e-10 s internal steps in a 10 ms step would be 1e8 RK4 steps (minutes): refused at once,
    naming h_internal, the step and the cap of 1e6; the state and outputs stay. At the cap the
    step runs."""
    watch = ["platform.r[3]", "motor[1].omega", "cable[1].T_platform", "energy.mechanical"]
    for h_internal, h, steps in ((1e-10, 1e-2, "1e+08"), (1e-9, 1.000002e-3, "1000002")):
        plant = make_plant({"N_nodes": 0, "h_internal": h_internal})
        plant.tau.set(plant.hold() + 0.5)
        before = plant.get(watch)
        with pytest.raises(FmuError, match="returned error") as err:
            plant.advance(h)
        assert (f"h_internal = {h_internal:g} s with communication step {h:g} s needs {steps} "
                "internal RK4 steps, beyond the cap of 1000000 per doStep") in str(err.value)
        assert plant.get(watch) == before
    plant = make_plant({"N_nodes": 0, "h_internal": 1e-9})  # exactly 1e6 steps: about 0.3 s
    plant.tau.set(plant.hold() + 0.5)
    plant.advance(1e-3)
    assert plant.get(["solver.h"])[0] == pytest.approx(1e-9, rel=1e-12)
    assert plant.get(["motor[1].omega"])[0] > 0.0


def test_internal_step_cap_names_the_automatic_step(make_plant):
    """A stiff smooth Coulomb friction (slope tau_coulomb/omega_coulomb at rest) shrinks the
    automatic step to A omega_c / tau_c = 7.5e-11 s: 1.3e7 steps for 1 ms, refused."""
    plant = make_plant({"N_nodes": 0, "motor[1].tau_coulomb": 10.0,
                        "motor.omega_coulomb": 1e-6})
    plant.hold()
    with pytest.raises(FmuError, match=r"h_internal = 0 \(automatic\) picks 7.52e-11 s from "
                       r"the stiffest mode: communication step 0.001 s needs 1.329787e\+07 "
                       r"internal RK4 steps, beyond the cap of 1000000 per doStep"):
        plant.advance(1e-3)


def test_call_sequence_errors_are_reported(make_plant):
    plant = make_plant({"N_nodes": 0}, initialize=False)
    c = plant.component
    # doStep before initialization
    assert plant.raw("fmi2DoStep")(c, 0.0, 1e-3, 1) == 3
    assert "fmi2DoStep is not allowed in instantiated" in plant.log[-1][2]
    plant.raw("fmi2Reset")(c)
    plant.initialize()
    # negative and zero steps, time going backwards
    for t, h, text in ((0.0, -1e-3, "must be positive"), (0.0, 0.0, "must be positive"),
                       (-1.0, 1e-3, "differs from the FMU time")):
        status = plant.raw("fmi2DoStep")(c, t, h, 1)
        assert status == 3 and text in plant.log[-1][2]
        plant.raw("fmi2Reset")(c)
        plant.initialize()
    # out-of-range value reference, parameter after initialization
    vr = (ctypes.c_uint * 1)(999_999)
    val = (ctypes.c_double * 1)(0.0)
    assert plant.raw("fmi2GetReal")(c, vr, 1, val) == 3
    assert "value reference 999999 is out of range" in plant.log[-1][2]
    plant.raw("fmi2Reset")(c)
    plant.initialize()
    vr[0] = plant.variable("platform.m").valueReference
    val[0] = 30.0
    assert plant.raw("fmi2SetReal")(c, vr, 1, val) == 3
    assert "can only be set before initialization ends" in plant.log[-1][2]
    # NULL arrays with a non-zero length
    assert plant.raw("fmi2GetReal")(c, None, 2, None) == 3
    # after terminate only a few calls are allowed
    plant.raw("fmi2Reset")(c)
    plant.initialize()
    plant.raw("fmi2Terminate")(c)
    assert plant.raw("fmi2DoStep")(c, 0.0, 1e-3, 1) == 3
    assert "not allowed in terminated" in plant.log[-1][2]


@pytest.mark.parametrize(("name", "text"), [
    ("cable.EA", "cable.EA is a calculated parameter"), ("platform.r[1]", "is a state"),
    ("cable[1].T_platform", "computed by the model")])
def test_calculated_values_cannot_be_set(make_plant, name, text):
    plant = make_plant({"N_nodes": 0})
    with pytest.raises(FmuError, match=text):
        plant.set({name: 1.0})


def test_generic_importer_sees_the_error(plant_path):
    """fmpy's own simulate_fmu stops with an exception instead of crashing."""
    with pytest.raises(Exception, match="fmi2SetReal"):
        simulate_fmu(str(plant_path), start_values={"platform.m": -5.0}, stop_time=0.01)


def test_unknown_variable_names_suggest_close_matches(make_plant):
    plant = make_plant({"N_nodes": 0}, initialize=False)
    with pytest.raises(KeyError, match=r"did you mean cable\[1\].T_platform"):
        plant.variable("cable[1].T_plattform")
