"""A job run beside the caller: in a forked child where that is safe, else at once."""

from __future__ import annotations

import os
import threading
from contextlib import contextmanager
from pathlib import Path

import pytest

from analysis.study.background import Background


def _write_pid(path: Path) -> None:
    path.write_text(str(os.getpid()))


def _fail() -> None:
    raise OSError("disk full")


def test_runs_in_a_child_and_waits_for_it(tmp_path):
    job = Background(_write_pid, tmp_path / "pid", what="the pid file")
    job.wait()
    assert int((tmp_path / "pid").read_text()) != os.getpid()


def test_a_failure_in_the_child_is_raised_with_its_message():
    job = Background(_fail, what="timeseries.csv")
    with pytest.raises(RuntimeError, match=r"timeseries.csv failed: OSError: disk full"):
        job.wait()


@contextmanager
def _another_thread():
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        yield
    finally:
        stop.set()
        other.join()


def test_with_another_thread_alive_it_runs_here(tmp_path):
    with _another_thread():
        job = Background(_write_pid, tmp_path / "pid")
        failing = Background(_fail)
    assert int((tmp_path / "pid").read_text()) == os.getpid()  # done before wait()
    job.wait()
    with pytest.raises(RuntimeError, match="disk full"):  # raised by wait(), as from a child
        failing.wait()
