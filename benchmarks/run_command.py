"""Wall time of the whole ``cablecam run`` command, split into its parts, beside the 3 s target.

The command runs in a fresh interpreter, as a user starts it; inside it the parts are timed by
wrapping the functions that do them (nothing in the package is changed): interpreter start,
imports, the argument parser, ``prepare`` (path check, the plant's equilibrium, the loop built
and checked), the loop itself (what ``metrics.json``'s ``wall_time_s`` measures), the metrics,
the figures, and writing ``timeseries.csv`` (in a forked child while the figures are drawn:
its own time, and how long the command waited for it after the figures). The whole command's
target is 3 s, its non-loop part's 1.5 s (issue 14). CPU time is printed too (the command's
processes): on a shared machine it moves less than wall time.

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
    parts: dict[str, float] = {"start": time.time(), "start_cpu": time.process_time()}
    t, c = time.perf_counter(), time.process_time()
    import analysis.cli as cli
    import analysis.study.run as study_run

    parts["imports"], parts["imports_cpu"] = time.perf_counter() - t, time.process_time() - c
    spent = dict.fromkeys(("prepare", "loop", "csv wait", "metrics", "figures"), 0.0)
    spent.update({f"{k}_cpu": 0.0 for k in list(spent)})

    def timed(key, module, name):
        fn = getattr(module, name)

        def wrapper(*args, **kwargs):
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[key] += time.perf_counter() - t0
                spent[f"{key}_cpu"] += time.process_time() - c0
        setattr(module, name, wrapper)

    timed("prepare", study_run, "prepare")
    timed("loop", study_run, "run_loop")
    write_csv = study_run.write_csv

    def csv_timed(*args):  # runs in the child that writes the CSV: it reports by file
        t0, c0 = time.perf_counter(), time.process_time()
        write_csv(*args)
        Path(report + ".csv").write_text(json.dumps(
            [time.perf_counter() - t0, time.process_time() - c0]))
    study_run.write_csv = csv_timed
    timed("csv wait", study_run.Background, "wait")
    timed("metrics", study_run, "loop_metrics")
    timed("figures", study_run, "run_figures")
    run_cmd = cli._cmd_run
    began = {}

    def cmd(args):
        began["t"], began["c"] = time.perf_counter(), time.process_time()
        return run_cmd(args)
    cli._cmd_run = cmd
    t, c = time.perf_counter(), time.process_time()
    sys.argv = ["cablecam", "run", *argv]
    code = cli.main()  # as the console script calls it
    parts["parser"], parts["parser_cpu"] = began["t"] - t, began["c"] - c
    parts["end_cpu"] = time.process_time()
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
        p["csv"], p["csv_cpu"] = json.loads(Path(str(report) + ".csv").read_text())
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    wall, used = {"loop": p["loop"]}, {"loop": p["loop_cpu"]}
    rows = [("interpreter start", p["start"] - start, p["start_cpu"]),
            ("imports", p["imports"], p["imports_cpu"]),
            ("argument parser", p["parser"], p["parser_cpu"]),
            ("prepare (check, equilibrium, build)", p["prepare"], p["prepare_cpu"]),
            ("loop", wall["loop"], used["loop"]), ("metrics", p["metrics"], p["metrics_cpu"]),
            ("figures", p["figures"], p["figures_cpu"]),
            ("waiting for timeseries.csv", p["csv wait"], p["csv wait_cpu"])]
    rows.append(("rest (output, exit)", total - sum(r[1] for r in rows),
                 cpu - sum(r[2] for r in rows) - p["csv_cpu"]))
    rows.append(("timeseries.csv (beside the figures)", p["csv"], p["csv_cpu"]))
    print(f"cablecam run {' '.join(argv)}: {total:.2f} s wall (target <= {TARGET_S:g} s), "
          f"CPU {cpu:.2f} s, exit code {p['code']}; load average {load:.2f} before, "
          f"{os.getloadavg()[0]:.2f} after")
    print(f"  {'':>36}   wall (s)       CPU (s)")
    for name, seconds, cpu_s in rows:
        print(f"  {name:>36}: {seconds:6.2f} {100 * seconds / total:5.1f} %  {cpu_s:6.2f}")
    print(f"  {'all but the loop':>36}: {total - wall['loop']:6.2f}         "
          f"{cpu - used['loop']:6.2f}   (target <= {NON_LOOP_TARGET_S:g} s)")


if __name__ == "__main__":
    main()
