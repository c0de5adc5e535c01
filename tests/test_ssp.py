"""SSP 1.0 read/write (cosim.engine.ssp): a two-plant system written, validated, read back by us
and by fmpy; bare SSD files with external parameter sets; clear errors for what is not supported."""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import fmpy.ssp.ssd as fmpy_ssd
import pytest
from lxml import etree

from cosim.engine.ssp import (
    NS,
    SspComponent,
    SspConnection,
    SspSystemDescription,
    SspWarning,
    read_ssp,
    validate_ssd,
    write_ssp,
)
from cosim.engine.ssp.description import SSC_NS, SSD_NS, SSV_NS
from cosim.engine.ssp.variables import decode_value, encode_value
from fmus import plant_fmu

SOURCE = "resources/plant.fmu"
CONNECTION = SspConnection("a", "platform.r[1]", "b", "motor[1].tau")
PARAMETERS = {"a": {"platform.m": 30.0, "N_nodes": 5}, "b": {"cable.rho": 0.5, "N_nodes": 0}}


def two_plants(**changes) -> SspSystemDescription:
    fields = {
        "name": "two_plants",
        "components": tuple(SspComponent(n, SOURCE, p) for n, p in PARAMETERS.items()),
        "connections": (CONNECTION,),
        "default_experiment": (0.0, 2.5),
        "step_size": 1e-3,
    } | changes
    return SspSystemDescription(**fields)


@pytest.fixture(scope="module")
def fmu() -> Path:
    return plant_fmu()


@pytest.fixture(scope="module")
def ssp(fmu, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("ssp") / "two_plants.ssp"
    assert write_ssp(path, two_plants(), {SOURCE: fmu}) == path
    return path


def ssd_text(elements: str, connections: str = "", bindings: str = "", extra: str = "") -> str:
    """A hand-written SSD around the given system content."""
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="{SSD_NS}" xmlns:ssc="{SSC_NS}" xmlns:ssv="{SSV_NS}"
    version="1.0" name="hand">
  <ssd:System name="hand">
    {bindings}
    <ssd:Elements>{elements}</ssd:Elements>
    {connections}
  </ssd:System>
  {extra}
</ssd:SystemStructureDescription>
"""


def component(name: str, content: str = "", **attrib: str) -> str:
    attrs = " ".join(f'{k}="{v}"' for k, v in ({"source": "plant.fmu"} | attrib).items())
    return f'<ssd:Component name="{name}" {attrs}>{content}</ssd:Component>'


def connections(*pairs: tuple[str | None, str, str | None, str], body: str = "") -> str:
    rows = []
    for se, sc, ee, ec in pairs:
        start = (f'startElement="{se}" ' if se else "") + f'startConnector="{sc}"'
        end = (f'endElement="{ee}" ' if ee else "") + f'endConnector="{ec}"'
        rows.append(f"<ssd:Connection {start} {end}>{body}</ssd:Connection>")
    return "<ssd:Connections>" + "".join(rows) + "</ssd:Connections>"


def binding(parameters: str = "", prefix: str | None = None, source: str | None = None) -> str:
    """One ParameterBinding: inline parameters, or a reference to an .ssv file."""
    attrs = (f' prefix="{prefix}"' if prefix is not None else "") + (
        f' source="{source}"' if source is not None else "")
    if source is not None:
        return f"<ssd:ParameterBinding{attrs}/>"
    return (f"<ssd:ParameterBinding{attrs}><ssd:ParameterValues>"
            f'<ssv:ParameterSet version="1.0" name="set"><ssv:Parameters>{parameters}'
            "</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>")


def bindings(*items: str) -> str:
    return "<ssd:ParameterBindings>" + "".join(items) + "</ssd:ParameterBindings>"


def inline_binding(parameters: str) -> str:
    return bindings(binding(parameters))


def parameter(name: str, kind: str, value: str) -> str:
    return f'<ssv:Parameter name="{name}"><ssv:{kind} value="{value}"/></ssv:Parameter>'


@pytest.fixture
def folder(fmu, tmp_path) -> Path:
    """A folder holding the plant FMU, for bare SSD files."""
    shutil.copy(fmu, tmp_path / "plant.fmu")
    return tmp_path


def write_ssd(folder: Path, text: str) -> Path:
    path = folder / "SystemStructure.ssd"
    path.write_text(text)
    return path


# --- writing and reading back ----------------------------------------------------------------

def test_written_ssp_validates(ssp):
    assert validate_ssd(ssp) == []


def test_archive_layout_connectors_and_units(ssp):
    with zipfile.ZipFile(ssp) as zf:
        assert sorted(zf.namelist()) == ["SystemStructure.ssd", SOURCE]  # one copy, shared
        root = etree.fromstring(zf.read("SystemStructure.ssd"))
    assert root.get("version") == "1.0"
    a, b = root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS)
    assert (a.get("source"), b.get("source")) == (SOURCE, SOURCE)
    (out,) = a.iterfind("ssd:Connectors/ssd:Connector", NS)
    (inp,) = b.iterfind("ssd:Connectors/ssd:Connector", NS)
    assert (out.get("name"), out.get("kind"), out.find("ssc:Real", NS).get("unit")) == (
        "platform.r[1]", "output", "m")
    assert (inp.get("name"), inp.get("kind"), inp.find("ssc:Real", NS).get("unit")) == (
        "motor[1].tau", "input", "N.m")
    units = {u.get("name"): dict(u.find("ssc:BaseUnit", NS).attrib)
             for u in root.iterfind("ssd:Units/ssc:Unit", NS)}
    assert units == {"m": {"m": "1"}, "N.m": {"kg": "1", "m": "2", "s": "-2"}}
    n_nodes = a.find(".//ssv:Parameter[@name='N_nodes']/ssv:Integer", NS)
    assert n_nodes.get("value") == "5"
    step = root.find("ssd:Annotations/ssc:Annotation[@type='org.cablecam.master']/*", NS)
    assert step.get("stepSize") == "0.001"


def test_read_back_same_description(ssp, tmp_path):
    got = read_ssp(ssp, extract_to=tmp_path / "x")
    want = two_plants()
    assert got.name == want.name
    assert [c.name for c in got.components] == ["a", "b"]
    for comp in got.components:
        assert comp.parameters == PARAMETERS[comp.name]
        assert Path(comp.source) == (tmp_path / "x" / SOURCE).resolve()
        assert Path(comp.source).is_file()
    a = got.components[0].parameters
    assert type(a["N_nodes"]) is int and type(a["platform.m"]) is float
    assert got.connections == (CONNECTION,)
    assert got.default_experiment == (0.0, 2.5)
    assert got.step_size == 1e-3


def test_read_into_temporary_folder_and_rewrite(ssp, tmp_path):
    """Sources read back are absolute FMU paths; write_ssp archives them as resources/."""
    first = read_ssp(ssp)
    try:
        again = write_ssp(tmp_path / "again.ssp", first, {})
        second = read_ssp(again, extract_to=tmp_path / "y")
    finally:
        shutil.rmtree(Path(first.components[0].source).parents[1])
    assert [c.parameters for c in second.components] == [c.parameters for c in first.components]
    assert second.connections == first.connections
    assert second.step_size == first.step_size


def test_fmpy_reads_our_ssp(ssp):
    ssd = fmpy_ssd.read_ssd(str(ssp))  # validates against the SSD schema too
    assert ssd.name == "two_plants" and ssd.version == "1.0"
    comps = fmpy_ssd.find_components(ssd.system)
    assert [(c.name, c.source) for c in comps] == [("a", SOURCE), ("b", SOURCE)]
    (con,) = ssd.system.connections
    assert (con.startElement, con.startConnector, con.endElement, con.endConnector) == (
        "a", "platform.r[1]", "b", "motor[1].tau")
    (binding,) = comps[0].parameterBindings
    values = {p.name: (p.type, p.value) for p in binding.parameterValues[0].parameters}
    assert values == {"platform.m": ("Real", "30.0"), "N_nodes": ("Integer", "5")}
    pairs = fmpy_ssd.get_connections(ssd.system)  # what fmpy's own SSP simulation wires
    assert [(s.name, e.name) for s, e in pairs] == [("platform.r[1]", "motor[1].tau")]


# --- bare SSD, external .ssv, prefixes, precedence -------------------------------------------

def test_bare_ssd_with_external_ssv(folder):
    (folder / "a.ssv").write_text(f"""<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="{SSV_NS}" version="1.0" name="a">
  <ssv:Parameters>
    {parameter("platform.m", "Real", "31")}
    {parameter("N_nodes", "Integer", "4")}
    {parameter("cable.rho", "Real", "0.4")}
    {parameter("not_a_variable", "Real", "1")}
  </ssv:Parameters>
</ssv:ParameterSet>
""")
    # a later binding overrides the file, its prefix completes the names; system-level
    # bindings (hierarchical names, or a component prefix) override component-level ones
    a = component("a", bindings(binding(source="a.ssv"),
                                binding(parameter("m", "Real", "32.5"), prefix="platform.")))
    system = bindings(binding(parameter("cable.rho", "Real", "0.6"), prefix="b."),
                      binding(parameter("a.N_nodes", "Integer", "6")))
    path = write_ssd(folder, ssd_text(
        a + component("b"),
        connections(("a", "platform.r[1]", "b", "motor[1].tau")),
        bindings=system,
        extra='<ssd:DefaultExperiment stopTime="3"/>'))
    assert validate_ssd(path) == []
    with pytest.warns(SspWarning, match="'not_a_variable'.*ignored"):
        got = read_ssp(path)
    assert got.name == "hand"
    a_params, b_params = (c.parameters for c in got.components)
    assert a_params == {"platform.m": 32.5, "N_nodes": 6, "cable.rho": 0.4}
    assert type(a_params["N_nodes"]) is int
    assert b_params == {"cable.rho": 0.6}
    assert got.components[0].source == str((folder / "plant.fmu").resolve())
    assert got.connections == (CONNECTION,)
    assert got.default_experiment == (0.0, 3.0)
    assert got.step_size is None


def test_bare_ssd_missing_ssv_is_reported(folder):
    path = write_ssd(folder, ssd_text(component("a", bindings(binding(source="gone.ssv")))))
    (message,) = validate_ssd(path)
    assert "gone.ssv" in message
    with pytest.raises(ValueError, match=r"gone\.ssv"):
        read_ssp(path)


def test_system_level_connection_is_left_out_with_a_warning(folder):
    path = write_ssd(folder, ssd_text(
        component("a") + component("b"),
        connections(("a", "platform.r[1]", "b", "motor[1].tau"),
                    ("a", "platform.r[2]", None, "out"))))
    with pytest.warns(SspWarning, match=r"a\.platform\.r\[2\] -> None\.out.*system-level"):
        got = read_ssp(path)
    assert got.connections == (CONNECTION,)


# --- errors ----------------------------------------------------------------------------------

def test_not_a_zip_nor_an_ssd(tmp_path):
    text = tmp_path / "notes.ssp"
    text.write_text("hello")
    other_xml = tmp_path / "other.ssd"
    other_xml.write_text("<foo/>")
    for path in (text, other_xml):
        with pytest.raises(ValueError, match=r"neither an SSP archive \(zip\) nor an SSD file"):
            read_ssp(path)
        with pytest.raises(ValueError, match="neither an SSP archive"):
            validate_ssd(path)
    with pytest.raises(FileNotFoundError):
        read_ssp(tmp_path / "missing.ssp")


def test_archive_without_system_structure(tmp_path):
    path = tmp_path / "empty.ssp"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("resources/readme.txt", "no ssd here")
    with pytest.raises(ValueError, match=r"without SystemStructure\.ssd"):
        read_ssp(path)
    with pytest.raises(ValueError, match=r"without SystemStructure\.ssd"):
        validate_ssd(path)


def test_write_connection_to_unknown_component(fmu, tmp_path):
    bad = SspConnection("a", "platform.r[1]", "c", "motor[1].tau")
    with pytest.raises(ValueError, match=r"a\.platform\.r\[1\] -> c\.motor.*unknown component 'c'"):
        write_ssp(tmp_path / "x.ssp", two_plants(connections=(bad,)), {SOURCE: fmu})
    assert not list(tmp_path.iterdir())  # nothing left behind


def test_read_connection_to_unknown_component(folder):
    path = write_ssd(folder, ssd_text(component("a"),
                                      connections(("a", "platform.r[1]", "c", "motor[1].tau"))))
    with pytest.raises(ValueError, match="unknown component 'c'"):
        read_ssp(path)


def test_nested_system(folder):
    nested = '<ssd:System name="sub"><ssd:Elements>' + component("inner") + \
        "</ssd:Elements></ssd:System>"
    path = write_ssd(folder, ssd_text(component("a") + nested))
    assert validate_ssd(path) == []  # valid SSP, just not supported
    with pytest.raises(ValueError, match="nested system 'sub' in system 'hand'"):
        read_ssp(path)


@pytest.mark.parametrize(("content", "message"), [
    (component("s", type="application/x-ssp-definition", source="sub.ssd"),
     "component 's' has type 'application/x-ssp-definition'"),
    (component("a", implementation="ModelExchange"), "ModelExchange"),
    (component("a", source="missing.fmu"), "component 'a': 'missing.fmu' not found"),
    (component("a", source="http://example.com/plant.fmu"), "only relative file URIs"),
    (component("a", inline_binding(parameter("N_nodes", "Real", "4.0"))),
     "parameter 'N_nodes': a Real value does not fit an Integer variable"),
    (component("a", inline_binding(parameter("platform.m", "Real", '30" unit="g'))),
     "unit 'g' differs from the variable's 'kg'"),
    (component("a", inline_binding(parameter("platform.r[1]", "Real", "1"))),
     "'platform.r\\[1\\]': variable is not settable"),
    (component("a", '<ssd:Connectors><ssd:Connector name="nope" kind="input"/>'
                    "</ssd:Connectors>"), "has no variable 'nope'"),
])
def test_unsupported_or_wrong_elements(folder, content, message):
    path = write_ssd(folder, ssd_text(content))
    with pytest.raises(ValueError, match=message):
        read_ssp(path)


@pytest.mark.parametrize(("pair", "body", "message"), [
    (("b", "motor[1].tau", "a", "platform.r[1]"), "", "is input, not an output"),
    (("a", "cable[1].slack", "b", "motor[1].tau"), "", r"types differ \(Boolean -> Real\)"),
    (("a", "platform.r[1]", "b", "motor[1].tau"), '<ssc:LinearTransformation factor="2"/>',
     "LinearTransformation is not supported"),
])
def test_bad_connections_on_read(folder, pair, body, message):
    path = write_ssd(folder, ssd_text(component("a") + component("b"),
                                      connections(pair, body=body)))
    with pytest.raises(ValueError, match=message):
        read_ssp(path)


@pytest.mark.parametrize(("changes", "files", "message"), [
    ({"components": (SspComponent("a", SOURCE, {"N_nodes": 2.5}),), "connections": ()}, None,
     r"parameter 'N_nodes': 2.5 \(float\) does not fit an Integer variable"),
    ({"components": (SspComponent("a", SOURCE, {"platform.mass": 1.0}),), "connections": ()},
     None, "has no variable 'platform.mass'"),
    ({"connections": (SspConnection("b", "motor[1].tau", "a", "motor[2].tau"),)}, None,
     "is input, not an output"),
    ({"connections": (CONNECTION, CONNECTION)}, None, "already connected"),
    ({}, {"resources/other.fmu": None}, "no FMU file for source 'resources/plant.fmu'"),
    ({"components": (SspComponent("a", "../plant.fmu"),), "connections": ()},
     {"../plant.fmu": None}, "not a path inside the archive"),
    ({"default_experiment": (1.0, 0.0)}, None, "need finite start < stop"),
    ({"step_size": 0.0}, None, "must be a positive number"),
])
def test_bad_descriptions_on_write(fmu, tmp_path, changes, files, message):
    files = {k: fmu for k in (files or {SOURCE: None})}
    with pytest.raises(ValueError, match=message):
        write_ssp(tmp_path / "x.ssp", two_plants(**changes), files)


def test_schema_errors_are_listed(folder):
    bad_set = component("a", inline_binding('<ssv:Parameter name="N_nodes"><ssv:Integer/>'
                                            "</ssv:Parameter>"))
    path = write_ssd(folder, ssd_text(bad_set).replace('version="1.0" name="hand"',
                                                       'name="hand"'))
    errors = validate_ssd(path)
    assert any("'version' is required" in e for e in errors)
    assert any("inline ParameterSet, line 6" in e and "'value' is required" in e for e in errors)
    with pytest.raises(ValueError, match=r"does not validate against SSP 1\.0"):
        read_ssp(path)


def test_value_literals():
    assert encode_value(True, "Boolean", "x") == ("Boolean", "true")
    assert encode_value("abc", "String", "x") == ("String", "abc")
    assert encode_value(float("inf"), "Real", "x") == ("Real", "INF")
    assert encode_value(3, "Real", "x") == ("Real", "3.0")
    with pytest.raises(ValueError, match="does not fit an Integer"):
        encode_value(True, "Integer", "x")
    with pytest.raises(ValueError, match="32-bit"):
        encode_value(2**40, "Integer", "x")

    class P:
        def __init__(self, type_, value, unit=None):
            self.type, self.value, self.unit = type_, value, unit

    assert decode_value(P("Boolean", "1"), "Boolean", None, "x") is True
    assert decode_value(P("Boolean", "false"), "Boolean", None, "x") is False
    assert decode_value(P("String", " a b "), "String", None, "x") == " a b "
    assert decode_value(P("Integer", "7"), "Real", None, "x") == 7.0
    assert decode_value(P("Real", "-INF"), "Real", None, "x") == float("-inf")
    with pytest.raises(ValueError, match="Enumeration parameter values are not supported"):
        decode_value(P("Enumeration", "red"), "Integer", None, "x")
    with pytest.raises(ValueError, match="bad Boolean value 'yes'"):
        decode_value(P("Boolean", "yes"), "Boolean", None, "x")
