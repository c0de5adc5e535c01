"""Parameter sweeps: config checks, case ids, Dask against direct runs, resume, failed cases, a
killed worker, seeded sampling and the summary figure (tiny loops: one 1.5 m edge in 1.5 s,
light cables, no interior nodes)."""

from __future__ import annotations

import csv
import json
import os
import tomllib

import numpy as np
import pytest

from analysis.cli import build_parser
from analysis.study.metrics import loop_metrics
from analysis.study.sweep import read_results, run_case, run_sweep
from analysis.study.sweep_config import ConfigError, load_config, parse_config
from analysis.study.sweep_figure import metric_value, summary_figure
from cosim.loop import LoopOptions, run_closed_loop

WAYPOINTS = [[10.0, 10.0, 5.0], [11.5, 10.0, 5.0]]
BASE = {"controller": "paper", "observer": "dob", "waypoints": WAYPOINTS, "durations": [1.5],
        "cable_density": 0.0456, "nodes": 0}
METRICS = ["mean_error_m", "max_error_m", "turning_point_errors_m", "tension_min_N",
           "completed"]


def config(grid: dict | None = None, random: dict | None = None, base: dict | None = None,
           metrics: list[str] = METRICS):
    swept = {**(grid or {}), **(random or {})}
    data = {"metrics": metrics,
            "base": {k: v for k, v in {**BASE, **(base or {})}.items() if k not in swept}}
    if grid is not None:
        data["grid"] = grid
    if random is not None:
        data["random"] = random
    return parse_config(data)


def reference(**fields) -> dict:
    """The metrics of a direct run_closed_loop of the tiny loop with ``fields`` changed."""
    opts = LoopOptions(**{**BASE, "waypoints": np.array(WAYPOINTS), **fields})
    metrics = loop_metrics(run_closed_loop(opts))
    metrics.pop("wall_time_s")
    return metrics


def cli(*argv: str) -> int:
    args = build_parser(argv).parse_args(list(argv))
    return args.func(args)


def case_metrics(out, case_id: str) -> dict:
    return json.loads((out / "cases" / case_id / "metrics.json").read_text())


# ------------------------------------------------------------------------------ config checks


@pytest.mark.parametrize(("text", "expected"), [
    ("[grid]\n\"plattform.m\" = [20, 30]", ["unknown parameter 'plattform.m'",
                                             "did you mean platform.m", "motor[*].A", "psi"]),
    ("[grid]\npsi = []", ["grid.psi is empty", "a number (> 0 s) or none"]),
    ("[grid]\nnodes = [1, 2.5]", ["grid.nodes[2] = 2.5", "a whole number in 0..50"]),
    ("[grid]\nplanner = [\"quintic\", \"fifth\"]", ["grid.planner[2] = 'fifth'", "'septic'"]),
    ("[grid]\ndob = [1, 0]", ["grid.dob[1] = 1", "true or false"]),
    ("[grid]\npsi = 0.3", ["a grid parameter takes a list", "[base]"]),
    ("[grid]\n\"platform.r_start[1]\" = [12.0]", ["set by the loop option 'waypoints'"]),
    ("[grid]\npsi = [0.3, 0.3]", ["lists 0.3 twice"]),
    ("[grid]\nspeed = [1, -2]", ["grid.speed[2] = -2", "a positive number"]),
    ("[random]\nsamples = 4\nseed = 1\nnodes = {uniform = [0, 3]}", ["uniform draws real",
                                                                      "use integers"]),
    ("[random]\nsamples = 4\nseed = 1\npsi = {uniform = [0.5, 0.2]}", ["uniform needs a < b"]),
    ("[random]\nsamples = 4\nseed = 1\npsi = {gauss = [0.5, 0.2]}", ["random.psi",
                                                                      "known: uniform, normal"]),
    ("[random]\nsamples = 0\nseed = 1\npsi = {uniform = [0.2, 0.5]}", ["random.samples = 0"]),
    ("[random]\nsamples = 3\nseed = {integers = [0, 9]}\npsi = {uniform = [0.2, 0.5]}",
     ["sampler's seed", "noise_seed"]),
    ("[random]\nsamples = 40\nseed = 2\ncable_density = {normal = [0.02, 0.05]}",
     ["random draw", "of cable_density", "is outside its range (>= 0 kg/m)"]),
    ("metrics = [\"mean_eror_m\"]\n[grid]\npsi = [0.3]", ["unknown metric 'mean_eror_m'",
                                                          "did you mean mean_error_m"]),
    ("metrics = [\"mean_error_m[1]\"]\n[grid]\npsi = [0.3]", ["only list metrics take an "
                                                              "index"]),
    ("[grid]\npsi = [0.3]\n[random]\nsamples = 2", ["exactly one of [grid]", "[random]"]),
    ("workers = 2\n[grid]\npsi = [0.3]", ["unknown top-level key(s) 'workers'"]),
    ("[base]\npsi = 0.3\n[grid]\npsi = [0.3, 0.5]", ["psi in both [base] and [grid]"]),
    ("[grid]\nseed = [1, 2]\nnoise_seed = [3]", ["seed and noise_seed both set seed"]),
    ("[grid]\ndurations = [[1.0, 1.0]]", ["durations gives 2 values for 3 edges",
                                           "one per edge"]),
])
def test_config_errors_name_the_key_and_what_is_right(tmp_path, text, expected):
    path = tmp_path / "bad.toml"
    path.write_text(text)  # no [base]: the paper's triangle (4 waypoints, 3 durations)
    with pytest.raises(ConfigError) as err:
        load_config(path)
    for piece in expected:
        assert piece in str(err.value), (piece, str(err.value))
    assert str(path) in str(err.value)


def test_cli_reports_bad_config_as_value_error(tmp_path):
    (tmp_path / "c.toml").write_text("[grid]\npsi = [0.3\n")
    with pytest.raises(ValueError, match="not valid TOML"):
        cli("sweep", str(tmp_path / "c.toml"), "--out", str(tmp_path / "o"), "--serial")
    with pytest.raises(ValueError, match="does not exist"):
        cli("sweep", str(tmp_path / "missing.toml"), "--serial")
    with pytest.raises(SystemExit):  # argparse: --serial and --scheduler exclude each other
        cli("sweep", "x.toml", "--serial", "--scheduler", "tcp://127.0.0.1:1")


def test_example_config_is_valid():
    from pathlib import Path

    import analysis.study

    cfg = load_config(Path(analysis.study.__file__).parent / "sweeps" / "example.toml")
    assert cfg.mode == "grid" and len(cfg.cases()) == np.prod([len(v)
                                                               for v in cfg.axes.values()])


def test_case_ids_hash_the_resolved_run():
    # speed 2 on 3 s durations is the same run as 1.5 s durations: the same id.
    a = config(grid={"speed": [2.0]}, base={"durations": [3.0]}).cases()[0]
    b = config(grid={"psi": ["default"]}).cases()[0]
    assert a.options["durations"] == [1.5] and a.id == b.id
    # a speed factor keeps every edge a whole number of 1 ms steps (the master needs that)
    fast = config(grid={"speed": [1.1, 0.9]}).cases()
    assert [c.options["durations"] for c in fast] == [[1.364], [1.667]]
    c = config(grid={"motor[*].A": [0.0008], "motor[2].C": [0.0003]}).cases()[0]
    assert c.options["plant_parameters"] == {**{f"motor[{i}].A": 0.0008 for i in range(1, 5)},
                                             "motor[2].C": 0.0003}
    assert c.id != b.id
    # platform.m written as a TOML dotted key (nested tables) is the plant parameter
    d = parse_config(tomllib.loads(f"[base]\nwaypoints = {WAYPOINTS}\ndurations = [1.5]\n"
                                   "[grid]\nplatform.m = [30]\n"))
    assert d.cases()[0].options["plant_parameters"] == {"platform.m": 30.0}


@pytest.mark.slow
def test_random_sampling_is_reproducible_by_seed():
    dists = {"psi": {"uniform": [0.2, 0.6]}, "bandwidth": {"loguniform": [2.0, 8.0]},
             "noise_seed": {"integers": [0, 3]}, "planner": {"choice": ["cubic", "quintic"]},
             "platform.m": {"normal": [25.0, 2.0]}}

    def sample(seed: int, n: int):
        return config(random={"samples": n, "seed": seed, **dists}).cases()

    a, b, other = sample(7, 200), sample(7, 200), sample(8, 200)
    assert [c.id for c in a] == [c.id for c in b]
    assert [c.parameters for c in a] == [c.parameters for c in b]
    assert [c.parameters for c in a] != [c.parameters for c in other]
    # more samples keep the first ones: an extended Monte Carlo resumes
    assert [c.id for c in sample(7, 20)] == [c.id for c in a[:20]]
    p = {k: np.array([c.parameters[k] for c in a]) for k in ("psi", "bandwidth", "platform.m")}
    assert p["psi"].min() >= 0.2 and p["psi"].max() <= 0.6
    assert p["bandwidth"].min() >= 2.0 and p["bandwidth"].max() <= 8.0
    # log-uniform: the log is uniform, so its median is the geometric mean (4)
    assert abs(np.median(p["bandwidth"]) - 4.0) < 0.6
    assert abs(p["platform.m"].mean() - 25.0) < 4 * 2.0 / np.sqrt(len(a))
    assert {c.parameters["noise_seed"] for c in a} == {0, 1, 2, 3}
    assert {c.options["seed"] for c in a} == {0, 1, 2, 3}
    assert {c.parameters["planner"] for c in a} == {"cubic", "quintic"}
    assert all(c.options["plant_parameters"]["platform.m"] == c.parameters["platform.m"]
               for c in a)


# ------------------------------------------------------------------------------ running


@pytest.mark.slow
def test_grid_on_local_cluster_equals_direct_runs(tmp_path):
    cfg = config(grid={"bandwidth": [5.0, 6.0], "psi": [0.3, 0.6]})
    outcome = run_sweep(cfg, tmp_path, workers=2, progress=False)
    assert (outcome.total, outcome.ran, outcome.ok, outcome.failed) == (4, 4, 4, 0)
    rows = read_results(tmp_path)
    assert len(rows) == 4
    for row in rows:
        bandwidth, psi = float(row["bandwidth"]), float(row["psi"])
        ref = reference(bandwidth=bandwidth, psi=psi)
        saved = case_metrics(tmp_path, row["case"])
        assert saved["status"] == "ok"
        assert saved["parameters"] == {"bandwidth": bandwidth, "psi": psi}
        assert int(saved["worker"].rsplit(":", 1)[1]) != os.getpid()  # ran in a Dask worker
        got = dict(saved["metrics"])
        got.pop("wall_time_s")
        assert got == ref  # exactly: same floats, from another process
        for m in ("mean_error_m", "max_error_m", "tension_min_N"):
            assert float(row[m]) == ref[m]
        assert json.loads(row["turning_point_errors_m"]) == ref["turning_point_errors_m"]
        assert row["completed"] == "True"
    info_png = tmp_path / "summary.png"
    assert info_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_resume_runs_only_the_rest(tmp_path, capsys):
    path = tmp_path / "sweep.toml"
    path.write_text(f"metrics = ['mean_error_m']\n[base]\nwaypoints = {WAYPOINTS}\n"
                    "durations = [1.5]\ncable_density = 0.0456\nnodes = 0\n"
                    "[grid]\npsi = [0.3, 0.4, 0.5]\n")
    out = tmp_path / "out"
    assert cli("sweep", str(path), "--out", str(out), "--serial", "--max-cases", "1",
               "--no-progress") == 0
    assert "1 run now (1 ok, 0 failed), 2 left" in capsys.readouterr().out
    first = read_results(out)
    assert len(first) == 1
    stamp = (out / "cases" / first[0]["case"] / "metrics.json").stat().st_mtime_ns
    with (out / "results.csv").open("a") as f:  # a client killed mid-write: a torn line
        f.write("0123456789ab,ok,0.4,0.0")
    assert cli("sweep", str(path), "--out", str(out), "--serial", "--no-progress") == 0
    assert "1 done before, 2 run now (2 ok, 0 failed), 0 left" in capsys.readouterr().out
    assert (out / "cases" / first[0]["case"] / "metrics.json").stat().st_mtime_ns == stamp
    with (out / "results.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["psi"] for r in rows] == ["0.3", "0.4", "0.5"]
    assert all(None not in r.values() for r in rows)
    # delete a row: that case (and only it) runs again
    lines = (out / "results.csv").read_text().splitlines(keepends=True)
    (out / "results.csv").write_text("".join(lines[:2] + lines[3:]))
    assert cli("sweep", str(path), "--out", str(out), "--serial", "--no-progress") == 0
    assert "2 done before, 1 run now" in capsys.readouterr().out
    assert sorted(r["psi"] for r in read_results(out)) == ["0.3", "0.4", "0.5"]
    # another sweep's table in the same directory is refused, naming the columns
    path.write_text(path.read_text().replace("'mean_error_m'", "'max_error_m'"))
    with pytest.raises(ValueError, match="another sweep's table"):
        cli("sweep", str(path), "--out", str(out), "--serial", "--no-progress")


@pytest.mark.slow
def test_failing_cases_are_recorded_and_the_rest_finish(tmp_path):
    # a negative platform mass the plant FMU refuses when it starts; speed 3 (1.5 m in 0.5 s)
    # leaves the wrench-feasible workspace, which the path check refuses before the run; only
    # (25, 1) runs. (A value the schema refuses, such as psi = -0.1, is a config error.)
    with pytest.raises(ConfigError, match=r"grid.psi\[1\] = -0.1 is outside its range"):
        config(grid={"psi": [-0.1, 0.3]})
    cfg = config(grid={"platform.m": [-1.0, 25.0], "speed": [1.0, 3.0]})
    outcome = run_sweep(cfg, tmp_path, serial=True, progress=False)
    assert (outcome.ran, outcome.ok, outcome.failed) == (4, 1, 3)
    rows = {(r["platform.m"], r["speed"]): r for r in read_results(tmp_path)}
    refused = rows[("-1.0", "1.0")]
    assert refused["status"] == "failed"
    assert "FmuError" in refused["error"] and "platform.m = -1" in refused["error"]
    for mass in ("-1.0", "25.0"):
        assert rows[(mass, "3.0")]["status"] == "failed"
        assert "wrench-feasible workspace" in rows[(mass, "3.0")]["error"]
    good = rows[("25.0", "1.0")]
    assert good["status"] == "ok" and good["error"] == ""
    assert float(good["mean_error_m"]) == reference()["mean_error_m"]
    saved = case_metrics(tmp_path, refused["case"])
    assert saved["status"] == "failed" and saved["metrics"] is None
    # the summary heat map shows the one value and leaves the failed cells empty
    info = summary_figure(read_results(tmp_path), cfg.parameters, "mean_error_m", "grid",
                          tmp_path / "s.png")
    assert info.kind == "heatmap" and info.x == ["-1.0", "25.0"] and info.y == ["1.0", "3.0"]
    assert info.values[0, 1] == float(good["mean_error_m"])
    assert np.isnan(info.values[0, 0]) and np.isnan(info.values[1]).all()
    # retry_failed runs the failed ones again (still failing: their new rows supersede)
    again = run_sweep(cfg, tmp_path, serial=True, progress=False, retry_failed=True)
    assert (again.skipped, again.ran, again.failed) == (1, 3, 3)


def test_a_run_that_stops_part_way_is_a_failed_row_with_its_metrics(tmp_path):
    # 10000x stiffer cables with a fixed 1 ms internal step and no damping: RK4 diverges
    cfg = config(grid={"cable.E": [2.8e14]}, base={"h_internal": 1e-3, "cable_damping": 0.0,
                                                    "nodes": 2})
    outcome = run_sweep(cfg, tmp_path, serial=True, progress=False)
    assert (outcome.ran, outcome.failed) == (1, 1)
    (row,) = read_results(tmp_path)
    assert row["status"] == "failed" and "diverged" in row["error"]
    assert row["completed"] == "False"
    saved = case_metrics(tmp_path, row["case"])
    assert saved["metrics"]["sim_time_s"] < 0.01 and not saved["metrics"]["completed"]


@pytest.mark.slow
def test_a_killed_worker_is_survived(tmp_path):
    from distributed import LocalCluster

    cfg = config(grid={"psi": [0.3, 0.4]})
    victim = cfg.cases()[1].id
    marker = tmp_path / "crashed"

    def crash_once(case, check_path):
        # The first worker to run the victim dies at once, as if killed (no cleanup at all).
        if case.id == victim and not marker.exists():
            marker.write_text(str(os.getpid()))
            os._exit(17)
        return run_case(case, check_path)

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        outcome = run_sweep(cfg, tmp_path / "out", scheduler=cluster.scheduler_address,
                            progress=False, runner=crash_once)
    assert marker.exists(), "the victim never ran"
    assert (outcome.ran, outcome.ok, outcome.failed) == (2, 2, 0)
    saved = case_metrics(tmp_path / "out", victim)
    assert saved["status"] == "ok"
    dead = int(marker.read_text())
    assert int(saved["worker"].rsplit(":", 1)[1]) != dead
    got = dict(saved["metrics"])
    got.pop("wall_time_s")
    assert got == reference(psi=0.4)


# ------------------------------------------------------------------------------ figure


def _rows(params: dict[str, list], metric: list, status: list[str] | None = None):
    n = len(metric)
    status = status or ["ok"] * n
    return [{"case": f"c{i}", "status": status[i], "m": metric[i],
             **{p: vals[i] for p, vals in params.items()}} for i in range(n)]


def test_summary_figure_kinds(tmp_path):
    line = summary_figure(_rows({"psi": ["0.5", "0.2", "0.3"], "nodes": ["1", "1", "1"]},
                                ["3.0", "1.0", "2.0"]), ["psi", "nodes"], "m", "grid",
                          tmp_path / "a.png")
    assert line.kind == "line" and line.parameters == ["psi"]
    assert line.x == [0.2, 0.3, 0.5] and line.values.tolist() == [1.0, 2.0, 3.0]
    bars = summary_figure(_rows({"planner": ["cubic", "quintic", "cubic", "quintic"]},
                                ["1.0", "[0.5, 4.0]", "3.0", "x"], ["ok", "ok", "ok", "failed"]),
                          ["planner"], "m", "grid", tmp_path / "b.png")
    assert bars.kind == "bars" and bars.x == ["cubic", "quintic"]
    assert bars.values.tolist() == [2.0, 4.0]  # mean of 1 and 3; the largest list entry
    rng = np.random.default_rng(0)
    xs, ys = rng.uniform(size=(2, 12)).astype(str)
    scatter = summary_figure(_rows({"a": list(xs), "b": list(ys)}, ["1.0"] * 12), ["a", "b"],
                             "m", "random", tmp_path / "c.png")
    assert scatter.kind == "scatter"
    panels = summary_figure(_rows({"a": list(xs), "b": list(ys), "c": list(xs)},
                                  ["1.0"] * 12), ["a", "b", "c"], "m", "random",
                            tmp_path / "d.png")
    assert panels.kind == "panels" and panels.parameters == ["a", "b", "c"]
    for name in "abcd":
        assert (tmp_path / f"{name}.png").stat().st_size > 5000
    assert metric_value("") != metric_value("")  # NaN
    assert metric_value("True") == 1.0 and metric_value("[null, 0.25]") == 0.25
