"""The FMU logger callbacks, with printf-style messages formatted.

The FMI 1.0 and 2.0 loggers are variadic: the FMU passes a format string and its arguments,
which ctypes cannot receive. fmpy ships a small C proxy (``fmpy.logging.addLoggerProxy``) that
formats the message with ``vsnprintf`` and forwards it to one Python function, kept in a C
global. Ours is a single module-level dispatcher for both versions (their loggers have the same
C signature), so many FMUs can log at once. It finds the slave of an FMI 2.0 message by the
instance's ``componentEnvironment``, a key we give each instance. FMI 1.0 has no component
environment: its logger gets the instance handle, unknown while the FMU is being instantiated
(and some FMUs, the Reference FMUs among them, pass NULL), and the instance name, which every
FMI 1.0 FMU passes. So an FMI 1.0 slave is found by its instance name, made unique among the
live FMI 1.0 instances of the process. Messages of instances we did not make (fmpy's own
``simulate_fmu``) are printed as fmpy would. The FMI 3.0 logger is not variadic: its message is
the formatted text.
"""

from __future__ import annotations

import ctypes
import itertools
from collections.abc import Callable

from fmpy.fmi1 import (
    fmi1CallbackAllocateMemoryTYPE,
    fmi1CallbackFreeMemoryTYPE,
    fmi1CallbackFunctions,
    printLogMessage,
)
from fmpy.fmi2 import (
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

__all__ = ["STATUS", "Sink", "fmi1_callbacks", "fmi2_callbacks", "fmi3_logger", "release"]

STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")

Sink = Callable[[int, bytes | None, bytes | None], None]
"""Receives (status, category, formatted message) of one instance."""

_sinks: dict[int, Sink] = {}  # FMI 2.0: by componentEnvironment
_named: dict[bytes, Sink] = {}  # FMI 1.0: by instance name
_keys = itertools.count(1)
_libc = ctypes.CDLL(None)
_libc.calloc.restype = ctypes.c_void_p
_libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_libc.free.argtypes = [ctypes.c_void_p]


def _dispatch(env: int | None, instance: bytes | None, status: int, category: bytes | None,
              message: bytes | None) -> None:
    sink = _sinks.get(env or 0) or _named.get(instance or b"")
    try:
        if sink is None:
            printLogMessage(env, instance, status, category, message)
        else:
            sink(status, category, message)
    except Exception:
        pass


_DISPATCH = fmi2CallbackLoggerTYPE(_dispatch)

try:
    from fmpy.logging import addLoggerProxy as _add_proxy
except Exception:  # no proxy library for this platform: messages stay unformatted
    _add_proxy = None


def fmi2_callbacks(sink: Sink) -> tuple[fmi2CallbackFunctions, int]:
    """FMI 2.0 callbacks whose logger formats the message and passes it to ``sink``.

    Returns the structure (keep it alive as long as the instance) and the key to give to
    :func:`release` when the instance is freed.
    """
    key = next(_keys)
    _sinks[key] = sink
    cb = fmi2CallbackFunctions()
    cb.logger = _DISPATCH
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(_libc.calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(_libc.free)
    cb.componentEnvironment = key
    if _add_proxy is not None:
        # points the proxy's global target at our dispatcher again (fmpy's simulate_fmu with
        # its own logger may have moved it) and puts the proxy into cb.logger
        _add_proxy(ctypes.byref(cb))
    return cb, key


def fmi1_callbacks(sink: Sink, name: str) -> tuple[fmi1CallbackFunctions, bytes, str]:
    """FMI 1.0 callbacks whose logger formats the message and passes it to ``sink``.

    Returns the structure (keep it alive as long as the instance), the key to give to
    :func:`release` when the instance is freed, and the instance name to instantiate with:
    ``name``, or ``name#<n>`` when a live FMI 1.0 instance has that name already (messages are
    told apart by it).
    """
    unique = name
    while unique.encode() in _named:
        unique = f"{name}#{next(_keys)}"
    key = unique.encode()
    _named[key] = sink
    cb = fmi1CallbackFunctions()
    cb.logger = _DISPATCH  # the FMI 1.0 logger type is the FMI 2.0 one (the same C signature)
    cb.allocateMemory = fmi1CallbackAllocateMemoryTYPE(_libc.calloc)
    cb.freeMemory = fmi1CallbackFreeMemoryTYPE(_libc.free)
    cb.stepFinished = None  # only asynchronous doStep calls it: ours are synchronous
    if _add_proxy is not None:  # as in fmi2_callbacks: the proxy into cb.logger
        _add_proxy(ctypes.byref(cb))
    return cb, key, unique


def fmi3_logger(sink: Sink) -> Callable[[object, int, bytes | None, bytes | None], None]:
    """An FMI 3.0 ``logMessage`` function (fmpy wraps it in its callback type)."""

    def log(env: object, status: int, category: bytes | None, message: bytes | None) -> None:
        try:
            sink(status, category, message)
        except Exception:
            pass

    return log


def release(key: int | bytes | None) -> None:
    """Forget the sink of a freed FMI 1.0 or 2.0 instance (None: nothing to forget)."""
    if isinstance(key, bytes):
        _named.pop(key, None)
    elif key is not None:
        _sinks.pop(key, None)
