"""The FMU's XML: ``modelDescription.xml`` for FMI 2.0 and FMI 3.0 (the same variables, units and
structure; FMI 3.0 with its own value references) and FMI 3.0's ``buildDescription.xml``, all
from the variable table."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from fmus.build.codegen import fmi3_value_references, guid_of
from fmus.build.sources import c_sources
from fmus.table import Table, Variable, dependency_indices

GENERATION_TOOL = "cablecam fmus.build"

# SI base-unit exponents of every unit the table uses (for <UnitDefinitions>).
UNITS: dict[str, dict[str, int]] = {
    "m": {"m": 1}, "s": {"s": 1}, "kg": {"kg": 1}, "rad": {"rad": 1},
    "m/s": {"m": 1, "s": -1}, "m/s2": {"m": 1, "s": -2},
    "N": {"kg": 1, "m": 1, "s": -2}, "Pa": {"kg": 1, "m": -1, "s": -2},
    "kg/m": {"kg": 1, "m": -1}, "kg/m3": {"kg": 1, "m": -3}, "N.s/m": {"kg": 1, "s": -1},
    "kg.m2": {"kg": 1, "m": 2}, "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "rad/s": {"rad": 1, "s": -1}, "rad/s2": {"rad": 1, "s": -2},
    "J": {"kg": 1, "m": 2, "s": -2}, "W": {"kg": 1, "m": 2, "s": -3},
}


def _fmt(x: float | int | bool) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    return repr(x) if isinstance(x, int) else repr(float(x))


def _units_categories_experiment(root: ET.Element, table: Table) -> None:
    """``<UnitDefinitions>``, ``<LogCategories>`` and ``<DefaultExperiment>`` (same in FMI 2.0
    and 3.0)."""
    units = ET.SubElement(root, "UnitDefinitions")
    used = sorted({v.unit for v in table.variables if v.unit})
    for unit in used:
        if unit not in UNITS:
            raise ValueError(f"unit {unit!r} is missing from fmus.build.description.UNITS")
        u = ET.SubElement(units, "Unit", {"name": unit})
        ET.SubElement(u, "BaseUnit", {key: str(val) for key, val in UNITS[unit].items()})
    cats = ET.SubElement(root, "LogCategories")
    for name, text in (("logStatusError", "Errors: bad input, failed initialization, divergence"),
                       ("logStatusWarning", "Warnings"), ("logAll", "Everything, incl. statics")):
        ET.SubElement(cats, "Category", {"name": name, "description": text})
    ET.SubElement(root, "DefaultExperiment",
                  {"startTime": "0.0", "stopTime": "20.0", "stepSize": "0.001"})


def _initial_unknown(v: Variable) -> bool:
    return (v.causality == "output" or v.causality == "calculatedParameter" or v.state
            or bool(v.derivative_of))


def _variable_attributes(v: Variable, vr: int) -> dict[str, str]:
    """name, value reference, description, causality, variability and initial of a variable
    (the same in FMI 2.0 and 3.0; the value references differ)."""
    attrs = {"name": v.name, "valueReference": str(vr)}
    if v.description:
        attrs["description"] = v.description
    attrs["causality"] = v.causality
    attrs["variability"] = v.variability
    if v.initial:
        attrs["initial"] = v.initial
    return attrs


def _value_attributes(v: Variable) -> dict[str, str]:
    """unit, nominal, min, max and start of a variable as model-description attributes (the
    same in FMI 2.0 and 3.0)."""
    attrs: dict[str, str] = {}
    if v.unit:
        attrs["unit"] = v.unit
    if v.nominal is not None:
        attrs["nominal"] = _fmt(v.nominal)
    for key in ("min", "max"):
        val = getattr(v, key)
        if val is not None:
            attrs[key] = _fmt(val if v.type == "Real" else int(val))
    if v.start is not None and v.initial != "calculated":
        attrs["start"] = _fmt(v.start if v.type != "Real" else float(v.start))
    return attrs


def render_model_description(table: Table) -> str:
    """``modelDescription.xml`` (FMI 2.0, Model Exchange and Co-Simulation)."""
    m = table.model
    ident = m["identifier"]
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": ident, "guid": guid_of(table),
        "description": " ".join(m["description"].split()), "author": m.get("author", ""),
        "version": m.get("version", ""), "generationTool": GENERATION_TOOL,
        "variableNamingConvention": "structured", "numberOfEventIndicators": "0"})
    caps = {"modelIdentifier": ident, "canGetAndSetFMUstate": "true",
            "canSerializeFMUstate": "true", "providesDirectionalDerivative": "false"}
    me = ET.SubElement(root, "ModelExchange", {**caps, "completedIntegratorStepNotNeeded": "true"})
    cs = ET.SubElement(root, "CoSimulation", {
        **caps, "canHandleVariableCommunicationStepSize": "true"})
    for element in (me, cs):
        files = ET.SubElement(element, "SourceFiles")
        for name in c_sources(2):
            ET.SubElement(files, "File", {"name": name})
    _units_categories_experiment(root, table)
    mv = ET.SubElement(root, "ModelVariables")
    by_name = table.by_name()
    for v in table.variables:
        sv = ET.SubElement(mv, "ScalarVariable", _variable_attributes(v, v.vr))
        tattrs: dict[str, str] = {}
        if v.derivative_of:
            tattrs["derivative"] = str(by_name[v.derivative_of].index)
        tattrs.update(_value_attributes(v))
        ET.SubElement(sv, v.type, tattrs)
    ms = ET.SubElement(root, "ModelStructure")

    def unknown(parent: ET.Element, v: Variable, deps: bool = True) -> None:
        attrs = {"index": str(v.index)}
        found = dependency_indices(table, v) if deps else None
        if found is not None:
            attrs["dependencies"] = " ".join(map(str, found))
        ET.SubElement(parent, "Unknown", attrs)

    outputs = ET.SubElement(ms, "Outputs")
    for v in table.variables:
        if v.causality == "output":
            unknown(outputs, v)
    ders = ET.SubElement(ms, "Derivatives")
    for v in table.derivatives():
        unknown(ders, v)
    init = ET.SubElement(ms, "InitialUnknowns")
    for v in table.variables:
        if _initial_unknown(v):
            unknown(init, v, deps=False)
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


def render_model_description_3(table: Table) -> str:
    """``modelDescription.xml`` (FMI 3.0, Model Exchange and Co-Simulation): the same variables,
    units and structure as FMI 2.0's, with FMI 3.0 value references
    (:func:`fmi3_value_references`), the independent variable ``time`` and the FMI 2.0 GUID as
    ``instantiationToken``."""
    m = table.model
    ident = m["identifier"]
    vr3 = fmi3_value_references(table)
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": ident, "instantiationToken": guid_of(table),
        "description": " ".join(m["description"].split()), "author": m.get("author", ""),
        "version": m.get("version", ""), "generationTool": GENERATION_TOOL,
        "variableNamingConvention": "structured"})
    caps = {"modelIdentifier": ident, "canGetAndSetFMUState": "true",
            "canSerializeFMUState": "true", "providesDirectionalDerivatives": "false"}
    ET.SubElement(root, "ModelExchange", {**caps, "needsCompletedIntegratorStep": "false"})
    ET.SubElement(root, "CoSimulation", {
        **caps, "canHandleVariableCommunicationStepSize": "true", "hasEventMode": "false",
        "mightReturnEarlyFromDoStep": "false", "providesIntermediateUpdate": "false"})
    _units_categories_experiment(root, table)
    mv = ET.SubElement(root, "ModelVariables")
    ET.SubElement(mv, "Float64", {"name": "time", "valueReference": str(vr3["time"]),
                                  "causality": "independent", "variability": "continuous",
                                  "description": "Simulation time", "unit": "s"})
    by_name = table.by_name()
    for v in table.variables:
        attrs = _variable_attributes(v, vr3[v.name])
        if v.derivative_of:
            attrs["derivative"] = str(vr3[by_name[v.derivative_of].name])
        attrs.update(_value_attributes(v))
        ET.SubElement(mv, FMI3_TYPES[v.type], attrs)
    ms = ET.SubElement(root, "ModelStructure")

    def unknown(tag: str, v: Variable, deps: bool = True) -> None:
        attrs = {"valueReference": str(vr3[v.name])}
        found = dependency_indices(table, v) if deps else None
        if found is not None:  # FMI 3.0 lists dependencies by value reference
            attrs["dependencies"] = " ".join(
                str(vr3[table.variables[i - 1].name]) for i in found)
        ET.SubElement(ms, tag, attrs)

    for v in table.variables:
        if v.causality == "output":
            unknown("Output", v)
    for v in table.derivatives():
        unknown("ContinuousStateDerivative", v)
    for v in table.variables:
        if _initial_unknown(v):
            unknown("InitialUnknown", v, deps=False)
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def render_build_description(table: Table) -> str:
    """``sources/buildDescription.xml`` (FMI 3.0: how an importer compiles the sources)."""
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    config = ET.SubElement(root, "BuildConfiguration",
                           {"modelIdentifier": table.model["identifier"]})
    files = ET.SubElement(config, "SourceFileSet", {"language": "C11"})
    for name in c_sources(3):
        ET.SubElement(files, "SourceFile", {"name": name})
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"

