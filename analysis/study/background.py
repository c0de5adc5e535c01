"""A function run in a forked child process while this one goes on (the CSV of a run is
written while its figures are drawn: two cores, half the wait).

Forking is used only where it is safe and cheap: a platform with ``fork`` and a process with
no other thread (forking a threaded process can deadlock the child). Anywhere else the
function runs at once, in this process, and the result is the same.
"""

from __future__ import annotations

import multiprocessing
import threading
import traceback
from collections.abc import Callable
from typing import Any

__all__ = ["Background"]


def _forkable() -> bool:
    """fork exists and no thread could hold a lock the child needs: tqdm's monitor thread
    (left running by a progress bar) only sleeps on its own event."""
    others = [t for t in threading.enumerate()
              if t is not threading.current_thread() and type(t).__name__ != "TMonitor"]
    return "fork" in multiprocessing.get_all_start_methods() and not others


def _child(conn: Any, fn: Callable[..., object], args: tuple) -> None:
    try:
        fn(*args)
        conn.send(None)
    except BaseException as exc:  # reported to the parent, which raises it
        conn.send(f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")
    finally:
        conn.close()


class Background:
    """``fn(*args)`` started in a forked child; :meth:`wait` returns when it is done and
    raises :class:`RuntimeError` with the child's error if it failed.

    Parameters
    ----------
    fn : callable
        What to run; its return value is dropped.
    *args
        Its arguments (the child sees them as they are now: forked, not pickled).
    what : str
        What it does, for the error message.
    """

    def __init__(self, fn: Callable[..., object], *args: object, what: str = "") -> None:
        self.what = what or getattr(fn, "__name__", "background job")
        self._process = None
        self._error: str | None = None
        if not _forkable():
            try:
                fn(*args)
            except Exception as exc:
                self._error = f"{type(exc).__name__}: {exc}"
            return
        ctx = multiprocessing.get_context("fork")
        self._conn, child = ctx.Pipe(duplex=False)
        self._process = ctx.Process(target=_child, args=(child, fn, args), daemon=True)
        self._process.start()
        child.close()

    def wait(self) -> None:
        """Wait for the job; raise RuntimeError when it failed."""
        if self._process is not None:
            try:
                message = self._conn.recv()
            except EOFError:  # the child died without a word (killed)
                message = "the child process ended without reporting"
            self._process.join()
            self._conn.close()
            if message is None and self._process.exitcode != 0:
                message = f"the child process exited with code {self._process.exitcode}"
            self._error, self._process = message, None
        if self._error is not None:
            raise RuntimeError(f"{self.what} failed: {self._error}")
