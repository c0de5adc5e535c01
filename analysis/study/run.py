"""One closed-loop run on disk, as the command line does it: a pre-run check of the path
against the wrench-feasible workspace, then time series, metrics and figures."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from analysis.study.background import Background
from analysis.study.figures import run_figures
from analysis.study.metrics import loop_metrics
from cosim.engine.master import write_csv
from cosim.loop.assembly import Loop, LoopRun, build_closed_loop, run_loop
from cosim.loop.options import LoopOptions
from cosim.robot.trajectory import plan

__all__ = ["check_path", "prepare", "run_and_write"]


def check_path(opts: LoopOptions, samples_per_second: int = 50) -> None:
    """Raise ValueError naming the first point of the planned path where no feasible tension
    distribution exists for the rigid nominal robot (before spending time on the run)."""
    robot = opts.context().robot
    traj = plan(np.asarray(opts.waypoints), opts.durations, opts.planner)
    ends = np.cumsum(opts.durations)
    # at least 20 samples per edge: a short fast edge peaks between its ends
    t = np.unique(np.concatenate([
        np.linspace(a, b, max(20, int((b - a) * samples_per_second)))
        for a, b in zip(np.r_[0.0, ends[:-1]], ends, strict=True)]))
    s = traj.sample(t)
    d = robot.distribute_tensions(s.position, robot.required_wrench(s.acceleration),
                                  raise_on_infeasible=False)
    if not d.feasible.all():
        n = int(np.argmin(d.feasible))
        raise ValueError(f"the path leaves the wrench-feasible workspace at t = {t[n]:.2f} s, "
                         f"X = {np.round(s.position[n], 3).tolist()} m (acceleration "
                         f"{np.round(s.acceleration[n], 2).tolist()} m/s^2): no tensions in "
                         f"[{robot.T_min:g}, {robot.T_max:g}] N hold it; slow down that edge or "
                         "move the point")


def prepare(opts: LoopOptions) -> Loop:
    """Everything that can be refused before a run, refused: the path checked, the loop built
    (the plant's equilibrium solved, the elements made and wired), the compiled kernels the
    elements load when they start built (so a first run's ``wall_time_s`` is its loop's, not a
    compiler's)."""
    from fmus import dynamics_library, kernels_library, statics_library

    check_path(opts)
    for build in (statics_library, dynamics_library, kernels_library):
        build()
    return build_closed_loop(opts)


def run_and_write(opts: LoopOptions | Loop, out: Path, record: str | Sequence[str] = "default",
                  real_time_factor: float | None = None,
                  progress: bool = False) -> tuple[LoopRun, dict]:
    """Run the loop and write ``timeseries.csv``, ``metrics.json`` and the figures into
    ``out``; a failed run still writes what it recorded and a metrics file saying why.

    ``record``: what the CSV holds (:func:`cosim.loop.assembly.record_names`);
    ``real_time_factor``: pace the run to the wall clock (metrics.json then counts the
    ``overruns``); ``progress``: a progress bar on stderr.
    """
    loop = opts if isinstance(opts, Loop) else prepare(opts)
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError:
        loop.close()
        raise
    run = run_loop(loop, record=record, real_time_factor=real_time_factor, progress=progress)
    # the CSV (what was recorded, also of a failed run) is written while the figures are drawn
    csv = (Background(write_csv, out / "timeseries.csv", run.result, what="timeseries.csv")
           if len(run.result) else None)
    try:
        metrics = loop_metrics(run)
        metrics["real_time_factor"], metrics["overruns"] = run.real_time_factor, run.overruns
        metrics["options"] = run.options.as_dict()
        (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
        if len(run.result) > 1:
            run_figures(run, out)
    finally:
        if csv is not None:
            csv.wait()
    return run, metrics
