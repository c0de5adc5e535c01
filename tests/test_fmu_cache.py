"""Loading an FMU once per process: one parse of the model description, one extracted folder
shared by the instances that may share it, removed when the process ends."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.engine.fmu_slave import FmuSlave

_SHOW_FOLDER = """
import multiprocessing, sys
from cosim.engine.fmu_slave import FmuSlave

def show(path):
    print(FmuSlave(path)._unzipped, flush=True)

if __name__ == "__main__":
    show(sys.argv[1])
    child = multiprocessing.get_context(sys.argv[2]).Process(target=show, args=(sys.argv[1],))
    child.start()
    child.join()
"""


def _step(slave: FmuSlave) -> np.ndarray:
    slave.enter_initialization(0.0)
    slave.exit_initialization()
    slave.do_step(0.0, 1e-3)
    return np.array(slave.get(["platform.r[3]", "cable[1].T_pulley"]))


def test_instances_share_the_parse_and_the_folder_and_run_apart(plant_path):
    light = {"cable.rho": 0.0456, "N_nodes": 2}
    a = FmuSlave(plant_path, name="a", parameters=light)
    b = FmuSlave(plant_path, name="b", parameters={"N_nodes": 2})
    assert a.model_description is b.model_description
    assert a._unzipped == b._unzipped and a._unzipped.shared
    heavy = _step(b)
    a.close()  # the shared folder stays for the other instance
    assert Path(b._unzipped).is_dir()
    assert np.array_equal(_step(FmuSlave(plant_path, name="c", parameters={"N_nodes": 2})),
                          heavy)  # after another instance came and went: the same values
    c = FmuSlave(plant_path, name="c", parameters=light)
    assert not np.array_equal(_step(c), heavy)  # its own state: the light cables
    b.close()
    c.close()


@pytest.mark.slow
def test_the_folder_goes_when_its_process_ends(plant_path, tmp_path):
    script = tmp_path / "show.py"
    script.write_text(_SHOW_FOLDER)
    for method in ("fork", "spawn"):  # a worker process too, which skips atexit
        proc = subprocess.run([sys.executable, str(script), str(plant_path), method],
                              capture_output=True, text=True, check=True)
        folders = proc.stdout.split()
        assert len(set(folders)) == 2  # a forked child extracts its own
        assert not any(Path(f).exists() for f in folders)
