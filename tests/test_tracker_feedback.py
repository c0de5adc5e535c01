"""The tracker's error through the winch servos (cosim.control.tracker_feedback), on by default
in the heavy-cable controller: its law by hand, its defaults where it can and cannot act, what
it buys against a mast surveyed 5 cm off, and its sampled-loop eigenvalues at p1-p3 with the
plant's and the model's 10 nodes, both densities (stable since the plant's cables have their
structural transverse damping; docs/control-defaults.md)."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.design.sampled_loop import GROWTH_TOLERANCE, growth_rate, loop_matrix, operating_point
from analysis.study.metrics import loop_metrics
from cosim.control.heavy_cable import HeavyCableController
from cosim.control.tracker_feedback import FEEDBACK_GAINS, default_gains
from cosim.loop import LoopOptions, run_closed_loop

OFF = dict.fromkeys(FEEDBACK_GAINS["heavy"], 0.0)
CORNERS = ([10.0, 10.0, 5.0], [30.0, 25.0, 10.0], [20.0, 20.0, 6.0])


def test_the_law_by_hand():
    """dx = Kp e + Ki int(e) + Kv e_v, dL = J dx, and the servos' references moved by -dL/lever
    and -J (Kp e_v + Ki e)/lever: the controller's compiled step with the feedback on, against
    the same step with it off, differs in its torques by exactly that (the integral after
    two steps of a constant error: 2 h Ki e, the rectangle rule)."""
    gains = {"position_gain": 2.0, "position_integral": 0.5, "velocity_gain": 0.1}
    opts = {"observer": None, "cable_density": 0.0456}
    taus = []
    for given in (gains, OFF):
        o = LoopOptions(**opts, **given)
        ctrl = HeavyCableController(o.context(None), **o.element("ctrl").params.model_dump())
        ctrl.initialize(0.0)
        start = np.asarray(o.context(None).r_start, dtype=float)
        e, e_v, h = np.array([0.01, -0.02, 0.03]), np.array([0.1, 0.0, -0.1]), 1e-3
        ins = ctrl.input_values
        try:
            for n in range(2):
                for stem, value in (("X_d", start), ("V_d", np.zeros(3)), ("A_d", np.zeros(3)),
                                    ("X", start - e), ("V", -e_v)):
                    ins[ctrl.input_slice(stem)] = value
                ctrl.do_step(n * h, h)
            taus.append(ctrl.output_values[ctrl.output_slice("tau")].copy())
            Kp_w, Kd_w, lever = ctrl.Kp_w, ctrl.Kd_w, ctrl.model.lever
            pulleys = ctrl.model.pulleys
        finally:
            ctrl.terminate()
    J = (start - pulleys) / np.linalg.norm(start - pulleys, axis=1)[:, None]
    Kp, Ki, Kv = gains.values()
    dx = Kp * e + 2 * h * Ki * e + Kv * e_v
    dx_dot = Kp * e_v + Ki * e
    expected = -(Kp_w * (J @ dx) + Kd_w * (J @ dx_dot)) / lever
    np.testing.assert_allclose(taus[0] - taus[1], expected, rtol=1e-9, atol=1e-12)


def _gains(opts: LoopOptions) -> dict[str, float]:
    ctrl = next(s for s in opts._setups if s.slot == "ctrl").params
    return {name: getattr(ctrl, name) for name in OFF}


def test_it_is_on_with_the_tracker_and_off_without():
    assert _gains(LoopOptions()) == FEEDBACK_GAINS["heavy"] == default_gains(0.456)
    assert _gains(LoopOptions(cable_density=0.0456)) == FEEDBACK_GAINS["light"]
    assert _gains(LoopOptions(measure="winch")) == OFF
    assert _gains(LoopOptions(dynamics="static")) == OFF
    assert _gains(LoopOptions(position_gain=0.5))["position_gain"] == 0.5
    with pytest.raises(ValueError, match="needs measure = 'tracker'"):
        LoopOptions(measure="winch", position_gain=1.0)


@pytest.mark.slow
def test_a_mast_5_cm_off_costs_half_as_much_with_it():
    """Pulley 1 of the plant 5 cm off the model's (Table 1's cables): 27 mm mean error without
    the feedback, 13 mm with it (measured); the nominal plant tracks to 1.3 mm with it."""
    plant = {"plant_parameters": {"pulley[1].r[1]": 0.05}}
    without = loop_metrics(run_closed_loop(LoopOptions(**plant, **OFF)))
    with_it = loop_metrics(run_closed_loop(LoopOptions(**plant)))
    nominal = loop_metrics(run_closed_loop(LoopOptions()))
    assert without["mean_error_m"] > 0.02
    assert with_it["mean_error_m"] < 0.6 * without["mean_error_m"]
    assert with_it["mean_error_m"] < 0.015 and with_it["slack_fraction"] == 0.0
    assert nominal["mean_error_m"] < 0.002


@pytest.mark.slow
@pytest.mark.parametrize("rho", [0.0456, 0.456])
def test_its_sampled_loop_is_stable_at_ten_nodes(rho):
    """10 nodes in the plant and the controller's model, no observer: every mode at p1, p2, p3
    decays or takes an hour or more to double (measured: at most 1e-7 1/s; with the plant's
    transverse damping off, up to 4e-3 1/s)."""
    opts = LoopOptions(cable_density=rho, nodes=10, observer=None)
    for pose in CORNERS:
        point = operating_point(np.array(pose), opts)
        assert growth_rate(loop_matrix(point), point.step) < GROWTH_TOLERANCE, pose
