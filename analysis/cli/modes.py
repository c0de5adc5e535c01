"""``cablecam modes``: the plant's modes at a pose (:mod:`analysis.design.modes`), frequency,
damping ratio and what moves; ``modes.json``, ``modes.png`` (the first mode shapes) and
``modes_path.png`` (the lowest frequencies along the paper's triangle)."""

from __future__ import annotations

import argparse
import json
import textwrap

import numpy as np

from analysis.cli.argtypes import position, positive_int
from analysis.cli.flags import add_plant_flags, options_from_args
from cosim.loop.plant_parameters import PLANT_OWNED, PLANT_PINNED

__all__ = ["add_command"]

PLANT_OPTIONS = tuple(o for o in PLANT_OWNED.values() if o not in PLANT_PINNED)
"""The loop options the command takes: those that set the plant (the pose, which the path's
start sets in a loop, is ``--pose``)."""
TABLE_ROWS = 20  # modes printed
SHAPES = 6  # mode shapes drawn
PATH_MODES = 12  # lowest modes per pose of the path figure
PATH_SAMPLES = 15
AMPLITUDE_M = 4.0  # largest displacement drawn: visible against the 30-40 m robot


def add_command(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``modes`` to the subcommands ``sub``."""
    md = sub.add_parser(
        "modes", help="the plant's modes at a pose: frequency, damping ratio and what moves; "
        "modes.json, modes.png (mode shapes) and modes_path.png (along the paper's path)",
        description="Linearize the plant FMU (Model Exchange, as dob-design does) about its "
        "static equilibrium at --pose, motor torques held, and list its modes by frequency: "
        "each with its damping ratio and the parts that carry its kinetic energy (platform "
        "x/y/z, cable i in-plane / out-of-plane of the vertical plane through its chord, "
        "winch i). Also samples the paper's triangle p1 -> p2 -> p3 -> p1 for the lowest "
        "frequencies against the position (--no-path to skip).")
    md.add_argument("--pose", type=position, default=None,
                    help="platform position x,y,z in m (default: the paper's p1)")
    add_plant_flags(md, PLANT_OPTIONS)
    md.add_argument("--path-samples", type=positive_int, default=PATH_SAMPLES,
                    help="poses sampled along the paper's triangle (default %(default)s)")
    md.add_argument("--no-path", action="store_true",
                    help="leave out the path sampling and modes_path.png")
    md.add_argument("--out", default="out/modes", help="output directory")
    md.set_defaults(func=_cmd_modes)
    return md


def _cmd_modes(args: argparse.Namespace) -> int:
    from analysis.cli import _writable_dir
    from analysis.design.modes import format_table, plant_modes, sample_path
    from cosim.robot.trajectory import paper_triangle

    options = options_from_args(args)  # refused here, before anything runs or is written
    if not args.no_path and args.path_samples < 2:
        raise ValueError(f"--path-samples {args.path_samples}: sample at least 2 poses")
    params = options.plant_values()
    pose = np.asarray(args.pose if args.pose is not None else options.waypoints[0], dtype=float)
    pm = plant_modes(params, pose)
    waypoints, _ = paper_triangle()
    path = None
    if not args.no_path:
        path = sample_path(params, waypoints, args.path_samples, lowest=PATH_MODES)
    out = _writable_dir(args.out)
    report = {"pose_m": pose.tolist(), "parameters": pm.parameters,
              "nodes": int(pm.parameters["N_nodes"]),
              "cable_density_kg_m": options.cable_density,
              "cable_tension_N": {"pulley": pm.tensions[:, 0].tolist(),
                                  "platform": pm.tensions[:, 1].tolist()},
              "cable_unstretched_m": pm.unstretched.tolist(),
              "modes": [m.as_dict(n) for n, m in enumerate(pm.modes, start=1)],
              "path": path}
    (out / "modes.json").write_text(json.dumps(report, indent=2))
    _figures(out, pm, path, waypoints, options.cable_density)
    print(f"modes of the plant at [{', '.join(f'{v:g}' for v in pose)}] m, "
          f"{report['nodes']} nodes per cable, rho {options.cable_density:g} kg/m")
    print(format_table(pm.modes, TABLE_ROWS))
    kinds = {k: sum(m.kind == k for m in pm.modes) for k in ("oscillatory", "real", "rigid")}
    low = pm.modes[0]
    print(f"{len(pm.modes)} modes ({', '.join(f'{v} {k}' for k, v in kinds.items())}); "
          f"lowest {low.frequency_hz:.4g} Hz ({low.description}), highest "
          f"{pm.modes[-1].frequency_hz:.4g} Hz"
          + ("" if path is None else f"; {args.path_samples} poses along the paper's path")
          + f"; written to {out}")
    return 0


def _figures(out, pm, path: dict | None, waypoints: np.ndarray, rho: float) -> None:
    from analysis.study.modes_figure import mode_shapes_figure, modes_path_figure
    from analysis.study.robot_view import RobotPose

    rest = RobotPose(pm.pulleys, pm.pose, pm.nodes)
    shapes = []
    for n, mode in enumerate(pm.modes[:SHAPES], start=1):
        zeta = "" if mode.damping_ratio is None else f", zeta {mode.damping_ratio:.3f}"
        title = "\n".join([f"mode {n}: {mode.frequency_hz:.3f} Hz{zeta}",
                           *textwrap.wrap(mode.description, 44)])
        shapes.append((title, RobotPose(pm.pulleys, *pm.displaced(mode, AMPLITUDE_M))))
    mode_shapes_figure(rest, shapes).savefig(out / "modes.png", dpi=90)
    if path is not None:
        labels = [f"p{n % (len(waypoints) - 1) + 1}" for n in range(len(waypoints))]
        modes_path_figure(np.array(path["s_m"]), path["frequency_hz"], path["family"],
                          path["corners_s_m"], labels,
                          title=f"lowest {PATH_MODES} modes along the paper's triangle, "
                          f"rho {rho:g} kg/m, {pm.parameters['N_nodes']} nodes"
                          ).savefig(out / "modes_path.png", dpi=100)
