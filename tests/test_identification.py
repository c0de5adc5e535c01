"""What the controller does not know, estimated from what it measures
(cosim.robot.identification), and the controller judged on a plant that is not its model.

The truth is the value set on the plant FMU (``plant_parameters``): the fit sees only the load
cells' tensions and the tracker's position of the plant at rest, and its model is the nominal
robot. Measured figures are in the docstrings.
"""

from __future__ import annotations

import numpy as np
import pytest

from analysis.study.metrics import loop_metrics
from cosim import Plant
from cosim.loop import LoopOptions, run_closed_loop
from cosim.robot import CameraRobot
from cosim.robot.identification import DENSITY_RANGE, identify_at_rest

LIGHT, TABLE1 = 0.0456, 0.456


def _at_rest(rho: float, pose: list[float], plant: dict) -> np.ndarray:
    """The pulley tensions of the plant FMU at rest at ``pose`` (its own equilibrium)."""
    opts = LoopOptions(cable_density=rho, waypoints=[pose, [pose[0] + 1.0, *pose[1:]]],
                       durations=[5.0], plant_parameters=plant)
    with Plant(opts.plant_values()) as p:
        p.initialize()
        return p.equilibrium()["T_pulley"]


@pytest.mark.parametrize("rho", [LIGHT, TABLE1])
@pytest.mark.parametrize("pose", [[10.0, 10.0, 5.0], [30.0, 25.0, 10.0], [20.0, 20.0, 6.0]])
@pytest.mark.parametrize("mass, factor", [(30.0, 1.0), (20.0, 0.9), (25.0, 1.1)])
def test_payload_and_cable_density_from_the_load_cells_at_rest(rho, pose, mass, factor):
    """The plant with another payload and cable density (Table 1's model): the fit finds both
    (measured: within 1e-10 relative; the tensions' residual below 1e-9 N)."""
    T = _at_rest(rho, pose, {"platform.m": mass, "cable.rho": rho * factor})
    nominal = CameraRobot.paper().replace(cable_rho=rho)
    est = identify_at_rest(nominal, np.array(pose), T)
    assert est.mass == pytest.approx(mass, rel=1e-7)
    assert est.cable_rho == pytest.approx(rho * factor, rel=1e-7)
    assert est.residual < 1e-6 and not est.clamped and est.trusted(T)


@pytest.mark.parametrize("rho", [LIGHT, TABLE1])
def test_what_the_model_cannot_explain_shows_in_the_residual(rho):
    """A pulley 5 cm off: the fit stays near the truth (mass within 1 %, density within 5 %;
    measured 0.4-0.6 % and 0.3-4 %) and says so in its residual (0.16-0.24 N), still trusted;
    a plant with massless cables is no heavy chain at all: the density is held at its bound
    and the fit is not trusted."""
    pose = np.array([10.0, 10.0, 5.0])
    nominal = CameraRobot.paper().replace(cable_rho=rho)
    T = _at_rest(rho, list(pose), {"pulley[1].r[1]": 0.05})
    est = identify_at_rest(nominal, pose, T)
    assert est.mass == pytest.approx(25.0, rel=0.01)
    assert est.cable_rho == pytest.approx(rho, rel=0.05)
    assert 1e-3 < est.residual and est.trusted(T)
    T = _at_rest(rho, list(pose), {"N_nodes": 0})
    est = identify_at_rest(nominal, pose, T)
    assert est.clamped and est.cable_rho == pytest.approx(DENSITY_RANGE[0] * rho)
    assert not est.trusted(T)


def test_bad_tensions_are_refused_by_name():
    nominal = CameraRobot.paper()
    with pytest.raises(ValueError, match="four finite positive numbers"):
        identify_at_rest(nominal, np.array([10.0, 10.0, 5.0]), np.array([1.0, -2.0, 3.0, 4.0]))


def _mean_error(**options) -> tuple[float, dict]:
    m = loop_metrics(run_closed_loop(LoopOptions(**options)))
    assert m["completed"] and m["slack_fraction"] == 0.0, m.get("error")
    return m["mean_error_m"], m


@pytest.mark.slow
@pytest.mark.parametrize("rho, plant, limit", [
    (TABLE1, {"platform.m": 30.0}, 0.005), (TABLE1, {"cable.rho": 0.5016}, 0.005),
    (LIGHT, {"platform.m": 20.0}, 0.0025), (LIGHT, {"cable.rho": 0.04104}, 0.0025)])
def test_the_default_controller_holds_its_accuracy_with_another_payload_or_cable(rho, plant,
                                                                                 limit):
    """The plant's payload 20 % or its cable density 10 % off the model's (the model kept
    nominal): the default loop tracks as on its nominal plant (measured 2.5-2.6 mm with Table
    1's cables, 1.2-1.3 mm light; 396 mm and 210 mm with Table 1's cables before the
    identification), and metrics.json says what the plant was, what the model was and what the
    controller estimated."""
    error, m = _mean_error(cable_density=rho, plant_parameters=plant)
    assert error < limit
    (name, value), = plant.items()
    record = m["plant_and_model"]
    assert record["plant"][name] == value
    assert record["model"][name] == {"platform.m": 25.0, "cable.rho": rho}[name]
    assert record["estimated"][name] == pytest.approx(value, rel=1e-6)


@pytest.mark.slow
def test_without_the_identification_the_payload_error_shows():
    """identify = 'off' keeps the nominal payload: 20 % more platform mass costs decimetres
    (measured 0.40 m mean and slack with Table 1's cables): what the estimate removes."""
    m = loop_metrics(run_closed_loop(LoopOptions(identify="off",
                                                 plant_parameters={"platform.m": 30.0})))
    assert m["mean_error_m"] > 0.1


def test_the_loop_runs_the_same_without_the_plants_equilibrium(monkeypatch):
    """No element starts from the plant's solved equilibrium (information a real controller
    does not have): the elements' context without it gives the same run bit for bit."""
    opts = LoopOptions(plant_parameters={"platform.m": 28.0}, durations=[2.0, 2.0, 2.0],
                       waypoints=[[10.0, 10.0, 5.0], [11.0, 10.5, 5.2], [10.5, 11.0, 5.0],
                                  [10.0, 10.0, 5.0]])
    first = run_closed_loop(opts).result
    context = LoopOptions.context
    monkeypatch.setattr(LoopOptions, "context", lambda self, equilibrium=None: context(self))
    second = run_closed_loop(opts).result
    for name in first.dtype.names:
        np.testing.assert_array_equal(first[name], second[name], err_msg=name)
