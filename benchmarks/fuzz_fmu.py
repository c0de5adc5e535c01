"""Fuzz campaign of the plant FMU under AddressSanitizer + UndefinedBehaviorSanitizer.

Runs ``fmi2_host fuzz`` (fmus/harness/) on the sanitized CablePlatform FMU: by default 10,000
cases, split over several seeds and chunks run in parallel processes. Prints cases, calls,
per-status counts, rejected calls with and without a log message, inconsistencies, crashes,
sanitizer reports and wall time; exits 1 if any crash, report or inconsistency was found.
A failing case replays on its own: ``fmi2_host LIB fuzz SEED 1 CASE trace``.

Run: ``python benchmarks/fuzz_fmu.py [--cases 10000] [--seeds 4] [--jobs 2] [--chunk 250]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor

from fmus import harness

COUNTS = ("cases", "calls", "rejected", "rejected_with_message", "rejected_without_message",
          "rejected_unreachable", "must_reject", "dead_handle_calls", "steps_ok", "inits_ok",
          "me_steps_ok", "restores_checked", "unchanged_checked", "alloc_failures_injected",
          "leaked_blocks", "inconsistencies")


def chunks(cases: int, seeds: int, seed0: int, chunk: int) -> list[tuple[int, int, int]]:
    """(seed, first case, number of cases) for every process to run."""
    if cases < 1 or seeds < 1 or chunk < 1:
        raise ValueError(f"cases, seeds and chunk must be positive, got {cases}, {seeds}, {chunk}")
    per_seed = [cases // seeds + (s < cases % seeds) for s in range(seeds)]
    return [(seed0 + s, first, min(chunk, n - first))
            for s, n in enumerate(per_seed) for first in range(0, n, chunk)]


def campaign(cases: int, seeds: int, seed0: int, chunk: int, jobs: int) -> dict:
    """Run the chunks in parallel and add up their summaries."""
    host = harness.build_host("asan")
    tasks = chunks(cases, seeds, seed0, chunk)

    def one(task: tuple[int, int, int]) -> tuple[tuple[int, int, int], harness.HostRun]:
        seed, first, n = task
        return task, harness.fuzz(seed, n, first=first, host=host)

    t0 = time.perf_counter()
    with ThreadPoolExecutor(max_workers=jobs) as pool:  # each task runs in its own process
        runs = list(pool.map(one, tasks))
    total: dict = {key: 0 for key in COUNTS}
    total |= {"status": {}, "crashes": 0, "sanitizer_reports": 0, "problems": [],
              "process_seconds": 0.0, "slowest_case_seconds": 0.0, "slowest_case": None}
    for (seed, first, n), run in runs:
        total["process_seconds"] += run.seconds
        total["sanitizer_reports"] += len(run.sanitizer_reports)
        if run.crashed:
            total["crashes"] += 1
            total["problems"].append(f"seed {seed} cases {first}..{first + n - 1}: exit "
                                     f"{run.returncode}: {run.stderr[-500:]}")
            continue
        s = run.summary
        for key in COUNTS:
            total[key] += s[key]
        for key, value in s["status"].items():
            total["status"][key] = total["status"].get(key, 0) + value
        total["problems"] += [f"seed {seed}: {p}" for p in s["problems"]]
        if s["slowest_case_seconds"] > total["slowest_case_seconds"]:
            total["slowest_case_seconds"] = s["slowest_case_seconds"]
            total["slowest_case"] = (seed, s["slowest_case"])
    total["wall_seconds"] = time.perf_counter() - t0
    total["seeds"] = list(range(seed0, seed0 + seeds))
    total["processes"] = len(tasks)
    return total


def report(t: dict) -> str:
    """The campaign's figures as text."""
    st = t["status"]
    lines = [
        f"cases {t['cases']}, calls {t['calls']} ({t['calls'] / max(t['cases'], 1):.0f} per case), "
        f"seeds {t['seeds'][0]}..{t['seeds'][-1]}, {t['processes']} processes",
        "status: " + ", ".join(f"{k} {v}" for k, v in st.items()),
        f"rejected {t['rejected']}: with message {t['rejected_with_message']}, without message "
        f"{t['rejected_without_message']}, no logger reachable {t['rejected_unreachable']} "
        f"(dead/foreign/NULL handle calls {t['dead_handle_calls']}); forbidden calls "
        f"{t['must_reject']}",
        f"deep paths: {t['inits_ok']} initializations, {t['steps_ok']} doSteps, "
        f"{t['me_steps_ok']} ME steps, {t['restores_checked']} state restores compared, "
        f"{t['unchanged_checked']} rejected calls shown to change nothing, "
        f"{t['alloc_failures_injected']} allocation failures injected",
        f"crashes {t['crashes']}, sanitizer reports {t['sanitizer_reports']}, inconsistencies "
        f"{t['inconsistencies']}, leaked blocks {t['leaked_blocks']}",
        f"wall {t['wall_seconds']:.1f} s ({t['process_seconds']:.1f} s in processes), slowest "
        f"case {t['slowest_case_seconds']:.2f} s (seed, case {t['slowest_case']})",
    ]
    lines += [f"PROBLEM {p}" for p in t["problems"][:20]]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=10_000, help="total number of cases")
    parser.add_argument("--seeds", type=int, default=4, help="seeds the cases are split over")
    parser.add_argument("--seed0", type=int, default=1, help="first seed")
    parser.add_argument("--chunk", type=int, default=250, help="cases per process")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                        help="processes at once")
    parser.add_argument("--json", help="also write the totals to this file")
    args = parser.parse_args(argv)
    totals = campaign(args.cases, args.seeds, args.seed0, args.chunk, args.jobs)
    print(report(totals))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(totals, f, indent=1)
    bad = (totals["crashes"] or totals["sanitizer_reports"] or totals["inconsistencies"]
           or totals["rejected_without_message"] or totals["leaked_blocks"])
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
