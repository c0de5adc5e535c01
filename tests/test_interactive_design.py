"""The interactive observer design (analysis/design/interactive.py) against independent
references: the plant FMU linearized with the drive parameters changed, the drive's |Delta Q| in
closed form, and the UI built headless and moved like a user would."""

from __future__ import annotations

import ast
import inspect

import numpy as np
import pytest

from analysis.design import interactive
from analysis.design.interactive import (
    ObserverDesign,
    design_widget,
    mismatched_plant,
    path_poses,
)
from analysis.design.linearize import linearize_plant
from analysis.design.sampled_loop import GROWTH_TOLERANCE
from cosim.loop import LoopOptions

P1, P2 = np.array([10.0, 10.0, 5.0]), np.array([30.0, 25.0, 10.0])
LOOP = LoopOptions(controller="paper", observer="dob", cable_density=0.0456, nodes=3)


@pytest.fixture(scope="module")
def design():
    return ObserverDesign(LOOP)


def _closed_form_delta_q(w, psi, inertia, friction, A, C, delay):
    """|Delta Q| of the drive 1/(inertia A s + friction C) e^{-s delay} around 1/(A s + C), with
    eq. (13)'s Q written out."""
    s = 1j * w
    delta = (A * s + C) / (inertia * A * s + friction * C) * np.exp(-s * delay) - 1
    return np.abs(delta * (3 * psi * s + 1) / (psi * s + 1) ** 3)


def test_path_poses_are_the_waypoints_and_edge_midpoints():
    poses = path_poses(LOOP)
    assert list(poses) == ["p1", "p1-p2 1/2", "p2", "p2-p3 1/2", "p3", "p3-p1 1/2"]
    np.testing.assert_array_equal(poses["p2"], P2)
    np.testing.assert_allclose(poses["p1-p2 1/2"], [20.0, 17.5, 7.5])
    np.testing.assert_allclose(poses["p3-p1 1/2"], [15.0, 15.0, 5.5])
    assert len(path_poses(LOOP, per_edge=1)) == 3


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="per_edge"):
        path_poses(LOOP, per_edge=0)
    with pytest.raises(ValueError, match="no observer"):
        ObserverDesign(LoopOptions(observer=None, nodes=0))
    with pytest.raises(ValueError, match="psi must be a positive"):
        ObserverDesign(LOOP).evaluate(-0.1)
    with pytest.raises(ValueError, match="pose"):
        ObserverDesign(LOOP).point(np.array([1.0, 2.0]))


def test_the_module_imports_without_ipywidgets():
    tree = ast.parse(inspect.getsource(interactive))
    top = [n for n in tree.body if isinstance(n, ast.Import | ast.ImportFrom)]
    names = {a.name for n in top for a in n.names} | {n.module for n in top
                                                       if isinstance(n, ast.ImportFrom)}
    assert not any(str(n).startswith(("ipywidgets", "matplotlib")) for n in names), names


@pytest.mark.slow
def test_the_mismatch_is_the_fmu_with_its_drive_parameters_changed(design):
    """The plant FMU linearized with motor[i].A x1.25 and motor[i].C x0.7 is what the scaled
    rows of the nominal linearization give."""
    point = design.point(P1)
    nominal = point.plant
    robot = LOOP.context().robot
    params = point.options.plant_values()
    n_nodes = int(params.pop("N_nodes"))
    for i in range(4):
        params[f"motor[{i + 1}].A"] = 1.25 * robot.motor_A[i]
        params[f"motor[{i + 1}].C"] = 0.7 * robot.motor_C[i]
    ref = linearize_plant(params, max_nodes=n_nodes, n_nodes=n_nodes,
                          outputs=nominal.output_names)
    got = mismatched_plant(nominal, 1.25, 0.7)
    assert got.state_names == ref.state_names
    changed = np.abs(got.A - nominal.A).max()
    assert changed > 0.1 * np.abs(nominal.A[10:14]).max()  # the omega rows really moved
    np.testing.assert_allclose(got.A, ref.A, rtol=1e-6, atol=1e-7 * np.abs(ref.A).max())
    np.testing.assert_allclose(got.B, ref.B, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(got.C, nominal.C)
    with pytest.raises(ValueError, match="inertia and friction factors"):
        mismatched_plant(nominal, 0.0, 1.0)


@pytest.mark.slow
def test_the_ui_builds_headless_and_a_slider_redraws(design):
    panel = design_widget(design)
    assert set(panel.controls) == {"psi", "inertia", "friction", "pose"}
    # in a notebook the panel displays as its widgets
    assert "application/vnd.jupyter.widget-view+json" in panel._repr_mimebundle_()
    first = panel.view
    png = panel.image.value
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    # the light-cable loop's psi (0.3 s): the sampled full loop is stable at p1
    assert first.psi == pytest.approx(0.3) and first.stable, first.verdict
    assert first.verdict.startswith("stable: sampled full loop")
    assert first.growth_rate <= GROWTH_TOLERANCE

    panel.controls["psi"].value = 0.05  # the slow PD mode is no longer damped
    view = panel.view
    assert view is not first and view.psi == pytest.approx(0.05)
    assert not view.stable and view.verdict.startswith("unstable: sampled full loop")
    assert view.growth_rate > 0.05  # docs/control-defaults.md: above 0.1 1/s at psi = 0.1 s
    assert panel.image.value != png
    assert "psi = 0.05 s" in panel.figure.axes[0].get_title()
    assert "unstable" in panel.verdict.value

    panel.controls["friction"].value = 0.7  # (the notebook's test moves the inertia too)
    view = panel.view
    A, C = design.robot.motor_A[0], design.robot.motor_C[0]
    delay = 1.5 * LOOP.step  # the loop's sampling delay: 1.5 communication steps
    w = view.frequencies
    ref = _closed_form_delta_q(w, 0.05, 1.0, 0.7, A, C, delay)
    low = w * delay < 0.2  # where the 3rd-order Pade of the delay is exact to ~1e-8
    np.testing.assert_allclose(view.delta_q["drive"][low], ref[low], rtol=1e-6)
    dense = np.concatenate([[0.0], np.logspace(-6, 3, 200_001)])  # the peak is at w = 0 here
    peak = _closed_form_delta_q(dense, 0.05, 1.0, 0.7, A, C, delay).max()
    assert peak == pytest.approx(1 / 0.7 - 1)  # Delta(0) = C / (0.7 C) - 1, Q(0) = 1
    assert view.hinf_norm["drive"] == pytest.approx(peak, rel=1e-6)
    # the figure's drive curve is the view's
    drive = next(ln for ln in panel.figure.axes[0].lines if ln.get_label().startswith("drive"))
    np.testing.assert_array_equal(drive.get_ydata(), view.delta_q["drive"])

    assert len(design._points) == 1
    panel.controls["pose"].value = "p2"  # a new pose: linearized once
    np.testing.assert_array_equal(panel.view.pose, P2)
    assert len(design._points) == 2
    assert panel.view.hinf_norm["FMU motor 1"] != view.hinf_norm["FMU motor 1"]

    wide = design_widget(design, psi=5.0)  # outside the slider's usual 1 ms to 3 s: not clamped
    assert wide.controls["psi"].value == pytest.approx(5.0) and wide.view.psi == pytest.approx(5)
    with pytest.raises(ValueError, match="psi must be a positive"):
        design_widget(design, psi=0.0)
