"""The options schema (cosim.loop.options, cosim.control.parameters): every option and element
parameter declared once, refused with its name, range and value before anything runs; element
parameters by qualified name, bare name or alias; plant parameters checked against the FMU's own
variable table; the signal routing checked up front; plug-ins from a module or a file."""

from __future__ import annotations

import numpy as np
import pytest

from cosim import Plant
from cosim.control import LoopElement, ParameterError, Schema, parameter
from cosim.control.element import BUILTIN
from cosim.control.feedforward import FeedForwardController
from cosim.control.observer import DisturbanceObserver, default_psi
from cosim.control.parameters import parameter_infos
from cosim.loop import LoopOptions
from cosim.loop.options import loop_parameters
from cosim.loop.plant_parameters import (
    free_parameters,
    parse_plant_value,
    plant_owner,
    plant_patterns,
    plant_scalars,
)
from fmus.table import load_table

TABLE = load_table().by_name()


def test_defaults_are_the_papers_scenario_and_declared_once():
    opts = LoopOptions()
    assert opts.planner == "quintic" and opts.durations == (10.0, 5.0, 5.0)
    assert np.allclose(opts.waypoints[1], [30.0, 25.0, 10.0])
    # from the FMU's variable table (Table 1), not written again
    assert opts.nodes == TABLE["N_nodes"].start and opts.cable_density == TABLE["cable.rho"].start
    # the best controller: the heavy-cable one with its observer
    assert opts.controller == BUILTIN["heavy"] and opts.observer == BUILTIN["heavy-dob"]
    assert opts.param("ctrl.dynamics") == "dynamic" and opts.param("ctrl.servo_bandwidth") == 20
    assert opts.param("obs.psi") == 0.3 and opts.param("obs.load") == "measured"
    # the paper's: eq. 10's gains, and its observer's psi derived from the cable density
    paper = LoopOptions(controller="paper", observer="dob")
    assert paper.param("ctrl.bandwidth") == 6.0 and paper.param("ctrl.winch_damping") == 0.02
    assert paper.param("obs.psi") == default_psi(0.456) == 1.0
    assert paper.replace(cable_density=0.0456).param("obs.psi") == default_psi(0.0456) == 0.3
    # what a slave gets is what the schema holds
    ctrl = FeedForwardController()
    assert (ctrl.Kp, ctrl.Kd, ctrl.Kw) == (36.0, 12.0, 0.02)
    info = parameter_infos(DisturbanceObserver.Parameters)["psi"]
    assert info.unit == "s" and info.bounds == (("gt", 0.0),) and info.optional


@pytest.mark.parametrize(("options", "message"), [
    ({"step": 0.0}, "step = 0.0 is outside its range (> 0 s): communication step"),
    ({"nodes": 51}, "nodes = 51 is outside its range (0..50)"),
    ({"nodes": 2.0}, "nodes = 2.0 is not valid: nodes takes a whole number in 0..50"),
    ({"cable_density": True}, "cable_density = True is not valid"),
    ({"planner": "fifth"}, "planner = 'fifth' is not valid: planner takes one of 'none'"),
    ({"durations": [1.0, 2.0]}, "durations gives 2 values for 3 edges"),
    ({"waypoints": [[1.0, 2.0, 3.0]], "durations": [1.0]}, "at least two finite points"),
    ({"noise": -0.1}, "noise = -0.1 is outside its range (>= 0 rad/s)"),
    ({"gust": float("nan")}, "gust = nan is not valid"),
    ({"psi": -0.3}, "obs.psi = -0.3 is outside its range (> 0 s)"),
    ({"obs.psi": 0.0004}, "psi = 0.0004 s makes the observer unstable"),
    ({"controller": "paper", "bandwidth": 0.0},
     "ctrl.bandwidth = 0.0 is outside its range (> 0 rad/s)"),
    ({"bandwidth": -1.0}, "ctrl.bandwidth = -1.0 is outside its range (>= 0 rad/s)"),
    ({"bandwidth": 4.0}, "the platform PD acts only with dynamics = 'static'"),
    ({"measure": "gps"}, "ctrl.measure = 'gps' is not valid: ctrl.measure takes one of "
                         "'tracker', 'winch'"),
    ({"dob": "yes"}, "obs.enabled = 'yes' is not valid: obs.enabled takes true or false"),
    ({"psy": 0.3}, "unknown option or parameter 'psy'; did you mean psi"),
    ({"params": {"obs.bandwidth": 3.0}}, "unknown parameter 'obs.bandwidth'"),
    ({"params": {"gust.amplitude": 3.0}, "gust": 5.0},
     "gust.amplitude is set by the loop option 'gust'"),
    ({"plant_parameters": {"platform.mass": 30.0}}, "unknown plant parameter 'platform.mass'; "
                                                    "did you mean platform.m"),
    ({"plant_parameters": {"N_nodes": 60}}, "plant parameter N_nodes = 60 is outside its "
                                            "range"),
    ({"drive_friction": -0.1}, "drive_friction = -0.1 is outside its range (>= 0 N.m)"),
    ({"plant_parameters": {"platform.r_start[2]": 10.0}}, "set by the loop option 'waypoints'"),
    ({"plant_parameters": {"tension_split": 2.0}}, "plant parameter tension_split = 2.0 is "
                                                  "outside its range"),
    ({"plant_parameters": {"motor[*].A": "big"}}, "motor[*].A = 'big' is not valid: it takes "
                                                  "a number"),
    ({"controller": "cosim.control.observer:DisturbanceObserver"},
     "is an element of role observer; controller takes a controller"),
    ({"controller": "cosim.control.feedforward:Nothing"}, "has no 'Nothing'"),
    ({"controller": "not a spec"}, "write it as package.module:Class"),
    ({"elements": ("cosim.control.disturbances:Gust",), "gust": 3.0}, "two elements in slot "
                                                                     "'gust'"),
])
def test_bad_values_are_refused_naming_what_is_wrong(options, message):
    with pytest.raises(ParameterError) as err:
        LoopOptions(**options)
    assert message in str(err.value)


def test_element_parameters_by_qualified_name_bare_name_and_alias():
    a = LoopOptions(controller="paper", observer="dob", psi=0.5, dob=False, bandwidth=4.0)
    b = LoopOptions(controller="paper", observer="dob",
                    params={"obs.psi": 0.5, "obs.enabled": False, "ctrl.bandwidth": 4.0})
    assert a.as_dict() == b.as_dict() and a.params == b.params
    assert a.param("obs.enabled") is False and a.param("ctrl.bandwidth") == 4.0
    # replace: a later value wins, other options are kept, derived defaults follow
    c = a.replace(psi=0.7, cable_density=0.0456)
    assert c.param("obs.psi") == 0.7 and c.param("ctrl.bandwidth") == 4.0
    assert LoopOptions(controller="paper", observer="dob", psi=None).replace(
        cable_density=0.0456).param("obs.psi") == 0.3
    # as_dict is the whole loop: building from it gives the same loop
    assert LoopOptions(**c.as_dict()).as_dict() == c.as_dict()
    # every name the command line and sweeps know, with its declaration
    names = loop_parameters(LoopOptions(gust=10.0))
    assert {"planner", "ctrl.bandwidth", "obs.psi", "gust.direction"} <= set(names)
    assert "gust.amplitude" not in names  # the loop option `gust` sets it
    assert names["gust.duration"].unit == "s" and names["nodes"].range_text() == "0..50"


def test_plant_parameters_against_the_fmus_table():
    opts = LoopOptions(plant_parameters={"motor[*].A": 1e-3, "platform.m": 30})
    values = opts.plant_values()
    assert [values[f"motor[{i}].A"] for i in range(1, 5)] == [1e-3] * 4
    assert values["platform.m"] == 30.0 and isinstance(values["platform.m"], float)
    # the options the loop owns come first, from their own options
    assert values["cable.rho"] == opts.cable_density and values["N_nodes"] == opts.nodes
    assert values["platform.r_start[2]"] == opts.waypoints[0][1]


def test_plant_parameters_set_the_plant_alone_over_the_loop_options_they_share():
    """cable_density sets the plant and the nominal model; cable.rho (and N_nodes, cable.c,
    the drive friction) in plant_parameters the plant alone: a model mismatch."""
    opts = LoopOptions(cable_density=0.0456, nodes=10, drive_friction=0.1,
                       plant_parameters={"cable.rho": 0.05, "N_nodes": 30,
                                         "motor[2].tau_coulomb": 0.3})
    values = opts.plant_values()
    assert values["cable.rho"] == 0.05 and values["N_nodes"] == 30
    assert [values[f"motor[{i}].tau_coulomb"] for i in range(1, 5)] == [0.1, 0.3, 0.1, 0.1]
    assert opts.context().robot.cable_rho == 0.0456  # the model keeps the loop's density
    with Plant(values) as plant:
        plant.initialize()
        assert plant.get(["cable.rho", "N_nodes"]) == [0.05, 30]


def test_drive_friction_sets_the_coulomb_torque_of_all_four_motors_and_nothing_else():
    assert LoopOptions().drive_friction == TABLE["motor[1].tau_coulomb"].start == 0.0
    opts = LoopOptions(drive_friction=0.4, nodes=0,
                       plant_parameters={"motor[*].C": 1e-3, "motor[2].A": 8e-4,
                                         "motor.omega_coulomb": 0.05})
    values = opts.plant_values()
    coulomb = [f"motor[{i}].tau_coulomb" for i in range(1, 5)]
    assert [values[n] for n in coulomb] == [0.4] * 4
    # owning motor[*].tau_coulomb leaves the other motor parameters to plant_parameters
    assert values["motor[3].C"] == 1e-3 and values["motor[2].A"] == 8e-4
    assert values["motor.omega_coulomb"] == 0.05
    assert plant_owner("motor[3].tau_coulomb") == plant_owner("motor[*].tau_coulomb") == (
        "drive_friction")
    for name in ("motor[3].tau_max", "motor[*].A", "motor.omega_coulomb", "motor[1].tau"):
        assert plant_owner(name) is None, name
    assert plant_owner("platform.r_start") == plant_owner("platform.r_start[3]") == "waypoints"
    assert plant_owner("platform.r_start_x") is None and plant_owner("cable.rho") == (
        "cable_density")
    assert LoopOptions().plant_values()["motor[2].tau_coulomb"] == 0.0
    # the plant gets it
    with Plant(values) as plant:
        plant.initialize()
        assert plant.get(coulomb) == [0.4] * 4
        plant.tau.set(plant.hold() + 0.5)
        for _ in range(100):
            plant.advance(1e-3)
        omega = np.array(plant.get([f"motor[{i}].omega" for i in range(1, 5)]))
        friction = plant.get([f"motor[{i}].tau_friction" for i in range(1, 5)])
    assert np.all(omega > 20 * 0.05)  # far above omega_coulomb: the full Coulomb torque
    np.testing.assert_allclose(friction, 1e-3 * omega + 0.4, rtol=1e-12)


class _Echo(LoopElement):
    """Reads the commanded tensions (which only the paper's controller writes)."""

    role = "actuator"
    inputs = {"T": "T_cmd", "tau_in": "tau"}
    outputs = {"tau": "tau"}

    class Parameters(Schema):
        gain: float = parameter(1.0, "a gain", ge=0)

    def step(self, t, h):
        return {"tau": self.params.gain * self.input("tau_in")}



def test_a_plant_name_means_the_same_to_options_sweeps_and_the_command_line():
    """One module matches plant names: ``[*]`` is every index, a pinned one is refused, the
    patterns a sweep lists are those of the free parameters, ``--set`` parses by the type."""
    assert plant_scalars("motor[*].A") == [f"motor[{i}].A" for i in range(1, 5)]
    assert plant_scalars("platform.m") == ["platform.m"]
    assert plant_scalars("motor[1].tau") == [] == plant_scalars("motor[*]")  # an input; no name
    with pytest.raises(ParameterError, match="set by the loop option 'waypoints'"):
        plant_scalars("platform.r_start[*]")
    assert "platform.r_start[1]" not in free_parameters() and "cable.rho" in free_parameters()
    assert "motor[*].A" in plant_patterns() and "platform.m" in plant_patterns()
    assert not any(p.startswith("platform.r_start") for p in plant_patterns())
    assert parse_plant_value("N_nodes", " 3") == 3 and parse_plant_value("N_nodes", "3.5") == "3.5"
    assert parse_plant_value("motor[*].A", "1e-3") == 1e-3

def test_the_signal_routing_is_checked_before_anything_runs():
    spec = f"{__name__}:_Echo"
    opts = LoopOptions(elements=(spec,), params={"echo.gain": 2.0})
    assert [s.slot for s in opts.element_setups] == ["ctrl", "obs", "echo"]
    assert opts.param("echo.gain") == 2.0
    with pytest.raises(ParameterError, match=r"echo \(_Echo\) reads the signal 'T_cmd'"):
        LoopOptions(controller="tests.test_plugin_elements:PlainPD", observer=None,
                    elements=(spec,))


def test_a_plug_in_from_a_file(tmp_path):
    path = tmp_path / "my_element.py"
    path.write_text("from cosim.control import LoopElement, Schema, parameter\n\n"
                    "class Scale(LoopElement):\n"
                    "    role = 'actuator'\n"
                    "    inputs = {'tau_in': 'tau'}\n"
                    "    outputs = {'tau': 'tau'}\n\n"
                    "    class Parameters(Schema):\n"
                    "        k: float = parameter(1.0, 'scale', gt=0)\n\n"
                    "    def step(self, t, h):\n"
                    "        return {'tau': self.params.k * self.input('tau_in')}\n")
    opts = LoopOptions(elements=(f"{path}:Scale",), k=0.5)
    assert opts.param("scale.k") == 0.5
    with pytest.raises(ParameterError, match=r"scale.k = -1.0 is outside its range \(> 0\)"):
        LoopOptions(elements=(f"{path}:Scale",), k=-1.0)
    with pytest.raises(ParameterError, match="cannot import"):
        LoopOptions(elements=(f"{tmp_path / 'missing.py'}:Scale",))


def test_an_element_class_is_checked_when_it_is_written():
    with pytest.raises(TypeError, match="role 'brain' is not one of sensor, controller"):
        type("Bad", (LoopElement,), {"role": "brain"})
    with pytest.raises(KeyError, match="'Xd' is not a loop signal; did you mean X_d"):
        type("Bad", (LoopElement,), {"inputs": {"x": "Xd"}})
    with pytest.raises(TypeError, match="both inputs and outputs"):
        type("Bad", (LoopElement,), {"inputs": {"tau": "tau"}, "outputs": {"tau": "tau"}})


def test_built_in_elements_by_short_name():
    opts = LoopOptions(controller="paper", observer="dob", elements=("gust",))
    assert opts.controller == BUILTIN["paper"] and opts.observer == BUILTIN["dob"]
    assert [s.slot for s in opts.element_setups] == ["ctrl", "obs", "gust"]
    assert LoopOptions(controller="heavy", observer="heavy-dob").as_dict() == \
        LoopOptions().as_dict()
    with pytest.raises(ParameterError, match="built-in names paper, heavy, dob"):
        LoopOptions(controller="heavy controller")
