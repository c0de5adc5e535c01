"""OSP system structures (:mod:`cosim.engine.osp`) against libcosim, run in the test on the same
file (libcosimpy's ``from_osp_config_file``).

libcosim's fixed-step algorithm is Jacobi-like, so our master runs the files with
``algorithm="jacobi"``. The two are compared at the communication points where every slave is
due (multiples of ``lcm(rates)``): in between, libcosim's observer shows a slave's values from
before its long step, our recorder those after it.

Cases: OSP's crane (``../shared/osp_cases/crane``), whole (its ``identity`` simulators are
FMI 1.0) and without its FMI 1.0 simulators (the crane alone: the published end values), and a
case written here on the Reference FMUs (``../shared/third_party_fmus``) with every type of
initial value and connection, both functions and three rates.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from lxml import etree

from cosim.engine import AlgebraicLoopError, FmuError, FmuSlave, Master, PySlave, System
from cosim.engine.functions import LinearTransformation, Sum
from cosim.engine.osp import (
    NAMESPACE,
    OspError,
    OspSourceNotFound,
    OspWarning,
    read_osp_system_structure,
    write_osp_system_structure,
)
from tests.reference_corpus import fmu_path, osp_cases_dir

pytest.importorskip("libcosimpy")

RTOL = 1e-9
# libcosim's own numbers for the crane after simulate_until(1 s) (osp_cases/README.md)
CRANE_FINAL = {"KnuckleBoomCrane.p_Crane.f[1]": 0.11530816402411265,
               "CraneController.p_Crane.f[1]": 0.09415842259809981,
               "OneIdentity.realIn": 123.4}

REFERENCE_CASE = """<?xml version="1.0" encoding="utf-8"?>
<OspSystemStructure xmlns="http://opensimulationplatform.com/MSMI/OSPSystemStructure"
                    version="0.1">
  <StartTime>0.5</StartTime>
  <EndTime>3.0</EndTime>
  <BaseStepSize>0.01</BaseStepSize>
  <Algorithm>fixedStep</Algorithm>
  <Simulators>
    <Simulator name="vdp" source="{vdp}" stepSize="0.01">
      <InitialValues>
        <InitialValue variable="mu"><Real value="1.5"/></InitialValue>
      </InitialValues>
    </Simulator>
    <Simulator name="ft" source="{ft}" stepSize="0.02">
      <InitialValues>
        <InitialValue variable="Float64_fixed_parameter"><Real value="-1.25"/></InitialValue>
        <InitialValue variable="Float64_discrete_input"><Real value="7.5"/></InitialValue>
        <InitialValue variable="Int32_input"><Integer value="7"/></InitialValue>
        <InitialValue variable="Boolean_input"><Boolean value="true"/></InitialValue>
        <InitialValue variable="String_input"><String value="hello OSP"/></InitialValue>
      </InitialValues>
    </Simulator>
    <Simulator name="ft2" source="{ft}" stepSize="0.04">
      <InitialValues>
        <InitialValue variable="Float64_tunable_parameter"><Real value="-3"/></InitialValue>
      </InitialValues>
    </Simulator>
  </Simulators>
  <Functions>
    <LinearTransformation name="scale" factor="-0.5" offset="3"/>
    <Sum name="total" inputCount="3"/>
  </Functions>
  <Connections>
    <SignalConnection><Variable simulator="vdp" name="x0"/><Signal function="scale" name="in"/>
    </SignalConnection>
    <SignalConnection><Signal function="scale" name="out"/>
      <Variable simulator="ft" name="Float64_continuous_input"/></SignalConnection>
    <SignalConnection><Variable simulator="vdp" name="x0"/>
      <Signal function="total" name="in[0]"/></SignalConnection>
    <SignalConnection><Variable simulator="vdp" name="x1"/>
      <Signal function="total" name="in[1]"/></SignalConnection>
    <SignalConnection><Variable simulator="ft" name="Float64_continuous_output"/>
      <Signal function="total" name="in[2]"/></SignalConnection>
    <SignalConnection><Signal function="total" name="out"/>
      <Variable simulator="ft2" name="Float64_continuous_input"/></SignalConnection>
    <VariableConnection><Variable simulator="ft2" name="Int32_input"/>
      <Variable simulator="ft" name="Int32_output"/></VariableConnection>
    <VariableConnection><Variable simulator="ft" name="Boolean_output"/>
      <Variable simulator="ft2" name="Boolean_input"/></VariableConnection>
    <VariableConnection><Variable simulator="ft" name="String_output"/>
      <Variable simulator="ft2" name="String_input"/></VariableConnection>
    <VariableConnection><Variable simulator="ft" name="Float64_continuous_output"/>
      <Variable simulator="ft2" name="Float64_discrete_input"/></VariableConnection>
  </Connections>
</OspSystemStructure>
"""


# ------------------------------------------------------------------ cases
def _reference_case(folder: Path, text: str | None = None) -> Path:
    """The Reference-FMU case (or ``text``, an edit of it) as ``folder/OspSystemStructure.xml``.
    """
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "OspSystemStructure.xml"
    path.write_text((text or REFERENCE_CASE).format(vdp=fmu_path(2, "VanDerPol").as_uri(),
                                                    ft=fmu_path(2, "Feedthrough").as_uri()))
    return path


def _crane_without_fmi1(folder: Path) -> Path:
    """OSP's crane without its FMI 1.0 ``identity`` simulators (and the function between them),
    the FMUs named by absolute ``file:`` URIs: the crane itself is untouched."""
    crane = osp_cases_dir() / "crane"
    tree = etree.parse(str(crane / "OspSystemStructure.xml"))
    ns = {"o": NAMESPACE}
    drop = {"TrueIdentity", "OneIdentity"}
    for sim in tree.xpath("//o:Simulator", namespaces=ns):
        if sim.get("name") in drop:
            sim.getparent().remove(sim)
        else:
            sim.set("source", (crane / sim.get("source")).resolve().as_uri())
    for conn in tree.xpath("//o:SignalConnection", namespaces=ns):
        if conn.xpath("o:Variable/@simulator", namespaces=ns)[0] in drop:
            conn.getparent().remove(conn)
    for f in tree.xpath("//o:LinearTransformation[@name='myScaling']", namespaces=ns):
        f.getparent().remove(f)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "OspSystemStructure.xml"
    tree.write(str(path))
    return path


def _fmi1_loads(fmu: Path) -> bool:
    try:
        FmuSlave(fmu).terminate()
    except FmuError as exc:
        if "FMI 1.0" in str(exc):
            return False
        raise
    return True


# ------------------------------------------------------------------ runs
def _recordable(system: System) -> list[tuple[str, str]]:
    """(``slave.variable``, type) of every Real, Integer and Boolean input and output of the
    FMU slaves (not Enumerations: libcosim's FMI Library leaves them out)."""
    out = []
    for name, slave in system.slaves.items():
        if not isinstance(slave, FmuSlave):
            continue
        kinds = {v.name: v.type for v in read_model_description(str(slave.path)).modelVariables}
        out += [(f"{name}.{p.name}", p.type) for p in slave.ports.values()
                if p.causality in ("input", "output")
                and kinds[p.name] in ("Real", "Integer", "Boolean")]
    return out


def _libcosim(path: Path, record: list[tuple[str, str]], n_steps: int,
              strings: tuple[str, ...] = ()) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """libcosim's run of ``path``: ``n_steps`` base steps, every recorded variable after each
    (its last-value observer), and the ``strings`` at the end."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_osp_config_file(osp_path=str(path))
    observer = CosimObserver.create_last_value()  # referenced for the whole run (DESIGN.md)
    execution.add_observer(observer)

    refs: dict[str, tuple[int, int]] = {}  # slave.variable -> (slave index, reference)
    for full, _ in record + [(s, "String") for s in strings]:
        slave, var = full.split(".", 1)
        index = execution.slave_index_from_instance_name(slave)
        found = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
        refs[full] = index, found[var]
    read = {"Real": observer.last_real_values, "Integer": observer.last_integer_values,
            "Boolean": observer.last_boolean_values}
    columns = [(read[kind], *refs[name]) for name, kind in record]
    values = np.zeros((n_steps, len(record)))
    for n in range(n_steps):
        assert execution.step(), f"libcosim failed at step {n}"
        values[n] = [get(i, [r])[0] for get, i, r in columns]
    last = {}
    for s in strings:
        value = observer.last_string_values(refs[s][0], [refs[s][1]])[0]
        last[s] = value.decode() if isinstance(value, bytes) else value
    del execution, observer  # libcosim does not call fmi2Terminate; free in this order
    return {name: values[:, j] for j, (name, _) in enumerate(record)}, last


def _agreement(ours: np.ndarray, theirs: dict[str, np.ndarray], every: int) -> dict[str, float]:
    """Per variable, the largest difference relative to the variable's magnitude (its largest
    absolute value in libcosim's run), at the points where every slave is due (ours has the
    start row first, libcosim's rows start after the first step).

    Relative to the magnitude, not pointwise: the two engines hand the FMUs the same times
    and steps to the last bit or two (libcosim computes them from integer nanoseconds), and
    the crane's ``p_Crane.f[1]`` then differs by 1e-14 where it crosses zero (-2.8e-6 on a
    signal of +-0.78), pointwise 4e-9."""
    out = {}
    for name, b in theirs.items():
        a = ours[name][1:].astype(float)[every - 1::every]
        b = b[every - 1::every]
        assert len(a) == len(b) > 0, name
        diff, scale = float(np.max(np.abs(a - b))), float(np.max(np.abs(b)))
        out[name] = diff / scale if scale > 0 else (0.0 if diff == 0 else math.inf)
    return out


def _assert_agree(ours: np.ndarray, theirs: dict[str, np.ndarray], every: int) -> None:
    rel = _agreement(ours, theirs, every)
    bad = {n: r for n, r in rel.items() if not r <= RTOL}
    assert not bad, f"differ from libcosim by more than {RTOL:g} relative: {bad}"


def _run_ours(path: Path, seconds: float, strings: tuple[str, ...] = ()):
    """Our master's run of ``path`` (Jacobi, the file's rates), every recordable variable,
    and the ``strings`` at the end."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OspWarning)
        osp = read_osp_system_structure(path)
    record = _recordable(osp.system)
    n = round(seconds / osp.step)
    try:
        result = osp.run(osp.start + n * osp.step, record=[r for r, _ in record])
        last = {}
        for full in strings:
            slave, var = full.split(".", 1)
            last[full] = osp.system.slaves[slave].get([var])[0]
    finally:
        osp.close()
    return osp, record, n, result, last


@pytest.mark.slow
# ------------------------------------------------------------------ agreement
def test_crane_agrees_with_libcosim(tmp_path):
    path = _crane_without_fmi1(tmp_path / "crane")
    osp, record, n, ours, _ = _run_ours(path, 0.99)  # 0.01 s to 1 s, as the README's run
    theirs, _ = _libcosim(path, record, n)
    assert {r for r, _ in record} >= set(list(CRANE_FINAL)[:2])
    _assert_agree(ours, theirs, math.lcm(*osp.rates.values()))
    assert ours["time"][-1] == pytest.approx(1.0, abs=1e-12)
    for name, value in list(CRANE_FINAL.items())[:2]:
        assert ours[name][-1] == pytest.approx(value, rel=RTOL)


@pytest.mark.slow
def test_crane_with_its_fmi1_simulators_agrees_with_libcosim():
    crane = osp_cases_dir() / "crane"
    if not _fmi1_loads(crane / "identity.fmu"):
        pytest.skip("this build has no FMI 1.0 slaves: the crane's identity simulators "
                    "cannot load")
    osp, record, n, ours, _ = _run_ours(crane, 0.99)
    assert "OneIdentity.realIn" in {r for r, _ in record}
    theirs, _ = _libcosim(crane, record, n)
    _assert_agree(ours, theirs, math.lcm(*osp.rates.values()))
    for name, value in CRANE_FINAL.items():
        assert ours[name][-1] == pytest.approx(value, rel=RTOL)


# the case's step sizes (vdp, ft, ft2) and the rates they give, functions included
RATES = {"slower consumers": (("0.01", "0.02", "0.04"),
                              {"scale": 2, "total": 4, "vdp": 1, "ft": 2, "ft2": 4}),
         "a fast consumer of a slow source": (("0.02", "0.01", "0.04"),
                                              {"scale": 1, "total": 4, "vdp": 2, "ft": 1,
                                               "ft2": 4})}


@pytest.mark.parametrize("rates", list(RATES))
def test_reference_fmu_case_agrees_with_libcosim(tmp_path, rates):
    """Both functions, initial values of every type, Real, Integer, Boolean and String
    connections, three rates, a start time, and a direct feed-through FMU feeding another
    (under Jacobi its outputs must stay those of the step's start); with a fast slave fed by a
    slower one, a connection carries values only where both ends are due."""
    (vdp, ft, ft2), expected = RATES[rates]
    text = (REFERENCE_CASE.replace('"{vdp}" stepSize="0.01"', f'"{{vdp}}" stepSize="{vdp}"')
            .replace('"{ft}" stepSize="0.02"', f'"{{ft}}" stepSize="{ft}"')
            .replace('"{ft}" stepSize="0.04"', f'"{{ft}}" stepSize="{ft2}"'))
    path = _reference_case(tmp_path / "ref", text)
    strings = ("ft2.String_output",)
    osp, record, n, ours, last = _run_ours(path, 2.5, strings)
    assert osp.rates == expected
    theirs, their_last = _libcosim(path, record, n, strings)
    _assert_agree(ours, theirs, 4)
    assert last == their_last == {"ft2.String_output": "hello OSP"}
    # the initial values took effect in both: not only the defaults agree
    assert theirs["ft2.Int32_output"][-1] == 7 and theirs["ft2.Boolean_output"][-1] == 1


# ------------------------------------------------------------------ the run settings
def test_settings_as_libcosim_reads_them(tmp_path):
    path = _crane_without_fmi1(tmp_path / "crane")
    with pytest.warns(OspWarning, match="KnuckleBoomCrane.: stepSize 0.000203 s"):
        osp = read_osp_system_structure(path)
    try:
        assert (osp.step, osp.start, osp.stop, osp.algorithm) == (1e-4, 0.01, None, "fixedStep")
        # 2.03e-4 s on a 1e-4 s base: libcosim warns "Effective step size for
        # KnuckleBoomCrane will be 0.0002 s" and steps it every 2 base steps
        assert osp.rates == {"mySum": 2, "CraneController": 2, "KnuckleBoomCrane": 2}
        assert list(osp.system.slaves) == ["mySum", "CraneController", "KnuckleBoomCrane"]
        assert osp.master_algorithm == "jacobi"
        assert {n: f.kind for n, f in osp.functions.items()} == {"mySum": "Sum"}
        assert osp.system.values["CraneController"] == {"cl1_min": 2.2, "cl1_max": 3.8}
        assert sorted(map(str, osp.system.connections)) == sorted([
            "CraneController.p_Crane.e[1] -> KnuckleBoomCrane.p_Crane.e[1]",
            "KnuckleBoomCrane.p_Crane.f[1] -> mySum.in[0]",
            "KnuckleBoomCrane.p_Crane.f[2] -> mySum.in[1]",
            "KnuckleBoomCrane.p_Crane.f[3] -> mySum.in[2]",
            "mySum.out -> CraneController.p_Crane.f[1]"])
    finally:
        osp.close()


def test_gauss_seidel_names_the_cranes_loop(tmp_path):
    """The crane's FMUs declare no output dependencies, so every output counts as fed through
    from every input: the loop crane -> Sum -> controller -> crane is algebraic for our
    Gauss-Seidel, which says so by name (libcosim's Jacobi-like scheme has no such order)."""
    path = _crane_without_fmi1(tmp_path / "crane")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OspWarning)
        osp = read_osp_system_structure(path)
    try:
        with pytest.raises(AlgebraicLoopError, match=r"mySum.in\[0\] -> mySum.out"):
            osp.master("gauss-seidel")
    finally:
        osp.close()


# ------------------------------------------------------------------ writing
def _schema() -> etree.XMLSchema:
    return etree.XMLSchema(etree.parse(str(osp_cases_dir() / "crane" /
                                           "OspSystemStructure.xsd")))


@pytest.mark.slow
@pytest.mark.parametrize("case", ["whole crane", "crane", "reference"])
def test_written_back_validates_and_runs_the_same_in_libcosim(tmp_path, case):
    if case == "whole crane":
        original = osp_cases_dir() / "crane" / "OspSystemStructure.xml"
        if not _fmi1_loads(original.parent / "identity.fmu"):
            pytest.skip("this build has no FMI 1.0 slaves")
    else:
        original = (_crane_without_fmi1(tmp_path / "in") if case == "crane"
                    else _reference_case(tmp_path / "in"))
    seconds = 0.2 if "crane" in case else 2.5
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OspWarning)
        osp = read_osp_system_structure(original)
    try:
        written = write_osp_system_structure(osp, tmp_path / "out")
        record = _recordable(osp.system)
        every = math.lcm(*osp.rates.values())
    finally:
        osp.close()
    schema = _schema()
    assert schema.validate(etree.parse(str(written))), schema.error_log
    n = round(seconds / osp.step)
    before, _ = _libcosim(original, record, n)
    after, _ = _libcosim(written, record, n)
    for name in before:  # the same configuration: libcosim gives the same bits
        np.testing.assert_array_equal(after[name], before[name], err_msg=name)
    again = read_osp_system_structure(written)  # whole multiples now: no warning
    try:
        assert (again.rates, again.step, again.start, again.stop) == (
            osp.rates, osp.step, osp.start, osp.stop)
        assert again.system.values == osp.system.values
        assert sorted(map(str, again.system.connections)) == sorted(
            map(str, osp.system.connections))
        ours = again.run(again.start + n * again.step, record=[r for r, _ in record])
    finally:
        again.close()
    _assert_agree(ours, after, every)


def test_a_system_built_in_python_runs_the_same_in_libcosim(tmp_path):
    """A System that never was an OSP file: FMU slaves, values of every type, both function
    slaves, rates; written, then run in libcosim and in our master (Jacobi) from the System."""
    system = System()
    system.add("osc", FmuSlave(fmu_path(2, "VanDerPol"), name="osc"))
    system.add("pass", FmuSlave(fmu_path(2, "Feedthrough"), name="pass"))
    system.add("gain", LinearTransformation(2.0, -1.0))  # after their consumer: Jacobi
    system.add("sum", Sum(2))                            # still transfers them first
    system.set("osc.mu", 0.7)
    system.set("pass.Int32_input", -4)
    system.set("pass.Boolean_input", True)
    system.set("pass.String_input", "from Python")
    system.connect("osc.x0", "gain.in")
    system.connect("gain.out", "pass.Float64_continuous_input")
    system.connect("osc.x1", "sum.in[0]")
    system.connect("pass.Float64_continuous_output", "sum.in[1]")
    system.connect("sum.out", "pass.Float64_discrete_input")
    rates = {"osc": 1, "pass": 3, "gain": 3, "sum": 3}
    assert Master(system, 0.005, algorithm="jacobi").order == ["gain", "sum", "osc", "pass"]
    path = write_osp_system_structure(system, tmp_path / "py" / "OspSystemStructure.xml",
                                      step=0.005, rates=rates, start=0.25, stop=1.0)
    schema = _schema()
    assert schema.validate(etree.parse(str(path))), schema.error_log
    record = _recordable(system)
    n = round(0.75 / 0.005)
    try:
        ours = Master(system, 0.005, algorithm="jacobi", rates=rates).run(
            1.0, record=[r for r, _ in record], start_time=0.25)
    finally:
        system.close()
    theirs, _ = _libcosim(path, record, n)
    _assert_agree(ours, theirs, 3)
    assert theirs["pass.Int32_output"][-1] == -4


def test_write_refuses_what_osp_cannot_hold(tmp_path):
    system = System()
    system.add("py", PySlave(outputs={"y": 1.0}, feedthrough=False))
    with pytest.raises(OspError, match="'py' is a PySlave, neither an FMU nor an OSP function"):
        write_osp_system_structure(system, tmp_path / "x.xml", step=0.1)
    system = System()
    system.add("sum", Sum(2))
    system.add("pass", FmuSlave(fmu_path(2, "Feedthrough"), name="pass"))
    system.connect("pass.Float64_continuous_output", "sum.in[0]")
    system.connect("sum.out", "pass.Float64_continuous_input")
    try:
        with pytest.raises(OspError, match=r"function 'sum': signal\(s\) in\[1\] not connected"):
            write_osp_system_structure(system, tmp_path / "x.xml", step=0.1)
    finally:
        system.close()


# ------------------------------------------------------------------ bad files
BAD = {
    "missing FMU": (("source=\"{ft}\" stepSize=\"0.02\"", "source=\"nowhere/ft.fmu\""),
                    OspSourceNotFound, r"simulator 'ft': its source 'nowhere/ft.fmu' is not a "
                    "file"),
    "unknown variable": (('name="x1"/>', 'name="x9"/>'), OspError,
                         r"connection vdp.x9 -> total.in\[1\]: vdp has no variable 'x9'"),
    "unknown function": (('function="scale" name="in"', 'function="scal" name="in"'), OspError,
                         r"unknown function 'scal' \(have scale, total\).*scale"),
    "unknown function type": (('<Sum name="total" inputCount="3"/>',
                               '<Product name="total"/>'), OspError,
                              r"unknown function <Product> 'total'"),
    "vector sum": (('<Sum name="total" inputCount="3"/>',
                    '<VectorSum name="total" inputCount="3" dimension="1"/>'), OspError,
                   "VectorSum is not supported"),
    "non-multiple step": (('stepSize="0.04"', 'stepSize="0.035"'), OspError,
                          r"simulator 'ft2': stepSize 0.035 s is not a whole multiple of "
                          r"BaseStepSize 0.01 s \(35000000 ns on 10000000 ns"),
    "ecco": (("<Algorithm>fixedStep</Algorithm>", "<Algorithm>ecco</Algorithm>"), OspError,
             "the ecco algorithm .* is not supported"),
    "unknown algorithm": (("<Algorithm>fixedStep</Algorithm>", "<Algorithm>rk4</Algorithm>"),
                          OspError, "unknown algorithm 'rk4'"),
    "signal connected twice": (('<Variable simulator="vdp" name="x1"/>\n'
                                '      <Signal function="total" name="in[1]"/>',
                                '<Variable simulator="vdp" name="x1"/>\n'
                                '      <Signal function="total" name="in[0]"/>'), OspError,
                               r"total.in\[0\] is connected twice"),
    "loose function input": (('<SignalConnection><Variable simulator="vdp" name="x1"/>\n'
                              '      <Signal function="total" name="in[1]"/></SignalConnection>',
                              ""), OspError,
                             r"function 'total': signal\(s\) in\[1\] not connected"),
    "unknown initial value": (('variable="mu"', 'variable="nu"'), OspError,
                              "initial value of vdp.nu: vdp has no variable 'nu'"),
    "bad boolean": (('<Boolean value="true"/>', '<Boolean value="yes"/>'), OspError,
                    "Boolean value of 'Boolean_input' is 'yes'"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_files_get_a_named_error(tmp_path, case):
    (old, new), kind, message = BAD[case]
    assert old in REFERENCE_CASE
    path = _reference_case(tmp_path, REFERENCE_CASE.replace(old, new))
    with pytest.raises(kind, match=message) as info:
        read_osp_system_structure(path, strict=True)
    assert str(path) in str(info.value)  # the file (and its line) named


def test_a_step_size_libcosim_rounds_down_only_warns_by_default(tmp_path):
    path = _reference_case(tmp_path, REFERENCE_CASE.replace('stepSize="0.04"',
                                                            'stepSize="0.035"'))
    with pytest.warns(OspWarning, match="steps every 3 base steps"):
        osp = read_osp_system_structure(path)
    osp.close()
    assert osp.rates["ft2"] == 3 and osp.rates["total"] == 3 and len(osp.notes) == 1


def test_step_sizes_are_truncated_to_nanoseconds_first(tmp_path):
    """0.0157 s is 15699999 ns as a double truncated (libcosim's ``to_duration``): on a 1e-4 s
    base libcosim warns "Effective step size for vdp will be 0.0156 s instead of configured
    value 0.0157 s", and so do we."""
    text = (REFERENCE_CASE.replace("<BaseStepSize>0.01</BaseStepSize>",
                                   "<BaseStepSize>1e-4</BaseStepSize>")
            .replace('stepSize="0.01"', 'stepSize="0.0157"'))
    with pytest.warns(OspWarning, match=r"'vdp': stepSize 0.0157 s .*15699999 ns on 100000 "
                                        r"ns.*every 156 base steps \(0.0156 s\)"):
        osp = read_osp_system_structure(_reference_case(tmp_path, text))
    osp.close()
    assert osp.rates["vdp"] == 156 and osp.rates["ft"] == 200


def test_the_end_time_is_the_default_stop(tmp_path):
    osp = read_osp_system_structure(_reference_case(tmp_path))
    try:
        assert (osp.start, osp.stop, osp.step) == (0.5, 3.0, 0.01)
        result = osp.run(record=["vdp.x0"])  # StartTime to EndTime
        assert result["time"][0] == 0.5 and result["time"][-1] == pytest.approx(3.0)
        assert len(result) == 251
    finally:
        osp.close()


def test_a_missing_file_and_a_folder(tmp_path):
    with pytest.raises(OspSourceNotFound, match="no OSP system structure"):
        read_osp_system_structure(tmp_path / "none.xml")
    _reference_case(tmp_path)
    osp = read_osp_system_structure(tmp_path)  # a folder: its OspSystemStructure.xml
    osp.close()
    assert osp.path == tmp_path / "OspSystemStructure.xml"


# ------------------------------------------------------------------ the functions
def test_function_slaves_compute_as_osp_defines_them():
    lt = LinearTransformation(0.1, 123.4)
    lt.set({"in": 2.0})
    assert lt.get(["out", "in"]) == [0.1 * 2.0 + 123.4, 2.0]
    total = Sum(3)
    total.set({"in[0]": 1.5, "in[1]": -0.25, "in[2]": 4.0})
    assert total.get(["out"]) == [5.25]
    assert total.feedthrough() == {"out": frozenset({"in[0]", "in[1]", "in[2]"})}
    with pytest.raises(ValueError, match="positive whole number"):
        Sum(0)
