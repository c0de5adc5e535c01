"""The third-party test FMUs of tests/fmu_factory.py (pythonfmu FMI 2.0, pythonfmu3 FMI 3.0):
valid for fmpy, exact zero-order-hold dynamics, FMI 2.0 and 3.0 agree, feed-through declared."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu
from scipy.linalg import expm

from tests.fmu_factory import gain_fmu, mass_spring_fmu

H = 1e-2  # communication step
T_END = 10.0
FREE = {"m": 1.0, "k": 4.0, "c": 0.2, "x0": 1.0}  # free oscillation, F = 0
FORCED = {"m": 1.0, "k": 4.0, "c": 2.0}  # x0 = v0 = 0, F = 2 (damping ratio 0.5)
F_CONST = 2.0


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("third_party_fmus")


@pytest.fixture(scope="session")
def mass_spring(fmu_dir):
    """{fmi_version: path} of the two mass-spring FMUs."""
    return {version: mass_spring_fmu(fmu_dir, fmi_version=version) for version in (2, 3)}


@pytest.fixture(scope="session")
def gain(fmu_dir):
    return gain_fmu(fmu_dir)


def _simulate(path, start_values, force=None):
    inputs = None
    if force is not None:
        inputs = np.array([(0.0, force), (T_END, force)], dtype=[("time", float), ("F", float)])
    return simulate_fmu(str(path), stop_time=T_END, output_interval=H, step_size=H,
                        start_values=start_values, input=inputs, output=["x", "v"])


@pytest.fixture(scope="session")
def free_runs(mass_spring):
    return {version: _simulate(path, FREE) for version, path in mass_spring.items()}


@pytest.fixture(scope="session")
def forced_runs(mass_spring):
    return {version: _simulate(path, FORCED, force=F_CONST)
            for version, path in mass_spring.items()}


def _damped(t, a, wd, x0, v0):
    """Free response of x'' + 2 a x' + (a**2 + wd**2) x = 0 (underdamped)."""
    return np.exp(-a * t) * (x0 * np.cos(wd * t) + (v0 + a * x0) / wd * np.sin(wd * t))


# (a) validity -----------------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("which", ["MassSpring2", "MassSpring3", "Gain2"])
def test_fmpy_validate_finds_no_problem(mass_spring, gain, which):
    path = {"MassSpring2": mass_spring[2], "MassSpring3": mass_spring[3], "Gain2": gain}[which]
    assert path.name == f"{which}.fmu"
    assert validate_fmu(str(path)) == []


@pytest.mark.slow
def test_interface_and_units(mass_spring):
    for version, path in mass_spring.items():
        md = read_model_description(str(path))
        assert md.fmiVersion.startswith(f"{version}.0")
        assert md.coSimulation.modelIdentifier == f"MassSpring{version}"
        by_name = {v.name: v for v in md.modelVariables}
        expected = {
            "m": ("parameter", "tunable", "kg", "1"),
            "k": ("parameter", "tunable", "N/m", "1"),
            "c": ("parameter", "tunable", "N.s/m", "0"),
            "x0": ("parameter", "fixed", "m", "0"),
            "v0": ("parameter", "fixed", "m/s", "0"),
            "F": ("input", "continuous", "N", "0"),
            "x": ("output", "continuous", "m", None),
            "v": ("output", "continuous", "m/s", None),
        }
        for name, (causality, variability, unit, start) in expected.items():
            v = by_name[name]
            assert (v.causality, v.variability, v.unit, v.start) == (causality, variability, unit,
                                                                     start), (version, name)
        assert {u.name for u in md.unitDefinitions} == {"kg", "m", "m/s", "N", "N/m", "N.s/m"}


# (b) free oscillation ---------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
def test_free_oscillation_matches_the_analytic_solution(free_runs, version):
    r = free_runs[version]
    t = r["time"]
    assert len(t) == round(T_END / H) + 1 and t[-1] == pytest.approx(T_END)
    a = FREE["c"] / (2 * FREE["m"])
    wd = np.sqrt(FREE["k"] / FREE["m"] - a**2)
    x = _damped(t, a, wd, FREE["x0"], 0.0)
    np.testing.assert_allclose(r["x"], x, rtol=0, atol=1e-9)
    v_exact = -np.exp(-a * t) * (a**2 + wd**2) / wd * FREE["x0"] * np.sin(wd * t)
    np.testing.assert_allclose(r["v"], v_exact, rtol=0, atol=1e-9)


# (c) constant force ----------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
def test_constant_force_approaches_the_static_offset(forced_runs, version):
    r = forced_runs[version]
    t = r["time"]
    offset = F_CONST / FORCED["k"]
    a = FORCED["c"] / (2 * FORCED["m"])
    wd = np.sqrt(FORCED["k"] / FORCED["m"] - a**2)
    np.testing.assert_allclose(r["x"], offset + _damped(t, a, wd, -offset, 0.0), rtol=0, atol=1e-9)
    assert abs(r["x"][-1] - offset) < 1e-4 and abs(r["v"][-1]) < 1e-4
    late = t > T_END / 2
    assert np.max(np.abs(r["x"][late] - offset)) < 0.01 * offset


# (d) FMI 3.0 == FMI 2.0 ------------------------------------------------------------------------

@pytest.mark.slow
def test_fmi3_gives_the_same_numbers_as_fmi2(free_runs, forced_runs):
    for runs in (free_runs, forced_runs):
        np.testing.assert_array_equal(runs[3]["time"], runs[2]["time"])
        np.testing.assert_array_equal(runs[3]["x"], runs[2]["x"])
        np.testing.assert_array_equal(runs[3]["v"], runs[2]["v"])


# (e) feed-through ------------------------------------------------------------------------------

def _dependencies(path):
    md = read_model_description(str(path))
    return {u.variable.name: u.dependencies for u in md.outputs}, md


@pytest.mark.slow
def test_mass_spring_declares_no_direct_feed_through(mass_spring):
    for path in mass_spring.values():
        outputs, md = _dependencies(path)
        # [] (attribute present and empty), not None (attribute absent = depends on all knowns)
        assert outputs == {"x": [], "v": []}
        initial = {u.variable.name: [d.name for d in u.dependencies] for u in md.initialUnknowns}
        assert initial == {"x": ["x0"], "v": ["v0"]}


@pytest.mark.slow
def test_gain_declares_direct_feed_through(gain):
    outputs, md = _dependencies(gain)
    assert {name: [d.name for d in deps] for name, deps in outputs.items()} == {"y": ["u"]}
    assert md.coSimulation.modelIdentifier == "Gain2"


def _instantiate(path, tmp_path):
    from fmpy import extract

    md = read_model_description(str(path))
    unzip = extract(str(path), unzipdir=str(tmp_path / path.stem))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=path.stem)
    fmu.instantiate()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return fmu, vr


@pytest.mark.slow
def test_feed_through_behaviour_at_one_communication_point(mass_spring, gain, tmp_path):
    """What the declarations promise: y follows u without a step, x does not follow F."""
    fmu, vr = _instantiate(gain, tmp_path)
    try:
        fmu.setReal([vr["K"]], [3.0])
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal([vr["u"]], [2.0])
        assert fmu.getReal([vr["y"]]) == [6.0]
        fmu.exitInitializationMode()
        fmu.setReal([vr["u"]], [-1.5])
        assert fmu.getReal([vr["y"]]) == [-4.5]
        fmu.doStep(0.0, H)
        fmu.setReal([vr["u"]], [0.25])
        assert fmu.getReal([vr["y"]]) == [0.75]
        fmu.terminate()
    finally:
        fmu.freeInstance()

    fmu, vr = _instantiate(mass_spring[2], tmp_path)
    try:
        fmu.setReal([vr["x0"], vr["v0"], vr["k"]], [0.5, -1.0, 4.0])
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        assert fmu.getReal([vr["x"], vr["v"]]) == [0.5, -1.0]  # initial unknowns from x0, v0
        fmu.exitInitializationMode()
        fmu.setReal([vr["F"]], [100.0])
        assert fmu.getReal([vr["x"], vr["v"]]) == [0.5, -1.0]  # no feed-through from F
        fmu.doStep(0.0, H)
        # the force acted over the step: the zero-order-hold map of (m, c, k) = (1, 0, 4)
        zoh = expm(np.array([[0.0, 1.0, 0.0], [-4.0, 0.0, 1.0], [0.0, 0.0, 0.0]]) * H)
        expected = zoh[:2] @ [0.5, -1.0, 100.0]
        np.testing.assert_allclose(fmu.getReal([vr["x"], vr["v"]]), expected, rtol=1e-15)
        fmu.terminate()
    finally:
        fmu.freeInstance()


# caching ----------------------------------------------------------------------------------------

@pytest.mark.slow
def test_built_fmus_are_reused_and_a_stale_hash_rebuilds(mass_spring, gain, fmu_dir):
    mtimes = {p: p.stat().st_mtime_ns for p in (*mass_spring.values(), gain)}
    assert mass_spring_fmu(fmu_dir, fmi_version=2) == mass_spring[2]
    assert mass_spring_fmu(fmu_dir, fmi_version=3) == mass_spring[3]
    assert gain_fmu(fmu_dir) == gain
    assert {p: p.stat().st_mtime_ns for p in mtimes} == mtimes

    other = fmu_dir / "stale"
    path = gain_fmu(other)
    stamp = path.with_name(path.name + ".sha256")
    digest = stamp.read_text()
    stamp.write_text("0" * 64)
    before = path.read_bytes()
    assert gain_fmu(other) == path
    assert stamp.read_text() == digest
    assert path.read_bytes() != before  # rebuilt (new GUID and timestamp)
    assert validate_fmu(str(path)) == []
    assert not [p for p in other.iterdir() if p.name.startswith(".")]  # no leftover build dirs


def test_bad_arguments():
    with pytest.raises(ValueError, match="fmi_version"):
        mass_spring_fmu("unused", fmi_version=1)
    with pytest.raises(ValueError, match="identifier"):
        gain_fmu("unused", name="not-a-name")


_LATE_BUILD = """
import sys
from fmpy import simulate_fmu
simulate_fmu(sys.argv[1], stop_time=0.1, output_interval=0.01)
simulate_fmu(sys.argv[2], stop_time=0.1, output_interval=0.01)
# the FMUs' embedded (and by now deleted) copies of the exporters are the imported ones
assert "resources" in sys.modules["pythonfmu"].__file__, sys.modules["pythonfmu"].__file__
assert "resources" in sys.modules["pythonfmu3"].__file__, sys.modules["pythonfmu3"].__file__
from tests.fmu_factory import gain_fmu, mass_spring_fmu
print(gain_fmu(sys.argv[3], name="LateGain"))
print(mass_spring_fmu(sys.argv[3], fmi_version=3, name="LateMassSpring"))
"""


@pytest.mark.slow
def test_building_after_loading_a_python_fmu_still_embeds_the_binaries(mass_spring, gain,
                                                                        tmp_path):
    """Regression: loading a pythonfmu FMU first leaves its embedded exporter copy (no binaries)
    in sys.modules; a later build must not use it."""
    root = Path(__file__).resolve().parents[1]
    done = subprocess.run([sys.executable, "-c", _LATE_BUILD, str(gain), str(mass_spring[3]),
                           str(tmp_path)], cwd=root, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    for line, binary in zip(done.stdout.split(), ["binaries/linux64/LateGain2.so",
                                                  "binaries/x86_64-linux/LateMassSpring3.so"],
                            strict=True):
        path = Path(line)
        assert binary in zipfile.ZipFile(path).namelist()
        assert validate_fmu(str(path)) == []
