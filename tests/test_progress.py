"""``cablecam run`` shows a progress bar when its stderr is a terminal, and none when it is
not (a log file or a pipe keeps clean)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from tests.terminal import run_on_terminal

ARGS = ["run", "--controller", "paper", "--observer", "dob", "--nodes", "0",
        "--cable-density", "0.0456", "--waypoints", "10,10,5;10.5,10,5", "--durations", "1"]


@pytest.mark.slow
@pytest.mark.skipif(sys.platform == "win32", reason="needs a pseudo-terminal")
def test_run_shows_a_progress_bar_on_a_terminal_only(tmp_path):
    cmd = [sys.executable, "-m", "analysis.cli", *ARGS]
    env = dict(os.environ)
    code, shown = run_on_terminal([*cmd, "--out", str(tmp_path / "tty")], env=env)
    assert code == 0, shown.decode(errors="replace")
    assert b"1000/1000" in shown and b"step" in shown
    piped = subprocess.run([*cmd, "--out", str(tmp_path / "pipe")], capture_output=True,
                           text=True, timeout=120, env=env)
    assert piped.returncode == 0, piped.stderr
    assert "1000/1000" not in piped.stderr and piped.stderr == ""
