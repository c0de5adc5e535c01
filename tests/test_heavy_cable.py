"""The heavy-cable controller (cosim.control.heavy_cable), a first step: what it reaches with the
3 mm rope (0.0456 kg/m), checked on the real plant FMU and by the sampled-loop eigenvalues, and
its position from the winch angles through the plant's own chain statics. Table 1's 0.456 kg/m
cables are not reached yet (see the docstring of the module and the closing note)."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from analysis.design.sampled_loop import GROWTH_TOLERANCE, growth_rate, loop_matrix, operating_point
from analysis.study.metrics import loop_metrics
from cosim import Plant
from cosim.control.heavy_cable import HeavyCableController
from cosim.loop import LoopOptions, run_closed_loop

LIGHT = 0.0456
FRICTION = {"drive_friction": 0.3, "plant_parameters": {"motor[*].C": 2 * 1.88e-4}}
CASES = {
    "paper": LoopOptions(cable_density=LIGHT, dob=False),
    "heavy": LoopOptions(controller="heavy", observer=None, cable_density=LIGHT),
    "heavy winch": LoopOptions(controller="heavy", observer=None, cable_density=LIGHT,
                               measure="winch"),
    "heavy friction": LoopOptions(controller="heavy", observer=None, cable_density=LIGHT,
                                  **FRICTION),
    "heavy friction+dob": LoopOptions(controller="heavy", observer="heavy-dob",
                                      cable_density=LIGHT, **FRICTION),
}


def _metrics(options: dict) -> dict:
    return loop_metrics(run_closed_loop(LoopOptions(**options)))


@pytest.fixture(scope="module")
def m() -> dict[str, dict]:
    with ProcessPoolExecutor(max_workers=2) as pool:
        runs = pool.map(_metrics, [o.as_dict() for o in CASES.values()])
        return dict(zip(CASES, runs, strict=True))


def test_every_run_completes_taut(m):
    assert all(v["completed"] and v["slack_fraction"] == 0.0 for v in m.values()), {
        k: (v["error"], v["slack_fraction"]) for k, v in m.items()}


def test_it_tracks_the_light_triangle_better_than_eq_10(m):
    """Measured: mean 8.6 mm, turning points 21 / 28 mm, against eq. (10)'s 12.3 mm and
    33 / 49 mm (the target of 5 mm and 10 mm is not reached yet)."""
    heavy, paper = m["heavy"], m["paper"]
    assert heavy["mean_error_m"] < 0.8 * paper["mean_error_m"]
    assert all(a < b for a, b in zip(heavy["turning_point_errors_m"],
                                     paper["turning_point_errors_m"], strict=True))
    assert heavy["torque_max_abs_Nm"] <= 15.8


def test_winch_measurement_is_within_twice_the_tracker(m):
    """No tracker: the position from the winch angles through the heavy chains' statics
    (measured 11.1 mm against 8.6 mm with the tracker)."""
    assert m["heavy winch"]["mean_error_m"] <= 2 * m["heavy"]["mean_error_m"]


def test_observer_cuts_drive_friction_at_least_3x(m):
    """Coulomb friction of 0.3 N m at every drive and twice the nominal viscous friction,
    which the controller's model does not know (measured 74 mm -> 19 mm)."""
    assert m["heavy friction"]["mean_error_m"] >= 3 * m["heavy friction+dob"]["mean_error_m"]


def test_the_nominal_loop_is_stable_at_the_three_corners():
    """The sampled loop linearized as it runs (3 nodes, without the observer): every mode at
    p1, p2 and p3 decays or takes longer than an hour to double (measured -3e-4..-1e-4 1/s)."""
    opts = LoopOptions(controller="heavy", observer=None, cable_density=LIGHT, nodes=3)
    for pose in ([10.0, 10.0, 5.0], [30.0, 25.0, 10.0], [20.0, 20.0, 6.0]):
        point = operating_point(np.array(pose), opts)
        assert growth_rate(loop_matrix(point), point.step) < GROWTH_TOLERANCE, pose


@pytest.mark.parametrize("rho", [LIGHT, 0.456])
def test_winch_estimate_finds_the_plant_where_it_hangs(rho):
    """At rest at a pose, the position whose heavy chains have the lengths the plant's winches
    paid out is that pose, for Table 1's cables too (the straight-cable estimate is off by
    metres there, the parabolic one by more than a metre)."""
    pose = np.array([18.0, 14.0, 7.0])
    with Plant({"cable.rho": rho, "N_nodes": 10,
                **{f"platform.r_start[{k + 1}]": float(pose[k]) for k in range(3)}}) as plant:
        plant.initialize()
        eq = plant.equilibrium()
    opts = LoopOptions(controller="heavy", observer=None, cable_density=rho, measure="winch",
                       waypoints=[pose.tolist(), (pose + np.array([1.0, 0.0, 0.0])).tolist()],
                       durations=[4.0])
    ctrl = HeavyCableController(opts.context(eq), **opts.element("ctrl").params.model_dump())
    ctrl.initialize(0.0)
    ctrl._X = pose + np.array([0.3, -0.2, 0.1])  # start the search away from it
    X = ctrl._estimate(np.zeros(4), np.zeros(3))
    np.testing.assert_allclose(X, pose, atol=1e-6)
