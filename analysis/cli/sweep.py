"""What ``cablecam sweep`` and ``cablecam cosim sweep`` share: the runner flags (where and how
much a sweep runs) and running a checked config with them
(:func:`analysis.study.sweep.run_sweep`)."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from analysis.cli.argtypes import positive_int

if TYPE_CHECKING:
    from analysis.study.sweep_config import SweepConfig

__all__ = ["run_sweep_command", "sweep_runner_flags"]


def sweep_runner_flags(sw: argparse.ArgumentParser) -> None:
    """Where and how much a sweep runs: the flags of ``sweep`` and ``cosim sweep``."""
    where = sw.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="a running Dask scheduler, e.g. tcp://10.0.0.5:8786 (default: a "
                       "LocalCluster on this machine)")
    where.add_argument("--serial", action="store_true", help="no Dask: one case after another")
    sw.add_argument("--workers", type=positive_int, default=None,
                    help="worker processes of the LocalCluster (default: the CPU count)")
    sw.add_argument("--max-cases", type=int, default=None, metavar="K",
                    help="run at most K of the remaining cases now (resume later)")
    sw.add_argument("--retry-failed", action="store_true",
                    help="run the cases recorded as failed again")
    sw.add_argument("--no-progress", dest="progress", action="store_false",
                    help="no progress bar")


def run_sweep_command(args: argparse.Namespace, config: SweepConfig, command: str,
                      **runner: Any) -> int:
    """Run ``config`` with the runner flags of ``args`` (``runner``: run_sweep's ``runner`` and
    ``prepare``, if not the closed loop's) and print the outcome: 0 when the sweep ran (failed
    cases are results too), 130 when interrupted (what finished is kept; the same command
    resumes). ``command`` names it in the messages (``sweep``, ``cosim sweep``)."""
    from analysis.study.sweep import run_sweep

    try:
        outcome = run_sweep(config, args.out, scheduler=args.scheduler, workers=args.workers,
                            serial=args.serial, max_cases=args.max_cases,
                            retry_failed=args.retry_failed, progress=args.progress, **runner)
    except OSError as exc:
        raise ValueError(f"output directory {args.out}: {exc.strerror or exc}") from exc
    except KeyboardInterrupt:
        print(f"cablecam {command}: interrupted; finished cases are in {args.out}/results.csv, "
              "run the same command again to resume")
        return 130
    print(f"{outcome.total} cases: {outcome.skipped} done before, {outcome.ran} run now "
          f"({outcome.ok} ok, {outcome.failed} failed), {outcome.remaining} left; "
          f"{outcome.wall_time_s:.1f} s; results in {outcome.out / 'results.csv'}"
          + (f", figure {outcome.figure}" if outcome.figure else ""))
    return 0
