"""The ``cablecam`` command line: each command a thin layer over one function.

The loop's flags (``run``, ``export-ssp``, ``dob-design``, ``robustness``; the plant's alone
for ``modes``) are derived from
the options schema (:mod:`analysis.cli.flags`): every loop option, every parameter of the
loop's elements (including plug-ins named with ``--controller``, ``--observer``,
``--element``), ``--param`` and ``--set``. Plug-ins are imported by ``package.module:Class``
(the current directory is on the import path) or ``path/to/file.py:Class``.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import signal
import sys
from collections.abc import Sequence
from importlib.metadata import version as package_version
from pathlib import Path

import numpy as np

from analysis.cli.argtypes import position, positive_float
from analysis.cli.cosim import add_cosim_commands
from analysis.cli.examples import add_examples
from analysis.cli.flags import add_loop_flags, check_elements, options_from_args
from analysis.cli.sweep import run_sweep_command, sweep_runner_flags
from analysis.study.statics import equilibrium_report, format_report
from cosim.errors import CablecamError
from fmus import plant_fmu, plant_source_fmu


def _cmd_fmu(args: argparse.Namespace) -> int:
    rebuild = args.action == "build"
    version = args.fmi_version
    path = (plant_source_fmu(rebuild=rebuild, fmi_version=version) if args.source
            else plant_fmu(rebuild=rebuild, fmi_version=version))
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


def _describe(opts: object) -> str:
    ctrl = opts.controller.rpartition(":")[2]
    obs = "no observer" if opts.observer is None else (
        f"observer {'on' if opts.param('obs.enabled', True) else 'off'}")
    return f"{ctrl}, {opts.planner}, {obs}, rho {opts.cable_density:g} kg/m"


def _cmd_run(args: argparse.Namespace) -> int:
    from analysis.study.run import prepare, run_and_write
    from cosim.loop.assembly import record_names

    opts = options_from_args(args)  # refused here, before anything runs or is written
    loop = prepare(opts)
    try:
        record_names(loop, args.record)  # a misspelt name refused before anything is written
        out = _writable_dir(args.out)
    except ValueError:
        loop.close()
        raise
    run, m = run_and_write(loop, out, record=args.record, real_time_factor=args.real_time,
                           progress=sys.stderr.isatty())
    if "mean_error_m" not in m:  # failed before its first sample: nothing was measured
        print(f"cablecam run: the run failed before it started: {run.error}; "
              f"{out / 'metrics.json'} says so", file=sys.stderr)
        return 1
    tp = ", ".join("n/a" if x is None else f"{x:.4f}" for x in m["turning_point_errors_m"])
    print(f"{_describe(opts)}: mean error {m['mean_error_m']:.4f} m, max "
          f"{m['max_error_m']:.4f} m, turning points {f'{tp} m' if tp else 'none'}; wall "
          f"{m['wall_time_s']:.1f} s for "
          f"{m['sim_time_s']:.1f} s"
          + ("" if args.real_time is None else
             f" paced at {args.real_time:g}x real time, {m['overruns']} overrun(s)")
          + f"; written to {out}")
    if run.error is not None:
        print(f"cablecam run: the run failed part-way: {run.error}", file=sys.stderr)
        return 1
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from analysis.study.reproduce import reproduce
    from cosim.control.element import load_element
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
    from analysis.study.reproduce import EXTRA_CONTROLLERS

    controllers = tuple(dict.fromkeys(args.controller or EXTRA_CONTROLLERS))
    for spec in controllers:
        if load_element(spec).role != "controller":
            raise ValueError(f"--controller {spec}: not a controller element")
    out = _writable_dir(args.out)
    reproduce(out, densities=densities, planners=planners, controllers=controllers,
              progress=sys.stderr.isatty(), robustness=args.robustness)
    print(f"report written to {out / 'report.md'} and {out / 'report.html'}")
    return 0


def _cmd_dob_design(args: argparse.Namespace) -> int:
    from analysis.design.dob_design import check_designable, dob_design
    from cosim.loop.codec import parse_points

    options = options_from_args(args)
    check_designable(options)
    psis = None
    if args.psi:
        psis = [float(p) for p in args.psi]
        if not all(p > 0 for p in psis):
            raise ValueError(f"--psi values {args.psi} must be positive (seconds)")
    poses = None
    if args.poses:
        poses = np.unique(parse_points(args.poses, "--poses"), axis=0)
    out = _writable_dir(args.out)
    report = dob_design(out, psis=psis, pose=None if args.pose is None else np.array(args.pose),
                        options=options, with_fmu=not args.no_fmu, poses=poses)
    print(f"psi range {report['psi_range_s']} s, recommended {report['recommended_psi_s']} s: "
          f"{report['recommended_psi_reason']}. Small-gain test (eq. 12): "
          f"{report['psi_range_small_gain_s']} s with the FMU models, "
          f"{report['psi_range_parametric_s']} s for the parametric drive models alone; "
          f"continuous observer loop stable for psi in {report['psi_range_eigen_s']} s; "
          f"written to {out}")
    return 0


def _cmd_export_ssp(args: argparse.Namespace) -> int:
    from cosim.loop.ssp_export import PARAMETER_SET, closed_loop_ssp

    opts = options_from_args(args)
    path = closed_loop_ssp(opts, args.out)
    print(f"wrote {path} (plant FMU, trajectory and {len(opts.element_setups)} element FMUs; "
          f"step {opts.step:g} s; parameter set '{PARAMETER_SET}')")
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


def build_parser(argv: Sequence[str] = ()) -> argparse.ArgumentParser:
    """The argument parser of ``cablecam``; ``argv`` decides which elements' parameter flags
    the loop commands get (default: the paper's controller and observer)."""
    parser = argparse.ArgumentParser(
        prog="cablecam",
        description="Simulate and design the motion control of cable-driven camera robots.",
        epilog="example: cablecam run --out out/run   (then cablecam COMMAND --help)")
    parser.add_argument("--version", action="version",
                        version=f"%(prog)s {package_version('cablecam')}")
    sub = parser.add_subparsers(dest="command", required=True)

    fmu = sub.add_parser("fmu", help="build the CablePlatform plant FMU or print its path")
    fmu.add_argument("action", choices=["build", "path"])
    fmu.add_argument("--source", action="store_true", help="the source-only FMU")
    fmu.add_argument("--fmi-version", type=int, choices=[2, 3], default=2,
                     help="FMI 2.0 (default) or FMI 3.0: the same model and variables")
    fmu.set_defaults(func=_cmd_fmu)

    st = sub.add_parser("statics", help="static equilibrium of the plant FMU at a pose "
                        "(heavy sagging cables), optionally hovering there")
    st.add_argument("--pose", type=position, default=None,
                    help="platform position x,y,z in m (default: the paper's p1)")
    st.add_argument("--rho", type=float, default=None,
                    help="cable linear density in kg/m (default Table 1's, the plant FMU's)")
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

    rn = sub.add_parser("run", help="run one closed loop (the paper's triangle by default)")
    add_loop_flags(rn, argv)
    rn.add_argument("--out", default="out/run", help="output directory")
    rn.add_argument("--record", default="default", metavar="default|all|NAME,...",
                    help="what timeseries.csv holds: default (what the metrics and figures "
                    "read), all (every plant variable, trajectory and element output), or "
                    "slave.variable names, separated by commas, besides the default (e.g. "
                    "plant.cable[1].sag,ctrl.tau[1])")
    rn.add_argument("--real-time", dest="real_time", nargs="?", const=1.0, default=None,
                    type=positive_float, metavar="FACTOR",
                    help="pace the run to the wall clock, FACTOR wall seconds per simulated "
                    "second (default 1: real time); metrics.json counts the overruns")
    rn.set_defaults(func=_cmd_run)

    from cosim.robot.trajectory import PLANNERS

    rp = sub.add_parser("reproduce", help="the paper's experiment matrix and report.md")
    rp.add_argument("--out", default="out/reproduce", help="output directory")
    from analysis.study.reproduce import DENSITIES

    rp.add_argument("--densities", default=",".join(map(str, DENSITIES)),
                    help="cable densities, kg/m")
    rp.add_argument("--planners", default=",".join(PLANNERS), help="planners to run")
    rp.add_argument("--controller", action="append", metavar="MODULE:CLASS",
                    help="also run this controller (quintic, without and, when it writes what "
                    "the observer reads, with the observer) as more rows, instead of the "
                    "heavy-cable controller's; repeatable")
    rp.add_argument("--robustness", action=argparse.BooleanOptionalAction, default=True,
                    help="the robustness section: the default controller against the named "
                    "set of plant mismatches on the paper's path, at every density (default "
                    "on; cablecam robustness runs more)")
    rp.set_defaults(func=_cmd_reproduce)

    dd = sub.add_parser("dob-design", help="frequency-domain observer design: ||Delta Q||inf "
                        "over practical drive models, the sampled loop's eigenvalues, the psi "
                        "range, dob.json and figures")
    dd.add_argument("--psi", nargs="+", help="psi values to evaluate (s); default a sweep")
    dd.add_argument("--pose", type=position, default=None, help="x,y,z for the FMU model")
    dd.add_argument("--poses", default=None, metavar='"x,y,z;..."',
                    help="operating points of the loop eigenvalue check (default the paper's "
                    "triangle p1, p2, p3, or --pose)")
    dd.add_argument("--no-fmu", action="store_true", help="leave out the FMU-linearized models")
    dd.add_argument("--out", default="out/dob", help="output directory")
    add_loop_flags(dd, argv, exclude=("psi", "planner", "waypoints", "durations", "gust",
                                      "noise", "torque_disturbance", "seed"))
    dd.set_defaults(func=_cmd_dob_design)

    ex = sub.add_parser("export-ssp", help="write the closed loop as an SSP 1.0 archive (plant "
                        "FMU, trajectory and every element as FMUs) for third-party masters")
    add_loop_flags(ex, argv)
    ex.add_argument("--out", default="out/ssp", help="output directory (closed_loop.ssp)")
    ex.set_defaults(func=_cmd_export_ssp)

    _add_sweep(sub)
    add_cosim_commands(sub)
    from analysis.cli.robustness import add_command as add_robustness

    add_robustness(sub, argv)
    from analysis.cli.modes import add_command as add_modes

    add_modes(sub)
    add_examples(parser)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``cablecam`` console script (``argv``: the arguments, default the
    process's own; then the process is taken to end with the command)."""
    whole_process = argv is None
    argv = list(sys.argv[1:] if argv is None else argv)
    if os.getcwd() not in sys.path:  # plug-ins by module name from where the user works
        sys.path.append(os.getcwd())
    words = [a for a in argv if not a.startswith("-")]
    command = " ".join(words[:2]) if words[:1] == ["cosim"] else (words or ["cablecam"])[0]
    try:
        if {"-h", "--help"} & set(argv):  # help for elements that do not load would list
            check_elements(argv)          # another loop's flags: say what is wrong instead
        parser = build_parser(argv)
        args = parser.parse_args(argv)
        code = args.func(args)
        if whole_process:
            sys.stdout.flush()  # a reader gone away (`... | head`) shows here, not at exit
        return code
    except (CablecamError, ValueError, KeyError) as exc:  # ours say what is wrong: no traceback
        print(f"cablecam {command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        if not whole_process:
            raise
        # nobody reads the rest: not an error of the command's; nothing more goes to the pipe
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE  # what a shell reports for a writer whose pipe closed
    finally:
        if whole_process:  # the interpreter's shutdown collections then skip every object
            gc.freeze()  # built so far (they would only walk what the exit frees anyway)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())


def _add_sweep(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    sw = sub.add_parser(
        "sweep", help="parameter sweep or Monte Carlo of the closed loop on Dask",
        description="Run a grid or a random sample of closed loops (config: a TOML file with "
        "[base] and [grid] or [random], see analysis/study/sweeps/example.toml); results.csv, "
        "cases/<id>/metrics.json and summary.png in --out. Run it again to resume.")
    sw.add_argument("config", help="the sweep config (TOML)")
    sw.add_argument("--out", default="out/sweep", help="output directory (default out/sweep)")
    sweep_runner_flags(sw)
    sw.set_defaults(func=_cmd_sweep)
    return sw


def _cmd_sweep(args: argparse.Namespace) -> int:
    """The ``cablecam sweep`` command: 0 when the sweep ran (failed cases are results too), 130
    when interrupted (what finished is kept; the same command resumes)."""
    from analysis.study.sweep_config import load_config

    return run_sweep_command(args, load_config(args.config), "sweep")
