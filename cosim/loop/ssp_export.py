"""A closed loop as an SSP 1.0 archive for third-party masters (``cablecam export-ssp``).

``closed_loop_ssp(opts, out_dir)`` writes ``out_dir/closed_loop.ssp``: the plant FMU, the
trajectory generator and every element of the loop exported as FMUs
(:mod:`cosim.loop.element_fmu`), their parameters, the connections, the default experiment (0 to
the path's end) and the communication step. Everything comes from the in-process loop of the
same options (:func:`cosim.loop.assembly.build_closed_loop`): its connection list is the SSP's,
its plant parameters and the elements' parameters and context are the SSP's parameters, so the
archive describes exactly the loop ``cablecam run`` simulates, whatever its elements.

All parameter sets get the one name ``cablecam`` (:data:`PARAMETER_SET`) by a small rewrite of
the SSD that ``cosim.engine.ssp.write_ssp`` produced (it names each set after its component):
Ecos applies only the parameter set named in ``init(parameter_set=...)``, so one shared name
lets it apply them all; our reader and libcosim (which takes each component's first set) do not
care.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

from lxml import etree

from cosim.engine.archive import write_zip
from cosim.engine.ssp import (
    NS,
    SSD_NAME,
    SspComponent,
    SspConnection,
    SspSystemDescription,
    validate_ssd,
    write_ssp,
)
from cosim.loop.assembly import build_closed_loop, plant_start_values
from cosim.loop.element_fmu import (
    element_fmu,
    fmu_parameter_values,
    trajectory_fmu,
    trajectory_parameter_values,
)
from cosim.loop.options import LoopOptions
from fmus import plant_fmu

__all__ = ["PARAMETER_SET", "SSP_NAME", "closed_loop_ssp"]

SSP_NAME = "closed_loop.ssp"
PARAMETER_SET = "cablecam"


def _rename_parameter_sets(path: Path, name: str) -> None:
    """Give every inline ParameterSet of the archive's SSD the name ``name``."""
    with zipfile.ZipFile(path) as zf:
        members = [(info.filename, (zf.read(info.filename), info.compress_type))
                   for info in zf.infolist()]
    root = etree.fromstring(dict(members)[SSD_NAME][0])
    for pset in root.iterfind(".//ssv:ParameterSet", NS):
        pset.set("name", name)
    data = etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)
    write_zip(path, [(member, (data, kind) if member == SSD_NAME else (content, kind))
                     for member, (content, kind) in members])


def closed_loop_ssp(opts: LoopOptions, out_dir: str | Path) -> Path:
    """Write ``out_dir/closed_loop.ssp`` for ``opts`` and return its path.

    Raises
    ------
    ValueError
        Options the loop refuses (they are checked before anything is written).
    """
    loop = build_closed_loop(opts)  # the wiring, the equilibrium and the elements as they run
    try:
        connections = tuple(SspConnection(c.source, c.source_var, c.target, c.target_var)
                            for c in loop.system.connections)
        params = {"plant": plant_start_values(opts, loop.equilibrium),
                  "traj": trajectory_parameter_values(opts.waypoints, opts.durations,
                                                      opts.planner),
                  **{slot: fmu_parameter_values(el) for slot, el in loop.elements.items()}}
        fmu_files = {"plant": plant_fmu(), "traj": trajectory_fmu(),
                     **{slot: element_fmu(type(el)) for slot, el in loop.elements.items()}}
        slaves = list(loop.system.slaves)
    finally:
        loop.close()
    sources = {slave: f"resources/{fmu_files[slave].name}" for slave in slaves}
    files = {sources[slave]: fmu_files[slave] for slave in slaves}
    description = SspSystemDescription(
        "cablecam_closed_loop",
        tuple(SspComponent(name, sources[name], params[name]) for name in slaves),
        connections, (0.0, opts.stop_time), float(opts.step))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = write_ssp(out / SSP_NAME, description, files)
    _rename_parameter_sets(path, PARAMETER_SET)
    errors = validate_ssd(path)
    if errors:
        raise RuntimeError(f"{path} does not validate: " + "; ".join(errors))
    return path
