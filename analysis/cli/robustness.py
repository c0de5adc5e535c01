"""``cablecam robustness``: the loop's controller against the named set of plant mismatches
(:mod:`analysis.study.robustness`), one at a time and all at half size together, on named
paths; ``robustness.md``, ``robustness.json`` and ``robustness.png``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from analysis.cli.argtypes import positive_int
from analysis.cli.flags import add_loop_flags, options_from_args

__all__ = ["add_command", "parse_paths", "parse_sizes"]


def parse_paths(text: str) -> tuple[str, ...]:
    """``paper,low wide,high`` (or ``all``: every named path) as path names; unknown names
    are refused by the study before anything runs."""
    from analysis.study.robustness import PATHS

    names = tuple(p.strip() for p in text.split(",") if p.strip())
    if names == ("all",):
        return tuple(PATHS)
    if not names:
        raise ValueError(f"--paths {text!r}: name at least one path, e.g. --paths paper")
    return names


def parse_sizes(text: str) -> tuple[float, ...]:
    """``0.25,0.5,1`` as mismatch sizes (fractions of the named set's)."""
    try:
        return tuple(float(s) for s in text.split(","))
    except ValueError:
        raise ValueError(f"--sizes {text!r} must be numbers separated by commas, fractions "
                         "of the named set's mismatch sizes, e.g. 0.25,0.5,1") from None


def add_command(sub: argparse._SubParsersAction, argv: Sequence[str] = ()
                ) -> argparse.ArgumentParser:
    """Add ``robustness`` to the subcommands ``sub`` (its loop flags from ``argv``)."""
    from analysis.study.robustness import LOOP_PATH, PATHS, SIZES

    rb = sub.add_parser(
        "robustness", help="the loop's controller against the named set of plant mismatches "
        "(its model nominal), robustness.md, .json and .png",
        description="Run the loop's controller (the loop flags: --controller, "
        "--cable-density, ...) on plants that differ from its model: each mismatch of the "
        "named set (platform mass +-20 %, cable density +-10 %, E -20 %, rotor inertia "
        "x1.5, pulley 1 moved 5 cm, 30 plant nodes, 0.3 N m drive friction) alone and all "
        "at half size together, and at further sizes for the figure; the verdict against "
        "the limits of the issue. A failing case is a failed row and the study goes on.")
    # (argparse %-formats the usage and the flags' help, never the description)
    add_loop_flags(rb, argv)
    rb.add_argument("--paths", default=None, metavar="NAME,...|all",
                    help=f"paths to run on, of {', '.join(PATHS)} (all: every one) and "
                    f"{LOOP_PATH} (the loop's own --waypoints/--durations); default paper, "
                    f"or {LOOP_PATH} when --waypoints is given")
    rb.add_argument("--sizes", default=",".join(f"{s:g}" for s in SIZES), metavar="S,...",
                    help="mismatch sizes of the error-against-size figure, fractions of the "
                    "named set's (default %(default)s; 1 is the named set)")
    rb.add_argument("--workers", type=positive_int, default=None,
                    help="cases run at a time, each in a process of its own (default: the "
                    "CPU count)")
    rb.add_argument("--out", default="out/robustness", help="output directory")
    rb.set_defaults(func=_cmd_robustness)
    return rb


def _cmd_robustness(args: argparse.Namespace) -> int:
    from analysis.cli import _writable_dir
    from analysis.study.robustness import LOOP_PATH, robustness_cases, run_robustness

    opts = options_from_args(args)
    given = getattr(args, "opt:waypoints", None) is not None
    paths = parse_paths(args.paths) if args.paths is not None else (
        (LOOP_PATH,) if given else ("paper",))
    sizes = parse_sizes(args.sizes)
    cases = robustness_cases(opts, paths, sizes)  # every case checked before anything runs
    out = _writable_dir(args.out)
    rows = run_robustness(opts, out, paths, sizes, workers=args.workers,
                          progress=sys.stderr.isatty(), cases=cases)
    named = [r for r in rows.values() if r["named"]]
    failed = [name for name, r in rows.items() if not r["completed"]]
    print(f"{sum(r['holds'] for r in named)} of {len(named)} runs of the named set hold the "
          f"limits ({len(cases)} runs, {len(failed)} failed"
          + (f": {', '.join(failed)}" if failed else "") + f"); written to {out}")
    return 0
