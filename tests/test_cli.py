"""The ``cablecam`` command line (run as the console script a user types)."""

from __future__ import annotations

import contextlib
import csv
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from analysis.cli import main


def _cablecam(*args: str) -> subprocess.CompletedProcess:
    exe = shutil.which("cablecam")
    cmd = [exe, *args] if exe else [sys.executable, "-m", "analysis.cli", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300)


@pytest.mark.slow
def test_statics_prints_the_equilibrium_and_hover_drift():
    proc = _cablecam("statics", "--hover", "0.5")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("platform at [10, 10, 5] m")
    rows = [ln.split() for ln in lines[3:7]]
    assert [r[0] for r in rows] == ["1", "2", "3", "4"]
    sags = [float(r[6]) for r in rows]
    assert max(sags) > 4.0  # Table 1's heavy cables
    drift = float(lines[-1].split()[-2])
    assert drift < 1e-3


def test_fmu_path_points_to_a_built_fmu(plant_path):
    proc = _cablecam("fmu", "path")
    assert proc.returncode == 0
    assert proc.stdout.strip() == str(plant_path)


def test_a_reader_that_goes_away_ends_the_command_quietly(plant_path):
    """``cablecam cosim info X | head``: the pipe closes before the command has written; the
    command ends as a shell expects (128 + SIGPIPE), without a traceback."""
    proc = subprocess.Popen([sys.executable, "-m", "analysis.cli", "fmu", "path"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # before the interpreter has even imported the CLI
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141, err
    assert "Traceback" not in err and "BrokenPipe" not in err, err


@pytest.mark.slow
def test_workspace_writes_figure_and_fractions(tmp_path):
    proc = _cablecam("workspace", "--acceleration", "1.5", "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    data = json.loads((tmp_path / "workspace.json").read_text())
    assert 0 < data["dynamic_fraction"] < data["static_fraction"] < 1
    assert (tmp_path / "workspace.png").stat().st_size > 10_000


@pytest.mark.slow
def test_durations_table_lists_every_planner():
    proc = _cablecam("durations", "--rho", "0.0456")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert [ln.split(":")[0].strip() for ln in lines[1:]] == [
        "none", "parabolic", "cubic", "quintic", "septic"]
    assert "velocity jumps" in lines[1] and "T_min" in lines[4]


@pytest.mark.slow
def test_run_writes_timeseries_metrics_and_figures(tmp_path):
    proc = _cablecam("run", "--planner", "quintic", "--no-dob", "--nodes", "4",
                     "--cable-density", "0.0456", "--waypoints", "10,10,5;14,13,6",
                     "--durations", "3", "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    for key in ("planner", "dob", "turning_point_errors_m", "final_error_m", "mean_error_m",
                "max_error_m", "mean_error_estimate_m", "tension_min_N", "tension_max_N",
                "torque_max_abs_Nm", "max_tension_step_N", "max_jerk_mps3", "sim_time_s",
                "wall_time_s"):
        assert key in metrics
    assert metrics["sim_time_s"] == pytest.approx(3.0) and metrics["mean_error_m"] < 0.05
    header = (tmp_path / "timeseries.csv").read_text().splitlines()[0]
    assert header.startswith('"time","plant.platform.r[1]"') and '"traj.X_d[1]"' in header
    assert {"cables.png", "motion.png", "tracking.png", "observer.png"} <= {
        p.name for p in tmp_path.iterdir()}


@pytest.mark.slow
def test_run_sets_any_plant_parameter_and_element_parameter(tmp_path):
    """--set reaches the plant FMU (checked by rigid statics: with massless cables the start
    tensions hold the 30 kg platform, W T = m g), --param and derived flags reach the elements,
    and metrics.json's options say what ran."""
    from cosim.robot import CameraRobot

    assert main(["run", "--nodes", "0", "--cable-density", "0.0456", "--waypoints",
                 "10,10,5;11,10,5", "--durations", "2", "--set", "platform.m=30",
                 "--torque-disturbance", "0.5", "--param", "obs.psi=0.4", "--no-project",
                 "--record", ",".join([*(f"plant.cable[{i}].T_platform" for i in range(1, 5)),
                                       "dist.tau[1]"]),
                 "--out", str(tmp_path)]) == 0
    options = json.loads((tmp_path / "metrics.json").read_text())["options"]
    assert options["plant_parameters"] == {"platform.m": 30.0}
    assert options["torque_disturbance"] == 0.5
    assert options["params"]["obs.psi"] == 0.4 and options["params"]["obs.project"] is False
    assert options["params"]["dist.start"] == 0.5  # a quarter of the run, derived
    rows = list(csv.DictReader((tmp_path / "timeseries.csv").open()))
    T = np.array([float(rows[0][f"plant.cable[{i}].T_platform"]) for i in range(1, 5)])
    robot = CameraRobot.paper()
    force = robot.structure_matrix(np.array([10.0, 10.0, 5.0])) @ T
    np.testing.assert_allclose(force, [0.0, 0.0, 30.0 * robot.gravity], atol=1e-6 * T.sum())
    assert float(rows[-1]["dist.tau[1]"]) - float(rows[-1]["obs.tau[1]"]) == pytest.approx(0.5)


# cablecam reproduce: tests/test_plugin_elements.py::test_reproduce_gives_it_its_own_rows


def test_a_run_that_fails_part_way_keeps_what_it_recorded(tmp_path):
    """Nothing lost: light cables with 25 nodes need a much smaller internal step than 1 ms, so
    the plant diverges after about 0.02 s; the rows before it and a metrics file saying where
    and why are on disk. (With 20 nodes the instability is marginal: whether it crosses the
    FMU's divergence check within the 3 s turned on the last bit of the controller's EA.)"""
    from analysis.study.run import run_and_write
    from cosim.loop import LoopOptions

    opts = LoopOptions(cable_density=0.0456, nodes=25, plant_parameters={"h_internal": 1e-3},
                       waypoints=np.array([[10.0, 10.0, 5.0], [11.0, 10.0, 5.0]]),
                       durations=np.array([3.0]))
    run, _ = run_and_write(opts, tmp_path)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["status"] == "failed" and not metrics["completed"]
    assert 0.01 < metrics["failed_at_s"] < 3.0
    assert "plant" in metrics["error"] and "diverged" in metrics["error"]
    rows = (tmp_path / "timeseries.csv").read_text().splitlines()
    assert len(rows) - 1 == len(run.result) > 10
    assert float(rows[-1].split(",")[0]) == pytest.approx(metrics["failed_at_s"])
    assert metrics["mean_error_m"] < 0.05  # the metrics of what was recorded



def test_a_run_that_fails_before_its_first_sample_says_why(tmp_path, capsys):
    """A controller that fails in its setup: exit code 1, the error on stderr and in
    metrics.json (nothing was measured, so no error metrics), no traceback."""
    plugin = tmp_path / "broken.py"
    plugin.write_text("from cosim.control.heavy_cable import HeavyCableController\n\n\n"
                      "class Broken(HeavyCableController):\n"
                      "    def setup(self, start_time):\n"
                      "        raise RuntimeError('broken on purpose')\n")
    out = tmp_path / "run"
    assert main(["run", "--controller", f"{plugin}:Broken", "--out", str(out)]) == 1
    assert "broken on purpose" in capsys.readouterr().err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "failed" and metrics["failed_at_s"] is None
    assert "initialization failed in slave 'ctrl': broken on purpose" in metrics["error"]
    assert "mean_error_m" not in metrics and not (out / "timeseries.csv").exists()

@pytest.mark.parametrize(("args", "text"), [
    (["run", "--waypoints", "10,10;20,20,5", "--durations", "5"],
     "point 1 '10,10' is not x,y,z"),
    (["run", "--waypoints", "10,10,5;20,20,5", "--durations", "a,b"], "is not a finite number"),
    (["run", "--step", "0"], "step = 0.0 is outside its range (> 0 s)"),
    (["run", "--waypoints", "10,10,5;10.5,10,5", "--durations", "0.05"],  # peaks mid-edge
     "leaves the wrench-feasible workspace at t = 0.00 s"),
    (["run", "--nodes", "99"], "nodes = 99 is outside its range (0..50)"),
    (["run", "--cable-density", "-1"], "cable_density = -1.0 is outside its range (>= 0 kg/m)"),
    (["run", "--controller", "paper", "--bandwidth", "-6"],
     "ctrl.bandwidth = -6.0 is outside its range (> 0 rad/s)"),
    (["run", "--param", "obs.psy=0.3"], "unknown parameter 'obs.psy'; did you mean psi?"),
    (["run", "--param", "psi"], "--param 'psi': write NAME=VALUE"),
    (["run", "--set", "platform.mm=30"], "unknown plant parameter 'platform.mm'; did you mean "
     "platform.m"),
    (["run", "--set", "platform.r_start[1]=12"], "set by the loop option 'waypoints'"),
    (["run", "--set", "motor[*].A=fast"], "plant parameter motor[*].A = 'fast' is not valid"),
    (["run", "--controller", "cosim.control.observer:DisturbanceObserver"],
     "is an element of role observer; controller takes a controller"),
    (["run", "--controller", "no_such_module:PD"], "cannot import no_such_module"),
    (["run", "--out", "/proc/cablecam"], "cannot be written"),
    (["reproduce", "--planners", "quintic,foo"], "unknown planner(s) ['foo']; choose from"),
    (["reproduce", "--densities", "abc"], "must be cable densities in kg/m"),
    (["dob-design", "--poses", "1,2", "--no-fmu"], "--poses: point 1 '1,2' is not x,y,z"),
    (["export-ssp", "--waypoints", "10,10,5;11,10,5", "--durations", "1,2"],
     "gives 2 values for 1 edges"),
    (["run", "--waypoints", "10,10,5;20,20,5", "--durations", "5,5"],
     "gives 2 values for 1 edges"),
    (["run", "--waypoints", "10,10,5;20,20,5", "--durations", "-5"],
     "every duration must be a positive number"),
    (["run", "--waypoints", "10,10,5;20,20,5"], "--waypoints needs --durations"),
    (["run", "--waypoints", "10,10,5;30,25,10", "--durations", "0.5"],
     "leaves the wrench-feasible workspace at t = "),
    (["run", "--psi", "0.0004"], "makes the observer unstable at the communication step"),
    (["run", "--record", "plant.cable[1].sga"], "did you mean plant.cable[1].sag"),
])
def test_run_refuses_bad_input_before_running(capsys, tmp_path, args, text):
    """Refused with the parameter, its range and the value, before anything runs or any
    output folder is created."""
    out = tmp_path / "out"
    if "--out" not in args:
        args = [*args, "--out", str(out)]
    assert main(args) == 2
    assert text in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize(("args", "text"), [
    (["statics", "--pose", "10,10"], "is not a position x,y,z"),
    (["statics", "--pose", "60,10,5"], "outside the horizontal hull"),
    (["statics", "--nodes", "99"], "N_nodes = 99 is outside 0..50"),
    (["statics", "--rho", "-1"], "cable.rho = -1 is outside its range"),
    (["statics", "--hover", "-2"], "hover time -2.0 s must be a non-negative number"),
    # refused only after the workspace is computed (4-5 s)
    pytest.param(["workspace", "--out", "/proc/cablecam"], "cannot be written",
                 marks=pytest.mark.slow),
    (["workspace", "--acceleration", "-1"], "acceleration bound -1.0 must be non-negative"),
    # the help of a loop whose controller does not load would list another loop's flags
    (["run", "--controller", "no_such_file.py:Nope", "--help"], "no file"),
    (["run", "--observer", "cosim.control.observer:Nope", "--help"], "Nope"),
])
def test_bad_arguments_give_a_clear_error(capsys, args, text):
    # argparse rejects malformed values itself (exit 2); the rest come back from the FMU
    parse_error = "10,10" in args
    with pytest.raises(SystemExit) if parse_error else contextlib.nullcontext():
        assert main(args) == 2
    assert text in capsys.readouterr().err


@pytest.mark.slow
def test_run_paced_to_real_time_records_what_it_is_asked(tmp_path, capsys):
    """--real-time paces the run (wall time at least the simulated second; metrics.json says
    the factor and the overruns); --record adds a named variable to the default columns and
    --record all gives every variable; a factor that is not positive is refused."""
    base = ["run", "--controller", "paper", "--observer", "dob", "--nodes", "0",
            "--cable-density", "0.0456", "--waypoints", "10,10,5;10.5,10,5"]
    assert main([*base, "--durations", "1", "--real-time", "--record", "plant.cable[1].sag",
                 "--out", str(tmp_path / "paced")]) == 0
    assert "paced at 1x real time" in capsys.readouterr().out
    metrics = json.loads((tmp_path / "paced" / "metrics.json").read_text())
    assert metrics["real_time_factor"] == 1.0 and metrics["overruns"] >= 0
    assert metrics["wall_time_s"] >= 1.0
    paced = (tmp_path / "paced" / "timeseries.csv").open().readline()
    assert '"plant.cable[1].sag"' in paced and '"plant.cable[1].T_platform"' not in paced
    assert main([*base, "--durations", "1", "--record", "all",
                 "--out", str(tmp_path / "all")]) == 0
    every = (tmp_path / "all" / "timeseries.csv").open().readline()
    assert '"plant.cable[1].T_platform"' in every and '"traj.J_d[1]"' in every
    assert json.loads((tmp_path / "all" / "metrics.json").read_text())["overruns"] == 0
    with pytest.raises(SystemExit):
        main([*base, "--durations", "1", "--real-time", "0"])
    assert "'0' is not a positive number" in capsys.readouterr().err


def test_version_is_the_installed_package_s(capsys):
    """``cablecam --version`` prints the version the package was installed with."""
    from importlib.metadata import version

    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"cablecam {version('cablecam')}"


def test_every_command_s_help_ends_with_an_example_that_parses(capsys):
    """Each command (and the cosim group) shows its example as the last line of its --help,
    on one line to copy, and the example is a valid command line of that command (parsed,
    not run: it cannot rot unnoticed)."""
    import shlex

    from analysis.cli import build_parser
    from analysis.cli.examples import EXAMPLES, PREFIX

    for words, example in EXAMPLES.items():
        with pytest.raises(SystemExit):
            main([*words.split(), "--help"])
        assert capsys.readouterr().out.rstrip().splitlines()[-1] == PREFIX + example, words
        argv = shlex.split(example)[1:]
        args = build_parser(argv).parse_args(argv)
        assert args.command == words.split()[0] and callable(args.func), words


def test_a_command_without_an_example_is_refused_by_name():
    """A new command must bring its example (analysis/cli/examples.py)."""
    import argparse

    from analysis.cli.examples import add_examples

    parser = argparse.ArgumentParser(prog="cablecam")
    parser.add_subparsers().add_parser("teleport")
    with pytest.raises(KeyError, match=r"without an example.*teleport"):
        add_examples(parser)
