"""The paper's loop (eq. 10 and its observer, ``controller="paper", observer="dob"``) on the
real plant FMU: the paper's directions, asserted where reached and pinned where not (see
cablecam reproduce's report; the heavy-cable controller, the default, is tested in
tests/test_heavy_cable.py).

Light cables (0.0456 kg/m, a real 3 mm rope) unless a test says otherwise; every run is the
paper's 20 s triangle (or a second triangle with other speeds), 1 ms step, 10 nodes per cable.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from analysis.study.metrics import loop_metrics
from cosim.loop.assembly import LoopOptions, run_closed_loop

pytestmark = pytest.mark.slow  # every test reads the module's 20 s runs (about 40 s)

LIGHT = 0.0456
OTHER = {"waypoints": np.array([[15.0, 8.0, 4.0], [28.0, 20.0, 12.0], [12.0, 22.0, 8.0],
                                [15.0, 8.0, 4.0]]), "durations": np.array([6.0, 6.0, 6.0])}


def paper(**options: object) -> LoopOptions:
    """The paper's controller and observer with these options."""
    return LoopOptions(controller="paper", observer="dob", **options)


CASES = {
    "none": paper(planner="none", dob=False, cable_density=LIGHT),
    "parabolic": paper(planner="parabolic", dob=False, cable_density=LIGHT),
    "cubic": paper(planner="cubic", dob=False, cable_density=LIGHT),
    "quintic": paper(planner="quintic", dob=False, cable_density=LIGHT),
    "quintic+dob": paper(planner="quintic", dob=True, cable_density=LIGHT),
    "quintic+dob psi=0.01": paper(planner="quintic", dob=True, psi=0.01, cable_density=LIGHT),
    "torque": paper(dob=False, cable_density=LIGHT, torque_disturbance=1.0),
    "torque+dob": paper(dob=True, cable_density=LIGHT, torque_disturbance=1.0),
    "other none": paper(planner="none", dob=False, cable_density=LIGHT, **OTHER),
    "other quintic": paper(planner="quintic", dob=False, cable_density=LIGHT, **OTHER),
    "other torque": paper(dob=False, cable_density=LIGHT, torque_disturbance=1.0, **OTHER),
    "other torque+dob": paper(dob=True, cable_density=LIGHT, torque_disturbance=1.0, **OTHER),
    "heavy quintic": paper(planner="quintic", dob=False, cable_density=0.456),
}


def _metrics(opts: LoopOptions) -> dict:
    return loop_metrics(run_closed_loop(opts))


@pytest.fixture(scope="module")
def m() -> dict[str, dict]:
    with ProcessPoolExecutor(max_workers=2) as pool:
        return dict(zip(CASES, pool.map(_metrics, CASES.values()), strict=True))


def test_every_run_completes(m):
    assert all(v["completed"] for v in m.values()), {k: v["error"] for k, v in m.items()}


@pytest.mark.parametrize("prefix", ["", "other "])
def test_quintic_cuts_turning_point_errors_at_least_5x(m, prefix):
    none = np.array(m[f"{prefix}none"]["turning_point_errors_m"])
    quintic = np.array(m[f"{prefix}quintic"]["turning_point_errors_m"])
    assert np.all(none >= 5 * quintic), (none, quintic)


@pytest.mark.parametrize(("prefix", "factor"), [("", 5.0), ("other ", 3.5)])
def test_observer_rejects_a_torque_disturbance(m, prefix, factor):
    """1 N m at the drives, mean error without / with the observer: measured 5.3x on the
    paper's triangle (0.142 -> 0.027 m), 3.9x on the other one (0.126 -> 0.032 m)."""
    ratio = m[f"{prefix}torque"]["mean_error_m"] / m[f"{prefix}torque+dob"]["mean_error_m"]
    assert ratio >= factor, ratio


def test_quintic_keeps_tensions_and_torques_within_limits(m):
    q = m["quintic"]
    assert 10.0 <= q["tension_min_N"] and q["tension_max_N"] <= 3000.0
    assert q["torque_max_abs_Nm"] <= 15.8
    assert q["slack_fraction"] == 0.0 and q["saturation_fraction"] == 0.0


def test_quintic_with_observer_keeps_tensions_and_torques_within_limits(m):
    q = m["quintic+dob"]
    assert 10.0 <= q["tension_min_N"] and q["tension_max_N"] <= 3000.0
    assert q["torque_max_abs_Nm"] <= 15.8
    assert q["slack_fraction"] == 0.0 and q["saturation_fraction"] == 0.0


def test_psi_outside_the_eigenvalue_range_shows_the_predicted_trouble(m):
    """cablecam dob-design's eigenvalue check of the observer loop on the linearized FMU says
    psi = 0.01 s is unstable (stable from 0.05 s since the cables' swing is damped; 0.3 s, the
    default, is the one whose full loop decays): in the run the cables chatter slack (1.8 % of
    the time; at 0.05 s, stable at rest, still 0.4 % in motion)."""
    bad, good = m["quintic+dob psi=0.01"], m["quintic+dob"]
    assert bad["slack_fraction"] > 0.01 and bad["tension_min_N"] < 10.0
    assert good["slack_fraction"] == 0.0


def test_parabolic_and_cubic_show_larger_tension_steps_than_quintic(m):
    q = m["quintic"]["max_tension_step_N"]
    assert m["parabolic"]["max_tension_step_N"] > q
    assert m["cubic"]["max_tension_step_N"] > q


def test_quintic_tracks_the_light_triangle_to_centimetres(m):
    q = m["quintic"]  # measured 12 mm mean, 49 mm max
    assert q["mean_error_m"] < 0.025 and q["max_error_m"] < 0.1


def test_printed_heavy_cables_track_far_worse(m):
    """Table 1's 0.456 kg/m: pinned behaviour, decimetres instead of centimetres (sag of
    metres, a rigid feed-forward off by up to 20 % in tension)."""
    assert m["heavy quintic"]["mean_error_m"] > 10 * m["quintic"]["mean_error_m"]
