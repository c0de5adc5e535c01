"""The tracker's error through the winch servos (cosim.control.tracker_feedback), an option of
the heavy-cable controller: its law by hand, what it buys against a mast surveyed 5 cm off,
and its sampled-loop eigenvalues where it is stable (3 nodes in the plant and the model)."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.design.sampled_loop import GROWTH_TOLERANCE, growth_rate, loop_matrix, operating_point
from analysis.study.metrics import loop_metrics
from cosim.control.tracker_feedback import TrackerFeedback
from cosim.loop import LoopOptions, run_closed_loop

GAINS = {"position_gain": 1.5, "position_integral": 0.02, "velocity_gain": 0.015}
"""The gains of docs/control-defaults.md (the sampled loop at 3 nodes: growth rates at most
8.7e-5 1/s at both densities)."""
CORNERS = ([10.0, 10.0, 5.0], [30.0, 25.0, 10.0], [20.0, 20.0, 6.0])


def test_the_law_by_hand():
    """dx = Kp e + Ki int(e) + Kv e_v, dL = J dx, dL/dt = J (Kp e_v + Ki e): a constant error
    integrates linearly (rectangle rule), the velocity error acts at once."""
    fb = TrackerFeedback(gain=2.0, integral=0.5, velocity=0.1)
    J = np.arange(12.0).reshape(4, 3) / 10
    e, ev = np.array([0.01, -0.02, 0.03]), np.array([0.1, 0.0, -0.1])
    for _ in range(10):
        dL, dL_dot = fb.step(e, ev, J, 1e-3)
    np.testing.assert_allclose(fb.integral, 0.5 * 10 * 1e-3 * e, rtol=1e-12)
    np.testing.assert_allclose(dL, J @ (2.0 * e + 0.5 * 10 * 1e-3 * e + 0.1 * ev), rtol=1e-12)
    np.testing.assert_allclose(dL_dot, J @ (2.0 * ev + 0.5 * e), rtol=1e-12)
    assert not TrackerFeedback().active and fb.active


def test_it_needs_the_tracker_and_the_dynamic_feed_forward():
    with pytest.raises(ValueError, match="needs measure = 'tracker'"):
        LoopOptions(measure="winch", position_gain=1.0)


def test_a_mast_5_cm_off_costs_half_as_much_with_it():
    """Pulley 1 of the plant 5 cm off the model's (Table 1's cables): 27 mm mean error without
    the feedback, 11 mm with it (measured); the nominal plant tracks to 1.1 mm with it."""
    plant = {"plant_parameters": {"pulley[1].r[1]": 0.05}}
    without = loop_metrics(run_closed_loop(LoopOptions(**plant)))
    with_it = loop_metrics(run_closed_loop(LoopOptions(**plant, **GAINS)))
    nominal = loop_metrics(run_closed_loop(LoopOptions(**GAINS)))
    assert without["mean_error_m"] > 0.02
    assert with_it["mean_error_m"] < 0.6 * without["mean_error_m"]
    assert with_it["mean_error_m"] < 0.015 and with_it["slack_fraction"] == 0.0
    assert nominal["mean_error_m"] < 0.002


@pytest.mark.parametrize("rho", [0.0456, 0.456])
def test_its_sampled_loop_is_stable_at_three_nodes(rho):
    """3 nodes in the plant and the controller's model, no observer: every mode at p1, p2, p3
    decays or takes an hour or more to double (at 10 nodes it does not: see the docs)."""
    opts = LoopOptions(cable_density=rho, nodes=3, observer=None, params={"ctrl.nodes": 3})
    for pose in CORNERS:
        point = operating_point(np.array(pose), opts)
        assert growth_rate(loop_matrix(point, **GAINS), point.step) < GROWTH_TOLERANCE, pose
