"""The robustness study: each named mismatch gives the plant the value it says and leaves the
controller's model alone; ``cablecam robustness`` on a short, cheap loop writes its table, JSON
and figure; bad input is refused by name before anything runs; a case that fails, or whose
process dies, is a failed row and the study goes on; ``reproduce`` has the section."""

from __future__ import annotations

import faulthandler
import json
import multiprocessing as mp
import os
import signal
import sys

import numpy as np
import pytest

from analysis.cli import main
from analysis.study import robustness
from analysis.study.isolated import run_isolated
from analysis.study.metrics import loop_metrics
from analysis.study.reproduce import _robustness_section, robustness_matrix
from analysis.study.robustness import (
    ALL_AT_HALF,
    MISMATCHES,
    TOGETHER,
    case_index,
    robustness_cases,
    run_robustness,
)
from cosim import Plant
from cosim.loop.assembly import run_closed_loop
from cosim.loop.options import LoopOptions
from fmus.table import load_table
from tests.terminal import run_on_terminal

TABLE = load_table().by_name()
START = {name: var.start for name, var in TABLE.items()}
#: a 2 s edge, 2 nodes in plant and model: a case takes a fraction of a second
SHORT = ["--nodes", "2", "--param", "ctrl.nodes=2", "--waypoints", "10,10,5;11.5,10,5.5",
         "--durations", "2"]
SHORT_OPTS = LoopOptions(nodes=2, params={"ctrl.nodes": 2},
                         waypoints=[[10, 10, 5], [11.5, 10, 5.5]], durations=[2])
FORK = pytest.mark.skipif("fork" not in mp.get_all_start_methods(),
                          reason="the patched case runner reaches forked workers only")


def _plant_values(opts: LoopOptions, names: list[str]) -> dict[str, float]:
    """The values the plant FMU instance holds for ``names`` after initialization."""
    with Plant(opts.plant_values()) as plant:
        plant.initialize()
        return dict(zip(names, plant.get(names), strict=True))


def _robot_fields(opts: LoopOptions) -> dict:
    robot = opts.context().robot
    return {k: np.asarray(v).tolist() for k, v in vars(robot).items()}


def test_each_mismatch_gives_the_plant_what_it_says_and_leaves_the_model_alone():
    base = LoopOptions()
    cases = robustness_cases(base, ["paper"])
    assert list(cases) == ["paper | nominal", *(f"paper | {n}" for n in MISMATCHES),
                           f"paper | {ALL_AT_HALF}"]
    motors = [f"motor[{i}].{p}" for i in range(1, 5) for p in ("A", "tau_coulomb")]
    pulleys = [f"pulley[{i}].r[{k}]" for i in range(1, 5) for k in (1, 2, 3)]
    names = ["platform.m", "cable.rho", "cable.E", "N_nodes", *motors, *pulleys]
    nominal = _plant_values(cases["paper | nominal"], names)
    rho = base.cable_density
    expected = {  # relative to the model's values: the variable table's, the loop's density
        "mass+20%": {"platform.m": 1.2 * START["platform.m"]},
        "mass-20%": {"platform.m": 0.8 * START["platform.m"]},
        "rho+10%": {"cable.rho": 1.1 * rho},
        "rho-10%": {"cable.rho": 0.9 * rho},
        "E-20%": {"cable.E": 0.8 * START["cable.E"]},
        "inertia x1.5": {f"motor[{i}].A": 1.5 * START[f"motor[{i}].A"] for i in range(1, 5)},
        "pulley 5 cm": {"pulley[1].r[1]": START["pulley[1].r[1]"] + 0.05},
        "30 nodes": {"N_nodes": 30},
        "friction 0.3 N m": {f"motor[{i}].tau_coulomb": 0.3 for i in range(1, 5)},
        ALL_AT_HALF: {"platform.m": 0.9 * START["platform.m"], "cable.rho": 0.95 * rho,
                      "cable.E": 0.9 * START["cable.E"], "N_nodes": 20,
                      "pulley[1].r[1]": START["pulley[1].r[1]"] + 0.025,
                      **{f"motor[{i}].A": 1.25 * START[f"motor[{i}].A"] for i in range(1, 5)},
                      **{f"motor[{i}].tau_coulomb": 0.15 for i in range(1, 5)}},
    }
    assert nominal["cable.rho"] == rho and nominal["N_nodes"] == base.nodes == 10
    assert all(nominal[n] == START[n] for n in names if n not in ("cable.rho", "N_nodes"))
    model = _robot_fields(base)
    for name, changed in expected.items():
        opts = cases[f"paper | {name}"]
        got = _plant_values(opts, names)
        for var, value in got.items():  # what it says, and nothing else
            assert value == pytest.approx(changed.get(var, nominal[var]), rel=1e-12,
                                          abs=1e-12), (name, var)
        assert _robot_fields(opts) == model, name  # the controller's model stays nominal
        assert opts.as_dict()["params"] == base.as_dict()["params"], name
    shift = _plant_values(cases["paper | pulley 5 cm"], ["pulley[1].r[1]"])["pulley[1].r[1]"]
    assert shift - START["pulley[1].r[1]"] == pytest.approx(0.05, abs=1e-15)


def test_the_combined_case_is_every_parameter_once_and_sizes_scale_it():
    # one direction per parameter: mass and density cannot be heavier and lighter at once
    assert len({MISMATCHES[n].label for n in TOGETHER}) == len(TOGETHER) == len(
        {m.label for m in MISMATCHES.values()})
    index = case_index(["paper", "high"], [0.5, 1.0, 2.0])
    assert index["high | mass+20% x2"].size == 2.0
    assert "paper | mass+20% x1" not in index  # the named case is not run twice
    assert index["paper | all x2"].mismatches == TOGETHER
    named = [n for n, c in index.items() if c.named]
    assert len(named) == 2 * (len(MISMATCHES) + 2)
    cases = robustness_cases(LoopOptions(), ["paper"], [2.0])
    assert cases["paper | mass+20% x2"].plant_parameters["platform.m"] == pytest.approx(
        1.4 * START["platform.m"])
    assert cases["paper | 30 nodes x2"].plant_parameters["N_nodes"] == 50


@pytest.mark.slow
def test_the_command_on_a_short_loop_writes_table_json_and_figure(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["robustness", *SHORT, "--sizes", "0.5,1", "--workers", "2",
                 "--out", str(out)]) == 0
    said = capsys.readouterr().out
    assert "runs of the named set hold the limits (21 runs, 0 failed)" in said
    data = json.loads((out / "robustness.json").read_text())
    rows = data["cases"]
    assert len(rows) == 11 + len(MISMATCHES) + 1  # named set, each at 0.5, all at 1
    assert {r["path"] for r in rows.values()} == {"loop"}  # --waypoints: the loop's path
    assert data["paths"]["loop"] == {"waypoints": [[10, 10, 5], [11.5, 10, 5.5]],
                                     "durations": [2.0]}
    assert all(r["completed"] for r in rows.values())
    heavy = rows["loop | mass+20%"]
    assert heavy["plant_parameters"] == {"platform.m": pytest.approx(30.0)}
    assert rows["loop | nominal"]["plant_parameters"] == {}
    # the row is that plant's run: the same numbers from the loop run directly
    direct = loop_metrics(run_closed_loop(SHORT_OPTS.replace(
        plant_parameters={"platform.m": 1.2 * START["platform.m"]})))
    assert heavy["mean_error_m"] == direct["mean_error_m"]
    assert heavy["holds"] == (not heavy["verdict"])
    text = (out / "robustness.md").read_text()
    assert "**Verdict: " in text and "of 11 runs of the named set hold the limits" in text
    assert "Limits: mean <= 20 mm, max <= 60 mm" in text  # Table 1's density
    table = [line for line in text.splitlines() if line.startswith("| loop | ")]
    assert len(table) == 11 + len(MISMATCHES) + 1  # the named rows and the size rows
    assert f"| loop | {ALL_AT_HALF} | " in text and "| loop | all | " in text
    from matplotlib.image import imread

    image = imread(out / "robustness.png")
    assert image.shape[0] > 500 and image.shape[1] > 1000
    assert image[..., :3].std() > 0.05  # something is drawn


@pytest.mark.parametrize(("args", "text"), [
    (["--paths", "paper,nowhere"], "unknown path(s) ['nowhere']; the paths are 'paper'"),
    (["--paths", "paper,lowwide"], "did you mean low wide?"),
    (["--sizes", "0.5,big"], "--sizes '0.5,big' must be numbers separated by commas"),
    (["--sizes", "0"], "mismatch sizes [0.0]: every size must be a positive number"),
    (["--sizes", "3"], "robustness case 'paper | 30 nodes x3': plant parameter N_nodes = 70 "
     "is outside its range"),
    (["--nodes", "99"], "nodes = 99 is outside its range (0..50)"),
    (["--set", "platform.mm=30"], "unknown plant parameter 'platform.mm'"),
    (["--paths", "loop", "--waypoints", "10,10,5;30,25,10", "--durations", "0.5"],
     "path 'loop': the path leaves the wrench-feasible workspace"),
])
def test_bad_input_is_refused_by_name_before_anything_runs(tmp_path, capsys, args, text):
    out = tmp_path / "out"
    assert main(["robustness", *args, "--out", str(out)]) == 2
    assert text in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.slow
def test_a_failing_case_is_a_failed_row_and_the_study_goes_on(tmp_path):
    """Motors that hold the nominal plant at the start (3.62 N m needed) but not a heavier
    one (3.88 N m at +20 % mass, 3.85 N m at +10 % density): those two plants fail to
    initialize, the rest run."""
    opts = SHORT_OPTS.replace(plant_parameters={"motor[*].tau_max": 3.7})
    rows = run_robustness(opts, tmp_path, paths=["loop"], workers=2)
    failed = {name for name, r in rows.items() if not r["completed"]}
    assert failed == {"loop | mass+20%", "loop | rho+10%"}
    for name in failed:
        assert "no static equilibrium with feasible tensions" in rows[name]["error"]
        assert rows[name]["verdict"][0].startswith("failed: ") and not rows[name]["holds"]
    assert rows["loop | nominal"]["completed"] and rows["loop | mass-20%"]["completed"]
    text = (tmp_path / "robustness.md").read_text()
    row = next(line for line in text.splitlines() if line.startswith("| loop | mass+20% |"))
    assert "| - | - |" in row and "failed: " in row and "no static equilibrium" in row
    assert "\n" not in row.split("|")[-2]  # a long multi-line error fits one cell
    assert (tmp_path / "robustness.png").exists()
    assert (tmp_path / "identification.png").exists()


def _crash_heavy(options: dict) -> dict:
    if options["plant_parameters"].get("platform.m", 0.0) > START["platform.m"]:
        faulthandler.disable()  # pytest's traceback of the crash: noise here
        os.kill(os.getpid(), signal.SIGSEGV)  # as a crash in C code would
    return _original_run_case(options)


_original_run_case = robustness.run_case


@pytest.mark.slow
@FORK
def test_a_case_that_kills_its_worker_is_a_failed_row(tmp_path, monkeypatch):
    monkeypatch.setattr(robustness, "run_case", _crash_heavy)
    rows = run_robustness(SHORT_OPTS, tmp_path, paths=["loop"], workers=2)
    failed = {name for name, r in rows.items() if not r["completed"]}
    assert failed == {"loop | mass+20%"}  # the only plant heavier than the model
    assert rows["loop | mass+20%"]["error"] == ("the worker process died of SIGSEGV before "
                                                "it returned a result")
    assert sum(r["completed"] for r in rows.values()) == 10


def _job(kind: str) -> str:
    if kind == "abort":
        faulthandler.disable()
        os.abort()
    if kind == "exit":
        os._exit(3)
    if kind == "raise":
        raise RuntimeError("broken on purpose")
    return kind.upper()


def test_isolated_jobs_name_the_one_that_died():
    jobs = {"a": "ok", "b": "abort", "c": "fine", "d": "exit", "e": "raise"}
    got = dict(run_isolated(_job, jobs, workers=2, failed=lambda why: f"failed: {why}"))
    assert got == {"a": "OK", "c": "FINE",
                   "b": "failed: the worker process died of SIGABRT before it returned a "
                        "result",
                   "d": "failed: the worker process ended (exit code 3) before it returned "
                        "a result",
                   "e": "failed: RuntimeError: broken on purpose"}


def test_reproduce_has_the_robustness_section():
    study = robustness_matrix((0.0456, 0.456))
    assert len(study) == 2 * 11
    for name, (rho, case, opts) in study.items():
        assert opts.cable_density == rho and case.path == "paper" and case.named
        assert opts.controller == LoopOptions().controller  # the default controller
        assert name.startswith(f"robustness rho={rho:g} | paper | ")
    metrics = {"completed": True, "mean_error_m": 0.008, "max_error_m": 0.01,
               "final_error_m": 0.001, "tension_min_N": 40.0, "tension_max_N": 900.0,
               "slack_fraction": 0.0, "saturation_fraction": 0.0}
    rows = {f"{rho:g}": {name.partition(" | ")[2]: robustness.row(case, opts, metrics)
                         for name, (r, case, opts) in study.items() if r == rho}
            for rho in (0.0456, 0.456)}
    text = _robustness_section(rows)
    assert "## Robustness of the default controller" in text
    assert "### Robustness, cable density 0.0456 kg/m" in text
    # the same errors hold Table 1's limits but not the light cables' (5 mm mean)
    assert "**Verdict: 11 of 11 runs of the named set hold the limits.**" in text
    assert "**Verdict: 0 of 11 runs" in text


@pytest.mark.slow
@pytest.mark.skipif(sys.platform == "win32", reason="needs a pseudo-terminal")
def test_the_command_shows_a_progress_bar_on_a_terminal(tmp_path):
    code, shown = run_on_terminal([sys.executable, "-m", "analysis.cli", "robustness", *SHORT,
                                   "--sizes", "1", "--out", str(tmp_path)])
    assert code == 0, shown.decode(errors="replace")
    assert b"robustness" in shown and b"12/12" in shown and b"run" in shown
