"""``cablecam cosim``: run, inspect, check and sweep any system of FMUs.

SYSTEM is an ``.ssp``, an ``.ssd``, an ``OspSystemStructure.xml`` or one or more ``.fmu`` files
(:func:`cosim.engine.loading.load_system`); several FMUs take their connections from
``--connections FILE`` (TOML/JSON, :mod:`cosim.engine.connection_file`) or ``--connect a.y=b.u``.
Each command is a thin layer over one function: the run is
:func:`analysis.study.cosim_run.run_system`, the sweep :func:`analysis.study.sweep.run_sweep`
with the case runner of :mod:`analysis.study.cosim_sweep`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from analysis.cli.argtypes import positive_float
from analysis.cli.sweep import run_sweep_command, sweep_runner_flags
from cosim.engine.connection_file import parse_connection
from cosim.engine.loading import KINDS, LoadedSystem, SystemFileError, load_system, system_kind

__all__ = ["add_cosim_commands"]


# ------------------------------------------------------------------------------ flag parsing
def _assignments(items: list[str] | None, flag: str) -> dict[str, str]:
    """``["a.x=1", "b.y=2"]`` as ``{"a.x": "1", "b.y": "2"}``; ValueError naming ``flag``."""
    out = {}
    for item in items or []:
        name, eq, value = item.partition("=")
        if not (eq and name.strip() and value.strip()):
            raise SystemFileError(f"{flag} {item!r}: give NAME=VALUE")
        out[name.strip()] = value.strip()
    return out


def _rates(items: list[str] | None) -> dict[str, int]:
    out = {}
    for item in ",".join(items or []).split(","):
        if not item.strip():
            continue
        name, eq, value = item.partition("=")
        try:
            rate = int(value)
        except ValueError:
            rate = 0
        if not (eq and name.strip()) or rate < 1:
            raise SystemFileError(f"--rates {item!r}: give SLAVE=N with N a whole number >= 1 "
                                  "(the slave steps every N base steps)")
        out[name.strip()] = rate
    return out


def _load(args: argparse.Namespace, parameters: dict | None = None) -> LoadedSystem:
    connections = [parse_connection(c) for c in args.connect or []]
    return load_system(args.system, connections=connections, connection_file=args.connections,
                       parameters=parameters, interface=args.interface)


def _system_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("system", nargs="+", metavar="SYSTEM",
                   help="an .ssp, an .ssd, an OspSystemStructure.xml, or one or more .fmu "
                   "files (each a slave named after its file)")
    p.add_argument("--connect", action="append", metavar="A.Y=B.U",
                   help="connect output A.Y to input B.U (repeatable)")
    p.add_argument("--connections", metavar="FILE",
                   help="a TOML or JSON file with connections = [\"a.y -> b.u\", ...] and "
                   "optionally a [parameters] table")
    p.add_argument("--interface", choices=["auto", "cs", "me"], default="auto",
                   help="FMU interface (auto: Co-Simulation when the FMU has it, as fmpy)")


# ------------------------------------------------------------------------------ run
def _cmd_run(args: argparse.Namespace) -> int:
    from analysis.study.cosim_run import plan_run, run_system

    started = time.perf_counter()
    loaded = _load(args, _assignments(args.set, "--set"))
    for warning in loaded.warnings:
        print(f"cablecam cosim run: warning: {warning}", file=sys.stderr)
    try:
        plan = plan_run(loaded, stop=args.stop, step=args.step, algorithm=args.algorithm,
                        rates=_rates(args.rates), record=args.record, rollback=args.rollback,
                        real_time_factor=args.real_time)
        run = run_system(loaded, plan, args.out, progress=sys.stderr.isatty(),
                         load_time_s=time.perf_counter() - started)
    finally:
        loaded.close()
    s = run.summary
    when = ("before the first step" if s["end_time_s"] is None
            else f"at t = {s['end_time_s']:g} s")
    print(f"{len(s['slaves'])} slave(s), {s['algorithm']}, step {s['step_s']:g} s: "
          f"{s['status']} {when}, {s['rows']} rows of {len(s['record'])} "
          f"variable(s); run {s['timings']['run_s']:.2f} s; written to {run.out}")
    if run.error is not None:
        print(f"cablecam cosim run: the run failed: {run.error}", file=sys.stderr)
        return 1
    return 0


# ------------------------------------------------------------------------------ info
def _variables(slave) -> list[dict]:
    return [{"name": p.name, "causality": p.causality, "type": p.type, "unit": p.unit,
             "variability": p.variability,
             "start": p.start if p.start is None or isinstance(p.start, int | float | bool)
             else str(p.start)} for p in slave.ports.values()]


def _order(system) -> dict:
    from cosim.engine.master import AlgebraicLoopError, gauss_seidel_order

    try:
        return {"gauss-seidel": gauss_seidel_order(system), "algebraic_loop": None}
    except AlgebraicLoopError as exc:
        return {"gauss-seidel": None, "algebraic_loop": str(exc)}


def _loaded_or_refused(args: argparse.Namespace) -> tuple[LoadedSystem | None, list[dict]]:
    """The system, and what was refused: for FMU files one by one (the others still load)."""
    kind = system_kind(args.system)
    if kind != "fmu" or len(args.system) == 1:
        try:
            return _load(args), []
        except SystemFileError as exc:
            return None, [{"what": " ".join(args.system), "why": str(exc)}]
    good, refused = [], []
    for path in args.system:
        try:
            load_system([path], interface=args.interface).close()
            good.append(path)
        except SystemFileError as exc:
            refused.append({"what": Path(path).name, "why": str(exc)})
    if not good:
        return None, refused
    args = argparse.Namespace(**{**vars(args), "system": good})
    try:
        return _load(args), refused
    except SystemFileError as exc:  # a connection to a refused FMU, say
        return None, [*refused, {"what": "connections", "why": str(exc)}]


def system_info(args: argparse.Namespace) -> dict:
    """What ``cablecam cosim info`` shows, as a dict (also its ``--json`` output)."""
    from analysis.study.cosim_run import RECORDABLE, slave_summary

    loaded, refused = _loaded_or_refused(args)
    if loaded is None:
        return {"system": args.system, "refused": refused}
    try:
        slaves = slave_summary(loaded)
        for name, slave in loaded.system.slaves.items():
            slaves[name]["variables"] = _variables(slave)
            refused += [{"what": f"{name}.{p.name}",
                         "why": f"a {p.type} variable: set and connected, but not recorded "
                                f"(only {', '.join(RECORDABLE)})"}
                        for p in slave.ports.values()
                        if p.type not in RECORDABLE and p.causality != "independent"]
        refused += [{"what": "SSP", "why": note} for note in loaded.notes]
        info = {"system": {"kind": loaded.kind, "sources": [str(s) for s in loaded.sources]},
                "default_experiment": {"start_s": loaded.start, "stop_s": loaded.stop,
                                       "step_s": loaded.step, "rates": loaded.rates,
                                       "algorithm": loaded.algorithm},
                "slaves": slaves,
                "connections": [str(c) for c in loaded.system.connections],
                "parameters": {f"{s}.{k}": v if isinstance(v, int | float | bool | str)
                               else str(v) for s, vals in loaded.system.values.items()
                               for k, v in vals.items()},
                "order": _order(loaded.system), "warnings": loaded.warnings,
                "refused": refused}
    finally:
        loaded.close()
    return info


def _print_info(info: dict) -> None:
    if "slaves" not in info:
        print("nothing could be loaded:")
    else:
        print(f"system: {info['system']['kind']} {', '.join(info['system']['sources'])}")
        de = info["default_experiment"]
        print(f"default experiment: start {de['start_s']:g} s, stop "
              f"{'none' if de['stop_s'] is None else format(de['stop_s'], 'g') + ' s'}, step "
              f"{'none' if de['step_s'] is None else format(de['step_s'], 'g') + ' s'}"
              + (f", rates {de['rates']}" if de["rates"] else "")
              + (f", algorithm {de['algorithm']}" if de["algorithm"] else ""))
        for name, s in info["slaves"].items():
            print(f"\nslave {name}: {s.get('model', s.get('type'))}"
                  + (f" (FMI {s['fmi_version']}, {s['interface'].upper()}, {s['file']})"
                     if "file" in s else ""))
            print(f"  {'variable':<32} {'causality':<20} {'type':<8} {'unit':<8} start")
            for v in s["variables"]:
                print(f"  {v['name']:<32} {v['causality']:<20} {v['type']:<8} "
                      f"{v['unit'] or '':<8} {'' if v['start'] is None else v['start']}")
        print("\nconnections:" + ("" if info["connections"] else " none"))
        for c in info["connections"]:
            print(f"  {c}")
        if info["parameters"]:
            print("values set by the system:")
            for k, v in info["parameters"].items():
                print(f"  {k} = {v}")
        order = info["order"]
        print("Gauss-Seidel order: " + (" -> ".join(order["gauss-seidel"])
                                        if order["gauss-seidel"] else
                                        f"none ({order['algebraic_loop']}; jacobi runs it)"))
        for warning in info["warnings"]:
            print(f"warning: {warning}")
    print("refused:" + ("" if info["refused"] else " nothing"))
    for r in info["refused"]:
        print(f"  {r['what']}: {r['why']}")


def _cmd_info(args: argparse.Namespace) -> int:
    info = system_info(args)
    if args.json:
        print(json.dumps(info, indent=2, default=str))
    else:
        _print_info(info)
    return 0 if "slaves" in info else 2


# ------------------------------------------------------------------------------ check
def system_check(args: argparse.Namespace) -> list[dict]:
    """The findings of ``cablecam cosim check``: ``{"check", "what", "ok", "detail"}`` each."""
    from fmpy.validation import validate_fmu

    from cosim.engine.master import AlgebraicLoopError, gauss_seidel_order
    from cosim.engine.ssp import validate_ssd

    findings: list[dict] = []

    def add(check: str, what: str, problems: list[str]) -> None:
        findings.append({"check": check, "what": what, "ok": not problems,
                         "detail": problems})

    kind = system_kind(args.system)
    if kind in ("ssp", "ssd"):
        try:
            add("SSP 1.0 schema", args.system[0], validate_ssd(args.system[0]))
        except (OSError, ValueError) as exc:
            add("SSP 1.0 schema", args.system[0], [str(exc)])
            return findings
    plain = argparse.Namespace(**{**vars(args), "connect": None, "connections": None})
    try:
        loaded = _load(plain)
    except (SystemFileError, ValueError) as exc:
        add("load", " ".join(args.system), [str(exc)])
        return findings
    try:
        for name, slave in loaded.system.slaves.items():
            path = getattr(slave, "path", None)
            if path is not None:
                add("fmpy validate", f"{name} ({Path(path).name})",
                    [str(p) for p in validate_fmu(str(path))])
        add("load", " ".join(args.system), [])
        extra = [parse_connection(c) for c in args.connect or []]
        if args.connections:
            from cosim.engine.connection_file import read_connection_file

            extra = read_connection_file(args.connections).connections + extra
        for c in loaded.system.connections:
            add("connection (causality, type, unit)", str(c), [])
        for source, target in extra:
            try:
                loaded.system.connect(source, target)
                add("connection (causality, type, unit)", f"{source} -> {target}", [])
            except (KeyError, ValueError) as exc:
                add("connection (causality, type, unit)", f"{source} -> {target}",
                    [str(exc.args[0]) if isinstance(exc, KeyError) else str(exc)])
        for c in loaded.system.connections:  # the master orders slaves, not one's insides
            feed = loaded.system.slaves[c.source].feedthrough()
            if c.source == c.target and c.target_var in feed.get(c.source_var, ()):
                add("algebraic loops", str(c), [f"{c.source_var} depends directly on "
                                                f"{c.target_var}: a loop inside {c.source}"])
        try:
            order = gauss_seidel_order(loaded.system)
            add("algebraic loops", f"Gauss-Seidel order {' -> '.join(order)}", [])
        except AlgebraicLoopError as exc:
            if loaded.algorithm == "jacobi":  # the system's own scheme needs no order
                add("algebraic loops", f"none for {loaded.kind.upper()}'s jacobi (a "
                    f"Gauss-Seidel order has none: {exc})", [])
            else:
                add("algebraic loops", "Gauss-Seidel", [f"{exc} (jacobi runs it, with a step "
                                                        "of delay on each connection)"])
        if loaded.kind == "osp":
            add("OSP step sizes", "whole multiples of BaseStepSize", loaded.warnings)
    finally:
        loaded.close()
    return findings


def _cmd_check(args: argparse.Namespace) -> int:
    findings = system_check(args)
    if args.json:
        print(json.dumps(findings, indent=2))
    else:
        for f in findings:
            print(f"{'ok     ' if f['ok'] else 'PROBLEM'} {f['check']}: {f['what']}")
            for d in f["detail"]:
                print(f"          {d}")
    bad = sum(not f["ok"] for f in findings)
    print(f"{len(findings)} check(s), {bad} problem(s)", file=sys.stderr)
    return 1 if bad else 0


# ------------------------------------------------------------------------------ sweep
def _cmd_sweep(args: argparse.Namespace) -> int:
    from analysis.study.cosim_sweep import load_cosim_config, run_cosim_case

    config = load_cosim_config(args.config)
    return run_sweep_command(args, config, "cosim sweep", runner=run_cosim_case,
                             prepare=config.prepare)


# ------------------------------------------------------------------------------ parser
def add_cosim_commands(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``cosim`` and its subcommands to the ``cablecam`` parser (``cosim sweep`` with the
    runner flags of ``cablecam sweep``)."""
    kinds = ", ".join(sorted(KINDS))
    co = sub.add_parser("cosim", help="run, inspect, check or sweep any system of FMUs (SSP, "
                        "OSP system structure, FMU files)",
                        description=f"Co-simulate anyone's FMUs. SYSTEM: a file ending in {kinds}"
                        " (several .fmu files connected by --connect or --connections).")
    cmd = co.add_subparsers(dest="cosim_command", required=True)

    rn = cmd.add_parser("run", help="run a system; result.csv, result.json, result.png")
    _system_flags(rn)
    rn.add_argument("--stop", type=float, default=None, metavar="T",
                    help="stop time in s (default: the system's default experiment)")
    rn.add_argument("--step", type=positive_float, default=None, metavar="H",
                    help="base communication step in s (default: the system's, else fmpy's "
                    "automatic output interval)")
    rn.add_argument("--algorithm", choices=["gauss-seidel", "jacobi"], default=None,
                    help="coupling scheme (default: the system's, else gauss-seidel)")
    rn.add_argument("--set", action="append", metavar="SLAVE.VAR=VALUE",
                    help="a parameter or input start value (repeatable)")
    rn.add_argument("--record", default="outputs", metavar="outputs|all|SLAVE.VAR,...",
                    help="what result.csv holds: every output (default), all variables with a "
                    "value, or the names given")
    rn.add_argument("--rates", action="append", metavar="SLAVE=N",
                    help="SLAVE steps every N base steps (repeatable or comma-separated)")
    rn.add_argument("--rollback", action="store_true",
                    help="retry a failed step as two halves (needs FMU state get/set)")
    rn.add_argument("--real-time", dest="real_time", nargs="?", const=1.0, default=None,
                    type=positive_float, metavar="FACTOR",
                    help="pace the run to the wall clock, FACTOR wall seconds per simulated "
                    "second (default 1)")
    rn.add_argument("--out", default="out/cosim", help="output directory (default out/cosim)")
    rn.set_defaults(func=_cmd_run)

    inf = cmd.add_parser("info", help="slaves, variables, connections, stepping order and what "
                         "is refused")
    _system_flags(inf)
    inf.add_argument("--json", action="store_true", help="print it as JSON")
    inf.set_defaults(func=_cmd_info)

    ck = cmd.add_parser("check", help="validate without running: SSP schema, fmpy validate, "
                        "connections, algebraic loops")
    _system_flags(ck)
    ck.add_argument("--json", action="store_true", help="print the findings as JSON")
    ck.set_defaults(func=_cmd_check)

    sw = cmd.add_parser("sweep", help="grid or Monte Carlo over parameters of any system, on "
                        "Dask", description="Sweep a system's slave.variable parameters and inputs "
                        "(config: see docs/cosim.md); results.csv, "
                        "cases/<id>/metrics.json and summary.png in --out; run again to resume.")
    sw.add_argument("config", help="the sweep config (TOML)")
    sw.add_argument("--out", default="out/cosim-sweep", help="output directory")
    sweep_runner_flags(sw)
    sw.set_defaults(func=_cmd_sweep)
    return co
