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
from cosim.robot.identification import (
    DENSITY_PRIOR,
    DENSITY_RANGE,
    LOAD_CELL_NOISE,
    identify_at_rest,
)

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


HIGH_START = [15.0, 15.0, 10.0]  # the robustness set's 'high' path starts here


@pytest.mark.parametrize("rho, pose", [(LIGHT, HIGH_START), (TABLE1, [10.0, 10.0, 5.0])])
def test_the_estimates_standard_deviations_are_the_load_cells_noise_through_the_fit(rho, pose):
    """The standard deviations the fit reports against a second method: the spread of the
    fits of 150 tension sets with the load cells' noise drawn at random (within 25 %: the
    sample's own spread is 6 %). With the 3 mm rope the density is barely determined
    (measured 9 % at the high start), with Table 1's cables to 0.1 %."""
    nominal = CameraRobot.paper().replace(cable_rho=rho)
    T = _at_rest(rho, pose, {"platform.m": 28.0})
    est = identify_at_rest(nominal, np.array(pose), T)
    rng = np.random.default_rng(1)
    fits = np.array([[e.mass, e.cable_rho] for e in (
        identify_at_rest(nominal, np.array(pose), T + rng.normal(0, LOAD_CELL_NOISE, 4))
        for _ in range(150))])
    assert fits.std(axis=0, ddof=1) == pytest.approx([est.mass_std, est.rho_std], rel=0.25)
    assert (est.rho_std / rho > 0.05) == (rho == LIGHT)


def test_the_prior_weighs_the_density_by_the_precisions():
    """With the density's prior the estimate is the precision-weighted mean of the fit's own
    (its mean and standard deviation without the prior) and the nominal density, and its
    standard deviation sqrt(1 / (1 / s_fit^2 + 1 / s_prior^2)), as for a linear Gaussian
    model (the fit is nearly linear here; within 2 % of the shrinkage): the rope's density,
    10 % off at the high start, is believed 5.7 % off, where the fit alone is 8.5 % unsure."""
    rho = LIGHT
    nominal = CameraRobot.paper().replace(cable_rho=rho)
    T = _at_rest(rho, HIGH_START, {"cable.rho": rho * 1.1})
    fit = identify_at_rest(nominal, np.array(HIGH_START), T)
    est = identify_at_rest(nominal, np.array(HIGH_START), T, density_prior=DENSITY_PRIOR)
    prior = DENSITY_PRIOR * rho
    weight = prior ** 2 / (prior ** 2 + fit.rho_std ** 2)
    assert est.cable_rho - rho == pytest.approx(weight * (fit.cable_rho - rho), rel=0.02)
    assert est.rho_std == pytest.approx((fit.rho_std ** -2 + prior ** -2) ** -0.5, rel=0.02)
    assert 0.4 < weight < 0.7


@pytest.mark.slow
def test_the_prior_keeps_a_mast_surveyed_off_from_biasing_the_rope():
    """A pulley 5 cm off at the rope's high start biases the fit alone to a density 13 % low,
    the estimate with the prior to 7 %; on that path the controller with the estimate at rest
    alone then holds the limits (measured 3.1 / 11.6 mm against 4.7 / 17.3 mm with the fit
    alone)."""
    nominal = CameraRobot.paper().replace(cable_rho=LIGHT)
    T = _at_rest(LIGHT, HIGH_START, {"pulley[1].r[1]": 0.05})
    fit = identify_at_rest(nominal, np.array(HIGH_START), T)
    est = identify_at_rest(nominal, np.array(HIGH_START), T, density_prior=DENSITY_PRIOR)
    assert abs(est.cable_rho / LIGHT - 1) < 0.6 * abs(fit.cable_rho / LIGHT - 1)
    path = {"waypoints": [[15.0, 15.0, 10.0], [28.0, 10.0, 6.0], [25.0, 24.0, 4.0],
                          [15.0, 15.0, 10.0]], "durations": [7.0, 7.0, 6.0],
            "cable_density": LIGHT, "plant_parameters": {"pulley[1].r[1]": 0.05}}
    errors = {prior: loop_metrics(run_closed_loop(LoopOptions(
        **path, params={"density_prior": prior, "identify": "rest"})))["max_error_m"]
        for prior in (0.0, 0.1)}
    assert errors[0.1] < 0.015 < errors[0.0]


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
    # exact at rest (but for the density's prior: the rope's believed 9.5 % off, not 10 %);
    # the estimate in motion then moves it by what the cable model's swing gets wrong
    # (measured up to 3.5e-4 in mass)
    tight = {"platform.m": 1e-3, "cable.rho": 0.01 if rho == LIGHT else 1e-3}[name]
    assert record["estimated"][name] == pytest.approx(value, rel=tight)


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


@pytest.mark.parametrize("rho", [LIGHT, TABLE1])
def test_the_estimate_in_motion_converges_to_the_robot_that_made_the_tensions(rho):
    """MotionEstimate fed the quasi-static pulley tensions of another robot (payload 26 kg,
    density 1.05x, its internal tension its own) along the paper's triangle with the path's
    accelerations, the model retuned to each estimate as the controller does: it converges to
    that robot's payload and density (within 5e-4 relative; measured 3e-5 to 3e-4: the null
    direction it projects out is the model's, the plant's internal tension 5 N away), from the
    prior alone."""
    from cosim.robot.cable_statics import CableStatics
    from cosim.robot.identification import MotionEstimate

    nominal = CameraRobot.paper().replace(cable_rho=rho)
    truth = nominal.replace(mass=26.0, cable_rho=1.05 * rho)
    plant = CableStatics(truth, 10)
    # a weak prior and a long memory: the data alone decide (the defaults weigh the rope's
    # barely visible density against its prior, as the estimate at rest does)
    motion = MotionEstimate(nominal, nominal, 10, None, memory=1000.0, tension_noise=0.1,
                            density_prior=1.0, moving_mass=0.0)
    model = CableStatics(nominal, 10)
    corners = np.array([[10.0, 10.0, 5.0], [30.0, 25.0, 10.0], [20.0, 20.0, 6.0],
                        [10.0, 10.0, 5.0]])
    for k in range(300):
        s = (k % 100) / 100.0
        leg = (k // 100) % 3
        X = corners[leg] + s * (corners[leg + 1] - corners[leg])
        A = 0.5 * np.sin(2 * np.pi * s) * (corners[leg + 1] - corners[leg]) / 10.0
        T_meas = plant.solve(X, force=-truth.mass * A, lam=plant.interval(X)[1] + 5.0).T_pulley
        mass, cable_rho = motion.theta
        model.retune(mass, cable_rho)
        lam = model.interval(X)[1]
        T_model = model.solve(X, force=-mass * A, lam=lam).T_pulley
        assert motion.update(X, A, lam, T_meas, T_model, 0.1)
        motion.retune(*motion.theta)
    assert motion.theta == pytest.approx([26.0, 1.05 * rho], rel=5e-4)


@pytest.mark.slow
@pytest.mark.parametrize("rho, plant, name", [
    (LIGHT, {"cable.rho": 1.1 * LIGHT}, "cable.rho"),
    (TABLE1, {"pulley[1].r[1]": 0.05}, "platform.m")])
def test_the_estimate_in_motion_refines_what_the_estimate_at_rest_leaves(rho, plant, name):
    """On the robustness set's high path (it starts where the rest fit sees least): the rope
    10 % denser, which the fit at rest sees only 5.7 % of through its prior, is found to within
    1 % along the path (measured 9.95 %); a pulley 5 cm off, which biases the payload at rest
    1.15 % with Table 1's cables, leaves it within 0.2 % (measured -0.06 %), and the tracking
    error falls (measured 11.2 / 31.1 mm at rest only, 6.6 / 14.5 mm in motion)."""
    path = {"waypoints": [[15.0, 15.0, 10.0], [28.0, 10.0, 6.0], [25.0, 24.0, 4.0],
                          [15.0, 15.0, 10.0]], "durations": [7.0, 7.0, 6.0],
            "cable_density": rho, "plant_parameters": plant}
    runs = {mode: run_closed_loop(LoopOptions(**path, params={"identify": mode}))
            for mode in ("rest", "motion")}
    truth = {"cable.rho": plant.get("cable.rho", rho), "platform.m": 25.0}[name]
    column = {"cable.rho": "ctrl.rho_hat", "platform.m": "ctrl.m_hat"}[name]
    at_rest = abs(runs["rest"].result[column][-1] / truth - 1)
    in_motion = abs(runs["motion"].result[column][-1] / truth - 1)
    assert in_motion < {"cable.rho": 0.01, "platform.m": 0.002}[name] < at_rest
    errors = {mode: loop_metrics(run)["mean_error_m"] for mode, run in runs.items()}
    assert errors["motion"] < errors["rest"]
