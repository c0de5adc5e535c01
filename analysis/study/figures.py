"""Figures of closed-loop runs, analogous to the paper's Figures 5-9.

Drawn on Agg figures made directly (no pyplot: nothing global, nothing to close), with fixed
margins and legends above the axes: ``tight_layout`` and ``loc="best"`` laid every figure out
twice and searched 20,001-point lines for a free corner, most of a run's figure time.
matplotlib is imported on the first figure, not with this module.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from analysis.study.metrics import estimation_error, tracking_error
from cosim.loop.assembly import LoopRun

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["CABLES", "RUN_FIGURES", "compare_planners", "compare_tracking", "run_figures"]

CABLES = tuple(f"cable {i}" for i in range(1, 5))
"""The legend of every four-curve plot (one curve per cable, or per its winch)."""
RUN_FIGURES = {
    "cables.png": "The pulley-end tension (top) and unstretched length (bottom) of each cable "
                  "over the run: look for tension steps at the corners and for a cable "
                  "approaching its minimum tension.",
    "motion.png": "The platform's velocity (top) and acceleration (bottom) along x, y and z "
                  "against the reference (dashed): how closely the motion follows the "
                  "planner's profile, and the ripple the cables add.",
    "tracking.png": "Left: the platform's horizontal path against the reference. Right: the "
                    "true error |X(t) - X_d(t)|; the error as the controller sees it, its "
                    "position `X_est(t)` (measured at t - h, one communication step earlier) "
                    "against the reference at t - h; and the estimation error "
                    "|X_est(t) - X(t - h)|, zero with the tracker's measurement. The two errors "
                    "lie on each other when the controller knows where the platform is.",
    "observer.png": "The observer's estimated disturbance at each winch (top) and the "
                    "compensating torque it adds (bottom): what it sees beside the "
                    "feed-forward, and what it does about it.",
}
"""What :func:`run_figures` writes, by file name, and what to look at in each."""


def _series(run: LoopRun, pattern: str, n: int) -> np.ndarray:
    return np.stack([run.result[pattern.format(j)] for j in range(1, n + 1)], axis=1)


def _figure(rows: int, cols: int, size: tuple[float, float], title: bool = False,
            legend_rows: int = 1, **kwargs) -> tuple[Figure, np.ndarray]:
    """An Agg figure of ``rows`` x ``cols`` axes (an array) with fixed margins: room for tick
    labels of six characters, an axis label, ``legend_rows`` of legend above the top axes
    (and a title)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size)
    FigureCanvasAgg(fig)
    ax = fig.subplots(rows, cols, squeeze=False, **kwargs)
    # inches: a title and the legend's rows
    top = 1.0 - ((0.85 if title else 0.45) + 0.17 * (legend_rows - 1)) / size[1]
    fig.subplots_adjust(left=0.9 / size[0], right=1.0 - 0.15 / size[0], bottom=0.55 / size[1],
                        top=top, wspace=2.0 / size[0], hspace=0.12)
    return fig, ax


def _legend(ax: Axes, *args, **kwargs) -> None:
    """A legend in one row above ``ax``: it never hides a line and needs no search."""
    labels = args[0] if args else ax.get_legend_handles_labels()[1]
    kwargs.setdefault("ncol", max(1, len(labels)))
    ax.legend(*args, loc="lower left", bbox_to_anchor=(0.0, 1.0), frameon=False,
              borderaxespad=0.1, **kwargs)


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=100)
    return path


def run_figures(run: LoopRun, out: Path) -> list[Path]:
    """Tensions and lengths, velocity and acceleration, tracking, observer signals of one run
    (the files of :data:`RUN_FIGURES` that apply), into ``out``; returns their paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t = run.result["time"]
    paths = []
    fig, ax = _figure(2, 1, (8, 6), title=True, sharex=True)
    ax = ax[:, 0]
    ax[0].plot(t, _series(run, "plant.cable[{}].T_pulley", 4))
    ax[0].set_ylabel("pulley-end tension (N)")
    _legend(ax[0], CABLES, fontsize=8)
    ax[1].plot(t, _series(run, "plant.cable[{}].L0", 4))
    ax[1].set_ylabel("unstretched length (m)")
    ax[1].set_xlabel("t (s)")
    fig.suptitle(f"cables, {run.options.planner} planning")
    paths.append(_save(fig, out / "cables.png"))
    fig, ax = _figure(2, 1, (8, 6), title=True, sharex=True)
    ax = ax[:, 0]
    ax[0].plot(t, _series(run, "plant.platform.v[{}]", 3))
    ax[0].plot(t, _series(run, "traj.V_d[{}]", 3), "k--", lw=0.7)
    ax[0].set_ylabel("velocity (m/s)")
    _legend(ax[0], ["x", "y", "z", "reference"], fontsize=8)
    ax[1].plot(t, _series(run, "plant.platform.a[{}]", 3))
    ax[1].plot(t, _series(run, "traj.A_d[{}]", 3), "k--", lw=0.7)
    ax[1].set_ylabel("acceleration (m/s^2)")
    ax[1].set_xlabel("t (s)")
    fig.suptitle("platform motion (dashed: reference)")
    paths.append(_save(fig, out / "motion.png"))
    fig, ax = _figure(1, 2, (11, 4.5), legend_rows=3)
    ax = ax[0]
    X, Xd = _series(run, "plant.platform.r[{}]", 3), _series(run, "traj.X_d[{}]", 3)
    ax[0].plot(Xd[:, 0], Xd[:, 1], "k--", label="reference")
    ax[0].plot(X[:, 0], X[:, 1], label="platform")
    ax[0].set_xlabel("x (m)")
    ax[0].set_ylabel("y (m)")
    ax[0].axis("equal")
    _legend(ax[0])
    ax[1].plot(t, tracking_error(run.result), label="true |X(t) - X_d(t)|")
    if "ctrl.X_est[1]" in run.result.dtype.names:  # h: one communication step
        ax[1].plot(t, tracking_error(run.result, believed=True), "--",
                   label="controller's view |X_est(t) - X_d(t - h)|")
        ax[1].plot(t, estimation_error(run.result), ":",
                   label="estimation error |X_est(t) - X(t - h)|")
    ax[1].set_xlabel("t (s)")
    ax[1].set_ylabel("error (m)")
    _legend(ax[1], ncol=1, fontsize=8)
    paths.append(_save(fig, out / "tracking.png"))
    if "obs.d_hat[1]" not in run.result.dtype.names:  # a loop without the paper's observer
        return paths
    fig, ax = _figure(2, 1, (8, 6), title=True, sharex=True)
    ax = ax[:, 0]
    ax[0].plot(t, _series(run, "obs.d_hat[{}]", 4))
    ax[0].set_ylabel("estimated disturbance (N m)")
    _legend(ax[0], CABLES, fontsize=8)
    ax[1].plot(t, _series(run, "obs.tau2[{}]", 4))
    ax[1].set_ylabel("compensation tau_2 (N m)")
    ax[1].set_xlabel("t (s)")
    fig.suptitle(f"observer (psi = {run.options.param('obs.psi'):g} s, "
                 f"{'on' if run.options.param('obs.enabled') else 'off'})")
    paths.append(_save(fig, out / "observer.png"))
    return paths


def compare_planners(runs: Sequence[LoopRun], path: Path) -> Path:
    """Paper Fig. 5: tension and length of every cable per planner."""
    fig, ax = _figure(2, len(runs), (3.4 * len(runs), 5.5), title=True, sharex=True)
    for col, run in enumerate(runs):
        t = run.result["time"]
        ax[0, col].plot(t, _series(run, "plant.cable[{}].T_pulley", 4))
        ax[0, col].set_title(run.options.planner)
        ax[1, col].plot(t, _series(run, "plant.cable[{}].L0", 4))
        ax[1, col].set_xlabel("t (s)")
    ax[0, 0].set_ylabel("tension (N)")
    ax[1, 0].set_ylabel("length (m)")
    # one legend for every panel (the same colours), above the planners' titles
    fig.legend(ax[0, 0].get_lines()[:4], CABLES, loc="upper left", bbox_to_anchor=(0.0, 1.0),
               ncol=4, frameon=False, fontsize=8)
    return _save(fig, path)


def compare_tracking(runs: Sequence[LoopRun], labels: Sequence[str], path: Path) -> Path:
    """Paper Figs. 7/8: horizontal paths and tracking errors of several runs."""
    fig, ax = _figure(1, 2, (11, 4.5))
    ax = ax[0]
    for run, label in zip(runs, labels, strict=True):
        X = _series(run, "plant.platform.r[{}]", 3)
        ax[0].plot(X[:, 0], X[:, 1], label=label)
        ax[1].plot(run.result["time"], tracking_error(run.result), label=label)
    Xd = _series(runs[0], "traj.X_d[{}]", 3)
    ax[0].plot(Xd[:, 0], Xd[:, 1], "k--", lw=0.8, label="reference")
    ax[0].axis("equal")
    ax[0].set_xlabel("x (m)")
    ax[0].set_ylabel("y (m)")
    ax[1].set_xlabel("t (s)")
    ax[1].set_ylabel("|X - X_d| (m)")
    _legend(ax[0], fontsize=8)
    _legend(ax[1], fontsize=8)
    return _save(fig, path)
