"""One closed-loop run as the command line does it: options from strings, a pre-run check of
the path against the wrench-feasible workspace, time series, metrics and figures on disk."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from analysis.study.figures import run_figures
from analysis.study.metrics import loop_metrics
from cosim.loop.assembly import LoopOptions, LoopRun, run_closed_loop
from cosim.robot import CameraRobot
from cosim.robot.trajectory import plan

__all__ = ["check_path", "options_from_args", "parse_durations", "parse_waypoints", "run_and_write"]


def parse_waypoints(text: str) -> np.ndarray:
    """``"x,y,z;x,y,z;..."`` -> array (n, 3); ValueError saying what is wrong."""
    points = []
    for n, part in enumerate(text.split(";")):
        try:
            xyz = [float(v) for v in part.split(",")]
        except ValueError:
            xyz = []
        if len(xyz) != 3 or not np.all(np.isfinite(xyz)):
            raise ValueError(f"waypoint {n + 1} {part.strip()!r} is not x,y,z in metres; write "
                             "e.g. \"10,10,5;30,25,10;20,20,6;10,10,5\"")
        points.append(xyz)
    if len(points) < 2:
        raise ValueError("--waypoints needs at least two points (start and end)")
    return np.array(points)


def parse_durations(text: str, edges: int) -> np.ndarray:
    """``"10,5,5"`` -> array; one positive duration per edge."""
    try:
        values = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise ValueError(f"--durations {text!r} must be numbers separated by commas, e.g. "
                         "\"10,5,5\"") from None
    if len(values) != edges:
        raise ValueError(f"--durations gives {len(values)} values for {edges} edges (one per "
                         "edge: one fewer than the waypoints)")
    if not np.all(np.isfinite(values) & (values > 0)):
        raise ValueError(f"--durations {text!r}: every duration must be positive")
    return values


def options_from_args(args: object, **fields: object) -> LoopOptions:
    """LoopOptions from command-line arguments: planner, dob, psi, nodes, step,
    cable_density, and the ``--waypoints``/``--durations`` strings; ``fields`` adds more."""
    opts = LoopOptions(planner=args.planner, dob=args.dob, psi=args.psi, nodes=args.nodes,
                       step=args.step, cable_density=args.cable_density, **fields)
    if args.waypoints:
        opts.waypoints = parse_waypoints(args.waypoints)
        if not args.durations:
            raise ValueError("--waypoints needs --durations (one per edge)")
    if args.durations:
        opts.durations = parse_durations(args.durations, len(opts.waypoints) - 1)
    return opts


def check_path(opts: LoopOptions, samples_per_second: int = 50) -> None:
    """Raise ValueError naming the first point of the planned path where no feasible tension
    distribution exists for the rigid nominal robot (before spending time on the run)."""
    robot = CameraRobot.paper().replace(cable_rho=opts.cable_density)
    traj = plan(opts.waypoints, opts.durations, opts.planner)
    # at least 20 samples per edge: a short fast edge peaks between its ends
    t = np.unique(np.concatenate([
        np.linspace(a, b, max(20, int((b - a) * samples_per_second)))
        for a, b in zip(np.r_[0.0, np.cumsum(opts.durations)[:-1]], np.cumsum(opts.durations),
                        strict=True)]))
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


def run_and_write(opts: LoopOptions, out: Path) -> tuple[LoopRun, dict]:
    """Run the loop and write ``timeseries.csv``, ``metrics.json`` and the figures into
    ``out``; a failed run still writes what it recorded and a metrics file saying why."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    check_path(opts)
    run = run_closed_loop(opts, csv_path=str(out / "timeseries.csv"))
    metrics = loop_metrics(run)
    metrics["options"] = opts.as_dict()
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    if len(run.result) > 1:
        run_figures(run, out)
    return run, metrics
