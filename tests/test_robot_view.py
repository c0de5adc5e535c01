"""The 3D robot view (analysis.study.robot_view) against the plant FMU's own outputs and geometry.

- the drawn cables start at the pulleys of the robot model and end at the platform position
  the FMU reports (a point-mass platform: all four cables end there);
- a heavy cable hangs in the vertical plane through its chord, its drawn length is the
  unstretched length stretched by at most T_max / EA, node 1 is next to the pulley, and the
  sag measured on the drawing is the FMU's ``cable[i].sag``;
- a recorded run gives the same shapes at t = 0 as the static equilibrium, and its GIF has
  one frame per requested instant.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

from analysis.study import robot_view
from analysis.study.robot_view import (
    RobotPose,
    animate_run,
    draw_robot,
    node_variables,
    pose_at_rest,
    poses_from_result,
    record_run,
    robot_figure,
)
from cosim import Plant
from cosim.loop import LoopOptions, LoopRun
from cosim.loop.plant import per_cable
from cosim.robot import CameraRobot

ROBOT = CameraRobot.paper()
N_NODES = 6


@cache
def _rest(rho: float) -> tuple[RobotPose, dict[str, np.ndarray]]:
    params = {"cable.rho": rho, "N_nodes": N_NODES}
    pose = pose_at_rest(params)
    with Plant(params) as plant:
        plant.initialize()
        outputs = {q: np.array(plant.get(per_cable(f"cable[{{i}}].{q}")))
                   for q in ("sag", "L0", "T_pulley")}
    return pose, outputs


@pytest.mark.parametrize("rho", [0.456, 0.0456])
def test_drawn_cables_end_at_the_pulleys_and_the_platform(rho):
    pose, _ = _rest(rho)
    np.testing.assert_allclose(pose.platform, ROBOT.start, atol=1e-9)  # p1, the FMU's start
    fig = Figure()
    ax = fig.add_subplot(projection="3d")
    artists = draw_robot(ax, pose)
    assert len(artists["cables"]) == 4
    for i, line in enumerate(artists["cables"]):
        xyz = np.array(line.get_data_3d()).T
        assert xyz.shape == (N_NODES + 2, 3)
        np.testing.assert_allclose(xyz[0], ROBOT.pulleys[i], atol=1e-12)
        np.testing.assert_allclose(xyz[-1], pose.platform, atol=1e-12)
        np.testing.assert_allclose(xyz[1:-1], pose.nodes[i], atol=1e-12)
    for i, mast in enumerate(artists["masts"]):  # vertical, from the ground to the pulley
        xyz = np.array(mast.get_data_3d()).T
        np.testing.assert_allclose(xyz, [[*ROBOT.pulleys[i, :2], 0.0], ROBOT.pulleys[i]])


@pytest.mark.parametrize("rho", [0.456, 0.0456])
def test_drawn_shape_is_a_hanging_cable(rho):
    pose, out = _rest(rho)
    EA = ROBOT.EA
    for i, c in enumerate(pose.cables):
        # in the vertical plane of the chord: horizontal offsets parallel to the chord's
        a, x = c[0, :2], c[-1, :2]
        d = c[:, :2] - a
        cross = d[:, 0] * (x - a)[1] - d[:, 1] * (x - a)[0]
        assert np.abs(cross).max() < 1e-6 * float(np.linalg.norm(x - a)) ** 2
        # node 1 next to the pulley, and the horizontal progress is monotone
        t = d @ (x - a) / float((x - a) @ (x - a))
        assert np.all(np.diff(t) > 0)
        # the polyline is the stretched cable: L0 <= length <= L0 (1 + T_pulley / EA)
        length = np.linalg.norm(np.diff(c, axis=0), axis=1).sum()
        assert out["L0"][i] <= length <= out["L0"][i] * (1 + out["T_pulley"][i] / EA)
    np.testing.assert_allclose(pose.sag(), out["sag"], rtol=1e-9, atol=1e-12)


def test_heavy_cables_sag_more():
    heavy, light = _rest(0.456)[0].sag(), _rest(0.0456)[0].sag()
    assert np.all(heavy > 2 * light)
    assert heavy.max() > 4.0  # metres at p1 with Table 1's cables (docs/modelling.md)


def test_poses_from_a_synthetic_result_keep_the_index_order():
    n, rows = 2, 3
    names = ["time", *(f"plant.platform.r[{k}]" for k in (1, 2, 3)), *node_variables(n)]
    result = np.zeros(rows, dtype=[(name, float) for name in names])
    result["time"] = [0.0, 0.5, 1.0]
    for name in names[1:]:
        result[name] = np.arange(rows) + 0.01 * (names.index(name))
    poses = poses_from_result(result, indices=[2])
    assert len(poses) == 1 and poses[0].time == 1.0
    p = poses[0]
    col = names.index("plant.cable[3].node[2].r[2]")
    assert p.nodes[2, 1, 1] == pytest.approx(2 + 0.01 * col)
    assert p.platform[2] == pytest.approx(2 + 0.01 * names.index("plant.platform.r[3]"))
    with pytest.raises(KeyError, match=r"cable\[1\]\.node\[3\].*2 nodes per cable recorded"):
        poses_from_result(result, n_nodes=3)


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="pulleys must have shape"):
        RobotPose(np.zeros((3, 3)), np.zeros(3), np.zeros((4, 1, 3)))
    with pytest.raises(ValueError, match="n_nodes must be an integer"):
        node_variables(-1)
    with pytest.raises(ValueError, match="one per pose"):
        robot_figure([_rest(0.0456)[0]], titles=["a", "b"])


def test_recorded_run_and_its_animation(tmp_path):
    opts = LoopOptions(nodes=2, cable_density=0.0456, step=2e-3,
                       waypoints=np.array([ROBOT.start, ROBOT.start + np.array([1.0, 0.5, 0.0])]),
                       durations=np.array([0.4]))
    run = record_run(opts)
    assert run.error is None
    first = poses_from_result(run.result, indices=[0])[0]
    rest = pose_at_rest({"cable.rho": 0.0456, "N_nodes": 2, "cable.c": opts.cable_damping})
    np.testing.assert_allclose(first.nodes, rest.nodes, atol=1e-9)
    last = poses_from_result(run.result, indices=[-1])[0]
    assert np.linalg.norm(last.platform - first.platform) > 0.1  # it moved
    gif = animate_run(run, tmp_path / "sub" / "robot.gif", frames=5, fps=5, dpi=40)
    with Image.open(gif) as im:
        assert im.n_frames == 5
    with pytest.raises(ValueError, match=r"must end in \.gif"):
        animate_run(run, tmp_path / "robot.mp4")
    with pytest.raises(ValueError, match="frames must be an integer >= 2"):
        animate_run(run, tmp_path / "robot.gif", frames=1)


def test_animation_draws_the_plant_s_pulleys(tmp_path, monkeypatch):
    """A run whose plant parameters move the pulleys (``pulley[*].r[3]`` sets all four) is
    drawn with the plant's pulleys, not Table 1's."""
    opts = LoopOptions(cable_density=0.0456, plant_parameters={"pulley[*].r[3]": 26.0})
    names = ["time", *(f"plant.platform.r[{k}]" for k in (1, 2, 3)), *node_variables(1)]
    result = np.zeros(2, dtype=[(name, float) for name in names])
    result["time"] = [0.0, 0.1]
    for k in (1, 2, 3):
        result[f"plant.platform.r[{k}]"] = ROBOT.start[k - 1]
    seen = []
    real = robot_view.poses_from_result

    def spy(result, robot=None, **kwargs):
        seen.append(robot)
        return real(result, robot, **kwargs)

    monkeypatch.setattr(robot_view, "poses_from_result", spy)
    animate_run(LoopRun(opts, result, 0.0), tmp_path / "robot.gif", frames=2, dpi=20)
    np.testing.assert_allclose(seen[0].pulleys[:, 2], 26.0)
    np.testing.assert_allclose(seen[0].pulleys[:, :2], ROBOT.pulleys[:, :2])
