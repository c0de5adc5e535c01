"""Wrench-feasible workspace: grid verdicts against an independent LP feasibility check."""

from __future__ import annotations

from itertools import product

import numpy as np
import pytest
from scipy.optimize import linprog

from analysis.study.workspace import save_workspace_figure, wrench_feasible_workspace
from cosim.robot import CameraRobot

ROBOT = CameraRobot.paper()


def _lp_feasible(X: np.ndarray, wrench: np.ndarray) -> bool:
    W = ROBOT.structure_matrix(X)
    return linprog(np.zeros(4), A_eq=W, b_eq=wrench,
                   bounds=[(ROBOT.T_min, ROBOT.T_max)] * 4).status == 0


@pytest.mark.slow
def test_grid_verdicts_agree_with_linear_programs(tmp_path):
    ws = wrench_feasible_workspace(ROBOT, x=np.linspace(1, 39, 9), y=np.linspace(1, 29, 7),
                                   z=np.array([1.0, 8.0, 16.0, 23.0]), acceleration=3.0)
    assert np.all(ws.dynamic <= ws.static)
    for i, j, k in product(range(9), range(7), range(4)):
        X = np.array([ws.x[i], ws.y[j], ws.z[k]])
        static = _lp_feasible(X, ROBOT.required_wrench())
        assert ws.static[i, j, k] == static, X
        dynamic = static and all(_lp_feasible(X, ROBOT.required_wrench(np.array(c)))
                                 for c in product((-3.0, 3.0), repeat=3))
        assert ws.dynamic[i, j, k] == dynamic, X
    static, dynamic = ws.fraction()
    assert 0 < dynamic < static < 1
    png = save_workspace_figure(ws, tmp_path / "ws.png")
    assert png.stat().st_size > 10_000


@pytest.mark.slow
def test_default_grid_covers_the_paper_triangle():
    ws = wrench_feasible_workspace(acceleration=2.0)
    for p in ([10, 10, 5], [30, 25, 10], [20, 20, 6]):
        i, j, k = (int(np.argmin(np.abs(ax - c))) for ax, c in zip((ws.x, ws.y, ws.z), p,
                                                                    strict=True))
        assert ws.static[i, j, k] and ws.dynamic[i, j, k]
