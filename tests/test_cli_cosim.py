"""``cablecam cosim``: FMUs no one here wrote (the Modelica Reference FMUs) through ``run``,
``info``, ``check`` and ``sweep``, against the corpus's references (fmpy.simulate_fmu), the
FMUs' own equations and direct runs of our master; refused inputs leave no folder behind.
The corpus lives in ``../shared/third_party_fmus`` (tests/reference_corpus.py)."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from analysis.cli import main
from analysis.study.sweep import read_results
from cosim import FmuSlave, Master, System
from tests.reference_corpus import (
    ME_TOLERANCE,
    MODELS,
    assert_matches_reference,
    available,
    experiment,
    fmu_path,
    reference,
)
from tests.terminal import run_on_terminal
from tests.test_reference_fmus import _without_resources

SOURCE, SINK = "Dahlquist", "Feedthrough"
IN, OUT = "Float64_continuous_input", "Float64_continuous_output"


def cosim(*argv: object) -> int:
    return main(["cosim", *map(str, argv)])


def read_csv(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    data = np.array([[float(x) for x in row] for row in rows[1:]])
    return {name: data[:, k] for k, name in enumerate(rows[0])}


def read_json(path: Path) -> dict:
    return json.loads(Path(path).read_text())


# ------------------------------------------------------------------------------ one FMU
# FMI 1.0's archives are separate per interface: all of fmi1/cs and fmi1/me; FMI 2.0 and 3.0:
# every model in Co-Simulation, the models with events or states in Model Exchange
CASES = ([(v, m, "cs") for v in (1, 2, 3) for m in MODELS]
         + [(1, m, "me") for m in MODELS if available(1, m, "me")]
         + [(v, m, "me") for v in (2, 3) for m in ("BouncingBall", "Dahlquist", "Stair")])
# one case per FMI version in the fast core (-m "not slow"), the others marked slow
FAST_CASES = {(1, "BouncingBall", "cs"), (2, "BouncingBall", "me"), (3, "VanDerPol", "cs")}


@pytest.mark.parametrize(("version", "model", "interface"), [
    pytest.param(*case, id="fmi{}-{}-{}".format(*case),
                 marks=() if case in FAST_CASES else pytest.mark.slow) for case in CASES])
def test_one_fmu_runs_as_fmpy_and_matches_its_reference(version, model, interface, tmp_path):
    """Stop time and step from the FMU's default experiment (a step only where it has none and
    the reference's interval is not the default: FMI 1.0 has no step size there, and its
    Co-Simulation references use fmpy's automatic output interval, the default step, while
    its Model Exchange references have a finer one), every output recorded, as fmpy records a
    lone FMU."""
    md_step = experiment(version, model, interface)[1]
    from fmpy import read_model_description

    fmu = fmu_path(version, model, interface)
    de = read_model_description(str(fmu)).defaultExperiment
    default = de.stepSize or version == 3 or (version, interface) == (1, "cs")
    step = [] if default else ["--step", md_step]
    out = tmp_path / "out"
    assert cosim("run", fmu, "--interface", interface, *step, "--out", out) == 0
    summary = read_json(out / "result.json")
    assert summary["step_s"] == pytest.approx(md_step)
    assert summary["slaves"][model]["fmi_version"] == f"{version}.0"
    assert summary["slaves"][model]["interface"] == interface
    ref = reference(version, model, interface)
    got = read_csv(out / "result.csv")
    assert set(got) == {"time", *(f"{model}.{n}" for n in ref if n != "time")}
    terminated = summary["terminated"]
    assert_matches_reference(got, ref, version, model, interface,
                             terminated and (terminated["slave"], terminated["time_s"]),
                             slave=model, label=" cosim run")
    # FMI 1.0 Co-Simulation cannot end a run early (no "terminated" status)
    ends_itself = model == "Stair" and (version, interface) != (1, "cs")
    assert summary["status"] == ("terminated" if ends_itself else "ok")
    assert (out / "result.png").stat().st_size > 5000


# ------------------------------------------------------------------------------ SSP
@pytest.fixture
def pair_ssp(tmp_path) -> Path:
    """Dahlquist (FMI 2.0) driving Feedthrough (FMI 3.0) as an SSP of the project's writer."""
    system = System()
    system.add("source", FmuSlave(fmu_path(2, SOURCE)))
    system.add("ft", FmuSlave(fmu_path(3, SINK)))
    system.connect("source.x", f"ft.{IN}")
    system.set("ft.Float64_discrete_input", 2.5)
    path = system.to_ssp(tmp_path / "pair.ssp", name="pair", stop_time=2.0, step=0.1)
    system.close()
    return path


def _check_pair(out: Path) -> dict[str, np.ndarray]:
    """Dahlquist's x is its reference exactly; Feedthrough's output is its input, which the
    master set from x at the last communication point (x is a state: Gauss-Seidel steps
    Feedthrough first)."""
    got = read_csv(out / "result.csv")
    x_ref = reference(2, SOURCE, "cs")
    n = len(got["time"])
    np.testing.assert_array_equal(got["source.x"], x_ref["x"][:n])
    np.testing.assert_array_equal(got[f"ft.{OUT}"][1:], got["source.x"][:-1])
    assert got[f"ft.{OUT}"][0] == got["source.x"][0]  # initialization passed x(0) on
    return got


def test_ssp_runs_with_its_experiment_and_values(pair_ssp, tmp_path):
    out = tmp_path / "run"
    assert cosim("run", pair_ssp, "--record", f"source.x,ft.{OUT},ft.Float64_discrete_output",
                 "--out", out) == 0
    got = _check_pair(out)
    assert got["time"][-1] == pytest.approx(2.0) and len(got["time"]) == 21  # 2 s, 0.1 s
    np.testing.assert_array_equal(got["ft.Float64_discrete_output"], 2.5)  # the SSP's value
    summary = read_json(out / "result.json")
    assert summary["connections"] == [f"source.x -> ft.{IN}"]
    assert summary["order"] == ["ft", "source"]
    assert summary["parameters"] == {"ft.Float64_discrete_input": 2.5}
    assert set(summary["timings"]) == {"load_s", "run_s", "write_s"}
    # --set overrides the SSP's value; jacobi gives the same delay here (x is a state)
    out2 = tmp_path / "run2"
    assert cosim("run", pair_ssp, "--set", "ft.Float64_discrete_input=-1", "--algorithm",
                 "jacobi", "--stop", 1, "--record", f"source.x,ft.{OUT},"
                 "ft.Float64_discrete_output", "--out", out2) == 0
    got2 = _check_pair(out2)
    assert len(got2["time"]) == 11
    np.testing.assert_array_equal(got2["ft.Float64_discrete_output"], -1.0)
    assert read_json(out2 / "result.json")["algorithm"] == "jacobi"


def test_ssp_info_and_check(pair_ssp, capsys):
    assert cosim("info", pair_ssp, "--json") == 0
    info = json.loads(capsys.readouterr().out)
    assert info["system"]["kind"] == "ssp"
    assert info["default_experiment"] == {"start_s": 0.0, "stop_s": 2.0, "step_s": 0.1,
                                          "rates": {}, "algorithm": None}
    assert set(info["slaves"]) == {"source", "ft"}
    x = next(v for v in info["slaves"]["source"]["variables"] if v["name"] == "x")
    assert (x["causality"], x["type"], x["start"]) == ("output", "Real", "1")
    assert info["connections"] == [f"source.x -> ft.{IN}"]
    assert info["order"] == {"gauss-seidel": ["ft", "source"], "algebraic_loop": None}
    refused = {r["what"] for r in info["refused"]}
    assert {"ft.String_input", "ft.Binary_output"} <= refused  # not recordable, said why
    assert cosim("info", pair_ssp) == 0
    text = capsys.readouterr().out
    assert "Gauss-Seidel order: ft -> source" in text and "Float64_continuous_input" in text

    assert cosim("check", pair_ssp, "--json") == 0
    findings = json.loads(capsys.readouterr().out)
    assert all(f["ok"] for f in findings), findings
    assert {f["check"] for f in findings} >= {"SSP 1.0 schema", "fmpy validate",
                                               "connection (causality, type, unit)",
                                               "algebraic loops"}


def test_check_reports_schema_errors_and_algebraic_loops(pair_ssp, tmp_path, capsys):
    import zipfile

    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(pair_ssp) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "SystemStructure.ssd":
                data = data.replace(b"<ssd:Connections>", b"<ssd:Bogus/><ssd:Connections>")
            zout.writestr(item, data)
    assert cosim("check", bad) == 1
    text = capsys.readouterr().out
    assert "PROBLEM SSP 1.0 schema" in text and "Bogus" in text
    # two feed-through FMUs in a ring: no Gauss-Seidel order
    a, b = fmu_path(3, SINK), fmu_path(2, SINK)
    assert cosim("check", a, b, "--connect", f"Feedthrough.{OUT}=Feedthrough_2.{IN}",
                 "--connect", f"Feedthrough_2.{OUT}=Feedthrough.{IN}") == 1
    text = capsys.readouterr().out
    assert "PROBLEM algebraic loops" in text and "algebraic loop" in text


# ------------------------------------------------------------------------------ FMU files
def test_fmu_files_with_a_connection_file(tmp_path):
    conn = tmp_path / "pair.toml"
    conn.write_text(f'connections = ["{SOURCE}.x -> {SINK}.{IN}"]\n'
                    f'[parameters]\n"{SINK}.Float64_discrete_input" = 4.0\n')
    out = tmp_path / "out"
    assert cosim("run", fmu_path(2, SOURCE), fmu_path(3, SINK), "--connections", conn,
                 "--stop", 2, "--record", f"{SOURCE}.x,{SINK}.{OUT},"
                 f"{SINK}.Float64_discrete_output", "--out", out) == 0
    got = read_csv(out / "result.csv")
    np.testing.assert_array_equal(got[f"{SINK}.{OUT}"][1:], got[f"{SOURCE}.x"][:-1])
    np.testing.assert_array_equal(got[f"{SINK}.Float64_discrete_output"], 4.0)
    np.testing.assert_array_equal(got[f"{SOURCE}.x"], reference(2, SOURCE, "cs")["x"][:21])


def test_fmi1_fmus_info_check_and_run(tmp_path, capsys):
    """FMI 1.0 FMUs of both interfaces (separate archives) as FMU files: Dahlquist (Model
    Exchange) driving Feedthrough (Co-Simulation). info and check see them as FMI 2.0's; the
    run is the reference; rollback is refused, saying why (FMI 1.0 has no FMU state)."""
    source, sink = fmu_path(1, SOURCE, "me"), fmu_path(1, SINK, "cs")
    pair = [source, sink, "--connect", f"{SOURCE}.x={SINK}.{IN}"]
    assert cosim("info", *pair, "--json") == 0
    info = json.loads(capsys.readouterr().out)
    assert {n: (s["fmi_version"], s["interface"]) for n, s in info["slaves"].items()} == {
        SOURCE: ("1.0", "me"), SINK: ("1.0", "cs")}
    assert info["default_experiment"]["step_s"] is None  # FMI 1.0 has no step size there
    variables = {v["name"]: v for v in info["slaves"][SOURCE]["variables"]}
    assert (variables["x"]["causality"], variables["k"]["causality"]) == ("output", "parameter")
    assert info["connections"] == [f"{SOURCE}.x -> {SINK}.{IN}"]
    assert info["order"]["gauss-seidel"] == [SINK, SOURCE]  # x is a state
    assert {r["what"] for r in info["refused"]} == {f"{SINK}.String_input",
                                                     f"{SINK}.String_output"}
    assert cosim("info", *pair) == 0
    assert f"slave {SOURCE}: {SOURCE} (FMI 1.0, ME, {source})" in capsys.readouterr().out

    assert cosim("check", *pair, "--json") == 0
    findings = json.loads(capsys.readouterr().out)
    assert all(f["ok"] for f in findings), findings
    assert [f["what"] for f in findings if f["check"] == "fmpy validate"] == [
        f"{SOURCE} (Dahlquist.fmu)", f"{SINK} (Feedthrough.fmu)"]

    out = tmp_path / "out"
    assert cosim("run", *pair, "--stop", 2, "--step", 0.01, "--record",
                 f"{SOURCE}.x,{SINK}.{OUT}", "--out", out) == 0
    got = read_csv(out / "result.csv")
    x_ref = reference(1, SOURCE, "me")
    assert len(got["time"]) == 201
    np.testing.assert_allclose(got["time"], x_ref["time"][:201], atol=1e-9)
    np.testing.assert_allclose(got[f"{SOURCE}.x"], x_ref["x"][:201], rtol=0,
                               atol=ME_TOLERANCE[SOURCE])
    np.testing.assert_array_equal(got[f"{SINK}.{OUT}"][1:], got[f"{SOURCE}.x"][:-1])

    refused = tmp_path / "refused"
    assert cosim("run", *pair, "--rollback", "--out", refused) == 2
    err = capsys.readouterr().err
    assert f"'{SOURCE}' (FMI 1.0 has no FMU state" in err, err
    assert not refused.exists()


def test_a_failing_run_writes_the_fmus_last_messages(tmp_path, capsys):
    broken = _without_resources(2, tmp_path)  # Resource.fmu without resources/y.txt
    out = tmp_path / "out"
    assert cosim("run", broken, "--step", 1, "--out", out) == 1
    summary = read_json(out / "result.json")
    assert summary["status"] == "failed"
    assert "initialization failed" in summary["error"] and "y.txt" in summary["error"]
    assert any("y.txt" in m for m in summary["messages"]["Resource2"])
    assert "the run failed" in capsys.readouterr().err


@pytest.mark.parametrize("case", ["not an FMU", "missing FMU", "unknown kind", "--set name",
                                  "--set value", "--record", "--connect", "--connect type",
                                  "--rates", "bad stop time"])
def test_refused_inputs_name_the_error_and_leave_no_folder(case, tmp_path, capsys):
    fake = tmp_path / "fake.fmu"
    fake.write_text("not a zip archive")
    a, b = fmu_path(2, SOURCE), fmu_path(3, SINK)
    argv, expected = {
        "not an FMU": ([fake], f"{fake} is not a readable FMU"),
        "missing FMU": ([tmp_path / "gone.fmu"], "gone.fmu: no such file (a missing FMU)"),
        "unknown kind": ([tmp_path], "not a system file"),
        "--set name": ([a, "--set", "Dahlquist.kk=2"], "--set Dahlquist.kk: Dahlquist has no "
                       "variable 'kk'; did you mean k?"),
        "--set value": ([a, "--set", "Dahlquist.k=fast"], "k is Real, give a finite number"),
        "--record": ([a, "--record", "Dahlquist.y"], "--record Dahlquist.y: Dahlquist has no "
                     "variable 'y'"),
        "--connect": ([a, b, "--connect", "Dahlquist.x=Feedthrough.nope"],
                      "connection Dahlquist.x -> Feedthrough.nope: Feedthrough has no "
                      "variable 'nope'"),
        "--connect type": ([a, b, "--connect", "Dahlquist.x=Feedthrough.Int32_input"],
                           "Dahlquist.x is Real but Feedthrough.Int32_input is Integer"),
        "--rates": ([a, "--rates", "Dahlquistt=2"], "--rates names no slave Dahlquistt"),
        "bad stop time": ([fmu_path(2, SINK),
                           "--stop", "-1"], "must come after the start time"),
    }[case]
    out = tmp_path / "out" / "run"
    assert cosim("run", *argv, "--out", out) == 2
    err = capsys.readouterr().err
    assert err.startswith("cablecam cosim run: error: ") and expected in err, err
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------------------ sweep
SWEEP = f"""
system = ["{{ball}}", "{{sink}}"]
connect = ["BouncingBall.h=Feedthrough.{IN}"]

[metrics]
h_mean = "mean(BouncingBall.h)"
v_peak = "max(abs(BouncingBall.v))"
gap_rms = "rms(Feedthrough.{OUT} - BouncingBall.h)"
u_final = "final(Feedthrough.Float64_discrete_output)"

[grid]
"BouncingBall.e" = {{{{linspace = [0.55, 0.85, 4]}}}}
"Feedthrough.Float64_discrete_input" = [0.0, 1.0, 2.0, 3.0]
"""


def _direct(e: float) -> np.ndarray:
    system = System()
    system.add("BouncingBall", FmuSlave(fmu_path(2, "BouncingBall"), parameters={"e": e}))
    result = Master(system, 0.01).run(3.0, record=["BouncingBall.h", "BouncingBall.v"])
    system.close()
    return result


@pytest.mark.slow
def test_sweep_of_a_third_party_system_resumed_on_dask_equals_serial(tmp_path):
    config = tmp_path / "sweep.toml"
    config.write_text(SWEEP.format(ball=fmu_path(2, "BouncingBall"), sink=fmu_path(3, SINK)))
    serial, dask = tmp_path / "serial", tmp_path / "dask"
    assert cosim("sweep", config, "--out", serial, "--serial", "--no-progress") == 0
    assert cosim("sweep", config, "--out", dask, "--workers", 2, "--max-cases", 6,
                 "--no-progress") == 0
    assert len(read_results(dask)) == 6  # interrupted after 6 ...
    assert cosim("sweep", config, "--out", dask, "--workers", 2, "--no-progress") == 0
    first, second = ({r["case"]: r for r in read_results(d)} for d in (serial, dask))
    assert len(first) == 16 and set(first) == set(second)  # ... and resumed: the same 16
    for case, row in first.items():
        assert row["status"] == "ok", row
        other = second[case]
        assert {k: v for k, v in row.items() if k != "wall_time_s"} == {
            k: v for k, v in other.items() if k != "wall_time_s"}
    # the metrics against a direct run of the ball and the Feedthrough's own equation
    for row in first.values():
        e, u = float(row["BouncingBall.e"]), float(row["Feedthrough.Float64_discrete_input"])
        direct = _direct(e)
        assert float(row["h_mean"]) == np.mean(direct["BouncingBall.h"])
        assert float(row["v_peak"]) == np.max(np.abs(direct["BouncingBall.v"]))
        assert float(row["u_final"]) == u
        h = direct["BouncingBall.h"]  # the sink shows h one step late (h is a state)
        assert float(row["gap_rms"]) == pytest.approx(
            np.sqrt(np.mean(np.r_[0.0, h[:-1] - h[1:]] ** 2)), rel=1e-12)
    assert len({row["h_mean"] for row in first.values()}) == 4  # e changes the bounces
    assert (serial / "summary.png").is_file()
    assert json.loads((serial / "cases" / case / "metrics.json").read_text())["metrics"]


@pytest.mark.parametrize(("edit", "expected"), [
    (("BouncingBall.e", "BouncingBall.ee"), "grid.BouncingBall.ee: BouncingBall has no "
     "variable 'ee'"),
    (("mean(BouncingBall.h)", "mean(BouncingBall.hh)"), "metrics.h_mean: --record "
     "BouncingBall.hh"),
    (("mean(BouncingBall.h)", "BouncingBall.h"), "a series, not one number"),
    (("mean(BouncingBall.h)", "__import__('os')"), "unknown function __import__()"),
    (('"Feedthrough.Float64_discrete_input"', '"Feedthrough.Float64_discrete_output"'),
     "only parameters and inputs can be swept"),
])
def test_sweep_config_errors_name_the_key(edit, expected, tmp_path):
    from analysis.study.sweep_config import ConfigError

    config = tmp_path / "sweep.toml"
    config.write_text(SWEEP.format(ball=fmu_path(2, "BouncingBall"),
                                   sink=fmu_path(3, SINK)).replace(*edit))
    from analysis.study.cosim_sweep import load_cosim_config

    with pytest.raises(ConfigError, match=None) as err:
        load_cosim_config(config)
    assert expected in str(err.value)


@pytest.mark.slow
# ------------------------------------------------------------------------------ terminal, pacing
@pytest.mark.skipif(sys.platform == "win32", reason="needs a pseudo-terminal")
def test_run_shows_a_progress_bar_on_a_terminal_only(tmp_path):
    import subprocess

    cmd = [sys.executable, "-m", "analysis.cli", "cosim", "run", str(fmu_path(2, SOURCE)),
           "--step", "0.01"]  # 1000 steps of its 10 s
    code, shown = run_on_terminal([*cmd, "--out", str(tmp_path / "tty")])
    assert code == 0, shown.decode(errors="replace")
    assert b"1000/1000" in shown and b"step" in shown
    piped = subprocess.run([*cmd, "--out", str(tmp_path / "pipe")], capture_output=True,
                           text=True, timeout=120)
    assert piped.returncode == 0 and piped.stderr == "", piped.stderr


def test_real_time_paces_the_run(tmp_path):
    out = tmp_path / "out"
    assert cosim("run", fmu_path(3, "BouncingBall"), "--stop", 0.4, "--real-time", 1.5,
                 "--out", out) == 0
    summary = read_json(out / "result.json")
    assert summary["real_time_factor"] == 1.5
    assert summary["timings"]["run_s"] >= 0.4 * 1.5 * 0.98  # 0.6 s of wall clock at least


def test_a_broken_ssp_is_refused_by_name_and_leaves_no_folder(pair_ssp, tmp_path, capsys):
    import zipfile

    not_zip = tmp_path / "text.ssp"
    not_zip.write_text("no archive")
    without = tmp_path / "without.ssp"  # the SSD names resources/Dahlquist.fmu, not there
    with zipfile.ZipFile(pair_ssp) as zin, zipfile.ZipFile(without, "w") as zout:
        for item in zin.infolist():
            if not item.filename.endswith("Dahlquist.fmu"):
                zout.writestr(item, zin.read(item))
    for path, expected in [(not_zip, "neither an SSP archive (zip) nor an SSD file"),
                           (without, "'resources/Dahlquist.fmu' not found")]:
        out = tmp_path / "out"
        assert cosim("run", path, "--out", out) == 2
        err = capsys.readouterr().err
        assert expected in err and str(path) in err, err
        assert not out.exists()


def test_record_all_takes_locals_and_parameters(pair_ssp, tmp_path):
    """``--record all``: every variable with a value; Dahlquist's local der(x) is -k x."""
    out = tmp_path / "out"
    assert cosim("run", pair_ssp, "--record", "all", "--set", "source.k=0.5", "--out", out) == 0
    got = read_csv(out / "result.csv")
    assert {"source.der(x)", "source.k", "ft.Float64_tunable_parameter",
            "ft.Int64_input"} <= set(got)
    assert not any(n.startswith(("ft.String", "ft.Binary")) for n in got)
    np.testing.assert_array_equal(got["source.k"], 0.5)
    np.testing.assert_allclose(got["source.der(x)"], -0.5 * got["source.x"], rtol=1e-15)


def test_a_case_that_cannot_run_is_a_failed_record(tmp_path):
    from dataclasses import replace

    from analysis.study.cosim_sweep import load_cosim_config, run_cosim_case

    config = tmp_path / "sweep.toml"
    config.write_text(SWEEP.format(ball=fmu_path(2, "BouncingBall"), sink=fmu_path(3, SINK)))
    case = load_cosim_config(config).cases()[0]
    gone = replace(case, options={**case.options, "system": [str(tmp_path / "gone.fmu")]})
    record = run_cosim_case(gone)
    assert record["status"] == "failed" and record["metrics"] is None
    assert "gone.fmu: no such file" in record["error"]
    assert run_cosim_case(case)["status"] == "ok"
