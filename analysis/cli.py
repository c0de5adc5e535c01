"""The ``cablecam`` command line: each command a thin layer over one function."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from analysis.study.statics import equilibrium_report, format_report
from cosim.engine.fmu_slave import FmuError
from fmus import BuildError, plant_fmu, plant_source_fmu


def _vector(text: str) -> tuple[float, float, float]:
    try:
        parts = [float(p) for p in text.split(",")]
    except ValueError:
        parts = []
    if len(parts) != 3 or not all(np.isfinite(parts)):
        raise argparse.ArgumentTypeError(f"{text!r} is not a position x,y,z in metres "
                                         "(three numbers separated by commas, e.g. 10,10,5)")
    return parts[0], parts[1], parts[2]


def _cmd_fmu(args: argparse.Namespace) -> int:
    if args.action == "build":
        path = plant_source_fmu(rebuild=True) if args.source else plant_fmu(rebuild=True)
    elif args.action == "path":
        path = plant_source_fmu() if args.source else plant_fmu()
    print(path)
    return 0


def _cmd_workspace(args: argparse.Namespace) -> int:
    from analysis.study.workspace import save_workspace_figure, wrench_feasible_workspace
    from cosim.robot import CameraRobot

    robot = CameraRobot.paper()
    if args.rho is not None:
        robot = robot.replace(cable_rho=args.rho)
    ws = wrench_feasible_workspace(robot, acceleration=args.acceleration,
                                   cable_weight=args.cable_weight)
    out = _writable_dir(args.out)
    png = save_workspace_figure(ws, out / "workspace.png")
    static, dynamic = ws.fraction()
    (out / "workspace.json").write_text(json.dumps({
        "acceleration_bound_m_s2": ws.acceleration, "cable_weight": args.cable_weight,
        "static_fraction": static, "dynamic_fraction": dynamic,
        "grid_m": {"x": [ws.x[0], ws.x[-1], len(ws.x)], "y": [ws.y[0], ws.y[-1], len(ws.y)],
                   "z": [ws.z[0], ws.z[-1], len(ws.z)]}}, indent=2))
    print(f"feasible fraction of the grid: static {static:.3f}, with |a_k| <= "
          f"{ws.acceleration:g} m/s^2 {dynamic:.3f}; figure {png}")
    return 0


def _cmd_durations(args: argparse.Namespace) -> int:
    from cosim.robot import CameraRobot
    from cosim.robot.time_scaling import shortest_durations
    from cosim.robot.trajectory import PLANNERS, paper_triangle

    robot = CameraRobot.paper()
    if args.rho is not None:
        robot = robot.replace(cable_rho=args.rho)
    waypoints, durations = paper_triangle()
    print(f"shortest feasible edge durations of the paper triangle (paper: "
          f"{', '.join(f'{d:g}' for d in durations)} s), cable weight "
          f"{'on' if args.cable_weight else 'off'}, rho = {robot.cable_rho:g} kg/m")
    for method in PLANNERS:
        edges = shortest_durations(robot, waypoints, method, cable_weight=args.cable_weight)
        cells = [f"{e.duration:6.3f} s ({e.limit} of cable {e.cable} vs {e.against})"
                 if np.isfinite(e.duration) else e.limit for e in edges]
        print(f"{method:>10}: " + " | ".join(cells))
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from analysis.study.run import options_from_args, run_and_write

    opts = options_from_args(args, measure=args.measure, gust=args.gust, noise=args.noise)
    out = _writable_dir(args.out)
    run, m = run_and_write(opts, out)
    tp = ", ".join("n/a" if x is None else f"{x:.4f}" for x in m["turning_point_errors_m"])
    print(f"{args.planner}, observer {'on' if args.dob else 'off'}, rho {args.cable_density:g} "
          f"kg/m: mean error {m['mean_error_m']:.4f} m, max {m['max_error_m']:.4f} m, turning "
          f"points {tp} m; wall {m['wall_time_s']:.1f} s for {m['sim_time_s']:.1f} s; "
          f"written to {out}")
    if run.error:
        print(f"cablecam run: the run failed part-way: {run.error}", file=sys.stderr)
        return 1
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from analysis.study.reproduce import reproduce
    from cosim.robot.trajectory import PLANNERS

    try:
        densities = tuple(float(v) for v in args.densities.split(","))
    except ValueError:
        raise ValueError(f"--densities {args.densities!r} must be cable densities in kg/m "
                         "separated by commas, e.g. 0.0456,0.456") from None
    if not all(np.isfinite(d) and d >= 0 for d in densities):
        raise ValueError(f"--densities {args.densities!r}: every density must be >= 0 kg/m")
    planners = tuple(p.strip() for p in args.planners.split(","))
    unknown = [p for p in planners if p not in PLANNERS]
    if unknown:
        raise ValueError(f"--planners: unknown planner(s) {unknown}; choose from "
                         f"{', '.join(PLANNERS)}")
    out = _writable_dir(args.out)
    reproduce(out, densities=densities, planners=planners)
    print(f"report written to {out / 'report.md'}")
    return 0


def _cmd_dob_design(args: argparse.Namespace) -> int:
    from analysis.design.dob_design import dob_design

    out = _writable_dir(args.out)
    psis = None
    if args.psi:
        psis = [float(p) for p in args.psi]
        if not all(p > 0 for p in psis):
            raise ValueError(f"--psi values {args.psi} must be positive (seconds)")
    poses = None
    if args.poses:
        from analysis.study.run import parse_waypoints

        try:
            poses = parse_waypoints(args.poses + ";" + args.poses) if ";" not in args.poses \
                else parse_waypoints(args.poses)
        except ValueError as exc:
            raise ValueError(f"--poses: {exc}".replace("waypoint", "pose")) from None
        poses = np.unique(poses, axis=0)
    report = dob_design(out, psis=psis, pose=None if args.pose is None else np.array(args.pose),
                        rho=args.cable_density, with_fmu=not args.no_fmu, poses=poses)
    print(f"psi range {report['psi_range_s']} s, recommended {report['recommended_psi_s']} s: "
          f"{report['recommended_psi_reason']}. Small-gain test (eq. 12): "
          f"{report['psi_range_small_gain_s']} s with the FMU models, "
          f"{report['psi_range_parametric_s']} s for the parametric drive models alone; "
          f"continuous observer loop stable for psi in {report['psi_range_eigen_s']} s; "
          f"written to {out}")
    return 0


def _writable_dir(path: str) -> Path:
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".cablecam-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise ValueError(f"output directory {out} cannot be written: {exc.strerror}") from exc
    return out


def _cmd_statics(args: argparse.Namespace) -> int:
    report = equilibrium_report(pose=args.pose, rho=args.rho, n_nodes=args.nodes,
                                tension_split=args.split, hover_s=args.hover)
    print(format_report(report))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``cablecam``."""
    parser = argparse.ArgumentParser(
        prog="cablecam",
        description="Simulate and design the motion control of cable-driven camera robots.")
    sub = parser.add_subparsers(dest="command", required=True)

    fmu = sub.add_parser("fmu", help="build the CablePlatform plant FMU or print its path")
    fmu.add_argument("action", choices=["build", "path"])
    fmu.add_argument("--source", action="store_true", help="the source-only FMU")
    fmu.set_defaults(func=_cmd_fmu)

    st = sub.add_parser("statics", help="static equilibrium of the plant FMU at a pose "
                        "(heavy sagging cables), optionally hovering there")
    st.add_argument("--pose", type=_vector, default=None,
                    help="platform position x,y,z in m (default: the paper's p1)")
    st.add_argument("--rho", type=float, default=None,
                    help="cable linear density in kg/m (default Table 1's 0.456)")
    st.add_argument("--nodes", type=int, default=None, help="lumped nodes per cable (0..50)")
    st.add_argument("--split", type=float, default=None,
                    help="tension split in [0, 1] (0.5 = most robust)")
    st.add_argument("--hover", type=float, default=0.0, metavar="SECONDS",
                    help="also hold the platform there for this long and report the drift")
    st.set_defaults(func=_cmd_statics)

    ws = sub.add_parser("workspace", help="wrench-feasible workspace on a grid, with a figure")
    ws.add_argument("--acceleration", type=float, default=2.0,
                    help="bound on each acceleration component, m/s^2 (default 2)")
    ws.add_argument("--rho", type=float, default=None, help="cable density kg/m")
    ws.add_argument("--cable-weight", action="store_true",
                    help="include the heavy-cable correction in the statics")
    ws.add_argument("--out", default="out/workspace", help="output directory")
    ws.set_defaults(func=_cmd_workspace)

    du = sub.add_parser("durations", help="shortest feasible edge durations of the paper "
                        "triangle per planner (tension and torque limits)")
    du.add_argument("--rho", type=float, default=None, help="cable density kg/m")
    du.add_argument("--no-cable-weight", dest="cable_weight", action="store_false",
                    help="leave out the heavy-cable correction")
    du.set_defaults(func=_cmd_durations)

    from cosim.robot.trajectory import PLANNERS

    rn = sub.add_parser("run", help="run one closed loop (the paper's triangle by default)")
    rn.add_argument("--planner", choices=PLANNERS, default="quintic")
    rn.add_argument("--dob", action=argparse.BooleanOptionalAction, default=True,
                    help="disturbance observer on (default) or off")
    rn.add_argument("--psi", type=float, default=None,
                    help="observer time constant (s); default 0.3 s for light cables and 1.0 s "
                    "for Table 1's (the eigenvalue check of cablecam dob-design)")
    rn.add_argument("--nodes", type=int, default=10, help="lumped nodes per cable")
    rn.add_argument("--step", type=float, default=1e-3, help="communication step (s)")
    rn.add_argument("--waypoints", help='"x,y,z;x,y,z;..." from start to end')
    rn.add_argument("--durations", help='"10,5,5": one duration per edge')
    rn.add_argument("--cable-density", type=float, default=0.456, metavar="KG_PER_M")
    rn.add_argument("--measure", choices=("tracker", "winch"), default="tracker")
    rn.add_argument("--gust", type=float, default=0.0, metavar="N", help="gust amplitude")
    rn.add_argument("--noise", type=float, default=0.0, metavar="RAD_PER_S",
                    help="motor-speed noise standard deviation")
    rn.add_argument("--out", default="out/run", help="output directory")
    rn.set_defaults(func=_cmd_run)

    rp = sub.add_parser("reproduce", help="the paper's experiment matrix and report.md")
    rp.add_argument("--out", default="out/reproduce", help="output directory")
    rp.add_argument("--densities", default="0.0456,0.456", help="cable densities, kg/m")
    rp.add_argument("--planners", default=",".join(PLANNERS), help="planners to run")
    rp.set_defaults(func=_cmd_reproduce)

    dd = sub.add_parser("dob-design", help="frequency-domain observer design: ||Delta Q||inf "
                        "over practical drive models, the psi range, dob.json and figures")
    dd.add_argument("--psi", nargs="+", help="psi values to evaluate (s); default a sweep")
    dd.add_argument("--pose", type=_vector, default=None, help="x,y,z for the FMU model")
    dd.add_argument("--poses", default=None, metavar='"x,y,z;..."',
                    help="operating points of the loop eigenvalue check (default the paper's "
                    "triangle p1, p2, p3, or --pose)")
    dd.add_argument("--cable-density", type=float, default=0.456, metavar="KG_PER_M")
    dd.add_argument("--no-fmu", action="store_true", help="leave out the FMU-linearized models")
    dd.add_argument("--out", default="out/dob", help="output directory")
    dd.set_defaults(func=_cmd_dob_design)

    from cosim.loop.ssp_export import add_command as add_export_ssp

    add_export_ssp(sub)

    from analysis.study.sweep import add_command as add_sweep

    add_sweep(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``cablecam`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (FmuError, BuildError, ValueError, KeyError) as exc:
        print(f"cablecam {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
