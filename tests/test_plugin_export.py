"""Plug-ins named by file path in the SSP export, and exported elements that cannot be made
(issue 21, item 5).

A plug-in given as ``path/to/file.py:Class`` is loaded under a module name only the loading
process knows (``cablecam_plugin_<hash>``); its FMU used to name that module, which no other
Python could import, and the run failed with "fmi2Instantiate failed: (the FMU logged no
message)". Now the FMU carries the file in its resources under that name. And a slave that
cannot be made in the FMU logs its traceback with fmi2Error and refuses its first step, so the
error names the exception (before: nothing was logged with logging off, and the refused step
read as the FMU ending the simulation).
"""

from __future__ import annotations

import inspect
import os
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim import FmuError, FmuSlave, Master, System
from cosim.engine.master import SimulationError
from cosim.engine.ssp import read_ssp
from cosim.loop import LoopOptions, build_closed_loop
from cosim.loop.element_fmu import element_fmu
from cosim.loop.ssp_export import closed_loop_ssp
from tests.test_plugin_elements import SHORT, PlainPD

ROOT = Path(__file__).resolve().parents[1]
RECORD = [f"plant.platform.r[{k}]" for k in (1, 2, 3)] + [f"ctrl.tau[{i}]" for i in range(1, 5)]

# the plug-in file: test_plugin_elements' PD, as the source of a file of its own
PLAIN_PD = ("from cosim.control import LoopElement, Schema, parameter\n\n\n"
            + inspect.getsource(PlainPD))

BOOM = '''
import os

from cosim.control import LoopElement


class Boom(LoopElement):
    """Passes the torques through; cannot be made where CABLECAM_TEST_BOOM is set."""

    role = "actuator"
    slot = "boom"
    inputs = {"tau_in": "tau"}
    outputs = {"tau": "tau"}

    def __init__(self, context=None, **parameters):
        if os.environ.get("CABLECAM_TEST_BOOM"):
            raise RuntimeError("the boom element refuses to be made here")
        super().__init__(context, **parameters)

    def step(self, t, h):
        return {"tau": self.input("tau_in")}
'''

RUN_SSP = '''
import sys
import numpy as np
from cosim.engine.ssp_runners import run_ours
result = run_ours(sys.argv[1], sys.argv[3:]).result
np.save(sys.argv[2], result)
'''


@pytest.fixture
def forget():
    """Removes the element FMUs a test built in the shared cache: a plug-in in a temporary
    folder has a new name at every run, so nothing would ever reuse them."""
    built: list[Path] = []
    yield built.append
    for fmu in built:
        for path in (fmu, fmu.with_name(fmu.name + ".sha256")):
            path.unlink(missing_ok=True)


def _write(folder: Path, name: str, text: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(textwrap.dedent(text))
    return path


@pytest.mark.slow
def test_a_plugin_by_file_path_travels_in_its_fmu(tmp_path, forget):
    """Exported, then the file removed and the SSP run by our master in a fresh Python in
    another folder: only the FMU's copy can serve, and the run is the in-process loop's."""
    plugin = _write(tmp_path / "src", "my_control.py", PLAIN_PD)
    opts = LoopOptions(controller=f"{plugin}:PlainPD", observer=None, kp=30.0, **SHORT)
    ssp = closed_loop_ssp(opts, tmp_path / "ssp")
    forget(element_fmu(opts.controller))  # the one the export built (cached)
    loop = build_closed_loop(opts)
    try:
        in_process = Master(loop.system, opts.step).run(opts.stop_time, record=RECORD)
    finally:
        loop.close()
    ctrl = next(c for c in read_ssp(ssp).components if c.name == "ctrl")
    assert ctrl.parameters["kp"] == 30.0
    with zipfile.ZipFile(ctrl.source) as fmu:  # read_ssp extracted it
        carried = [n for n in fmu.namelist() if n.startswith("resources/cablecam_plugin_")]
        assert len(carried) == 1 and fmu.read(carried[0]).decode() == plugin.read_text()
    plugin.unlink()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = tmp_path / "result.npy"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    proc = subprocess.run([sys.executable, "-c", RUN_SSP, str(ssp), str(out), *RECORD],
                          cwd=elsewhere, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    from_archive = np.load(out)
    for name in RECORD:
        np.testing.assert_array_equal(from_archive[name], in_process[name])


@pytest.fixture
def boom_fmu(tmp_path, forget) -> Path:
    fmu = element_fmu(f"{_write(tmp_path, 'boom.py', BOOM)}:Boom")
    forget(fmu)
    return fmu


def test_an_element_that_cannot_be_made_names_its_exception(boom_fmu, monkeypatch):
    """Logging off (the default): the traceback still reaches the error, the first step is
    refused as a failure (not read as the FMU ending the run), and nothing crashes."""
    monkeypatch.setenv("CABLECAM_TEST_BOOM", "1")
    system = System()
    boom = system.add("boom", FmuSlave(boom_fmu, name="boom"))
    try:
        with pytest.raises(SimulationError, match=r"(?s)run failed at t = 0 s in slave 'boom'"
                           r".*cannot make its slave .*Boom'\): RuntimeError: the boom "
                           r"element refuses to be made here.*Traceback.*boom.py") as err:
            Master(system, 1e-3).run(0.01, record=["boom.tau[1]"])
        # once: the FMU's messages that the error quotes are not repeated after it
        assert str(err.value).count("Traceback (most recent call last)") == 1
        # and at initialization already, in its log
        assert any(status == "error" and "refuses to be made" in text
                   for status, _, text in boom.log)
    finally:
        system.close()


def test_an_exported_slave_that_cannot_be_made_fails_the_export(tmp_path, monkeypatch):
    """At export the same failure is an error: never an FMU without variables."""
    monkeypatch.setenv("CABLECAM_TEST_BOOM", "1")
    with pytest.raises(RuntimeError, match="RuntimeError: the boom element refuses"):
        element_fmu(f"{_write(tmp_path, 'boom.py', BOOM)}:Boom", rebuild=True)


def test_a_working_python_fmu_runs_as_before_with_its_failure_logging(boom_fmu):
    """The same FMU where it can be made: logging on for failures only (pythonfmu's
    categories) changes nothing of a healthy run; a closed instance cannot restart."""
    slave = FmuSlave(boom_fmu, name="boom")
    try:
        slave.initialize(0.0, 1.0)
        slave.set({"tau_in[2]": 1.5})
        slave.do_step(0.0, 1e-3)
        assert slave.get(["tau[2]"]) == [1.5]
        assert slave.log == []
    finally:
        slave.close()
    with pytest.raises(FmuError, match="closed"):
        slave.restart()
