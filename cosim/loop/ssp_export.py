"""The closed loop as an SSP 1.0 archive for third-party masters: ``cablecam export-ssp``.

``closed_loop_ssp(opts, out_dir)`` writes ``out_dir/closed_loop.ssp``: the plant FMU and the
trajectory, controller and observer exported as FMUs (:mod:`cosim.export`), their parameters,
the connections, the default experiment (0 to the path's end) and the communication step.
Everything comes from the in-process loop of the same options
(:func:`cosim.loop.assembly.build_closed_loop`): its connection list is the SSP's, its plant
parameters and initial equilibrium are the SSP's parameters, so the archive describes exactly
the loop ``cablecam run`` simulates. The Python disturbance slaves (gust, speed noise, torque
disturbance) are not exported; options that need them are refused.

All parameter sets get the one name ``cablecam`` (:data:`PARAMETER_SET`) by a small rewrite of
the SSD that ``cosim.engine.ssp.write_ssp`` produced (it names each set after its component): Ecos
applies only the parameter set named in ``init(parameter_set=...)``, so one shared name lets it
apply them all; our reader and libcosim (which takes each component's first set) do not care.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np
from lxml import etree

from cosim.engine.fmu_export import export_fmus
from cosim.engine.ssp import (
    NS,
    SSD_NAME,
    SspComponent,
    SspConnection,
    SspSystemDescription,
    validate_ssd,
    write_ssp,
)
from cosim.loop.assembly import LoopOptions, build_closed_loop, observer_psi, plant_parameters
from cosim.loop.codec import format_numbers, format_points
from cosim.loop.plant import per_axis, per_cable
from fmus import plant_fmu

__all__ = ["PARAMETER_SET", "SSP_NAME", "add_command", "closed_loop_ssp", "component_parameters"]

SSP_NAME = "closed_loop.ssp"
PARAMETER_SET = "cablecam"
#: the loop's slaves that are exported, and the FMU role of each
EXPORTED = {"traj": "trajectory", "ctrl": "controller", "obs": "observer"}


def _check_exportable(opts: LoopOptions) -> None:
    extra = [name for name, on in (("gust", opts.gust), ("noise", opts.noise),
                                   ("torque_disturbance", opts.torque_disturbance)) if on]
    if extra:
        raise ValueError(f"options {extra} need Python disturbance slaves that are not exported "
                         "as FMUs; export the loop without them (set them to 0)")


def component_parameters(opts: LoopOptions, equilibrium: dict) -> dict[str, dict[str, object]]:
    """The SSP parameters of each component for ``opts``, given the plant's initial
    ``equilibrium`` (``tau_hold`` and ``L0`` as from :meth:`cosim.loop.plant.Plant.equilibrium`)."""
    waypoints = np.asarray(opts.waypoints, dtype=float)
    start = dict(zip(per_axis("r_start[{k}]"), map(float, waypoints[0]), strict=True))
    nominal = {"cable_rho": float(opts.cable_density), **start}
    tau_hold = [float(v) for v in equilibrium["tau_hold"]]
    return {
        "plant": {**plant_parameters(opts),
                  **dict(zip(per_cable("motor[{i}].tau"), tau_hold, strict=True))},
        "traj": {"waypoints": format_points(waypoints),
                 "durations": format_numbers(opts.durations), "planner": str(opts.planner)},
        "ctrl": {**nominal, "step": float(opts.step), "bandwidth": float(opts.bandwidth),
                 "winch_damping": 0.02 if opts.winch_damping is None
                 else float(opts.winch_damping),
                 "cable_weight": bool(opts.cable_weight_feedforward),
                 "measure": str(opts.measure), "platform_psi": float(opts.platform_psi or 0.0),
                 **dict(zip(per_cable("tau_hold[{i}]"), tau_hold, strict=True)),
                 **dict(zip(per_cable("L0_start[{i}]"), map(float, equilibrium["L0"]),
                            strict=True))},
        "obs": {**nominal, "step": float(opts.step), "psi": observer_psi(opts),
                "enabled": bool(opts.dob)},
    }


def _rename_parameter_sets(path: Path, name: str) -> None:
    """Give every inline ParameterSet of the archive's SSD the name ``name``."""
    with zipfile.ZipFile(path) as zf:
        members = {info.filename: (info, zf.read(info.filename)) for info in zf.infolist()}
    root = etree.fromstring(members[SSD_NAME][1])
    for pset in root.iterfind(".//ssv:ParameterSet", NS):
        pset.set("name", name)
    data = etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        with zipfile.ZipFile(tmp, "w") as zf:
            for member, (info, content) in members.items():
                zf.writestr(info, data if member == SSD_NAME else content)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def closed_loop_ssp(opts: LoopOptions, out_dir: str | Path) -> Path:
    """Write ``out_dir/closed_loop.ssp`` for ``opts`` and return its path.

    Raises
    ------
    ValueError
        Options that cannot be exported (disturbance slaves) or are invalid (the in-process
        loop refuses them first: unknown planner, mismatched durations, psi, ...).
    """
    _check_exportable(opts)
    system, _, facts = build_closed_loop(opts)  # validates opts; the wiring and the facts
    try:
        connections = tuple(SspConnection(c.source, c.source_var, c.target, c.target_var)
                            for c in system.connections)
        slaves = list(system.slaves)
    finally:
        system.close()
    if sorted(slaves) != sorted(["plant", *EXPORTED]):
        raise ValueError(f"the loop has slaves {slaves}; only plant, traj, ctrl and obs can "
                         "be exported")
    fmu_paths = export_fmus()
    files = {"resources/CablePlatform.fmu": plant_fmu()}
    files.update({f"resources/{fmu_paths[role].name}": fmu_paths[role]
                  for role in EXPORTED.values()})
    sources = {"plant": "resources/CablePlatform.fmu",
               **{slave: f"resources/{fmu_paths[role].name}" for slave, role in EXPORTED.items()}}
    params = component_parameters(opts, facts["equilibrium"])
    description = SspSystemDescription(
        "cablecam_closed_loop",
        tuple(SspComponent(name, sources[name], params[name]) for name in slaves),
        connections, (0.0, float(np.sum(opts.durations))), float(opts.step))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = write_ssp(out / SSP_NAME, description, files)
    _rename_parameter_sets(path, PARAMETER_SET)
    errors = validate_ssd(path)
    if errors:
        raise RuntimeError(f"{path} does not validate: " + "; ".join(errors))
    return path


# ------------------------------------------------------------------------------ command line

def _cmd_export_ssp(args: argparse.Namespace) -> int:
    from analysis.study.run import options_from_args

    path = closed_loop_ssp(options_from_args(args), args.out)
    print(f"wrote {path} (plant FMU, trajectory, controller and observer FMUs; step "
          f"{args.step:g} s; parameter set '{PARAMETER_SET}')")
    return 0


def add_command(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``export-ssp`` to the ``cablecam`` subcommands ``sub``; its ``func`` takes the parsed
    arguments and returns the exit code (ValueError for bad input)."""
    from cosim.robot.trajectory import PLANNERS

    ex = sub.add_parser("export-ssp", help="write the closed loop as an SSP 1.0 archive "
                        "(plant FMU + trajectory, controller and observer FMUs) for "
                        "third-party masters")
    ex.add_argument("--planner", choices=PLANNERS, default="quintic")
    ex.add_argument("--dob", action=argparse.BooleanOptionalAction, default=True,
                    help="disturbance observer on (default) or off")
    ex.add_argument("--psi", type=float, default=None,
                    help="observer time constant (s); default by cable density as in run")
    ex.add_argument("--nodes", type=int, default=10, help="lumped nodes per cable")
    ex.add_argument("--step", type=float, default=1e-3, help="communication step (s)")
    ex.add_argument("--waypoints", help='"x,y,z;x,y,z;..." from start to end')
    ex.add_argument("--durations", help='"10,5,5": one duration per edge')
    ex.add_argument("--cable-density", type=float, default=0.456, metavar="KG_PER_M")
    ex.add_argument("--out", default="out/ssp", help="output directory (closed_loop.ssp)")
    ex.set_defaults(func=_cmd_export_ssp)
    return ex
