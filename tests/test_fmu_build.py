"""The FMU as an artefact: built by the project, valid FMI 2.0, the variable contract, the
source FMU compiles elsewhere (fmpy compile) and behaves like the binary."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from cosim import Plant
from cosim.loop.plant import per_axis
from fmus import plant_fmu, plant_source_fmu
from fmus.build.sources import c_sources
from fmus.table import load_table
from tests.conftest import run_torques

CONTRACT = {
    "input": ["motor[{i}].tau", "platform.F_ext[{k}]"],
    "output": ["platform.r[{k}]", "platform.v[{k}]", "platform.a[{k}]", "cable[{i}].T_platform",
               "cable[{i}].T_pulley", "cable[{i}].L_chord", "cable[{i}].L0", "cable[{i}].sag",
               "cable[{i}].slack", "motor[{i}].phi", "motor[{i}].omega", "motor[{i}].tau_applied",
               "motor[{i}].tau_hold", "energy.mechanical", "energy.motor_work"],
    "parameter": ["N_nodes", "platform.r_start[{k}]", "pulley[{i}].r[{k}]", "platform.m",
                  "cable.rho", "cable.E", "cable.d", "tension_split", "h_internal"],
    "calculatedParameter": ["cable.EA"],
}


def _expand(pattern: str) -> set[str]:
    return {pattern.format(i=i, k=k) for i in range(1, 5) for k in range(1, 4)}


@pytest.mark.slow
def test_fmpy_validate_finds_no_problem(plant_path):
    assert validate_fmu(str(plant_path)) == []


def test_binary_and_sources_are_in_the_archive(plant_path):
    names = zipfile.ZipFile(plant_path).namelist()
    assert "binaries/linux64/CablePlatform.so" in names
    assert {"sources/model.c", "sources/fmi2.c", "sources/statics_api.c", "sources/variables.c",
            "sources/variables.h", "modelDescription.xml"} <= set(names)
    assert {f"sources/{name}" for name in c_sources(2)} <= set(names)  # all it compiles


def test_variable_contract(plant_path):
    md = read_model_description(str(plant_path))
    by_name = {v.name: v for v in md.modelVariables}
    for causality, patterns in CONTRACT.items():
        for pattern in patterns:
            for name in _expand(pattern):
                assert name in by_name, name
                assert by_name[name].causality == causality, name
    assert by_name["platform.r[1]"].unit == "m"
    assert by_name["cable[2].T_platform"].unit == "N"
    assert by_name["motor[3].omega"].unit == "rad/s"
    assert md.modelExchange is not None and md.coSimulation is not None
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    assert md.coSimulation.canGetAndSetFMUstate


def test_direct_feed_through_is_declared(plant_path):
    """States and tensions do not depend on the torque inputs; the applied torque does."""
    md = read_model_description(str(plant_path))
    deps = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    assert not deps["platform.r[1]"] & inputs
    assert not deps["cable[1].T_platform"] & inputs
    assert deps["motor[2].tau_applied"] == {"motor[2].tau"}
    assert "platform.F_ext[3]" in deps["platform.a[3]"]


def test_one_table_drives_xml_and_c(plant_path):
    """Value references in the XML are the table's, and the C side agrees (defaults read back
    through the binary equal the table's start values)."""
    table = load_table()
    md = read_model_description(str(plant_path))
    xml = {v.name: (v.valueReference, v.start) for v in md.modelVariables}
    for v in table.variables:
        assert xml[v.name][0] == v.vr
    with Plant(fmu=plant_path) as plant:
        for name in ("platform.m", "cable.rho", "pulley[3].r[2]", "motor[4].tau_max"):
            assert plant.get([name])[0] == pytest.approx(float(xml[name][1]))


def test_build_is_cached_and_rebuilt_only_when_stale(plant_path):
    stamp = plant_path.stat().st_mtime_ns
    assert plant_fmu() == plant_path
    assert plant_path.stat().st_mtime_ns == stamp


@pytest.mark.slow
def test_source_fmu_compiles_with_fmpy_and_matches_the_binary(tmp_path, plant_path):
    src = tmp_path / "CablePlatform.fmu"
    shutil.copy(plant_source_fmu(), src)
    assert not any(n.startswith("binaries/") for n in zipfile.ZipFile(src).namelist())
    proc = subprocess.run([sys.executable, "-m", "fmpy", "compile", "--all-warnings",
                           "--warning-as-error", str(src)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert any(n.startswith("binaries/") for n in zipfile.ZipFile(src).namelist())
    push = lambda t: np.array([0.3, 0.0, -0.2, 0.1])  # noqa: E731
    paths = []
    for fmu in (plant_path, src):
        with Plant({"N_nodes": 5}, fmu=fmu) as plant:
            plant.initialize()
            paths.append(run_torques(plant, 1.0, push, per_axis("platform.r[{k}]")))
    np.testing.assert_allclose(paths[0], paths[1], rtol=0, atol=1e-9)
    assert np.linalg.norm(paths[0][-1] - paths[0][0]) > 1e-3


def test_wrong_guid_is_refused(plant_path):
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(plant_path))
    fmu = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=extract(
        str(plant_path)), modelIdentifier=md.coSimulation.modelIdentifier, instanceName="x")
    with pytest.raises(Exception, match="instantiate"):
        fmu.instantiate()
    fmu.freeLibrary()
