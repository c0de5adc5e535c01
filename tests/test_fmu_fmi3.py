"""The plant FMU as FMI 3.0: valid, the same variables as the FMI 2.0 build, the same
trajectories (in our master and in fmpy, Co-Simulation and Model Exchange), and the FMI 3.0
entry points that have no FMI 2.0 twin.

Model Exchange runs through ``fmpy.simulate_fmu`` and through our own slave's Model Exchange
driver (CVode). The FMI 2.0 build is the reference everywhere: it is the same model, so the
trajectories must agree to 1e-12 (they agree bit for bit, measured).
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Model, FMU3Slave
from fmpy.validation import validate_fmu

from cosim import Plant
from cosim.engine.fmu_slave import FmuSlave
from cosim.loop.plant import per_axis, per_cable
from fmus import plant_fmu, plant_source_fmu
from fmus.build.compiler import platform_folder, shared_library_suffix
from fmus.build.sources import c_sources
from fmus.table import default_array
from tests.conftest import run_torques

PARAMETERS = {"N_nodes": 3, "cable.rho": 0.0456, "cable.c": 20.0}
STEP = np.array([0.5, 0.0, -0.3, 0.2])  # N m on top of the holding torques, from T_STEP on
T_STEP = 0.05
RECORD = (per_axis("platform.r[{k}]") + per_axis("platform.v[{k}]")
          + per_cable("cable[{i}].T_platform") + per_cable("motor[{i}].omega"))
TAU = per_cable("motor[{i}].tau")


@pytest.fixture(scope="module")
def fmu3():
    return plant_fmu(fmi_version=3)


@pytest.fixture(scope="module")
def md3(fmu3):
    return read_model_description(str(fmu3))


@pytest.fixture(scope="module")
def md2(plant_path):
    return read_model_description(str(plant_path))


def _start() -> np.ndarray:
    return np.array(default_array("platform.r_start[{k}]"), dtype=float)


# ---------------------------------------------------------------- the artefact

@pytest.mark.slow
def test_fmpy_validate_finds_no_problem(fmu3):
    assert validate_fmu(str(fmu3)) == []


def test_archive_holds_the_fmi3_binary_and_the_shared_sources(fmu3):
    names = set(zipfile.ZipFile(fmu3).namelist())
    assert "binaries/x86_64-linux/CablePlatform.so" in names
    assert {"sources/model.c", "sources/glue.c", "sources/fmi3.c", "sources/variables.c",
            "sources/buildDescription.xml"} <= names
    assert {f"sources/{name}" for name in c_sources(3)} <= names  # all it compiles
    assert "sources/fmi2.c" not in names


def test_source_fmu_compiles_with_fmpy_and_hides_the_internals(tmp_path, fmu3):
    """The FMI 3.0 source FMU compiles alone from its buildDescription.xml (fmpy, warnings as
    errors), without the project's flags: it behaves like the binary FMU, and the statics'
    functions shared between their files stay hidden (as static ones would)."""
    src = tmp_path / "CablePlatform.fmu"
    shutil.copy(plant_source_fmu(fmi_version=3), src)
    proc = subprocess.run([sys.executable, "-m", "fmpy", "compile", "--all-warnings",
                           "--warning-as-error", str(src)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    binary = extract(str(src), str(tmp_path / "unzipped"))
    lib = ctypes.CDLL(str(Path(binary) / "binaries" / platform_folder(3)
                          / f"CablePlatform{shared_library_suffix()}"))
    assert hasattr(lib, "fmi3InstantiateCoSimulation")
    for internal in ("chain_solve", "setup", "walk", "evaluate", "find_interval"):
        assert not hasattr(lib, internal), internal
    paths = []
    for fmu in (fmu3, src):
        with Plant({"N_nodes": 5}, fmu=fmu) as plant:
            plant.initialize()
            paths.append(run_torques(plant, 0.5, lambda t: STEP, per_axis("platform.r[{k}]")))
    np.testing.assert_allclose(paths[0], paths[1], rtol=0, atol=1e-9)  # other flags


def test_same_variables_units_and_structure_as_fmi2(md2, md3):
    assert md3.fmiVersion == "3.0"
    assert md3.guid == md2.guid  # instantiationToken: FMI 2.0's GUID, one derivation
    assert md3.modelExchange is not None and md3.coSimulation is not None
    assert md3.coSimulation.canGetAndSetFMUstate and md3.coSimulation.canSerializeFMUstate
    v2 = {v.name: v for v in md2.modelVariables}
    v3 = {v.name: v for v in md3.modelVariables}
    assert v3.pop("time").causality == "independent"
    assert v3.keys() == v2.keys()
    fmi3_type = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
    for name, a in v2.items():
        b = v3[name]
        assert (b.type, b.causality, b.variability, b.unit, b.start) == (
            fmi3_type[a.type], a.causality, a.variability, a.unit, a.start), name
    vrs = [v.valueReference for v in md3.modelVariables]
    assert len(set(vrs)) == len(vrs)  # FMI 3.0: unique over all types
    # derivatives point at the same states; outputs depend on the same knowns
    assert ({d.variable.name: d.variable.derivative.name for d in md3.derivatives}
            == {d.variable.name: d.variable.derivative.name for d in md2.derivatives})

    def deps(md):
        return {u.variable.name: sorted(d.name for d in u.dependencies or []) for u in md.outputs}

    assert deps(md3) == deps(md2)
    assert ({u.variable.name for u in md3.initialUnknowns}
            == {u.variable.name for u in md2.initialUnknowns})


# ---------------------------------------------------------------- the same trajectories

@pytest.mark.parametrize("case", ["rest", "step"])
def test_master_cosimulation_matches_fmi2(plant_path, fmu3, case):
    push = (lambda t: np.zeros(4)) if case == "rest" else (lambda t: STEP * (t >= T_STEP))
    paths = []
    for fmu in (plant_path, fmu3):
        with Plant(PARAMETERS, fmu=fmu) as plant:
            plant.initialize()
            paths.append(run_torques(plant, 0.2, push, RECORD))
    np.testing.assert_allclose(paths[1], paths[0], rtol=0, atol=1e-12)
    moved = np.abs(paths[0][-1, :3] - _start()).max()
    if case == "rest":
        assert moved < 1e-8  # the equilibrium holds
    else:
        assert moved > 1e-4  # the step does something


@pytest.fixture(scope="module")
def small_fmus():
    """A 3-node-slot variant of both builds: a small state vector for CVode's dense LU."""
    return plant_fmu(max_nodes=3), plant_fmu(max_nodes=3, fmi_version=3)


@pytest.fixture(scope="module")
def holding_torques(small_fmus):
    with Plant(PARAMETERS, fmu=small_fmus[0]) as plant:
        plant.initialize()
        return np.array(plant.get(per_cable("motor[{i}].tau_hold")))


@pytest.mark.slow
@pytest.mark.parametrize("case", ["rest", "step"])
def test_our_model_exchange_slave_matches_fmi2(small_fmus, holding_torques, case):
    """Both builds as Model Exchange slaves of our own (cosim.engine's driver, CVode), under the
    same torques: the same trajectories."""
    paths = []
    for fmu in small_fmus:
        slave = FmuSlave(fmu, interface="me", parameters=PARAMETERS, rtol=1e-10)
        try:
            slave.initialize(0.0, 0.2)
            access, rows, t = slave.real_access(RECORD), [], 0.0
            for _ in range(200):
                push = STEP * (t >= T_STEP) if case == "step" else np.zeros(4)
                slave.set(dict(zip(TAU, holding_torques + push, strict=True)))
                slave.do_step(t, 1e-3)
                t += 1e-3
                rows.append(access.get().copy())
            paths.append(np.array(rows))
        finally:
            slave.close()
    np.testing.assert_allclose(paths[1], paths[0], rtol=0, atol=1e-12)
    moved = np.abs(paths[0][-1, :3] - _start()).max()
    assert moved < 1e-7 if case == "rest" else moved > 1e-4


def _inputs(hold: np.ndarray, case: str, stop: float) -> np.ndarray:
    dtype = [("time", float)] + [(n, float) for n in TAU]
    step = STEP if case == "step" else np.zeros(4)
    # a jump is two rows at the same time (fmpy interpolates between rows)
    rows = [(0.0, *hold), (T_STEP, *hold), (T_STEP, *(hold + step)), (stop, *(hold + step))]
    return np.array(rows, dtype=dtype)


@pytest.mark.slow
@pytest.mark.parametrize("interface", ["CoSimulation", "ModelExchange"])
@pytest.mark.parametrize("case", ["rest", "step"])
def test_fmpy_simulate_matches_fmi2(small_fmus, holding_torques, interface, case):
    stop = 0.1
    results = [simulate_fmu(str(fmu), fmi_type=interface, stop_time=stop, output_interval=0.01,
                            start_values=PARAMETERS, input=_inputs(holding_torques, case, stop),
                            output=RECORD, relative_tolerance=1e-8)
               for fmu in small_fmus]
    a, b = (np.array([r[n] for n in RECORD], dtype=float) for r in results)
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-12)
    moved = np.abs(a[:3, -1] - _start()).max()
    assert moved < 1e-6 if case == "rest" else moved > 1e-5


# ---------------------------------------------------------------- FMI 3.0 entry points

def _open(fmu3, md3, cls=FMU3Slave, **kwargs):
    ident = (md3.coSimulation if cls is FMU3Slave else md3.modelExchange).modelIdentifier
    fmu = cls(guid=md3.guid, unzipDirectory=extract(str(fmu3)), modelIdentifier=ident,
              instanceName="p3")
    log: list[str] = []
    fmu.instantiate(logMessage=lambda env, status, cat, msg: log.append(msg.decode()), **kwargs)
    return fmu, log


def _vr(md, name: str) -> int:
    return next(v.valueReference for v in md.modelVariables if v.name == name)


def test_cosimulation_instantiation_flags(fmu3, md3):
    fmu = FMU3Slave(guid=md3.guid, unzipDirectory=extract(str(fmu3)),
                    modelIdentifier="CablePlatform", instanceName="p3")
    log: list[str] = []

    def logger(env, status, cat, msg):
        log.append(msg.decode())

    with pytest.raises(Exception, match="instantiate"):
        fmu.instantiate(eventModeUsed=True, logMessage=logger)
    assert "hasEventMode = false" in log[-1]
    fmu.instantiate(earlyReturnAllowed=True, logMessage=logger)  # fine: it never returns early
    fmu.enterInitializationMode(startTime=0.5)
    fmu.exitInitializationMode()
    ev, term, early, last = fmu.doStep(0.5, 1e-3)
    assert (ev, term, early) == (False, False, False) and last == pytest.approx(0.501)
    assert fmu.getFloat64([_vr(md3, "time")]) == [pytest.approx(0.501)]
    fmu.terminate()
    fmu.freeInstance()
    bad = FMU3Slave(guid="{00000000-0000-0000-0000-000000000000}",
                    unzipDirectory=extract(str(fmu3)), modelIdentifier="CablePlatform",
                    instanceName="x")
    with pytest.raises(Exception, match="instantiate"):
        bad.instantiate(logMessage=logger)
    assert "instantiationToken does not match" in log[-1]


def test_values_by_fmi3_value_reference(fmu3, md3):
    fmu, log = _open(fmu3, md3)
    n_vr, slack_vr = _vr(md3, "N_nodes"), _vr(md3, "cable[1].slack")
    fmu.setInt32([n_vr], [0])
    assert fmu.getInt32([n_vr]) == [0]
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    assert fmu.getBoolean([slack_vr]) == [False]
    m = fmu.getFloat64([_vr(md3, "platform.m")])
    assert m == [float(next(v.start for v in md3.modelVariables if v.name == "platform.m"))]
    # each refused call logs why (and leaves the instance in the error state: reset after it)
    refused = [(lambda: fmu.getFloat64([_vr(md3, "platform.m")], nValues=2), "nValues = 2"),
               (lambda: fmu.setFloat64([_vr(md3, "time")], [1.0]), "independent variable"),
               (lambda: fmu.setFloat64([_vr(md3, "platform.r[1]")], [1.0]),
                "use fmi3SetContinuousStates"),
               (lambda: fmu.getFloat32([0]), "no Float32 variables"),
               (lambda: fmu.getInt32([slack_vr]), "out of range"),
               (fmu.enterStepMode, "no event mode")]
    for call, why in refused:
        with pytest.raises(FMICallException):
            call()
        assert why in log[-1]
        fmu.reset()
    fmu.freeInstance()


def test_model_exchange_counts_nominals_and_derivatives(fmu3, md3):
    fmu, _ = _open(fmu3, md3, FMU3Model)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.updateDiscreteStates()
    fmu.enterContinuousTimeMode()
    n = fmu.getNumberOfContinuousStates()
    states = [d.variable.derivative for d in md3.derivatives]
    assert n == len(states) and fmu.getNumberOfEventIndicators() == 0

    def read(function) -> np.ndarray:
        out = (ctypes.c_double * n)()
        function(out, n)
        return np.array(out)

    nominal = read(fmu.getNominalsOfContinuousStates)
    assert list(nominal) == [float(s.nominal or 1.0) for s in states]
    x = read(fmu.getContinuousStates)
    np.testing.assert_array_equal(x, fmu.getFloat64([s.valueReference for s in states]))
    hold = fmu.getFloat64([_vr(md3, n) for n in per_cable("motor[{i}].tau_hold")])
    fmu.setFloat64([_vr(md3, n) for n in TAU], hold)
    dx = read(fmu.getContinuousStateDerivatives)
    ders = fmu.getFloat64([d.variable.valueReference for d in md3.derivatives])
    np.testing.assert_array_equal(dx, ders)
    assert np.abs(dx).max() < 1e-6  # the initial equilibrium is at rest
    fmu.terminate()
    fmu.freeInstance()


def test_fmu_state_round_trip_and_serialization(fmu3, md3):
    fmu, _ = _open(fmu3, md3)
    fmu.setInt32([_vr(md3, "N_nodes")], [2])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    tau = [_vr(md3, n) for n in TAU]
    r = [_vr(md3, n) for n in per_axis("platform.r[{k}]")]
    hold = fmu.getFloat64([_vr(md3, n) for n in per_cable("motor[{i}].tau_hold")])
    fmu.setFloat64(tau, list(np.array(hold) + STEP))
    t = 0.0
    for _ in range(20):
        fmu.doStep(t, 1e-3)
        t += 1e-3
    state = fmu.getFMUState()
    blob = fmu.serializeFMUState(state)
    fmu.freeFMUState(state)
    for k in range(20):
        fmu.doStep(t + k * 1e-3, 1e-3)
    after = fmu.getFloat64(r)
    fmu.setFMUState(fmu.deserializeFMUState(blob))
    for k in range(20):
        fmu.doStep(t + k * 1e-3, 1e-3)
    assert fmu.getFloat64(r) == after  # the restored state continues exactly
    fmu.freeInstance()
