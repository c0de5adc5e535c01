"""Jobs run each in a process of its own, at most ``workers`` at a time.

A job that takes its process down (a segfault in C code, an abort, the out-of-memory killer) is
one failed result and the rest go on. A process pool cannot promise that: when one of its
workers dies, every pending job fails with it (``BrokenProcessPool``) and nothing says which job
killed it. One process per job costs a fork (milliseconds; a closed-loop run takes about a
second) and names the culprit. On Linux the processes are forked, so they inherit what the
parent has built and imported; elsewhere they are spawned, so ``task`` must be importable.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
from collections import deque
from collections.abc import Callable, Iterator, Mapping
from multiprocessing.connection import Connection, wait
from typing import Any, TypeVar

__all__ = ["death_reason", "run_isolated"]

T = TypeVar("T")


def death_reason(exitcode: int | None) -> str:
    """What a process's exit code says about how it ended (``-11``: killed by SIGSEGV)."""
    if exitcode is not None and exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        return f"the worker process died of {name} before it returned a result"
    return f"the worker process ended (exit code {exitcode}) before it returned a result"


def _child(task: Callable[[Any], Any], job: Any, conn: Connection) -> None:
    try:
        result: tuple[bool, Any] = (True, task(job))
    except BaseException as exc:  # the parent turns it into a failed result
        result = (False, f"{type(exc).__name__}: {exc}")
    try:
        conn.send(result)
    except Exception as exc:  # an unpicklable result
        conn.send((False, f"the result could not be sent back: {type(exc).__name__}: {exc}"))
    conn.close()


def _context() -> mp.context.BaseContext:
    return mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")


def run_isolated(task: Callable[[Any], T], jobs: Mapping[str, Any], workers: int,
                 failed: Callable[[str], T]) -> Iterator[tuple[str, T]]:
    """Run ``task(job)`` for every job, each in a new process, ``workers`` at a time.

    Parameters
    ----------
    task : callable
        Takes a job, returns a picklable result.
    jobs : mapping
        Jobs by name, started in this order.
    workers : int
        Processes at a time (at least 1).
    failed : callable
        The result of a job whose process died or whose ``task`` raised, from the reason.

    Yields
    ------
    (name, result)
        In the order the jobs finish. Stopping the iteration early (or an interrupt) kills the
        processes still running.
    """
    ctx = _context()
    pending = deque(jobs.items())
    running: dict[Connection, tuple[str, mp.process.BaseProcess]] = {}
    try:
        while pending or running:
            while pending and len(running) < max(1, workers):
                name, job = pending.popleft()
                receive, send = ctx.Pipe(duplex=False)
                process = ctx.Process(target=_child, args=(task, job, send), daemon=True)
                process.start()
                send.close()  # the child holds the only sending end: its death is an EOF here
                running[receive] = (name, process)
            for conn in wait(list(running)):
                name, process = running.pop(conn)
                try:
                    ok, value = conn.recv()
                except EOFError:
                    ok = False
                    process.join()
                    value = death_reason(process.exitcode)
                conn.close()
                process.join()
                yield name, value if ok else failed(value)
    finally:
        for conn, (_, process) in running.items():
            process.kill()
            process.join()
            conn.close()
