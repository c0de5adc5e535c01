"""The ``cablecam`` command line: each command a thin layer over one function."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np

from analysis.statics import equilibrium_report, format_report
from cosim.slave import FmuError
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
