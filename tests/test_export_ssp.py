"""The closed loop as SSP for third-party masters (cosim.loop.element_fmu, cosim.loop.ssp_export,
cosim.engine.fmu_export, cosim.engine.ssp_runners): the exported trajectory, controller and
observer FMUs pass fmpy's validation; the SSP validates and carries the paper's data flow and
the plant's own equilibrium; run in our master it reproduces the in-process loop exactly
(Gauss-Seidel and Jacobi, also with disturbance elements); libcosim and Ecos, both Jacobi, agree
with our Jacobi run within 1 mm on the platform path; bad input gives clear errors.

Scenario: 1.5 m edge with a rise of 0.5 m in 2 s (quintic), light cables, 2 nodes, 1 ms step.
"""

from __future__ import annotations

import re
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from analysis.cli import main
from cosim import Plant
from cosim.control.feedforward import FeedForwardController
from cosim.control.observer import DisturbanceObserver
from cosim.engine.fmu_slave import FmuError, FmuSlave
from cosim.engine.master import Master
from cosim.engine.ssp import NS, read_ssp, validate_ssd
from cosim.engine.ssp_runners import run_ecos, run_libcosim, run_ours
from cosim.loop import LoopOptions, build_closed_loop
from cosim.loop.element_fmu import element_fmu, trajectory_fmu
from cosim.loop.plant import per_axis, per_cable
from cosim.loop.ssp_export import PARAMETER_SET, closed_loop_ssp

STOP = 2.0
PATH = [f"plant.{n}" for n in per_axis("platform.r[{k}]")]
RECORD = (PATH + [f"plant.{n}" for n in per_cable("motor[{i}].omega")]
          + [f"traj.X_d[{k}]" for k in (1, 2, 3)] + [f"ctrl.tau[{i}]" for i in range(1, 5)]
          + [f"ctrl.T_cmd[{i}]" for i in range(1, 5)] + [f"obs.tau[{i}]" for i in range(1, 5)])


def options(**changes) -> LoopOptions:
    fields = {"controller": "paper", "observer": "dob",
              "planner": "quintic", "nodes": 2, "cable_density": 0.0456, "step": 1e-3,
              "waypoints": np.array([[10.0, 10.0, 5.0], [11.5, 10.0, 5.5]]),
              "durations": np.array([STOP])} | changes
    return LoopOptions(**fields)


@pytest.fixture(scope="module")
def fmu_paths() -> dict[str, Path]:
    return {"trajectory": trajectory_fmu(), "controller": element_fmu(FeedForwardController),
            "observer": element_fmu(DisturbanceObserver)}


@pytest.fixture(scope="module")
def ssp(tmp_path_factory, fmu_paths) -> Path:
    return closed_loop_ssp(options(), tmp_path_factory.mktemp("ssp"))


def in_process(algorithm: str, opts: LoopOptions | None = None,
               record: list[str] = RECORD) -> np.ndarray:
    loop = build_closed_loop(opts or options())
    try:
        return Master(loop.system, 1e-3, algorithm=algorithm).run(STOP, record=record,
                                                                   progress=False)
    finally:
        loop.close()


@pytest.fixture(scope="module")
def runs(ssp) -> dict:
    out = {"ours-gs": run_ours(ssp, RECORD), "ours-jacobi": run_ours(ssp, RECORD,
                                                                    algorithm="jacobi"),
           "libcosim": run_libcosim(ssp, RECORD), "ecos": run_ecos(ssp, RECORD)}
    print("\nwall time for 2000 steps of 1 ms, load included: "
          + ", ".join(f"{k} {r.wall_time_s:.2f} s" for k, r in out.items()))
    return out


def max_difference(a: np.ndarray, b: np.ndarray, names: list[str]) -> float:
    """Largest |a - b| over ``names`` at the times both have."""
    common, ia, ib = np.intersect1d(np.round(a["time"], 9), np.round(b["time"], 9),
                                    return_indices=True)
    assert len(common) >= round(STOP / 1e-3)  # libcosim starts at t = h, the others at 0
    return max(float(np.max(np.abs(a[n][ia] - b[n][ib]))) for n in names)


# ------------------------------------------------------------------------------ the FMUs

@pytest.mark.slow
@pytest.mark.parametrize("role", ["trajectory", "controller", "observer"])
def test_exported_fmu_passes_fmpy_validate(fmu_paths, role):
    path = fmu_paths[role]
    assert validate_fmu(str(path)) == []
    done = subprocess.run([sys.executable, "-m", "fmpy", "validate", str(path)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "No problems found" in done.stdout


def _description(path: Path) -> ElementTree.Element:
    with zipfile.ZipFile(path) as zf:
        return ElementTree.fromstring(zf.read("modelDescription.xml"))


def test_model_descriptions_declare_what_masters_need(fmu_paths):
    """Unique model identifiers; fixed parameters; exact outputs; feed-through only where the
    Python slave has it (the trajectory has none, the controller's outputs see its inputs)."""
    roots = {role: _description(p) for role, p in fmu_paths.items()}
    names = {r.find("CoSimulation").get("modelIdentifier") for r in roots.values()}
    assert names == {"CablecamTrajectory", "CablecamFeedForwardController",
                     "CablecamDisturbanceObserver"}
    for root in roots.values():
        scalars = root.find("ModelVariables").findall("ScalarVariable")
        for sv in scalars:
            if sv.get("causality") == "parameter":
                assert sv.get("variability") == "fixed", sv.get("name")
            if sv.get("causality") == "output":
                assert sv.get("initial") == "exact", sv.get("name")
    traj = roots["trajectory"]
    assert all(u.get("dependencies") == ""
               for u in traj.find("ModelStructure/Outputs").findall("Unknown"))
    ctrl = roots["controller"]
    scalars = ctrl.find("ModelVariables").findall("ScalarVariable")
    index = {sv.get("name"): str(i + 1) for i, sv in enumerate(scalars)}
    tau1 = next(u for u in ctrl.find("ModelStructure/Outputs").findall("Unknown")
                if u.get("index") == index["tau[1]"])
    deps = set(tau1.get("dependencies").split())
    assert {index["X[1]"], index["omega[4]"], index["A_d[3]"]} <= deps
    assert index["bandwidth"] not in deps  # only inputs


@pytest.mark.parametrize(("role", "parameters", "message"), [
    ("trajectory", {"planner": "warp"}, r"CablecamTrajectory instance 'x'.*'warp'.*quintic"),
    ("trajectory", {"waypoints": "10,10,5;11,10"}, r"waypoints: point 2 '11,10' is not x,y,z"),
    ("observer", {"psi": -1.0}, r"CablecamDisturbanceObserver instance 'x'.*psi = -1.0 is "
     r"outside its range \(> 0 s\)"),
])
def test_a_bad_fmu_parameter_fails_the_first_step_naming_it(fmu_paths, role, parameters,
                                                            message):
    """The error is logged in initialization and the first fmi2DoStep is refused (pythonfmu
    mishandles Python exceptions, so the FMUs never raise one into it)."""
    slave = FmuSlave(fmu_paths[role], name="x", parameters=parameters, logging=True)
    try:
        slave.initialize(0.0, 1.0)
        assert any(status == "error" and re.search(message, text)
                   for status, _, text in slave.log)
        with pytest.raises(FmuError, match=message):
            slave.do_step(0.0, 1e-3)
    finally:
        slave.close()


def test_trajectory_fmu_outputs_the_start_point_already_in_initialization(fmu_paths):
    """Masters read outputs in initialization mode (libcosim, Ecos): they must already be the
    path's start, computed from the parameters set so far."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    path = str(fmu_paths["trajectory"])
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="t")
    fmu.instantiate()
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setString([vr["waypoints"]], ["3,4,5;6,4,5"])
        fmu.setString([vr["durations"]], ["2"])
        assert fmu.getReal([vr[f"X_d[{k}]"] for k in (1, 2, 3)]) == [3.0, 4.0, 5.0]
        fmu.exitInitializationMode()
        fmu.doStep(0.0, 1.0)
        x = fmu.getReal([vr["X_d[1]"]])[0]
        assert 4.4 < x < 4.6  # the quintic's midpoint is 4.5 at t = 1 s
        fmu.terminate()
    finally:
        fmu.freeInstance()


# ------------------------------------------------------------------------------ the SSP

def _paper_wiring() -> set[tuple[str, str, str, str]]:
    """The paper's data flow (trajectory -> controller (eq. 10) -> observer (eqs. 11-13) ->
    plant, the measurements back), written out by hand: what the archive must connect."""
    wires = set()
    for k in (1, 2, 3):
        for key in ("X_d", "V_d", "A_d"):
            wires.add(("traj", f"{key}[{k}]", "ctrl", f"{key}[{k}]"))
        wires.add(("plant", f"platform.r[{k}]", "ctrl", f"X[{k}]"))
        wires.add(("plant", f"platform.v[{k}]", "ctrl", f"V[{k}]"))
        wires.add(("ctrl", f"X_est[{k}]", "obs", f"X[{k}]"))
    for i in range(1, 5):
        wires.add(("plant", f"motor[{i}].phi", "ctrl", f"phi[{i}]"))
        wires.add(("plant", f"motor[{i}].omega", "ctrl", f"omega[{i}]"))
        wires.add(("plant", f"motor[{i}].omega", "obs", f"omega[{i}]"))
        wires.add(("ctrl", f"tau[{i}]", "obs", f"tau1[{i}]"))
        wires.add(("ctrl", f"T_cmd[{i}]", "obs", f"T_cmd[{i}]"))
        # the load cells: the controller starts from them at rest, the observer reads them
        # only with load = "measured"
        wires.add(("plant", f"cable[{i}].T_pulley", "ctrl", f"T_meas[{i}]"))
        wires.add(("plant", f"cable[{i}].T_pulley", "obs", f"T_meas[{i}]"))
        wires.add(("obs", f"tau[{i}]", "plant", f"motor[{i}].tau"))
    return wires


def test_ssp_validates_and_carries_the_paper_loop(ssp):
    assert validate_ssd(ssp) == []
    description = read_ssp(ssp)
    assert {(c.start_element, c.start_connector, c.end_element, c.end_connector)
            for c in description.connections} == _paper_wiring()
    comps = {c.name: c for c in description.components}
    assert sorted(comps) == ["ctrl", "obs", "plant", "traj"]
    plant = comps["plant"].parameters
    assert plant["N_nodes"] == 2 and plant["cable.rho"] == 0.0456
    # the plant starts held in its own equilibrium, solved here by the plant FMU itself
    with Plant({"N_nodes": 2, "cable.rho": 0.0456, "cable.c": 20.0,
                **dict(zip(per_axis("platform.r_start[{k}]"), [10.0, 10.0, 5.0],
                           strict=True))}) as probe:
        probe.initialize()
        tau_hold = list(probe.equilibrium()["tau_hold"])
    assert [plant[f"motor[{i}].tau"] for i in range(1, 5)] == tau_hold
    ctrl = comps["ctrl"].parameters
    assert [ctrl[f"loop.equilibrium.tau_hold[{i}]"] for i in range(1, 5)] == tau_hold
    assert ctrl["bandwidth"] == 6.0 and ctrl["loop.step"] == 1e-3
    assert comps["traj"].parameters["waypoints"] == "10.0,10.0,5.0;11.5,10.0,5.5"
    assert comps["obs"].parameters["psi"] == 0.3  # the light-cable default of the observer
    assert description.default_experiment == (0.0, STOP) and description.step_size == 1e-3
    with zipfile.ZipFile(ssp) as zf:
        root = ElementTree.fromstring(zf.read("SystemStructure.ssd"))
    names = {p.get("name") for p in root.iter(f"{{{NS['ssv']}}}ParameterSet")}
    assert names == {PARAMETER_SET}  # one name: Ecos applies one named set


# ------------------------------------------------------------------------------ the engines

@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_ssp_in_our_master_is_the_in_process_loop(runs, algorithm):
    """Same controller, same wiring, same parameters: identical to round-off."""
    reference = in_process(algorithm)
    run = runs["ours-gs" if algorithm == "gauss-seidel" else "ours-jacobi"]
    assert max_difference(run.result, reference, RECORD) <= 1e-10
    # and the loop does track: the platform follows the 1.6 m path to within decimetres
    error = np.sqrt(sum((reference[f"plant.platform.r[{k}]"] - reference[f"traj.X_d[{k}]"]) ** 2
                        for k in (1, 2, 3)))
    assert 0.0 < error.max() < 0.3


@pytest.mark.slow
def test_libcosim_and_ecos_agree_with_our_jacobi_run(runs):
    jacobi, gauss_seidel = runs["ours-jacobi"].result, runs["ours-gs"].result
    diffs = {name: max_difference(runs[name].result, jacobi, PATH)
             for name in ("libcosim", "ecos")}
    diffs["libcosim-ecos"] = max_difference(runs["libcosim"].result, runs["ecos"].result, PATH)
    print(f"\nmax platform-path difference (m): {diffs}")
    assert max(diffs.values()) < 1e-3
    # like with like: Jacobi differs from Gauss-Seidel (two steps more loop delay) far more
    coupling = max_difference(jacobi, gauss_seidel, PATH)
    assert coupling > 100 * max(diffs.values())
    for name in ("libcosim", "ecos"):  # every exported slave's outputs agree too
        assert max_difference(runs[name].result, jacobi, RECORD) < 1e-6


@pytest.mark.slow
def test_disturbance_elements_ship_in_the_ssp_too(tmp_path):
    """Every element is an FMU like any other: a loop with a gust and a torque disturbance,
    from its archive in our master, is the in-process loop exactly."""
    opts = options(gust=40.0, torque_disturbance=0.5)
    path = closed_loop_ssp(opts, tmp_path)
    comps = {c.name: c.parameters for c in read_ssp(path).components}
    assert sorted(comps) == ["ctrl", "dist", "gust", "obs", "plant", "traj"]
    assert comps["gust"]["amplitude"] == 40.0 and comps["dist"]["start"] == STOP / 4
    record = PATH + [f"dist.tau[{i}]" for i in range(1, 5)] + ["gust.F[1]"]
    run = run_ours(path, record)
    assert max_difference(run.result, in_process("gauss-seidel", opts, record), record) == 0.0
    assert run.result["gust.F[1]"].max() > 0.0


# ------------------------------------------------------------------------------ bad input

@pytest.mark.parametrize(("changes", "message"), [
    ({"planner": "warp"}, "warp"),
    ({"psi": -1.0}, r"obs.psi = -1.0 is outside its range"),
    ({"durations": np.array([1.0, 1.0])}, "duration"),
])
def test_bad_options_are_refused(tmp_path, changes, message):
    with pytest.raises(ValueError, match=message):
        closed_loop_ssp(options(**changes), tmp_path)
    assert not (tmp_path / "closed_loop.ssp").exists()


def test_command_writes_the_ssp(tmp_path, fmu_paths):
    assert main(["export-ssp", "--planner", "cubic", "--no-dob", "--nodes", "1",
                 "--waypoints", "10,10,5;11,10,5", "--durations", "1.5",
                 "--cable-density", "0.0456", "--out", str(tmp_path)]) == 0
    description = read_ssp(tmp_path / "closed_loop.ssp")
    comps = {c.name: c.parameters for c in description.components}
    assert comps["traj"]["planner"] == "cubic" and comps["obs"]["enabled"] is False
    assert comps["plant"]["N_nodes"] == 1 and description.default_experiment == (0.0, 1.5)


def test_command_bad_input(tmp_path, capsys):
    assert main(["export-ssp", "--waypoints", "10,10,5;11,10,5", "--durations", "1,2",
                 "--out", str(tmp_path)]) == 2
    assert "one per edge" in capsys.readouterr().err
    assert main(["export-ssp", "--waypoints", "10,10,5;11,10,5", "--out", str(tmp_path)]) == 2
    assert "--waypoints needs --durations" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # argparse names the valid planners
        main(["export-ssp", "--planner", "warp"])
    assert not (tmp_path / "closed_loop.ssp").exists()
