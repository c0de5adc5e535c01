"""Reading an SSP archive or a bare SSD into an :class:`SspSystemDescription`: the archive
extracted safely, the flat system's components, connections and parameter bindings checked
against the FMUs."""

from __future__ import annotations

import math
import shutil
import tempfile
import warnings
import zipfile
from collections.abc import Mapping
from pathlib import Path, PurePosixPath
from typing import Any

import fmpy.ssp.ssd as fmpy_ssd
from lxml import etree

from cosim.engine.ssp.description import (
    ANNOTATION_TYPE,
    FMU_TYPE,
    NS,
    PARAMETER_SET_TYPE,
    SSV_NS,
    ParameterValue,
    SspComponent,
    SspConnection,
    SspSystemDescription,
    SspWarning,
)
from cosim.engine.ssp.files import open_ssd, relative_uri
from cosim.engine.ssp.validate import validation_errors
from cosim.engine.ssp.variables import FmuVariables, check_connection, decode_value

__all__ = ["extract_archive", "read_ssp"]

_TRANSFORMATIONS = ("LinearTransformation", "BooleanMappingTransformation",
                    "IntegerMappingTransformation", "EnumerationMappingTransformation")


def extract_archive(path: Path, extract_to: Path | None) -> Path:
    """Extract an SSP archive (refusing members that would land outside the target)."""
    with zipfile.ZipFile(path) as zf:
        for name in zf.namelist():
            member = PurePosixPath(name)
            if member.is_absolute() or ".." in member.parts or "\\" in name:
                raise ValueError(f"{path}: unsafe member name '{name}' in the archive")
        if extract_to is None:
            target = Path(tempfile.mkdtemp(prefix="cablecam-ssp-"))
        else:
            target = Path(extract_to)
            target.mkdir(parents=True, exist_ok=True)
        zf.extractall(target)
    return target.resolve()


def _resolve(base: Path, uri: str, where: str, contained: bool) -> Path:
    file = (base / relative_uri(uri, where)).resolve()
    if contained and not file.is_relative_to(base):
        raise ValueError(f"{where}: '{uri}' points outside the SSP")
    if not file.is_file():
        raise ValueError(f"{where}: '{uri}' not found")
    return file


def _binding_parameters(binding: etree._Element, base: Path, where: str, contained: bool,
                        validate: bool) -> list[tuple[str, Any]]:
    """(prefixed name, fmpy Parameter) of one ParameterBinding, in file order."""
    where = f"{where}, ParameterBinding (line {binding.sourceline})"
    btype = binding.get("type", PARAMETER_SET_TYPE)
    if btype != PARAMETER_SET_TYPE:
        raise ValueError(f"{where}: unsupported type '{btype}'")
    if binding.find("ssd:ParameterMapping", NS) is not None:
        raise ValueError(f"{where}: ParameterMapping is not supported")
    if binding.get("sourceBase", "SSD") != "SSD":
        raise ValueError(f"{where}: sourceBase='{binding.get('sourceBase')}' is not supported")
    values = binding.find("ssd:ParameterValues", NS)
    source = binding.get("source")
    sets = []
    if source is not None:
        if values is not None:
            raise ValueError(f"{where}: both a source and inline ParameterValues")
        file = _resolve(base, source, where, contained)
        try:
            sets.append(fmpy_ssd.read_ssv(str(file), validate=validate))
        except Exception as exc:
            raise ValueError(f"{where}: parameter file '{source}': {exc}") from exc
    elif values is not None:
        for child in values:
            if not isinstance(child.tag, str):  # comments
                continue
            if child.tag != f"{{{SSV_NS}}}ParameterSet":
                raise ValueError(f"{where}: unsupported ParameterValues content {child.tag}")
            sets.append(fmpy_ssd._get_parameter_set(child))  # fmpy's inline parser (private)
    prefix = binding.get("prefix", "")
    return [(prefix + p.name, p) for s in sets for p in s.parameters]


def _system_elements(system: etree._Element) -> list[etree._Element]:
    """The components of a flat system; ValueError for anything else."""
    if system is None:
        raise ValueError("no ssd:System in the SSD")
    sname = system.get("name")
    if system.find("ssd:SignalDictionaries", NS) is not None:
        raise ValueError(f"system '{sname}': signal dictionaries are not supported")
    elements = system.find("ssd:Elements", NS)
    components: list[etree._Element] = []
    names: set[str] = set()
    for el in [] if elements is None else elements:
        if not isinstance(el.tag, str):
            continue
        tag, name = etree.QName(el).localname, el.get("name")
        if tag == "System":
            raise ValueError(f"nested system '{name}' in system '{sname}' is not supported "
                             "(only flat systems of FMUs)")
        if tag != "Component":
            raise ValueError(f"{tag} '{name}' in system '{sname}' is not supported")
        ctype = el.get("type", FMU_TYPE)
        if ctype != FMU_TYPE:
            raise ValueError(f"component '{name}' has type '{ctype}'; only FMUs ({FMU_TYPE}) "
                             "are supported")
        if el.get("implementation", "any") == "ModelExchange":
            raise ValueError(f"component '{name}': implementation='ModelExchange' is not "
                             "supported (co-simulation only)")
        if name in names:
            raise ValueError(f"system '{sname}': duplicate component name '{name}'")
        names.add(name)
        components.append(el)
    return components


def _connections(system: etree._Element, fmus: Mapping[str, FmuVariables]) -> list[SspConnection]:
    result: list[SspConnection] = []
    driven: set[str] = set()
    for c in system.iterfind("ssd:Connections/ssd:Connection", NS):
        con = SspConnection(c.get("startElement"), c.get("startConnector"),
                            c.get("endElement"), c.get("endConnector"))
        if con.start_element is None or con.end_element is None:
            warnings.warn(f"connection {con}: system-level connector left out (only connections "
                          "between components are supported)", SspWarning, stacklevel=4)
            continue
        for t in _TRANSFORMATIONS:
            if c.find(f"ssc:{t}", NS) is not None:
                raise ValueError(f"connection {con}: {t} is not supported")
        check_connection(con, fmus, driven)
        result.append(con)
    return result


def _experiment(root: etree._Element) -> tuple[tuple[float, float] | None, float | None]:
    """Default experiment (start defaults to 0; None without a stop time) and step size."""
    experiment = None
    de = root.find("ssd:DefaultExperiment", NS)
    if de is not None and de.get("stopTime") is not None:
        experiment = (float(de.get("startTime", "0")), float(de.get("stopTime")))
    step = None
    for ann in root.iterfind(f"ssd:Annotations/ssc:Annotation[@type='{ANNOTATION_TYPE}']", NS):
        for child in ann:
            if isinstance(child.tag, str) and child.get("stepSize") is not None:
                step = float(child.get("stepSize"))
                if not (math.isfinite(step) and step > 0):
                    raise ValueError(f"{ANNOTATION_TYPE} annotation: stepSize {step} must be a "
                                     "positive number")
    return experiment, step


def read_ssp(path: str | Path, extract_to: Path | None = None, *,
             validate: bool = True) -> SspSystemDescription:
    """Read a flat system of FMUs from an SSP archive or a bare SSD file.

    Parameter bindings are applied: component-level ones (bare variable names) first, then the
    system-level ones (``<component>.<variable>`` names), later bindings overriding earlier ones;
    the binding's ``prefix`` is prepended to every name of its parameter set.

    Parameters
    ----------
    path : str or Path
        ``.ssp`` archive (zip with SystemStructure.ssd and resources/) or ``.ssd`` file (its
        sources are then relative to its folder).
    extract_to : Path, optional
        Where an archive is extracted (created when missing). Default: a new temporary
        directory that is *not* removed, since the returned FMU paths point into it. Ignored
        for a bare SSD.
    validate : bool
        Check the SSD and the parameter sets against the SSP 1.0 schema first.

    Returns
    -------
    SspSystemDescription
        Component sources are absolute paths of the FMUs on disk.

    Raises
    ------
    FileNotFoundError
        ``path`` does not exist.
    ValueError
        The file is not an SSP/SSD, is invalid, or uses an unsupported feature (the message
        names the element).

    Warns
    -----
    SspWarning
        For connections to system-level connectors and binding names that match no variable.
    """
    path = Path(path)
    root, label, load = open_ssd(path)
    if validate:
        errors = validation_errors(root, label, load)
        if errors:
            raise ValueError(f"{label} does not validate against SSP 1.0:\n" + "\n".join(errors))
    archive = zipfile.is_zipfile(path)
    base = extract_archive(path, extract_to) if archive else path.parent.resolve()
    try:
        return _read_system(root, base, archive, validate)
    except BaseException:
        if archive and extract_to is None:
            shutil.rmtree(base, ignore_errors=True)
        raise


def _read_system(root: etree._Element, base: Path, archive: bool,
                 validate: bool) -> SspSystemDescription:
    """The description of a parsed SSD whose files are under ``base``."""
    system = root.find("ssd:System", NS)
    elements = _system_elements(system)
    fmus: dict[str, FmuVariables] = {}
    by_file: dict[Path, FmuVariables] = {}
    sources: dict[str, Path] = {}
    for el in elements:
        name = el.get("name")
        where = f"component '{name}'"
        file = _resolve(base, el.get("source"), where, archive)
        if file not in by_file:
            by_file[file] = FmuVariables(file, where)
        fmus[name], sources[name] = by_file[file], file
        for c in el.iterfind("ssd:Connectors/ssd:Connector", NS):
            fmus[name].variable(c.get("name"), f"{where}, connector '{c.get('name')}'")

    # (component, variable name, fmpy Parameter, where) in order of precedence
    bindings: list[tuple[str, str, Any, str]] = []
    for el in elements:
        name = el.get("name")
        where = f"component '{name}'"
        for b in el.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            bindings += [(name, pname, p, where)
                         for pname, p in _binding_parameters(b, base, where, archive, validate)]
    swhere = f"system '{system.get('name')}'"
    for b in system.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        for pname, p in _binding_parameters(b, base, swhere, archive, validate):
            owner = max((n for n in fmus if pname.startswith(n + ".")), key=len, default=None)
            if owner is None:
                warnings.warn(f"{swhere}: parameter '{pname}' names no component; ignored",
                              SspWarning, stacklevel=3)
                continue
            bindings.append((owner, pname[len(owner) + 1:], p, f"{swhere} ('{owner}')"))

    parameters: dict[str, dict[str, ParameterValue]] = {n: {} for n in fmus}
    for owner, vname, p, where in bindings:
        fmu = fmus[owner]
        pwhere = f"{where}, parameter '{vname}'"
        var = fmu.variables.get(vname)
        if var is None:
            warnings.warn(f"{pwhere}: {fmu.path.name} has no such variable; ignored",
                          SspWarning, stacklevel=3)
            continue
        if not fmu.settable(var):
            raise ValueError(f"{pwhere}: variable is not settable before initialization "
                             f"({var.causality}, {var.variability})")
        parameters[owner][vname] = decode_value(p, fmu.ssp_type(var, pwhere), fmu.unit(var), pwhere)

    experiment, step = _experiment(root)
    return SspSystemDescription(
        name=root.get("name"),
        components=tuple(SspComponent(n, str(sources[n]), parameters[n]) for n in fmus),
        connections=tuple(_connections(system, fmus)),
        default_experiment=experiment,
        step_size=step,
    )

