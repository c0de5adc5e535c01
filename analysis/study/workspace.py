"""Wrench-feasible workspace of the camera robot on a grid (static and with an acceleration
bound), with a figure."""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product
from pathlib import Path

import numpy as np

from cosim.robot import CameraRobot


@dataclass
class WorkspaceResponse:
    """Result of :func:`wrench_feasible_workspace`.

    Attributes
    ----------
    x, y, z : ndarray
        Grid axes (m).
    static : ndarray of bool (nx, ny, nz)
        A tension distribution within [T_min, T_max] holds the platform at rest.
    dynamic : ndarray of bool (nx, ny, nz)
        ... and also for every acceleration with ``|a_k| <= acceleration`` (the feasible wrench
        set is convex, so the 8 corners of the acceleration box decide).
    width : ndarray (nx, ny, nz)
        Width of the static feasible null-space interval (N), a robustness margin (0 outside).
    acceleration : float
        The acceleration bound (m/s^2).
    """

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    static: np.ndarray
    dynamic: np.ndarray
    width: np.ndarray
    acceleration: float
    robot: CameraRobot

    def fraction(self) -> tuple[float, float]:
        """Feasible volume fraction of the grid (static, dynamic)."""
        return float(self.static.mean()), float(self.dynamic.mean())

    def plot(self, levels: tuple[float, ...] = (3.0, 8.0, 15.0),
             path: np.ndarray | None = None):
        """Horizontal slices at heights ``levels``: static (light) and dynamic (dark) feasible
        sets, the pulleys and an optional path (n, 3)."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, len(levels), figsize=(4.2 * len(levels), 3.6), sharey=True)
        for ax, level in zip(np.atleast_1d(axes), levels, strict=True):
            k = int(np.argmin(np.abs(self.z - level)))
            img = self.static[:, :, k].astype(float) + self.dynamic[:, :, k]
            ax.imshow(img.T, origin="lower", cmap="Blues", vmin=0, vmax=2.2, aspect="equal",
                      extent=(self.x[0], self.x[-1], self.y[0], self.y[-1]))
            p = self.robot.pulleys
            ax.plot(p[:, 0], p[:, 1], "ks", ms=6)
            if path is not None:
                ax.plot(path[:, 0], path[:, 1], "r-", lw=1.2)
            ax.set_title(f"z = {self.z[k]:.1f} m")
            ax.set_xlabel("x (m)")
        np.atleast_1d(axes)[0].set_ylabel("y (m)")
        fig.suptitle(f"Wrench-feasible workspace: static (light), |a_k| <= "
                     f"{self.acceleration:g} m/s^2 (dark)")
        fig.tight_layout()
        return fig


def wrench_feasible_workspace(robot: CameraRobot | None = None, x: np.ndarray | None = None,
                              y: np.ndarray | None = None, z: np.ndarray | None = None,
                              acceleration: float = 2.0,
                              cable_weight: bool = False) -> WorkspaceResponse:
    """Evaluate where the robot can hold (and accelerate) the platform with feasible tensions.

    Parameters
    ----------
    robot : CameraRobot, optional
        Default ``CameraRobot.paper()``.
    x, y, z : array, optional
        Grid axes (default: the pulleys' box at 0.5 m in x, y and 1 m in z, below the pulleys).
    acceleration : float
        Bound on each acceleration component for the dynamic workspace (m/s^2).
    cable_weight : bool
        Include the heavy-cable correction in the statics.
    """
    robot = robot or CameraRobot.paper()
    if acceleration < 0 or not np.isfinite(acceleration):
        raise ValueError(f"acceleration bound {acceleration} must be non-negative")
    lo, hi = robot.pulleys.min(axis=0), robot.pulleys.max(axis=0)
    x = np.arange(lo[0] + 0.25, hi[0], 0.5) if x is None else np.asarray(x, dtype=float)
    y = np.arange(lo[1] + 0.25, hi[1], 0.5) if y is None else np.asarray(y, dtype=float)
    z = np.arange(0.5, lo[2], 1.0) if z is None else np.asarray(z, dtype=float)
    grid = np.stack(np.meshgrid(x, y, z, indexing="ij"), axis=-1).reshape(-1, 3)
    static = robot.distribute_tensions(grid, cable_weight=cable_weight, raise_on_infeasible=False)
    dynamic = static.feasible.copy()
    for corner in product((-acceleration, acceleration), repeat=3):
        wrench = robot.required_wrench(np.array(corner))
        d = robot.distribute_tensions(grid, wrench, cable_weight=cable_weight,
                                      raise_on_infeasible=False)
        dynamic &= d.feasible
    width = np.where(static.feasible, static.interval[:, 1] - static.interval[:, 0], 0.0)
    shape = (len(x), len(y), len(z))
    return WorkspaceResponse(x, y, z, static.feasible.reshape(shape), dynamic.reshape(shape),
                             width.reshape(shape), float(acceleration), robot)


def save_workspace_figure(response: WorkspaceResponse, out: Path,
                          path: np.ndarray | None = None) -> Path:
    """Write the slice figure of ``response`` to ``out`` (PNG) and return the path."""
    import matplotlib.pyplot as plt

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig = response.plot(path=path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
