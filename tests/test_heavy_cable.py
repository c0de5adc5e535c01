"""The heavy-cable controller (cosim.control.heavy_cable, the default) on the real plant FMU:
the targets of its issue on the paper's triangle and a second one, at both cable densities
(Table 1's printed 0.456 kg/m and the 3 mm rope's 0.0456 kg/m), with its cable model
(cosim.robot.cable_dynamics) checked against the plant's own statics, and its position from the
winch angles through the plant's chain statics.

Every run: quintic, 1 ms step, 10 nodes per cable in the plant and in the controller's model,
the observer on unless named. Measured figures are in the docstrings.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from analysis.design.sampled_loop import GROWTH_TOLERANCE, growth_rate, loop_matrix, operating_point
from analysis.study.metrics import loop_metrics
from cosim import Plant, SimulationError
from cosim.control.heavy_cable import HeavyCableController
from cosim.loop import LoopOptions, run_closed_loop
from cosim.robot import CameraRobot
from cosim.robot.cable_dynamics import CableDynamics

LIGHT, TABLE1 = 0.0456, 0.456
DENSITIES = {"light": LIGHT, "table1": TABLE1}
FRICTION = {"drive_friction": 0.3, "plant_parameters": {"motor[*].C": 2 * 1.88e-4}}
OTHER = {"waypoints": [[15.0, 8.0, 4.0], [28.0, 20.0, 12.0], [12.0, 22.0, 8.0],
                       [15.0, 8.0, 4.0]], "durations": [6.0, 6.0, 6.0]}
CORNERS = ([10.0, 10.0, 5.0], [30.0, 25.0, 10.0], [20.0, 20.0, 6.0])
NO_FEEDBACK = {"position_gain": 0.0, "position_integral": 0.0, "velocity_gain": 0.0}


def _cases() -> dict[str, LoopOptions]:
    cases = {}
    for name, rho in DENSITIES.items():
        cases |= {
            f"{name}": LoopOptions(cable_density=rho),
            f"{name} no dob": LoopOptions(cable_density=rho, dob=False),
            f"{name} friction no dob": LoopOptions(cable_density=rho, dob=False, **FRICTION),
            f"{name} friction": LoopOptions(cable_density=rho, **FRICTION),
            f"{name} other friction no dob": LoopOptions(cable_density=rho, dob=False,
                                                         **FRICTION, **OTHER),
            f"{name} other friction": LoopOptions(cable_density=rho, **FRICTION, **OTHER),
            f"{name} winch": LoopOptions(cable_density=rho, measure="winch"),
            f"{name} no feedback": LoopOptions(cable_density=rho, **NO_FEEDBACK),
        }
    return cases


CASES = _cases()


def _metrics(options: dict) -> dict:
    return loop_metrics(run_closed_loop(LoopOptions(**options)))


@pytest.fixture(scope="module")
def m() -> dict[str, dict]:
    with ProcessPoolExecutor(max_workers=2) as pool:
        runs = pool.map(_metrics, [o.as_dict() for o in CASES.values()])
        return dict(zip(CASES, runs, strict=True))


@pytest.mark.slow
def test_every_run_completes_taut(m):
    assert all(v["completed"] and v["slack_fraction"] == 0.0 for v in m.values()), {
        k: (v["error"], v["slack_fraction"]) for k, v in m.items()}


@pytest.mark.slow
def test_table1_cables_track_within_the_papers_figure(m):
    """Table 1's 0.456 kg/m cables, quintic, observer on: mean <= 4 cm (the paper's figure),
    each turning point <= 5 cm, tensions and torques within their limits (measured 1.5 mm
    mean, 1.6 / 2.0 mm at the turning points, 53-477 N, 4.9 N m; eq. 10: 0.335 m)."""
    q = m["table1"]
    assert q["mean_error_m"] <= 0.04
    assert max(q["turning_point_errors_m"]) <= 0.05
    assert 10.0 <= q["tension_min_N"] and q["tension_max_N"] <= 3000.0
    assert q["torque_max_abs_Nm"] <= 15.8 and q["saturation_fraction"] == 0.0


@pytest.mark.slow
def test_light_cables_track_to_millimetres(m):
    """0.0456 kg/m: mean <= 5 mm, each turning point <= 1 cm (measured 0.5 mm, 1.1 / 1.4 mm;
    eq. 10: 12.3 mm, 33 / 49 mm)."""
    q = m["light"]
    assert q["mean_error_m"] <= 0.005
    assert max(q["turning_point_errors_m"]) <= 0.01


def _friction_ratio(m: dict, name: str) -> float:
    return m[f"{name} friction no dob"]["mean_error_m"] / m[f"{name} friction"]["mean_error_m"]


@pytest.mark.slow
def test_observer_cuts_drive_friction_3x_on_light_cables_on_the_papers_triangle(m):
    """Coulomb friction of 0.3 N m at every drive and twice the nominal viscous friction, which
    the controller's model does not know (measured 10.8 -> 3.2 mm)."""
    assert _friction_ratio(m, "light") >= 3.0


@pytest.mark.slow
@pytest.mark.parametrize(("name", "floor"), [("light other", 2.4), ("table1", 1.6),
                                             ("table1 other", 1.3)])
def test_observer_helps_against_drive_friction_elsewhere(m, name, floor):
    """Pinned where the issue's 3x is not reached (measured: light cables on the second
    triangle 10.8 -> 4.0 mm, 2.7x; Table 1's on the paper's 10.8 -> 5.7 mm, 1.9x, on the second
    12.4 -> 8.5 mm, 1.5x). What is left is the cables' swing, all but undamped, that the
    friction's sign change at every winch reversal kicks up faster than Q (psi 0.3 s) follows;
    stiffer winch servos cut both runs (40 rad/s, Table 1: 4.7 mm without, 3.2 mm with)."""
    assert _friction_ratio(m, name) > floor


@pytest.mark.slow
@pytest.mark.parametrize("name", list(DENSITIES))
def test_observer_is_never_worse_on_the_clean_plant(m, name):
    """Without friction (measured: light 1.34 -> 1.25 mm, Table 1 2.538 -> 2.535 mm)."""
    assert m[f"{name} no dob"]["mean_error_m"] >= m[name]["mean_error_m"]


@pytest.mark.slow
@pytest.mark.parametrize("name", list(DENSITIES))
def test_winch_measurement_is_within_twice_the_tracker(m, name):
    """No tracker: the controller needs none (feed-forward from its cable model and collocated
    servos), and the position it reports from the winch angles is the statics' estimate. Like
    for like, the tracker read but not fed back: the same error (measured 2.5 mm Table 1,
    1.2 mm light). Fed back, the tracker does better than the winches can (1.5 and 0.55 mm:
    2.3x with the light rope), which is what it is for."""
    assert m[f"{name} winch"]["mean_error_m"] <= 2 * m[f"{name} no feedback"]["mean_error_m"]
    assert m[name]["mean_error_m"] < m[f"{name} winch"]["mean_error_m"]


def test_a_reference_without_planning_is_refused_clearly():
    """planner = "none": the reference's velocity jumps from rest at the start, which would ask
    the cables for an infinite force; the run stops there, saying so (the paper's controller
    runs it: tests/test_closed_loop.py compares it with quintic)."""
    run = run_closed_loop(LoopOptions(planner="none", cable_density=LIGHT,
                                      durations=[2.0, 1.0, 1.0]))
    assert isinstance(run.error, SimulationError) and "velocity jumps" in run.message
    assert "transition planner" in run.message


@pytest.mark.slow
@pytest.mark.parametrize("rho", [LIGHT, TABLE1])
def test_the_nominal_loop_is_stable_at_the_three_corners(rho):
    """The sampled loop linearized as it runs (3 nodes in the plant and the controller's model,
    without the observer): every mode at p1, p2 and p3 decays or takes longer than an hour to
    double (the cables' transverse modes are all but undamped: growth rates about 1e-5 1/s)."""
    opts = LoopOptions(cable_density=rho, nodes=3, observer=None, params={"ctrl.nodes": 3})
    for pose in CORNERS:
        point = operating_point(np.array(pose), opts)
        assert growth_rate(loop_matrix(point), point.step) < GROWTH_TOLERANCE, pose


@pytest.mark.slow
@pytest.mark.parametrize("rho", [LIGHT, TABLE1])
def test_dob_design_finds_a_stable_psi_for_the_default_loop(rho, tmp_path):
    """cablecam dob-design on the default loop (the heavy-cable controller and its observer; 3
    nodes here, in the plant and the controller's model): the sampled full loop is stable at
    p1, p2 and p3 with psi = 0.3 s, the observer's default (at 10 nodes, measured: stable for
    psi from 0.1 to 1.0 s at both densities)."""
    from analysis.design.dob_design import dob_design

    opts = LoopOptions(cable_density=rho, nodes=3, params={"ctrl.nodes": 3})
    report = dob_design(tmp_path, psis=[0.3], options=opts)
    assert report["psi_range_s"] == [0.3, 0.3]


@pytest.mark.parametrize("rho", [LIGHT, TABLE1])
def test_cable_model_at_rest_holds_the_plants_static_torques(rho):
    """The controller's cable model held at rest at the start: its lengths stay (to 1e-9 rad)
    and the torques it feeds forward are the holding torques the plant's statics computed
    (another code path, fmus/statics/; measured within 4e-5 relative)."""
    robot = CameraRobot.paper().replace(cable_rho=rho)
    with Plant({"cable.rho": rho, "N_nodes": 10}) as plant:
        plant.initialize()
        hold = plant.equilibrium()["tau_hold"]
    model = CableDynamics(robot, n_nodes=10)
    try:
        model.start()
        target = model.end_tensions()
        for _ in range(200):
            step = model.advance(robot.start, np.zeros(3), np.zeros(3), target, 1e-3)
        np.testing.assert_allclose(step.phi, 0.0, atol=1e-9)
        np.testing.assert_allclose(step.tau, hold, rtol=2e-4)
        assert step.residual < 1e-8
    finally:
        model.close()


@pytest.mark.parametrize("rho", [LIGHT, TABLE1])
def test_winch_estimate_finds_the_plant_where_it_hangs(rho):
    """At rest at a pose, the position whose heavy chains have the lengths the plant's winches
    paid out is that pose, for Table 1's cables too (the straight-cable estimate is off by
    metres there, the parabolic one by more than a metre)."""
    pose = np.array([18.0, 14.0, 7.0])
    with Plant({"cable.rho": rho, "N_nodes": 10,
                **{f"platform.r_start[{k + 1}]": float(pose[k]) for k in range(3)}}) as plant:
        plant.initialize()
        eq = plant.equilibrium()
    opts = LoopOptions(observer=None, cable_density=rho, measure="winch",
                       waypoints=[pose.tolist(), (pose + np.array([1.0, 0.0, 0.0])).tolist()],
                       durations=[4.0])
    ctrl = HeavyCableController(opts.context(eq), **opts.element("ctrl").params.model_dump())
    ctrl.initialize(0.0)
    ctrl.position.X = pose + np.array([0.3, -0.2, 0.1])  # start the search away from it
    X = ctrl.position.estimate(np.zeros(4), np.zeros(3), ctrl._kernel.lam)
    np.testing.assert_allclose(X, pose, atol=1e-6)
    ctrl.terminate()


def test_a_path_too_fast_for_the_cables_completes_holding_the_last_tensions():
    """The paper's first two edges in 3 and 1.5 s with Table 1's cables: around p2 the tensions
    the reference asks for are beyond the limits, or no taut equilibrium exists at all, for
    hundreds of steps. The controller holds its last feasible tensions and searches on from the
    last feasible interval on its branch (measured: about 170 us per step over the run; before,
    the run stopped at 3.146 s where the solve at the clamped lambda found no taut cables, and a
    cold interval scan per step in those poses took up to 0.25 s)."""
    run = run_closed_loop(LoopOptions(cable_density=TABLE1, durations=[3.0, 1.5],
                                      waypoints=[CORNERS[0], CORNERS[1], CORNERS[2]]))
    assert run.error is None
    assert loop_metrics(run)["completed"]


def test_platform_pd_is_refused_with_the_dynamic_feed_forward():
    with pytest.raises(ValueError, match="correction_bandwidth"):
        LoopOptions(params={"ctrl.bandwidth": 4.0})


def test_the_dynamic_step_rolls_back_and_refuses_a_jump_without_moving():
    """The controller alone on a constant-acceleration reference from rest (light cables): a
    rollback to a saved step repeats the same outputs (to the statics' Newton tolerance: their
    warm start is no saved state), and a step whose velocity jumps is refused with its message
    and leaves the state as it was (the next good step gives what it gives without the refused
    one)."""
    opts = LoopOptions(observer=None, cable_density=LIGHT)
    ctrl = HeavyCableController(opts.context(None), **opts.element("ctrl").params.model_dump())
    ctrl.initialize(0.0)
    ins, h, a = ctrl.input_values, 1e-3, np.array([0.5, -0.3, 0.2])
    start = np.asarray(opts.context(None).r_start, dtype=float)

    def step(n: int, jump: float = 0.0) -> np.ndarray:
        t = (n + 1) * h
        for stem, value in (("X_d", start + 0.5 * a * t * t), ("V_d", a * t + [jump, 0.0, 0.0]),
                            ("A_d", a), ("X", start + 0.5 * a * t * t), ("V", a * t)):
            ins[ctrl.input_slice(stem)] = value
        ctrl.do_step(n * h, h)
        return ctrl.output_values.copy()

    try:
        for n in range(20):
            step(n)
        saved = ctrl.save()
        first = [step(n) for n in range(20, 40)]
        ctrl.restore(saved)
        again = [step(n) for n in range(20, 40)]
        np.testing.assert_allclose(np.array(again), np.array(first), rtol=1e-6, atol=1e-9)
        ctrl.restore(saved)
        with pytest.raises(Exception, match=r"velocity jumps by 0\.1 m/s"):
            step(20, jump=0.1)
        np.testing.assert_allclose(step(20), first[0], rtol=1e-6, atol=1e-9)
    finally:
        ctrl.terminate()
