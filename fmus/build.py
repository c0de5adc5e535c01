"""Build the CablePlatform FMU (binary and source) from its C sources and the variable table.

Generated from ``CablePlatform/variables.toml``: ``variables.h`` (value-reference macros),
``variables.c`` (names, start values, kinds, ranges) and ``modelDescription.xml``. The binary is
compiled with the system C compiler; the FMI headers come from fmpy's bundled copy. One table,
one ``model.c`` and one shared glue (``glue.c``) serve both interface versions: ``fmi2.c`` makes
the FMI 2.0 FMU, ``fmi3.c`` the FMI 3.0 one (each Model Exchange and Co-Simulation in one binary).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
import xml.etree.ElementTree as ET
from pathlib import Path

from cosim.engine.archive import write_zip
from cosim.errors import CablecamError
from fmus.table import Table, Variable, dependency_indices, load_table

SOURCE_DIR = Path(__file__).with_name("CablePlatform")
FMI_VERSIONS = (2, 3)
C_HEADERS = ("model.h", "statics.h", "glue.h", "variables.h")
# The chain statics alone, as a shared library for controllers (cosim/robot/cable_statics.py).
STATICS_SOURCES = ("statics.c",)
STATICS_HEADERS = ("statics.h",)
# The loop elements' per-step arithmetic (one pose's tension distribution, the observer's
# filters), as a shared library (cosim/robot/kernels.py).
KERNEL_DIR = Path(__file__).with_name("kernels")
KERNEL_SOURCES = ("kernels.c",)
KERNEL_HEADERS = ("kernels.h",)
# The cables' inverse dynamics for controllers (cosim/robot/cable_dynamics.py): the FMU's own
# model.c with the kernel around it, and the generated variable table (variables.c).
DYNAMICS_SOURCES = ("cable_dynamics.c", "model.c", "statics.c")
DYNAMICS_HEADERS = ("cable_dynamics.h", "model.h", "statics.h")
# -pthread: the glue's instance registry is guarded by a mutex. -O3 -fno-math-errno: sqrt
# inline (no errno path) and more inlining, ~18 % off the plant's step in the closed loop with
# the same bits (IEEE operations unchanged: never -ffast-math, nor -march=native, which would
# bring FMA contraction and a machine-bound binary). -ffp-contract=off: no a*b+c fused into one
# rounding, as GCC does in ISO C mode anyway; clang fuses by default, so without it the same
# sources would give other bits with CC=clang
CFLAGS = ("-std=c11", "-O3", "-fno-math-errno", "-ffp-contract=off", "-Wall", "-Wextra",
          "-Wpedantic", "-Werror", "-fvisibility=hidden", "-fPIC", "-pthread")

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

# Kinds of Real variables, as the C glue checks who may set what (must match model.h).
KIND = {"parameter": 0, "calculatedParameter": 1, "input": 2, "state": 3, "computed": 4}


class BuildError(CablecamError, RuntimeError):
    """The FMU could not be built (compiler missing or failing)."""


def check_fmi_version(fmi_version: int) -> int:
    """``fmi_version`` if it is one this FMU is built for (2 or 3), else a ValueError."""
    if fmi_version not in FMI_VERSIONS:
        raise ValueError(f"fmi_version must be 2 or 3 (FMI 2.0 or FMI 3.0), got {fmi_version!r}")
    return fmi_version


def c_sources(fmi_version: int = 2) -> tuple[str, ...]:
    """The C files compiled into the FMU of one FMI version (``variables.c`` is generated)."""
    return ("model.c", "statics.c", "glue.c", f"fmi{check_fmi_version(fmi_version)}.c",
            "variables.c")


def fmi3_value_references(table: Table) -> dict[str, int]:
    """FMI 3.0 value references, unique over all variables (FMI 2.0's are unique per type):
    the Reals keep theirs, the independent variable ``time`` follows them, then the Integers,
    then the Booleans (each in table order)."""
    n = {t: sum(v.type == t for v in table.variables) for t in ("Real", "Integer")}
    base = {"Real": 0, "Integer": n["Real"] + 1, "Boolean": n["Real"] + 1 + n["Integer"]}
    out = {v.name: base[v.type] + v.vr for v in table.variables}
    out["time"] = n["Real"]
    return out


def _kind(v: Variable) -> int:
    if v.state:
        return KIND["state"]
    if v.causality in ("parameter", "calculatedParameter", "input"):
        return KIND[v.causality]
    return KIND["computed"]


def _c_double(x: float | None, default: str) -> str:
    if x is None:
        return default
    return repr(float(x))


def guid_of(table: Table) -> str:
    """A GUID that changes whenever the variable table (or its dimensions) changes."""
    text = repr((table.dims,
                 [(v.name, v.type, v.vr, v.causality, v.start) for v in table.variables]))
    return "{" + str(uuid.UUID(hashlib.md5(text.encode()).hexdigest())) + "}"


def render_header(table: Table) -> str:
    """``variables.h``: dimensions, counts and one value-reference macro per table row."""
    d = table.dims
    counts = {t: sum(v.type == t for v in table.variables) for t in ("Real", "Integer", "Boolean")}
    lines = [
        "/* Generated by fmus/build.py from variables.toml: do not edit. */",
        "#ifndef CABLEPLATFORM_VARIABLES_H", "#define CABLEPLATFORM_VARIABLES_H", "",
        f'#define MODEL_GUID "{guid_of(table)}"',
        f"#define N_CABLES {d['i']}", f"#define N_AXES {d['k']}",
        f"#define N_MAX_NODES {d['max_nodes']}",
        f"#define N_REALS {counts['Real']}", f"#define N_INTEGERS {counts['Integer']}",
        f"#define N_BOOLEANS {counts['Boolean']}", f"#define N_STATES {len(table.states())}", "",
        "/* FMI 3.0 value references (fmi3_value_references): time, then Integers, Booleans */",
        *_fmi3_bases(table), "",
        "/* value references; indices are zero-based: i = cable, j = node, k = axis */",
    ]
    stride = {"i": d["i"], "j": d["max_nodes"], "k": d["k"]}
    for g in table.groups:
        if not g.letters:
            lines.append(f"#define VR_{g.c_name} {g.base_vr}")
            continue
        args = ",".join(g.letters)
        expr = ""
        for pos, letter in enumerate(g.letters):
            expr = f"({letter})" if pos == 0 else f"({expr})*{stride[letter]}+({letter})"
        lines.append(f"#define VR_{g.c_name}({args}) ({g.base_vr}+{expr})")
    lines += [
        "", "extern const char *const REAL_NAMES[N_REALS];",
        "extern const char *const INTEGER_NAMES[N_INTEGERS];",
        "extern const char *const BOOLEAN_NAMES[N_BOOLEANS];",
        "extern const double REAL_START[N_REALS];", "extern const double REAL_MIN[N_REALS];",
        "extern const double REAL_MAX[N_REALS];", "extern const unsigned char REAL_KIND[N_REALS];",
        "extern const int INTEGER_START[N_INTEGERS];", "extern const int INTEGER_MIN[N_INTEGERS];",
        "extern const int INTEGER_MAX[N_INTEGERS];",
        "extern const unsigned char INTEGER_KIND[N_INTEGERS];",
        "extern const unsigned char BOOLEAN_KIND[N_BOOLEANS];",
        "extern const unsigned int STATE_VR[N_STATES];",
        "extern const unsigned int DERIVATIVE_VR[N_STATES];",
        "extern const double STATE_NOMINAL[N_STATES];",
        "", "#endif", "",
    ]
    return "\n".join(lines)


def _fmi3_bases(table: Table) -> list[str]:
    vr3 = fmi3_value_references(table)
    first = {t: min((vr3[v.name] for v in table.variables if v.type == t), default=None)
             for t in ("Integer", "Boolean")}
    # with no variable of a type its base is where it would start (nothing is ever in range)
    integer_base = first["Integer"] if first["Integer"] is not None else vr3["time"] + 1
    boolean_base = (first["Boolean"] if first["Boolean"] is not None
                    else integer_base + sum(v.type == "Integer" for v in table.variables))
    return [f"#define FMI3_VR_TIME {vr3['time']}u", f"#define FMI3_VR_INTEGER_BASE {integer_base}u",
            f"#define FMI3_VR_BOOLEAN_BASE {boolean_base}u"]


def _c_array(ctype: str, name: str, items: list[str], per_line: int = 6) -> str:
    if not items:
        items = ["0"]
    rows = [", ".join(items[n:n + per_line]) for n in range(0, len(items), per_line)]
    return f"const {ctype} {name}[] = {{\n    " + ",\n    ".join(rows) + "\n};\n"


def render_tables(table: Table) -> str:
    """``variables.c``: names, start values, ranges and kinds, indexed by value reference."""
    by_type = {t: [v for v in table.variables if v.type == t]
               for t in ("Real", "Integer", "Boolean")}
    reals, ints, bools = by_type["Real"], by_type["Integer"], by_type["Boolean"]
    by_name = table.by_name()
    out = ["/* Generated by fmus/build.py from variables.toml: do not edit. */",
           "#include <math.h>", '#include "variables.h"', ""]
    out.append(_c_array("char *const", "REAL_NAMES", [f'"{v.name}"' for v in reals], 3))
    out.append(_c_array("char *const", "INTEGER_NAMES", [f'"{v.name}"' for v in ints], 3))
    out.append(_c_array("char *const", "BOOLEAN_NAMES", [f'"{v.name}"' for v in bools], 3))
    out.append(_c_array("double", "REAL_START", [_c_double(v.start, "0.0") for v in reals]))
    out.append(_c_array("double", "REAL_MIN", [_c_double(v.min, "-INFINITY") for v in reals]))
    out.append(_c_array("double", "REAL_MAX", [_c_double(v.max, "INFINITY") for v in reals]))
    out.append(_c_array("unsigned char", "REAL_KIND", [str(_kind(v)) for v in reals], 20))
    out.append(_c_array("int", "INTEGER_START", [str(int(v.start or 0)) for v in ints]))
    out.append(_c_array("int", "INTEGER_MIN", [str(int(v.min if v.min is not None else -2**31 + 1))
                                                 for v in ints]))
    out.append(_c_array("int", "INTEGER_MAX", [str(int(v.max if v.max is not None else 2**31 - 1))
                                                 for v in ints]))
    out.append(_c_array("unsigned char", "INTEGER_KIND", [str(_kind(v)) for v in ints], 20))
    out.append(_c_array("unsigned char", "BOOLEAN_KIND", [str(_kind(v)) for v in bools], 20))
    out.append(_c_array("unsigned int", "STATE_VR", [str(v.vr) for v in table.states()], 12))
    out.append(_c_array("unsigned int", "DERIVATIVE_VR",
                        [str(by_name[v.name].vr) for v in table.derivatives()], 12))
    out.append(_c_array("double", "STATE_NOMINAL",
                        [_c_double(v.nominal, "1.0") for v in table.states()]))
    return "\n".join(out)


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
            raise ValueError(f"unit {unit!r} is missing from fmus.build.UNITS")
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



def _variable_attributes(v, vr: int) -> dict[str, str]:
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


def _value_attributes(v) -> dict[str, str]:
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
        "version": m.get("version", ""), "generationTool": "cablecam fmus/build.py",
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
        "version": m.get("version", ""), "generationTool": "cablecam fmus/build.py",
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


def platform_folder(fmi_version: int = 2) -> str:
    """The binaries folder name of this machine, the folder fmpy loads the binary from: FMI
    2.0's ``fmpy.platform`` (linux64, darwin64, win64), FMI 3.0's ``fmpy.platform_tuple``
    (x86_64-linux, ...)."""
    import fmpy

    return fmpy.platform_tuple if check_fmi_version(fmi_version) == 3 else fmpy.platform


def shared_library_suffix() -> str:
    """``.so``, ``.dylib`` or ``.dll``: fmpy's ``fmpy.sharedLibraryExtension``."""
    import fmpy

    return fmpy.sharedLibraryExtension


def fmi_include_dir(fmi_version: int = 2) -> Path:
    """Folder holding ``fmi2Functions.h`` / ``fmi3Functions.h`` (fmpy ships the standard
    headers of both versions)."""
    import fmpy

    path = Path(fmpy.__file__).parent / "c-code"
    header = f"fmi{check_fmi_version(fmi_version)}Functions.h"
    if not (path / header).exists():
        raise BuildError(f"FMI {fmi_version}.0 headers ({header}) not found in {path}; is fmpy "
                         "installed?")
    return path


def generate_sources(table: Table, dest: Path, fmi_version: int = 2) -> None:
    """Write the C sources (static and generated) and the model description into ``dest``
    (for FMI 3.0 also ``buildDescription.xml``)."""
    dest.mkdir(parents=True, exist_ok=True)
    for name in c_sources(fmi_version)[:-1] + C_HEADERS[:-1]:
        shutil.copy2(SOURCE_DIR / name, dest / name)
    (dest / "variables.h").write_text(render_header(table))
    (dest / "variables.c").write_text(render_tables(table))
    if fmi_version == 3:
        (dest / "modelDescription.xml").write_text(render_model_description_3(table))
        (dest / "buildDescription.xml").write_text(render_build_description(table))
    else:
        (dest / "modelDescription.xml").write_text(render_model_description(table))


def compile_binary(src: Path, out: Path, cc: str | None = None,
                   extra_flags: tuple[str, ...] = (), fmi_version: int = 2) -> None:
    """Compile the sources in ``src`` into the shared library ``out``."""
    cc = cc or os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        raise BuildError(f"C compiler {cc!r} not found: install gcc or set CC")
    cmd = [cc, *CFLAGS, *extra_flags, "-shared", f"-I{src}",
           f"-I{fmi_include_dir(fmi_version)}", "-o", str(out),
           *(str(src / f) for f in c_sources(fmi_version)), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError("compiling the CablePlatform FMU failed:\n" + " ".join(cmd) + "\n"
                         + proc.stdout + proc.stderr)


def _zip(folder: Path, fmu: Path) -> None:
    """Zip the files under ``folder`` into ``fmu``, atomically: readers (another process that
    builds or loads the same FMU) never see a half-written archive."""
    write_zip(fmu, [(path.relative_to(folder).as_posix(), path)
                    for path in sorted(folder.rglob("*")) if path.is_file()])


def source_digest(max_nodes: int | None, extra_flags: tuple[str, ...] = (),
                  fmi_version: int = 2) -> str:
    """Hash of everything that goes into the FMU (used to rebuild only when stale)."""
    h = hashlib.sha256()
    for path in sorted(SOURCE_DIR.iterdir()):
        if path.is_file():
            h.update(path.name.encode() + path.read_bytes())
    for path in (Path(__file__), Path(__file__).with_name("table.py")):
        h.update(path.read_bytes())
    h.update(repr((max_nodes, extra_flags, CFLAGS, fmi_version)).encode())
    return h.hexdigest()


def statics_library_name() -> str:
    """File name of the statics library on this machine: ``libcablestatics.so`` etc."""
    return "libcablestatics" + shared_library_suffix()


def kernels_library_name() -> str:
    """File name of the loop elements' kernels on this machine: ``libcablekernels.so`` etc."""
    return "libcablekernels" + shared_library_suffix()


def _library_digest(folder: Path, files: tuple[str, ...], extra_flags: tuple[str, ...],
                    *also: Path) -> str:
    """Hash of a library's ``files`` in ``folder``, this build script, ``also`` and the flags."""
    h = hashlib.sha256()
    for name in files:
        h.update(name.encode() + (folder / name).read_bytes())
    for path in (Path(__file__), *also):
        h.update(path.read_bytes())
    h.update(repr((extra_flags, CFLAGS)).encode())
    return h.hexdigest()


def statics_digest(extra_flags: tuple[str, ...] = ()) -> str:
    """Hash of everything that goes into the statics library (rebuilt only when stale)."""
    return _library_digest(SOURCE_DIR, STATICS_SOURCES + STATICS_HEADERS, extra_flags)


def kernels_digest(extra_flags: tuple[str, ...] = ()) -> str:
    """Hash of everything that goes into the kernels library (rebuilt only when stale)."""
    return _library_digest(KERNEL_DIR, KERNEL_SOURCES + KERNEL_HEADERS, extra_flags)


def dynamics_library_name() -> str:
    """File name of the cable-dynamics library on this machine: ``libcabledynamics.so`` etc."""
    return "libcabledynamics" + shared_library_suffix()


def dynamics_digest(extra_flags: tuple[str, ...] = ()) -> str:
    """Hash of everything that goes into the cable-dynamics library (its C sources, the
    variable table and the code that generates from it)."""
    return _library_digest(SOURCE_DIR, DYNAMICS_SOURCES + DYNAMICS_HEADERS + ("variables.toml",),
                           extra_flags, Path(__file__).with_name("table.py"))


def _compile_library(out: Path, sources: list[Path], include: Path, define: str, what: str,
                     cc: str | None, extra_flags: tuple[str, ...]) -> Path:
    """Compile ``sources`` into the shared library ``out`` with the FMU's flags; ``define``
    exports the library's API (everything else stays hidden). Written atomically: a process
    loading the library never sees half a file."""
    cc = cc or os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        raise BuildError(f"C compiler {cc!r} not found: install gcc or set CC")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    cmd = [cc, *CFLAGS, *extra_flags, f"-D{define}", "-shared", f"-I{include}",
           "-o", str(tmp), *map(str, sources), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise BuildError(f"compiling the {what} library failed:\n" + " ".join(cmd) + "\n"
                         + proc.stdout + proc.stderr)
    os.replace(tmp, out)
    return out


def build_kernels_library(out: Path, cc: str | None = None,
                          extra_flags: tuple[str, ...] = ()) -> Path:
    """Compile ``kernels/kernels.c`` (the loop elements' per-step arithmetic) into the shared
    library ``out``; exports the ``pk_*`` functions."""
    return _compile_library(out, [KERNEL_DIR / f for f in KERNEL_SOURCES], KERNEL_DIR,
                            "PK_SHARED_LIBRARY", "kernels", cc, extra_flags)


def build_statics_library(out: Path, cc: str | None = None,
                          extra_flags: tuple[str, ...] = ()) -> Path:
    """Compile ``statics.c`` (the FMU's own chain statics) into the shared library ``out``.

    Same flags as the FMU; ``CS_SHARED_LIBRARY`` exports the ``cs_*`` functions.
    """
    return _compile_library(out, [SOURCE_DIR / f for f in STATICS_SOURCES], SOURCE_DIR,
                            "CS_SHARED_LIBRARY", "statics", cc, extra_flags)


def build_dynamics_library(out: Path, cc: str | None = None,
                           extra_flags: tuple[str, ...] = ()) -> Path:
    """Compile the cable-dynamics kernel (``cable_dynamics.c``) with the FMU's physics
    (``model.c``, ``statics.c``) and the generated variable table (``variables.c``, all the
    table's node slots) into the shared library ``out``; ``CD_SHARED_LIBRARY`` exports the
    ``cd_*`` functions."""
    table = load_table()
    with tempfile.TemporaryDirectory(prefix="cablecam-dynamics-") as tmp:
        src = Path(tmp)
        for name in DYNAMICS_SOURCES + DYNAMICS_HEADERS:
            shutil.copy2(SOURCE_DIR / name, src / name)
        (src / "variables.h").write_text(render_header(table))
        (src / "variables.c").write_text(render_tables(table))
        return _compile_library(out, [src / f for f in (*DYNAMICS_SOURCES, "variables.c")],
                                src, "CD_SHARED_LIBRARY", "cable-dynamics", cc, extra_flags)


def build_fmu(out_dir: Path, max_nodes: int | None = None, source_only: bool = False,
              extra_flags: tuple[str, ...] = (), name: str | None = None,
              fmi_version: int = 2) -> Path:
    """Build the FMU into ``out_dir`` and return its path.

    Parameters
    ----------
    out_dir : Path
        Destination folder (created when missing).
    max_nodes : int, optional
        Node slots per cable compiled in (default: the table's 50). A smaller value gives a
        smaller Model Exchange state vector; the physics is the same.
    source_only : bool
        Write a source FMU (no binary; compile it with ``fmpy compile``).
    extra_flags : tuple of str
        Extra compiler flags (e.g. sanitizers).
    name : str, optional
        File name of the FMU (default ``CablePlatform.fmu``).
    fmi_version : {2, 3}
        FMI 2.0 or FMI 3.0 (same model, table and glue; ``fmi2.c`` or ``fmi3.c``).
    """
    check_fmi_version(fmi_version)
    table = load_table(max_nodes)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ident = table.model["identifier"]
    fmu = out_dir / (name or f"{ident}.fmu")
    with tempfile.TemporaryDirectory(prefix="cablecam-fmu-") as tmp:
        root = Path(tmp) / "fmu"
        generate_sources(table, root / "sources", fmi_version)
        shutil.move(root / "sources" / "modelDescription.xml", root / "modelDescription.xml")
        if not source_only:
            binaries = root / "binaries" / platform_folder(fmi_version)
            binaries.mkdir(parents=True)
            compile_binary(root / "sources", binaries / f"{ident}{shared_library_suffix()}",
                           extra_flags=extra_flags, fmi_version=fmi_version)
        _zip(root, fmu)
    return fmu


if __name__ == "__main__":  # pragma: no cover - convenience
    print(build_fmu(Path(sys.argv[1] if len(sys.argv) > 1 else "build")))
