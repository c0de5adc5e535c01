"""SSP 1.0 (System Structure and Parameterization): read and write flat systems of FMUs.

Independent of the master's classes: :func:`read_ssp` turns an ``.ssp`` archive (or a bare
``.ssd`` file) into an :class:`SspSystemDescription`, :func:`write_ssp` writes one back, and
:func:`validate_ssd` checks a ``SystemStructure.ssd`` against fmpy's bundled SSP 1.0 schema.

Supported subset (anything else raises ``ValueError`` naming the element):

* one flat system: FMU components (``application/x-fmu-sharedlibrary``, co-simulation)
  directly in the top-level system; no nested systems, no SSD/SSP components, no signal
  dictionaries;
* connections between component connectors without transformations; a connection must run
  from an FMU output to an FMU input of the same type;
* parameter bindings on a component or on the system, with inline ``ssv:ParameterSet`` values
  or an external ``.ssv`` file (``source=``, resolved against the SSD), with ``prefix``; no
  parameter mappings, no ``sourceBase="component"``; Real, Integer, Boolean and String values
  (no Enumeration or Binary), no unit conversion.

Connections to the system's own connectors (system-level inputs/outputs) are dropped with an
:class:`SspWarning`: the master only runs closed systems, and an FMU input fed from outside
keeps its start value. Binding names that match no variable are ignored with a warning too,
as the standard says (a typo in a parameter file thus only warns).

The step size is not part of SSP 1.0; it is stored in a top-level annotation of type
``org.cablecam.master`` (``<cc:Master stepSize="..."/>``), which third-party tools ignore.
"""

from __future__ import annotations

import copy
import math
import numbers
import os
import shutil
import tempfile
import warnings
import zipfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path, PurePosixPath
from typing import Any
from urllib.parse import quote, unquote, urlsplit

import fmpy.ssp.ssd as fmpy_ssd
import numpy as np
from fmpy import read_model_description
from lxml import etree

from cosim.engine.archive import write_zip
from cosim.errors import EngineError

__all__ = [
    "ParameterValue",
    "SspComponent",
    "SspConnection",
    "SspSystemDescription",
    "SspWarning",
    "read_ssp",
    "validate_ssd",
    "write_ssp",
]

ParameterValue = float | int | bool | str
FilePath = str | os.PathLike[str]

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
NS = {"ssd": SSD_NS, "ssc": SSC_NS, "ssv": SSV_NS}

SSD_NAME = "SystemStructure.ssd"
FMU_TYPE = "application/x-fmu-sharedlibrary"
PARAMETER_SET_TYPE = "application/x-ssp-parameter-set"
ANNOTATION_TYPE = "org.cablecam.master"
ANNOTATION_NS = "urn:org.cablecam:ssp:master"
SCHEMA_DIR = Path(fmpy_ssd.__file__).parent / "schema"

_TRANSFORMATIONS = ("LinearTransformation", "BooleanMappingTransformation",
                    "IntegerMappingTransformation", "EnumerationMappingTransformation")
# FMI variable types -> SSP types (FMI 3 names included for a clear error message later).
_SSP_TYPE = {"Real": "Real", "Float32": "Real", "Float64": "Real", "Integer": "Integer",
             "Int8": "Integer", "UInt8": "Integer", "Int16": "Integer", "UInt16": "Integer",
             "Int32": "Integer", "Boolean": "Boolean", "String": "String",
             "Enumeration": "Enumeration"}
_INT32 = (-(2**31), 2**31 - 1)  # range of xs:int (ssv:Integer)


class SspWarning(UserWarning):
    """Part of an SSP was left out (system-level connections, unmatched parameter names)."""


@dataclass(frozen=True)
class SspComponent:
    """An FMU instance of the system.

    Attributes
    ----------
    name : str
        Instance name, unique in the system.
    source : str
        FMU path inside the archive (``"resources/plant.fmu"``) when writing; when read, the
        absolute path of the FMU on disk.
    parameters : dict
        Start values by FMU variable name (float, int, bool or str, as the variable's type).
    """

    name: str
    source: str
    parameters: dict[str, ParameterValue] = field(default_factory=dict, hash=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "parameters", dict(self.parameters))


@dataclass(frozen=True)
class SspConnection:
    """``start_element.start_connector`` (an FMU output) feeds ``end_element.end_connector``
    (an FMU input)."""

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str

    def __str__(self) -> str:
        return (f"{self.start_element}.{self.start_connector} -> "
                f"{self.end_element}.{self.end_connector}")


@dataclass(frozen=True)
class SspSystemDescription:
    """A flat system of FMUs.

    Attributes
    ----------
    name : str
        Name of the system structure (also used for the top-level system).
    components : tuple of SspComponent
    connections : tuple of SspConnection
    default_experiment : (float, float) or None
        ``(start_time, stop_time)`` in s.
    step_size : float or None
        Communication step size of the master (s); kept in a cablecam annotation.
    """

    name: str
    components: tuple[SspComponent, ...]
    connections: tuple[SspConnection, ...] = ()
    default_experiment: tuple[float, float] | None = None
    step_size: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "components", tuple(self.components))
        object.__setattr__(self, "connections", tuple(self.connections))
        if self.default_experiment is not None:
            start, stop = self.default_experiment
            object.__setattr__(self, "default_experiment", (float(start), float(stop)))


# --------------------------------------------------------------------------------------------
# FMU variables

class _Fmu:
    """The variables of one FMU file, looked up by name."""

    def __init__(self, path: Path, where: str) -> None:
        try:
            md = read_model_description(str(path), validate=False)
        except Exception as exc:
            raise ValueError(f"{where}: cannot read the model description of {path}: {exc}") \
                from exc
        if md.coSimulation is None:
            raise ValueError(f"{where}: {path.name} has no co-simulation interface")
        self.path = path
        self.fmi_version = md.fmiVersion
        self.variables = {v.name: v for v in md.modelVariables}
        self.units = {u.name: u for u in md.unitDefinitions}

    def variable(self, name: str, where: str) -> Any:
        try:
            return self.variables[name]
        except KeyError:
            raise ValueError(f"{where}: {self.path.name} has no variable '{name}'") from None

    def ssp_type(self, var: Any, where: str) -> str:
        kind = _SSP_TYPE.get(var.type)
        if kind is None:
            raise ValueError(f"{where}: variable '{var.name}' has unsupported type {var.type}")
        return kind

    @staticmethod
    def unit(var: Any) -> str | None:
        if var.unit:
            return var.unit
        return var.declaredType.unit if var.declaredType is not None else None

    def settable(self, var: Any) -> bool:
        """Whether a start value may be set before initialization (SSP 1.0, 5.3.3)."""
        if self.fmi_version == "1.0":
            return var.causality == "input" or var.start is not None
        return var.variability != "constant" and var.initial in ("exact", "approx")


def _check_connection(con: SspConnection, fmus: Mapping[str, _Fmu], driven: set[str]) -> None:
    """Known components and variables, output -> input, same type, one driver per input."""
    where = f"connection {con}"
    for element in (con.start_element, con.end_element):
        if element not in fmus:
            raise ValueError(f"{where}: unknown component '{element}'")
    start_fmu, end_fmu = fmus[con.start_element], fmus[con.end_element]
    start = start_fmu.variable(con.start_connector, where)
    end = end_fmu.variable(con.end_connector, where)
    if start.causality != "output":
        raise ValueError(f"{where}: start '{con.start_element}.{con.start_connector}' is "
                         f"{start.causality}, not an output")
    if end.causality != "input":
        raise ValueError(f"{where}: end '{con.end_element}.{con.end_connector}' is "
                         f"{end.causality}, not an input")
    start_type, end_type = start_fmu.ssp_type(start, where), end_fmu.ssp_type(end, where)
    if start_type != end_type:
        raise ValueError(f"{where}: types differ ({start_type} -> {end_type})")
    key = f"{con.end_element}.{con.end_connector}"
    if key in driven:
        raise ValueError(f"{where}: input '{key}' is already connected")
    driven.add(key)


# --------------------------------------------------------------------------------------------
# parameter values

def _format_double(x: float) -> str:
    """xs:double literal (round-trips exactly)."""
    if math.isnan(x):
        return "NaN"
    if math.isinf(x):
        return "INF" if x > 0 else "-INF"
    return repr(float(x))


def _a(kind: str) -> str:
    return ("an " if kind[0] in "AEIOU" else "a ") + kind


def _encode(value: Any, kind: str, where: str) -> tuple[str, str]:
    """The ssv element name and value literal of ``value`` for a variable of SSP type ``kind``."""
    is_bool = isinstance(value, bool | np.bool_)
    if kind == "Real" and isinstance(value, numbers.Real) and not is_bool:
        return "Real", _format_double(float(value))
    if kind == "Integer" and isinstance(value, numbers.Integral) and not is_bool:
        if not _INT32[0] <= int(value) <= _INT32[1]:
            raise ValueError(f"{where}: {value} is outside the 32-bit Integer range")
        return "Integer", str(int(value))
    if kind == "Boolean" and is_bool:
        return "Boolean", "true" if value else "false"
    if kind == "String" and isinstance(value, str):
        return "String", value
    if kind == "Enumeration":
        raise ValueError(f"{where}: Enumeration parameters are not supported")
    raise ValueError(f"{where}: {value!r} ({type(value).__name__}) does not fit "
                     f"{_a(kind)} variable")


def _decode(parameter: Any, kind: str, unit: str | None, where: str) -> ParameterValue:
    """Typed value of an fmpy ``Parameter`` for a variable of SSP type ``kind``."""
    ptype, text = parameter.type, (parameter.value or "").strip()
    if ptype not in ("Real", "Integer", "Boolean", "String"):
        raise ValueError(f"{where}: {ptype or 'untyped'} parameter values are not supported")
    fits = {"Real": ("Real",), "Integer": ("Integer", "Real"), "Boolean": ("Boolean",),
            "String": ("String",)}
    if kind not in fits[ptype]:
        raise ValueError(f"{where}: {_a(ptype)} value does not fit {_a(kind)} variable")
    if ptype == "Real" and parameter.unit and unit and parameter.unit != unit:
        raise ValueError(f"{where}: unit '{parameter.unit}' differs from the variable's "
                         f"'{unit}' (no unit conversion)")
    try:
        if ptype == "Real":
            return float(text)
        if ptype == "Integer":
            return int(text) if kind == "Integer" else float(int(text))
        if ptype == "Boolean":
            return {"true": True, "1": True, "false": False, "0": False}[text]
    except (KeyError, ValueError) as exc:
        raise ValueError(f"{where}: bad {ptype} value '{text}'") from exc
    return parameter.value or ""


# --------------------------------------------------------------------------------------------
# files: archive or folder

class _MalformedXml(EngineError, ValueError):
    """A file that should be XML does not parse."""


def _parse_xml(data: bytes, label: str) -> etree._Element:
    try:
        return etree.fromstring(data, parser=etree.XMLParser(resolve_entities=False))
    except etree.XMLSyntaxError as exc:
        raise _MalformedXml(f"{label}: not well-formed XML: {exc}") from exc


def _is_ssd(root: etree._Element) -> bool:
    return root.tag == f"{{{SSD_NS}}}SystemStructureDescription"


def _relative_uri(uri: str, where: str) -> PurePosixPath:
    """The relative path of a same-package URI (no scheme, no fragment, no absolute path)."""
    parts = urlsplit(uri)
    if parts.scheme or parts.netloc or parts.fragment or parts.query:
        raise ValueError(f"{where}: only relative file URIs are supported, not '{uri}'")
    path = PurePosixPath(unquote(parts.path))
    if path.is_absolute() or not parts.path:
        raise ValueError(f"{where}: only relative file URIs are supported, not '{uri}'")
    return path


def _open_ssd(path: Path) -> tuple[etree._Element, str, Callable[[PurePosixPath], bytes | None]]:
    """SystemStructure.ssd of an archive or a bare SSD: its root, a label for messages and a
    loader of files relative to it (``None`` when missing)."""
    if not path.is_file():
        raise FileNotFoundError(f"no such file: {path}")
    if zipfile.is_zipfile(path):
        label = f"{path.name}/{SSD_NAME}"

        def load_member(rel: PurePosixPath) -> bytes | None:
            try:
                with zipfile.ZipFile(path) as zf:
                    name = rel.as_posix()
                    return zf.read(name) if name in zf.namelist() else None
            except (zipfile.BadZipFile, OSError) as exc:
                raise ValueError(f"{path}: damaged SSP archive: {exc}") from exc

        data = load_member(PurePosixPath(SSD_NAME))
        if data is None:
            raise ValueError(f"{path}: SSP archive without {SSD_NAME} at its root")
        return _parse_xml(data, label), label, load_member
    try:
        root = _parse_xml(path.read_bytes(), str(path))
    except _MalformedXml:
        root = None
    if root is None or not _is_ssd(root):
        raise ValueError(f"{path}: neither an SSP archive (zip) nor an SSD file "
                         "(ssd:SystemStructureDescription)")
    base = path.parent

    def load_file(rel: PurePosixPath) -> bytes | None:
        file = base / rel
        return file.read_bytes() if file.is_file() else None

    return root, path.name, load_file


@cache
def _schema(name: str) -> etree.XMLSchema:
    return etree.XMLSchema(etree.parse(str(SCHEMA_DIR / name)))


def _schema_messages(schema: etree.XMLSchema, doc: etree._Element, label: str) -> list[str]:
    if schema.validate(doc):
        return []
    return [f"{label}, line {e.line}: {e.message}" for e in schema.error_log]


def _validation_errors(root: etree._Element, label: str,
                       load: Callable[[PurePosixPath], bytes | None]) -> list[str]:
    """Schema errors of the SSD and of its inline and referenced parameter sets."""
    if not _is_ssd(root):
        return [f"{label}: root element is {root.tag}, not ssd:SystemStructureDescription"]
    errors = _schema_messages(_schema("SystemStructureDescription.xsd"), root, label)
    # The SSD schema takes ParameterValues content laxly (xs:any): check the sets on their own.
    ssv = _schema("SystemStructureParameterValues.xsd")
    for ps in root.iterfind(".//ssd:ParameterBinding/ssd:ParameterValues/ssv:ParameterSet", NS):
        errors += [m.replace(", line ", ", inline ParameterSet, line ", 1)  # copy keeps lines
                   for m in _schema_messages(ssv, copy.deepcopy(ps), label)]
    for binding in root.iterfind(".//ssd:ParameterBinding[@source]", NS):
        if binding.get("sourceBase", "SSD") != "SSD":
            continue
        try:
            rel = _relative_uri(binding.get("source"), label)
        except ValueError as exc:
            errors.append(str(exc))
            continue
        data = load(rel)
        if data is None:
            errors.append(f"{label}, line {binding.sourceline}: parameter file '{rel}' not found")
            continue
        try:
            errors += _schema_messages(ssv, _parse_xml(data, str(rel)), str(rel))
        except ValueError as exc:
            errors.append(str(exc))
    return errors


def validate_ssd(path: str | Path) -> list[str]:
    """Validate SystemStructure.ssd against fmpy's bundled SSP 1.0 schema (XSD 1.0).

    Inline ``ssv:ParameterSet`` elements and ``.ssv`` files referenced by parameter bindings are
    checked against the SSV schema too (the SSD schema itself skips them).

    Parameters
    ----------
    path : str or Path
        An ``.ssp`` archive or a bare ``.ssd`` file.

    Returns
    -------
    list of str
        Error messages with file and line; empty when valid.

    Raises
    ------
    FileNotFoundError
        ``path`` does not exist.
    ValueError
        ``path`` is neither an SSP archive nor an SSD file, or an archive has no
        SystemStructure.ssd.
    """
    path = Path(path)
    try:
        root, label, load = _open_ssd(path)
    except _MalformedXml as exc:  # an archive's SSD that does not parse
        return [str(exc)]
    return _validation_errors(root, label, load)


# --------------------------------------------------------------------------------------------
# reading

def _extract(path: Path, extract_to: Path | None) -> Path:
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
    file = (base / _relative_uri(uri, where)).resolve()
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


def _connections(system: etree._Element, fmus: Mapping[str, _Fmu]) -> list[SspConnection]:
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
        _check_connection(con, fmus, driven)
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
    root, label, load = _open_ssd(path)
    if validate:
        errors = _validation_errors(root, label, load)
        if errors:
            raise ValueError(f"{label} does not validate against SSP 1.0:\n" + "\n".join(errors))
    archive = zipfile.is_zipfile(path)
    base = _extract(path, extract_to) if archive else path.parent.resolve()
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
    fmus: dict[str, _Fmu] = {}
    by_file: dict[Path, _Fmu] = {}
    sources: dict[str, Path] = {}
    for el in elements:
        name = el.get("name")
        where = f"component '{name}'"
        file = _resolve(base, el.get("source"), where, archive)
        if file not in by_file:
            by_file[file] = _Fmu(file, where)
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
        parameters[owner][vname] = _decode(p, fmu.ssp_type(var, pwhere), fmu.unit(var), pwhere)

    experiment, step = _experiment(root)
    return SspSystemDescription(
        name=root.get("name"),
        components=tuple(SspComponent(n, str(sources[n]), parameters[n]) for n in fmus),
        connections=tuple(_connections(system, fmus)),
        default_experiment=experiment,
        step_size=step,
    )


# --------------------------------------------------------------------------------------------
# writing

def _archive_sources(description: SspSystemDescription,
                     fmu_files: Mapping[str, FilePath]) -> dict[str, tuple[str, Path]]:
    """Component name -> (archive member, local FMU file)."""
    result: dict[str, tuple[str, Path]] = {}
    members: dict[str, Path] = {}
    for comp in description.components:
        where = f"component '{comp.name}'"
        if comp.source in fmu_files:
            member, file = comp.source, Path(fmu_files[comp.source])
            rel = _relative_uri(quote(member, safe="/"), where)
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
               fmus: Mapping[str, _Fmu]) -> etree._Element:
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
                ptype, text = _encode(value, fmu.ssp_type(var, where), where)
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
                b.set("factor", _format_double(factor))
            if offset != 0.0:
                b.set("offset", _format_double(offset))

    if description.default_experiment is not None:
        start, stop = description.default_experiment
        _sub(root, "ssd", "DefaultExperiment", startTime=_format_double(start),
             stopTime=_format_double(stop))
    if description.step_size is not None:
        ann = _sub(_sub(root, "ssd", "Annotations"), "ssc", "Annotation", type=ANNOTATION_TYPE)
        etree.SubElement(ann, f"{{{ANNOTATION_NS}}}Master", nsmap={"cc": ANNOTATION_NS},
                         stepSize=_format_double(description.step_size))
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
    by_file: dict[Path, _Fmu] = {}
    fmus: dict[str, _Fmu] = {}
    for comp in description.components:
        file = sources[comp.name][1].resolve()
        if file not in by_file:
            by_file[file] = _Fmu(file, f"component '{comp.name}'")
        fmus[comp.name] = by_file[file]
    driven: set[str] = set()
    for con in description.connections:
        _check_connection(con, fmus, driven)

    root = _build_ssd(description, {n: m for n, (m, _) in sources.items()}, fmus)
    errors = _validation_errors(root, SSD_NAME, lambda rel: None)
    if errors:  # e.g. names the schema refuses
        raise ValueError("the SSD would not validate:\n" + "\n".join(errors))
    data = etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)

    files = dict(sources.values())  # archive member -> local file, once each
    # the SSD deflated, the FMUs (zips themselves) stored
    write_zip(path, {SSD_NAME: data, **{member: (Path(file), zipfile.ZIP_STORED)
                                        for member, file in files.items()}})
    return path

