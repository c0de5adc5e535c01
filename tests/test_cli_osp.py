"""``cablecam cosim`` on OSP system structures: OSP's crane (``../shared/osp_cases/crane``, its
FMI 1.0 ``identity`` simulators and both functions included) through ``run``, ``info``,
``check`` and ``sweep``, against libcosim run in the test on the same file with the helpers of
tests/test_osp.py (libcosimpy's ``from_osp_config_file``, compared where every slave is due,
relative to each variable's size); a Reference-FMU case for the defaults from ``StartTime``
and ``EndTime``; bad files and unknown variables refused by name, leaving no folder.

The helpers come from tests/test_osp.py, imported inside the tests that run libcosim: that
module skips itself without libcosimpy, and the other tests here need none.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from analysis.study.sweep import read_results
from cosim.engine.osp import OspWarning, read_osp_system_structure, write_osp_system_structure
from tests.reference_corpus import osp_cases_dir
from tests.test_cli_cosim import cosim, read_csv, read_json

F1 = "KnuckleBoomCrane.p_Crane.f[1]"
CRANE_RATES = {"myScaling": 2, "mySum": 2, "CraneController": 2, "KnuckleBoomCrane": 2,
               "TrueIdentity": 2, "OneIdentity": 2}
TRUNCATED = ("KnuckleBoomCrane", "TrueIdentity", "OneIdentity")  # stepSize 2.03e-4 on 1e-4
CRANE_CONNECTIONS = [
    "KnuckleBoomCrane.p_Crane.f[1] -> mySum.in[0]",
    "CraneController.p_Crane.e[1] -> KnuckleBoomCrane.p_Crane.e[1]",
    "KnuckleBoomCrane.p_Crane.f[2] -> mySum.in[1]",
    "KnuckleBoomCrane.p_Crane.f[3] -> mySum.in[2]",
    "mySum.out -> CraneController.p_Crane.f[1]",
    "TrueIdentity.realOut -> myScaling.in",
    "myScaling.out -> OneIdentity.realIn"]


def _osp_tests():
    """tests/test_osp.py, whose helpers run libcosim (skips the test without libcosimpy)."""
    from tests import test_osp

    return test_osp


def _crane() -> Path:
    return osp_cases_dir() / "crane" / "OspSystemStructure.xml"


def _read(path: Path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OspWarning)
        return read_osp_system_structure(path)


def _recorded(path: Path) -> tuple[list[tuple[str, str]], int]:
    """What test_osp records of ``path`` (every Real, Integer and Boolean input and output of
    its FMUs) and the lcm of its rates (where every slave is due)."""
    osp = _read(path)
    try:
        return _osp_tests()._recordable(osp.system), math.lcm(*osp.rates.values())
    finally:
        osp.close()


@pytest.mark.slow
# ------------------------------------------------------------------------------ run
def test_the_crane_runs_through_the_cli_as_in_libcosim(tmp_path, capsys):
    """The whole crane, from the file alone (and --stop: it has no EndTime): StartTime 0.01 s,
    base step 1e-4 s, every simulator every 2 base steps (2.03e-4 s rounded down, with
    libcosim's warning), the functions' rates from their targets, the initial values, Jacobi.
    Every recorded variable agrees with libcosim to 1e-9 of its size."""
    t = _osp_tests()
    crane = _crane()
    record, every = _recorded(crane)
    names = [r for r, _ in record]
    assert {F1, "OneIdentity.realIn", "TrueIdentity.booleanOut"} <= set(names)
    out = tmp_path / "crane"
    assert cosim("run", crane, "--stop", 1.0, "--record", ",".join(names), "--out", out) == 0
    err = capsys.readouterr().err
    for name in TRUNCATED:
        assert (f"cablecam cosim run: warning: simulator '{name}': stepSize 0.000203 s is not a "
                "whole multiple of BaseStepSize 0.0001 s") in err, err
    summary = read_json(out / "result.json")
    assert (summary["algorithm"], summary["start_s"], summary["stop_s"], summary["step_s"]) == (
        "jacobi", 0.01, 1.0, 1e-4)
    assert summary["rates"] == CRANE_RATES
    assert summary["order"][:2] == ["myScaling", "mySum"]  # the functions first, as libcosim
    assert summary["connections"] == CRANE_CONNECTIONS
    assert summary["parameters"] == {"CraneController.cl1_min": 2.2,
                                     "CraneController.cl1_max": 3.8,
                                     "TrueIdentity.booleanIn": True,
                                     "OneIdentity.booleanIn": True}
    assert len(summary["system"]["warnings"]) == 3
    assert summary["slaves"]["TrueIdentity"]["fmi_version"] == "1.0"
    assert summary["slaves"]["mySum"] == {"type": "Sum"}

    got = read_csv(out / "result.csv")
    n = round(0.99 / 1e-4)
    assert len(got["time"]) == n + 1 and got["time"][0] == 0.01
    assert got["time"][-1] == pytest.approx(1.0, abs=1e-12)
    theirs, _ = t._libcosim(crane, record, n)
    agreement = t._agreement(got, theirs, every)
    assert set(agreement) == set(names)
    bad = {k: v for k, v in agreement.items() if not v <= t.RTOL}
    assert not bad, f"differ from libcosim by more than {t.RTOL:g} relative: {bad}"
    for name, value in t.CRANE_FINAL.items():  # libcosim's published end values
        assert got[name][-1] == pytest.approx(value, rel=t.RTOL)
    # the initial value and the function: OneIdentity.realIn = 0.1 * TrueIdentity's 0 + 123.4
    np.testing.assert_array_equal(got["OneIdentity.realIn"][every::every], 123.4)
    np.testing.assert_array_equal(got["TrueIdentity.booleanOut"][1:], 1.0)


def test_the_end_time_start_time_and_base_step_are_the_defaults(tmp_path):
    """A file with StartTime 0.5 s and EndTime 3 s (tests/test_osp.py's Reference-FMU case:
    both functions, initial values of every type, three rates) runs from the file alone, as
    libcosim runs it."""
    t = _osp_tests()
    path = t._reference_case(tmp_path / "ref")
    record, every = _recorded(path)
    out = tmp_path / "out"
    assert cosim("run", path, "--record", ",".join(r for r, _ in record), "--out", out) == 0
    summary = read_json(out / "result.json")
    assert (summary["start_s"], summary["stop_s"], summary["step_s"], summary["algorithm"]) == (
        0.5, 3.0, 0.01, "jacobi")
    assert summary["rates"] == {"scale": 2, "total": 4, "vdp": 1, "ft": 2, "ft2": 4}
    assert summary["system"]["warnings"] == []
    got = read_csv(out / "result.csv")
    assert len(got["time"]) == 251 and got["time"][0] == 0.5
    theirs, _ = t._libcosim(path, record, 250)
    t._assert_agree(got, theirs, every)
    np.testing.assert_array_equal(got["ft2.Int32_output"][4:], 7)  # an initial value


def test_rates_given_on_the_command_line_carry_the_functions_along(tmp_path):
    """--rates overrides a simulator's stepSize; a function's rate follows its targets (the
    lcm of theirs, as libcosim derives it) unless it is given too. The run's 400 base steps
    end inside KnuckleBoomCrane's last step of 3: it takes the one left."""
    out = tmp_path / "out"
    assert cosim("run", _crane(), "--stop", 0.05, "--rates", "CraneController=4",
                 "--rates", "KnuckleBoomCrane=3", "--record", F1, "--out", out) == 0
    summary = read_json(out / "result.json")
    assert summary["status"] == "ok" and summary["rows"] == 401
    assert summary["rates"] == {**CRANE_RATES, "mySum": 4, "CraneController": 4,
                                "KnuckleBoomCrane": 3}


@pytest.mark.parametrize("stop", [0.7, 1.23])
def test_the_fmus_are_told_no_stop_time_as_in_libcosim(stop, tmp_path):
    """The crane's FMUs refuse a step that ends past their stop time, and 0.01 s + 6898 steps
    of 1e-4 s, plus the last 2e-4 s, is an ulp past 0.7 s: told none (libcosim's setup), the
    run ends at the stop time."""
    out = tmp_path / "out"
    assert cosim("run", _crane(), "--stop", stop, "--record", F1, "--out", out) == 0
    summary = read_json(out / "result.json")
    assert summary["status"] == "ok" and summary["stop_time_defined"] is False
    assert read_csv(out / "result.csv")["time"][-1] == pytest.approx(stop, abs=1e-12)


def test_gauss_seidel_is_refused_naming_the_cranes_loop(tmp_path, capsys):
    out = tmp_path / "out"
    assert cosim("run", _crane(), "--stop", 1, "--algorithm", "gauss-seidel", "--out",
                 out) == 2
    err = capsys.readouterr().err
    assert "cablecam cosim run: error: gauss-seidel cannot run this system: algebraic loop" in err
    assert "KnuckleBoomCrane.p_Crane.f[1] -> mySum.in[0] -> mySum.out" in err
    assert "runs as jacobi (libcosim's fixedStep" in err and "leave out the algorithm" in err
    assert not out.exists()


# ------------------------------------------------------------------------------ info, check
def test_crane_info(capsys):
    crane = _crane()
    assert cosim("info", crane, "--json") == 0
    info = json.loads(capsys.readouterr().out)
    assert info["system"] == {"kind": "osp", "sources": [str(crane)]}
    assert info["default_experiment"] == {"start_s": 0.01, "stop_s": None, "step_s": 1e-4,
                                          "rates": CRANE_RATES, "algorithm": "jacobi"}
    assert list(info["slaves"]) == list(CRANE_RATES)
    assert info["slaves"]["myScaling"]["type"] == "LinearTransformation"
    assert [v["name"] for v in info["slaves"]["mySum"]["variables"]] == [
        "in[0]", "in[1]", "in[2]", "out"]
    assert info["slaves"]["OneIdentity"]["fmi_version"] == "1.0"
    assert info["connections"] == CRANE_CONNECTIONS
    assert info["parameters"]["CraneController.cl1_max"] == 3.8
    assert info["order"]["gauss-seidel"] is None
    assert "mySum.in[0] -> mySum.out" in info["order"]["algebraic_loop"]
    assert [w.split("'")[1] for w in info["warnings"]] == list(TRUNCATED)
    assert "every 2 base steps (0.0002 s), as libcosim does" in info["warnings"][0]
    assert {r["what"] for r in info["refused"]} == {  # Strings: set, connected, not recorded
        f"{s}.string{d}" for s in ("TrueIdentity", "OneIdentity") for d in ("In", "Out")}
    assert cosim("info", crane) == 0
    text = capsys.readouterr().out
    assert "start 0.01 s, stop none, step 0.0001 s" in text and "algorithm jacobi" in text
    assert "slave mySum: Sum" in text
    assert "warning: simulator 'KnuckleBoomCrane': stepSize 0.000203 s" in text


@pytest.mark.slow
def test_crane_check(capsys):
    """The crane's own FMUs fail fmpy's validation (no InitialUnknowns), its step sizes are
    rounded down; its loop is no problem for the Jacobi it runs with."""
    assert cosim("check", _crane(), "--json") == 1
    findings = json.loads(capsys.readouterr().out)
    by = {(f["check"], f["what"]): f for f in findings}
    assert {what for (check, what), f in by.items() if check == "fmpy validate"
            and not f["ok"]} == {"CraneController (CraneController.fmu)",
                                 "KnuckleBoomCrane (KnuckleBoomCrane.fmu)"}
    assert "InitialUnknowns" in by["fmpy validate", "CraneController (CraneController.fmu)"][
        "detail"][0]
    assert by["load", str(_crane())]["ok"]
    connections = [f for f in findings if f["check"] == "connection (causality, type, unit)"]
    assert [f["what"] for f in connections] == CRANE_CONNECTIONS
    assert all(f["ok"] for f in connections)
    loops = [f for f in findings if f["check"] == "algebraic loops"]
    assert len(loops) == 1 and loops[0]["ok"] and "jacobi" in loops[0]["what"]
    steps = by["OSP step sizes", "whole multiples of BaseStepSize"]
    assert not steps["ok"] and [d.split("'")[1] for d in steps["detail"]] == list(TRUNCATED)
    assert sum(not f["ok"] for f in findings) == 3


def test_a_clean_osp_file_checks_clean(tmp_path, capsys):
    path = _osp_tests()._reference_case(tmp_path / "ref")
    assert cosim("check", path, "--json") == 0
    findings = json.loads(capsys.readouterr().out)
    assert all(f["ok"] for f in findings), findings
    assert {f["check"] for f in findings} == {"fmpy validate", "load", "algebraic loops",
                                               "connection (causality, type, unit)",
                                               "OSP step sizes"}


# ------------------------------------------------------------------------------ refused
@pytest.mark.parametrize("case", ["missing FMU", "unknown variable", "unknown function",
                                  "unknown function type", "vector sum", "ecco",
                                  "unknown algorithm", "signal connected twice",
                                  "loose function input", "unknown initial value",
                                  "bad boolean", "not XML"])
def test_a_bad_osp_file_is_refused_by_name_and_leaves_no_folder(case, tmp_path, capsys):
    """The reader's own messages (tests/test_osp.py's bad files but the step size that
    libcosim rounds down: the CLI runs it as libcosim does), naming the file and line,
    from run (exit 2, nothing written), info (exit 2) and check (a load problem)."""
    t = _osp_tests()
    if case == "not XML":
        path = t._reference_case(tmp_path / "case", "<OspSystemStructure><Simulators>")
        message = "is not well-formed XML"
    else:
        (old, new), _, message = t.BAD[case]
        path = t._reference_case(tmp_path / "case", t.REFERENCE_CASE.replace(old, new))
    out = tmp_path / "out"
    assert cosim("run", path, "--out", out) == 2
    err = capsys.readouterr().err
    assert err.startswith("cablecam cosim run: error: ") and str(path) in err, err
    assert re.search(message, err), (message, err)
    assert not out.exists()
    assert cosim("info", path) == 2
    assert "nothing could be loaded" in capsys.readouterr().out
    assert cosim("check", path, "--json") == 1
    findings = json.loads(capsys.readouterr().out)
    assert [(f["check"], f["ok"]) for f in findings] == [("load", False)]
    assert str(path) in findings[0]["detail"][0]


@pytest.mark.parametrize(("flags", "expected"), [
    (["--set", "CraneController.cl1_maxx=3"], "--set CraneController.cl1_maxx: CraneController "
     "has no variable 'cl1_maxx'; did you mean cl1_max"),
    (["--set", "Crane.cl1_max=3"], "--set Crane.cl1_max: no slave 'Crane'"),
    (["--set", "CraneController.cl1_max=high"], "--set CraneController.cl1_max = 'high': "
     "cl1_max is Real, give a finite number"),
    (["--record", f"{F1},KnuckleBoomCrane.p_Crane.f[9]"], "--record KnuckleBoomCrane.p_Crane."
     "f[9]: KnuckleBoomCrane has no variable 'p_Crane.f[9]'; did you mean p_Crane.f[3]"),
    (["--record", "mySum.in[3]"], "--record mySum.in[3]: slave 'mySum' has no variable 'in[3]'; "
     "did you mean in[2]"),
    (["--record", "OneIdentity.stringOut"], "--record OneIdentity.stringOut: a String variable "
     "cannot be recorded"),
    (["--rates", "mySumm=2"], "--rates names no slave mySumm"),
    ([], "the system has no default experiment with a stop time: give --stop T"),
])
def test_unknown_variables_are_named_and_leave_no_folder(flags, expected, tmp_path, capsys):
    out = tmp_path / "out"
    stop = [] if not flags else ["--stop", 0.1]
    assert cosim("run", _crane(), *stop, *flags, "--out", out) == 2
    err = capsys.readouterr().err
    assert f"cablecam cosim run: error: {expected}" in err, err
    assert not out.exists()


# ------------------------------------------------------------------------------ sweep
SWEEP = """
system = "{crane}"
stop = 0.3

[metrics]
f1_final = "final(KnuckleBoomCrane.p_Crane.f[1])"
f1_rms = "rms(KnuckleBoomCrane.p_Crane.f[1])"
scaled = "final(OneIdentity.realIn)"

[base]
"CraneController.cl1_max" = 3.8

[grid]
"KnuckleBoomCrane.m3" = [1000.0, 1264.0]
"TrueIdentity.realIn" = [0.0, 10.0]
"""


@pytest.mark.slow
def test_a_sweep_over_the_crane(tmp_path):
    """Each case is the OSP file with its values set (the file's rates, Jacobi, its start
    time): the metrics equal direct runs of the read file, the function scales the swept
    input, and a case with a changed initial value agrees with libcosim on the file the
    project writes for it."""
    t = _osp_tests()
    config = tmp_path / "sweep.toml"
    config.write_text(SWEEP.format(crane=_crane()))
    out = tmp_path / "sweep"
    assert cosim("sweep", config, "--out", out, "--serial", "--no-progress") == 0
    rows = read_results(out)
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows), rows
    finals = {}
    for row in rows:
        m3, x = float(row["KnuckleBoomCrane.m3"]), float(row["TrueIdentity.realIn"])
        osp = _read(_crane())
        try:
            osp.system.set("KnuckleBoomCrane.m3", m3)
            osp.system.set("TrueIdentity.realIn", x)
            osp.system.set("CraneController.cl1_max", 3.8)
            direct = osp.run(0.3, record=[F1])
        finally:
            osp.close()
        assert float(row["f1_final"]) == direct[F1][-1]
        assert float(row["f1_rms"]) == np.sqrt(np.mean(np.square(direct[F1])))
        assert float(row["scaled"]) == 0.1 * x + 123.4  # myScaling on TrueIdentity's output
        finals[m3] = float(row["f1_final"])
    assert finals[1000.0] != finals[1264.0]  # the mass matters

    osp = _read(_crane())
    try:
        osp.system.set("KnuckleBoomCrane.m3", 1000.0)
        written = write_osp_system_structure(osp, tmp_path / "m3")
    finally:
        osp.close()
    theirs, _ = t._libcosim(written, [(F1, "Real")], round(0.29 / 1e-4))
    assert finals[1000.0] == pytest.approx(theirs[F1][-1],
                                           abs=t.RTOL * np.max(np.abs(theirs[F1])))


def test_a_sweep_asking_gauss_seidel_of_the_crane_is_refused_before_any_case(tmp_path):
    from analysis.study.cosim_sweep import load_cosim_config
    from analysis.study.sweep_config import ConfigError

    config = tmp_path / "sweep.toml"
    config.write_text(SWEEP.format(crane=_crane()).replace(
        "stop = 0.3", 'stop = 0.3\nalgorithm = "gauss-seidel"'))
    with pytest.raises(ConfigError, match=r"run: gauss-seidel cannot run this system: "
                                          r"algebraic loop .*mySum.in\[0\] -> mySum.out"):
        load_cosim_config(config)
