"""A controller written once, as a plug-in in this file only, works everywhere: ``cablecam run``
(by its ``module:Class`` name, its parameters as flags), ``cablecam reproduce`` (as more rows),
a sweep over its own parameter by name, ``export-ssp`` (an FMU carrying its parameters, run by
our master from the archive) and the sampled-loop linearization (whose eigenvalues are checked
against the nonlinear co-simulation).

The controller: a plain PD on the platform with gravity compensation, tensions from the middle of
the feasible interval, and a collocated winch damping (without it a PD on the platform alone,
with winch inertia and elastic cables between, does not damp the cable-stretch mode).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import curve_fit

from analysis.design.sampled_loop import loop_matrix, operating_point
from analysis.study.metrics import loop_metrics
from analysis.study.sweep import read_results, run_sweep
from analysis.study.sweep_config import parse_config
from cosim.control import LoopElement, ParameterError, Schema, parameter
from cosim.control.element import element_spec
from cosim.engine.ssp import read_ssp
from cosim.engine.ssp_runners import run_ours
from cosim.loop import LoopOptions, build_closed_loop, run_closed_loop
from cosim.loop.ssp_export import closed_loop_ssp

ROOT = Path(__file__).resolve().parents[1]


class PlainPD(LoopElement):
    """A PD on the platform with gravity compensation and winch damping."""

    role = "controller"
    inputs = {"X": "X", "V": "V", "X_d": "X_d", "V_d": "V_d", "A_d": "A_d",
              "omega": "motor.omega"}
    outputs = {"tau": "tau"}

    class Parameters(Schema):
        kp: float = parameter(36.0, "position gain", "1/s2", gt=0)
        kd: float = parameter(12.0, "velocity gain", "1/s", ge=0)
        kw: float = parameter(0.02, "winch damping", "N.m.s/rad", ge=0)

    def step(self, t, h):
        r, p = self.robot, self.params
        X, V = self.input("X"), self.input("V")
        a = (self.input("A_d") + p.kp * (self.input("X_d") - X)
             + p.kd * (self.input("V_d") - V))
        T = r.distribute_tensions(X, r.required_wrench(a), method="centred",
                                  raise_on_infeasible=False).tensions
        _, L_dot, _ = r.cable_kinematics(X, V, a)
        return {"tau": r.lever * T + p.kw * (-L_dot / r.lever - self.input("omega"))}


SPEC = element_spec(PlainPD)  # "tests.test_plugin_elements:PlainPD"
SHORT = {"waypoints": [[10.0, 10.0, 5.0], [11.5, 10.0, 5.5]], "durations": [2.0],
         "cable_density": 0.0456, "nodes": 2}


def options(**changes) -> LoopOptions:
    return LoopOptions(**{"controller": SPEC, "observer": None, **SHORT, **changes})


def _cablecam(*args: str) -> subprocess.CompletedProcess:
    exe = shutil.which("cablecam") or str(Path(sys.executable).with_name("cablecam"))
    return subprocess.run([exe, *args], capture_output=True, text=True, timeout=600, cwd=ROOT)


def test_its_parameters_are_declared_once_and_checked():
    opts = options(kp=20.0)  # the bare name is unique in this loop
    assert opts.param("ctrl.kp") == 20.0 and opts.param("ctrl.kd") == 12.0
    with pytest.raises(ParameterError, match=r"ctrl.kp = -1.0 is outside its range \(> 0 1/s2\)"):
        options(kp=-1.0)
    # the paper's observer needs the commanded tensions, which this controller does not write
    with pytest.raises(ParameterError, match=r"obs .* reads the signal 'T_cmd', which no "
                       r"element before it writes"):
        LoopOptions(controller=SPEC, **SHORT)


@pytest.mark.slow
def test_cablecam_run_takes_it_by_name_with_its_flags(tmp_path):
    help_text = _cablecam("run", "--controller", SPEC, "--observer", "none", "--help").stdout
    assert "--kp KP" in help_text and "position gain" in help_text and "--psi" not in help_text
    proc = _cablecam("run", "--controller", SPEC, "--observer", "none", "--kp", "25",
                     "--nodes", "2", "--cable-density", "0.0456", "--waypoints",
                     "10,10,5;11.5,10,5.5", "--durations", "2", "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("PlainPD, quintic, no observer")
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["controller"] == SPEC and metrics["observer"] is None
    assert metrics["options"]["params"] == {"ctrl.kp": 25.0, "ctrl.kd": 12.0, "ctrl.kw": 0.02}
    assert metrics["completed"] and metrics["slack_fraction"] == 0.0
    assert metrics["max_error_m"] < 0.2  # it tracks the 1.6 m edge
    assert {"cables.png", "motion.png", "tracking.png"} <= {p.name for p in tmp_path.iterdir()}


@pytest.mark.slow
def test_reproduce_gives_it_its_own_rows(tmp_path):
    """A reduced matrix (one planner, the light cables) to keep the suite short; the full one
    is the README's `cablecam reproduce`."""
    proc = _cablecam("reproduce", "--planners", "quintic", "--densities", "0.0456",
                     "--controller", SPEC, "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    report = (tmp_path / "report.md").read_text()
    assert (tmp_path / "report.html").stat().st_size > len(report)  # the figures inlined
    assert "| quintic nodob rho=0.0456 |" in report and "| quintic dob rho=0.0456 |" in report
    assert "| PlainPD quintic rho=0.0456 |" in report
    assert "PlainPD quintic dob" not in report  # it does not write what the observer reads
    assert "paper 0.16 vs 0.04 m" in report and "0.33 s" in report
    summary = json.loads((tmp_path / "summary.json").read_text())
    plain = summary["PlainPD quintic rho=0.0456"]
    assert plain["completed"] and plain["controller"] == SPEC
    # without the paper's feed-forward of the drives and the cable weight it tracks worse
    assert plain["mean_error_m"] > summary["quintic nodob rho=0.0456"]["mean_error_m"]
    assert summary["quintic nodob torque rho=0.0456"]["mean_error_m"] > 5 * summary[
        "quintic dob torque rho=0.0456"]["mean_error_m"]
    assert (tmp_path / "fig8_dob_rho=0.0456.png").exists()
    # the default controller's robustness section (on by default; tests/test_robustness.py)
    assert "## Robustness of the default controller" in report
    rows = json.loads((tmp_path / "robustness.json").read_text())["0.0456"]
    assert len(rows) == 11 and all(r["controller"] == LoopOptions().controller
                                   for r in rows.values() if r["completed"])


@pytest.mark.slow
def test_a_two_case_sweep_over_its_gain(tmp_path):
    cfg = parse_config({"metrics": ["mean_error_m", "max_error_m"],
                        "base": {"controller": SPEC, "observer": "none", **SHORT},
                        "grid": {"kp": [16.0, 49.0]}})
    cases = cfg.cases()
    assert [c.options["params"]["ctrl.kp"] for c in cases] == [16.0, 49.0]
    outcome = run_sweep(cfg, tmp_path, serial=True, progress=False)
    assert (outcome.ran, outcome.ok) == (2, 2)
    rows = {float(r["kp"]): r for r in read_results(tmp_path)}
    for kp, row in rows.items():
        direct = loop_metrics(run_closed_loop(options(kp=kp)))
        assert float(row["mean_error_m"]) == direct["mean_error_m"]
    assert float(rows[49.0]["mean_error_m"]) < float(rows[16.0]["mean_error_m"])  # stiffer


@pytest.mark.slow
def test_export_ssp_ships_it_as_an_fmu_with_its_parameters(tmp_path):
    opts = options(kp=30.0)
    path = closed_loop_ssp(opts, tmp_path)
    comps = {c.name: c for c in read_ssp(path).components}
    assert sorted(comps) == ["ctrl", "plant", "traj"]
    assert Path(comps["ctrl"].source).name.startswith("CablecamPlainPD_")
    assert comps["ctrl"].parameters["kp"] == 30.0 and comps["ctrl"].parameters["kw"] == 0.02
    record = [f"plant.platform.r[{k}]" for k in (1, 2, 3)] + [f"ctrl.tau[{i}]"
                                                             for i in range(1, 5)]
    from_archive = run_ours(path, record).result
    loop = build_closed_loop(opts)
    try:
        from cosim.engine.master import Master

        in_process = Master(loop.system, opts.step).run(opts.stop_time, record=record)
    finally:
        loop.close()
    for name in record:
        np.testing.assert_array_equal(from_archive[name], in_process[name])


def _damped(t, a, sigma, w, phase, c):
    return a * np.exp(sigma * t) * np.cos(w * t + phase) + c


def test_its_linearized_loop_predicts_the_co_simulation():
    """At rest at p1 with light gains (kp = 9 1/s2, kd = 1.2 1/s), the sampled loop's least
    damped slow eigenvalue says the loop grows slowly (about 0.28 1/s near 2 rad/s: a plain PD
    on this plant is slowly unstable at rest, as the paper's PD feed-forward is); after a small
    torque step the nonlinear co-simulation shows that frequency and growth."""
    p1 = [10.0, 10.0, 5.0]
    gains = {"kp": 9.0, "kd": 1.2}
    point = operating_point(np.array(p1), options(**gains))
    z = np.linalg.eigvals(loop_matrix(point))
    w = np.abs(np.angle(z)) / point.step
    slow = (w > 1.0) & (w < 6.0)
    mode = z[slow][np.argmax(np.abs(z[slow]))]
    predicted_sigma, predicted_w = np.log(np.abs(mode)) / point.step, np.angle(mode) / point.step
    assert predicted_sigma > 0.1
    run = run_closed_loop(options(**gains, waypoints=[p1, [p1[0] + 0.001, *p1[1:]]],
                                  durations=[8.0], torque_disturbance=0.05,
                                  params={"dist.start": 1.0}))
    assert run.error is None, run.error
    r = run.result
    after = r["time"] > 1.2
    t = r["time"][after] - 1.2
    k = int(np.argmax([np.ptp(r[f"plant.platform.r[{j}]"][after]) for j in (1, 2, 3)]))
    x = r[f"plant.platform.r[{k + 1}]"][after]
    guess = (np.ptp(x) / 2, predicted_sigma, abs(predicted_w), 0.0, x.mean())
    fit, _ = curve_fit(_damped, t, x, p0=guess, maxfev=20000)
    assert np.std(x - _damped(t, *fit)) < 0.05 * np.ptp(x)  # one mode describes it
    assert abs(fit[2]) == pytest.approx(abs(predicted_w), rel=0.05)
    assert fit[1] == pytest.approx(predicted_sigma, rel=0.25)


class _Integrator(LoopElement):
    """y(t + h) = y(t) + h u(t) per axis, written straight into the output array (the hot-path
    API of compiled elements)."""

    role = "sensor"
    slot = "integrator"
    inputs = {"u": "X_d"}
    outputs = {"y": "X"}

    def step(self, t, h):
        out, here = self.output_values, self.output_slice("y")
        out[here] += h * self.input_values[self.input_slice("u")]
        return None


def test_an_element_that_writes_its_output_array_in_place():
    from cosim.engine.master import Master
    from cosim.engine.slave import PySlave
    from cosim.engine.system import System

    element = _Integrator()
    assert element.input_slice("u") == slice(0, 3) and element.output_slice("y") == slice(0, 3)
    source = PySlave.from_function(lambda t, h: {f"u[{k}]": float(k) for k in (1, 2, 3)},
                                   {}, {f"u[{k}]": 0.0 for k in (1, 2, 3)}, feedthrough=False)
    system = System()
    system.add("src", source)
    system.add("int", element)
    for k in (1, 2, 3):
        system.connect(f"src.u[{k}]", f"int.u[{k}]")
    result = Master(system, 0.01, rollback=True).run(
        1.0, record=[f"int.y[{k}]" for k in (1, 2, 3)])
    # the source's outputs are k from its first step on (0 at t = 0): y(1) = k (1 - h)
    for k in (1, 2, 3):
        assert result[f"int.y[{k}]"][-1] == pytest.approx(k * 0.99, rel=1e-12)


def test_a_sweep_config_finds_a_plugin_file_beside_itself(tmp_path, monkeypatch):
    """``controller = "file.py:Class"`` in a config file means the file beside the config, not
    in whatever folder a (Dask) worker runs in."""
    from analysis.study.sweep_config import load_config

    folder = tmp_path / "study"
    folder.mkdir()
    shutil.copy(Path(__file__), folder / "my_pd.py")
    (folder / "sweep.toml").write_text(
        'metrics = ["mean_error_m"]\n[base]\ncontroller = "my_pd.py:PlainPD"\n'
        'observer = "none"\n[grid]\nkp = [16.0, 49.0]\n')
    monkeypatch.chdir(tmp_path)  # elsewhere: a relative path would not be found from here
    cases = load_config(folder / "sweep.toml").cases()
    assert {c.options["controller"] for c in cases} == {f"{folder / 'my_pd.py'}:PlainPD"}
    assert LoopOptions(**cases[0].options).controller.endswith("my_pd.py:PlainPD")
