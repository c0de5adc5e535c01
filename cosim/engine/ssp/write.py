"""Writing an :class:`SspSystemDescription` as an SSP 1.0 archive: the SSD built from the
description and the FMUs' variables, validated, zipped with the FMUs."""

from __future__ import annotations

import math
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any
from urllib.parse import quote

from lxml import etree

from cosim.engine.archive import write_zip
from cosim.engine.ssp.description import (
    ANNOTATION_NS,
    ANNOTATION_TYPE,
    FMU_TYPE,
    NS,
    SSD_NAME,
    SSD_NS,
    FilePath,
    SspSystemDescription,
)
from cosim.engine.ssp.files import relative_uri
from cosim.engine.ssp.validate import validation_errors
from cosim.engine.ssp.variables import FmuVariables, check_connection, encode_value, format_double

__all__ = ["write_ssp"]


def _archive_sources(description: SspSystemDescription,
                     fmu_files: Mapping[str, FilePath]) -> dict[str, tuple[str, Path]]:
    """Component name -> (archive member, local FMU file)."""
    result: dict[str, tuple[str, Path]] = {}
    members: dict[str, Path] = {}
    for comp in description.components:
        where = f"component '{comp.name}'"
        if comp.source in fmu_files:
            member, file = comp.source, Path(fmu_files[comp.source])
            rel = relative_uri(quote(member, safe="/"), where)
            if ".." in rel.parts or rel.as_posix() == SSD_NAME or "\\" in member:
                raise ValueError(f"{where}: source '{member}' is not a path inside the archive")
            member = rel.as_posix()
        elif Path(comp.source).is_absolute() and Path(comp.source).is_file():
            file = Path(comp.source)  # as returned by read_ssp
            member = f"resources/{file.name}"
        else:
            raise ValueError(f"{where}: no FMU file for source '{comp.source}' (give it in "
                             "fmu_files, keyed by the source)")
        if not file.is_file():
            raise FileNotFoundError(f"{where}: FMU file {file} not found")
        if members.setdefault(member, file.resolve()) != file.resolve():
            raise ValueError(f"{where}: '{member}' already holds another FMU")
        result[comp.name] = (member, file)
    return result


_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _base_unit(base: Any) -> tuple[tuple[int, ...], float, float]:
    """fmpy BaseUnit as a comparable value (fmpy's class compares by identity)."""
    return (tuple(int(getattr(base, e)) for e in _BASE_UNITS), float(base.factor),
            float(base.offset))


def _sub(parent: etree._Element, ns: str, tag: str, **attrib: str) -> etree._Element:
    return etree.SubElement(parent, f"{{{NS[ns]}}}{tag}", attrib)


def _build_ssd(description: SspSystemDescription, members: Mapping[str, str],
               fmus: Mapping[str, FmuVariables]) -> etree._Element:
    root = etree.Element(f"{{{SSD_NS}}}SystemStructureDescription", nsmap=NS,
                         version="1.0", name=description.name, generationTool="cablecam")
    system = _sub(root, "ssd", "System", name=description.name)

    # connectors: the variables used in connections, in order of first use
    used: dict[str, dict[str, None]] = {c.name: {} for c in description.components}
    for con in description.connections:
        used[con.start_element][con.start_connector] = None
        used[con.end_element][con.end_connector] = None
    units: dict[str, Any] = {}

    elements = _sub(system, "ssd", "Elements") if description.components else None
    for comp in description.components:
        fmu = fmus[comp.name]
        el = _sub(elements, "ssd", "Component", name=comp.name, type=FMU_TYPE,
                  source=quote(members[comp.name], safe="/"), implementation="CoSimulation")
        if used[comp.name]:
            connectors = _sub(el, "ssd", "Connectors")
            for vname in used[comp.name]:
                var = fmu.variables[vname]
                c = _sub(connectors, "ssd", "Connector", name=vname, kind=var.causality)
                kind = fmu.ssp_type(var, f"connector '{comp.name}.{vname}'")
                if kind == "Enumeration":
                    raise ValueError(f"connector '{comp.name}.{vname}': Enumeration connectors "
                                     "are not supported")
                t = _sub(c, "ssc", kind)
                unit = fmu.unit(var)
                base = fmu.units[unit].baseUnit if unit in fmu.units else None
                if kind == "Real" and base is not None:  # else the FMU's own unit applies
                    t.set("unit", unit)
                    if units.setdefault(unit, _base_unit(base)) != _base_unit(base):
                        raise ValueError(f"unit '{unit}' is defined differently by the FMUs")
        if comp.parameters:
            binding = _sub(_sub(el, "ssd", "ParameterBindings"), "ssd", "ParameterBinding")
            pset = _sub(_sub(binding, "ssd", "ParameterValues"), "ssv", "ParameterSet",
                        version="1.0", name=comp.name)
            plist = _sub(pset, "ssv", "Parameters")
            for vname, value in comp.parameters.items():
                where = f"component '{comp.name}', parameter '{vname}'"
                var = fmu.variable(vname, where)
                if not fmu.settable(var):
                    raise ValueError(f"{where}: variable is not settable before initialization "
                                     f"({var.causality}, {var.variability})")
                ptype, text = encode_value(value, fmu.ssp_type(var, where), where)
                _sub(_sub(plist, "ssv", "Parameter", name=vname), "ssv", ptype, value=text)

    if description.connections:
        connections = _sub(system, "ssd", "Connections")
        for con in description.connections:
            _sub(connections, "ssd", "Connection", startElement=con.start_element,
                 startConnector=con.start_connector, endElement=con.end_element,
                 endConnector=con.end_connector)

    if units:
        units_el = _sub(root, "ssd", "Units")
        for uname, (exponents, factor, offset) in units.items():
            b = _sub(_sub(units_el, "ssc", "Unit", name=uname), "ssc", "BaseUnit")
            for exp, n in zip(_BASE_UNITS, exponents, strict=True):
                if n:
                    b.set(exp, str(n))
            if factor != 1.0:
                b.set("factor", format_double(factor))
            if offset != 0.0:
                b.set("offset", format_double(offset))

    if description.default_experiment is not None:
        start, stop = description.default_experiment
        _sub(root, "ssd", "DefaultExperiment", startTime=format_double(start),
             stopTime=format_double(stop))
    if description.step_size is not None:
        ann = _sub(_sub(root, "ssd", "Annotations"), "ssc", "Annotation", type=ANNOTATION_TYPE)
        etree.SubElement(ann, f"{{{ANNOTATION_NS}}}Master", nsmap={"cc": ANNOTATION_NS},
                         stepSize=format_double(description.step_size))
    return root


def _check_description(description: SspSystemDescription) -> None:
    names = [c.name for c in description.components]
    for name in names:
        if not name or names.count(name) > 1:
            raise ValueError(f"component names must be unique and non-empty: {name!r}")
    if not description.name:
        raise ValueError("the system needs a name")
    if description.default_experiment is not None:
        start, stop = description.default_experiment
        if not (math.isfinite(start) and math.isfinite(stop) and start < stop):
            raise ValueError(f"default experiment ({start}, {stop}): need finite start < stop")
    step = description.step_size
    if step is not None and not (math.isfinite(step) and step > 0):
        raise ValueError(f"step size {step} must be a positive number")


def write_ssp(path: str | Path, description: SspSystemDescription,
              fmu_files: Mapping[str, FilePath]) -> Path:
    """Write a flat system of FMUs as an SSP 1.0 archive.

    The archive holds SystemStructure.ssd (one component per FMU instance with the connectors
    used in connections, typed and with units from the FMU; the connections; an inline
    ParameterSet per component; the default experiment; the step size as an
    ``org.cablecam.master`` annotation) and a copy of each FMU under its source path.

    Parameters
    ----------
    path : str or Path
        The ``.ssp`` file to write (replaced atomically).
    description : SspSystemDescription
        Component sources are archive paths such as ``"resources/plant.fmu"``; a source that
        is an absolute path of an existing FMU (as :func:`read_ssp` returns) is archived as
        ``resources/<file name>``.
    fmu_files : mapping of str to Path
        Local FMU file for each archive source (several components may share one source).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValueError
        Unknown components or variables in connections or parameters, wrong causality or
        type, a source without an FMU file, or an otherwise invalid description.
    FileNotFoundError
        An FMU file does not exist.
    """
    path = Path(path)
    _check_description(description)
    sources = _archive_sources(description, fmu_files)
    by_file: dict[Path, FmuVariables] = {}
    fmus: dict[str, FmuVariables] = {}
    for comp in description.components:
        file = sources[comp.name][1].resolve()
        if file not in by_file:
            by_file[file] = FmuVariables(file, f"component '{comp.name}'")
        fmus[comp.name] = by_file[file]
    driven: set[str] = set()
    for con in description.connections:
        check_connection(con, fmus, driven)

    root = _build_ssd(description, {n: m for n, (m, _) in sources.items()}, fmus)
    errors = validation_errors(root, SSD_NAME, lambda rel: None)
    if errors:  # e.g. names the schema refuses
        raise ValueError("the SSD would not validate:\n" + "\n".join(errors))
    data = etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)

    files = dict(sources.values())  # archive member -> local file, once each
    # the SSD deflated, the FMUs (zips themselves) stored
    write_zip(path, {SSD_NAME: data, **{member: (Path(file), zipfile.ZIP_STORED)
                                        for member, file in files.items()}})
    return path

