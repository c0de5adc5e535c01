"""Wall time of the whole ``cablecam run`` command, split into its parts, beside the 3 s target.

The command runs in a fresh interpreter, as a user starts it; inside it the parts are timed by
wrapping the functions that do them (nothing in the package is changed): interpreter start,
imports, the argument parser, ``prepare`` (path check, the plant's equilibrium, the loop built
and checked), the loop itself (what ``metrics.json``'s ``wall_time_s`` measures, less the CSV),
writing ``timeseries.csv``, the metrics and the figures. The whole command's target is 3 s, its
non-loop part's 1.5 s (issue 14). CPU time of the child is printed too: on a shared machine it
moves less than wall time.

Run: ``python benchmarks/run_command.py [cablecam run flags, e.g. --cable-density 0.0456]``.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_S, NON_LOOP_TARGET_S = 3.0, 1.5


def _child(report: str, argv: list[str]) -> None:
    """Run ``cablecam run argv`` here with its parts timed; the split goes to ``report``."""
    parts: dict[str, float] = {"start": time.time()}
    t = time.perf_counter()
    import analysis.cli as cli
    import analysis.study.run as study_run
    import cosim.engine.master as master

    parts["imports"] = time.perf_counter() - t
    spent = dict.fromkeys(("prepare", "loop+csv", "csv", "metrics", "figures"), 0.0)

    def timed(key, module, name):
        fn = getattr(module, name)

        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[key] += time.perf_counter() - t0
        setattr(module, name, wrapper)

    timed("prepare", study_run, "prepare")
    timed("loop+csv", study_run, "run_loop")
    timed("csv", master, "write_csv")
    timed("metrics", study_run, "loop_metrics")
    timed("figures", study_run, "run_figures")
    run_cmd = cli._cmd_run
    began = {}

    def cmd(args):
        began["t"] = time.perf_counter()
        return run_cmd(args)
    cli._cmd_run = cmd
    t = time.perf_counter()
    code = cli.main(["run", *argv])
    end = time.perf_counter()
    parts["parser"] = began["t"] - t
    parts["command"] = end - began["t"]
    parts.update(spent)
    parts["code"] = code
    Path(report).write_text(json.dumps(parts))


def main() -> None:
    argv = sys.argv[1:]
    if argv[:1] == ["--child"]:
        _child(argv[1], argv[2:])
        return
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "parts.json"
        load = os.getloadavg()[0]
        start = time.time()
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run([sys.executable, __file__, "--child", str(report), *argv, "--out",
                        str(Path(tmp) / "run")], check=True, stdout=subprocess.DEVNULL)
        total = time.time() - start
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        p = json.loads(report.read_text())
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    loop = p["loop+csv"] - p["csv"]
    rows = [("interpreter start", p["start"] - start), ("imports", p["imports"]),
            ("argument parser", p["parser"]), ("prepare (check, equilibrium, build)",
                                                p["prepare"]),
            ("loop", loop), ("timeseries.csv", p["csv"]), ("metrics", p["metrics"]),
            ("figures", p["figures"])]
    rows.append(("rest", total - sum(s for _, s in rows)))
    print(f"cablecam run {' '.join(argv)}: {total:.2f} s wall (target <= {TARGET_S:g} s), "
          f"CPU {cpu:.2f} s, exit code {p['code']}; load average {load:.2f} before, "
          f"{os.getloadavg()[0]:.2f} after")
    for name, seconds in rows:
        print(f"  {name:>36}: {seconds:6.2f} s  {100 * seconds / total:5.1f} %")
    print(f"  {'all but the loop':>36}: {total - loop:6.2f} s  (target <= "
          f"{NON_LOOP_TARGET_S:g} s)")


if __name__ == "__main__":
    main()
