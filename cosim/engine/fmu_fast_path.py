"""The ctypes fast path of :class:`~cosim.engine.fmu_slave.FmuSlave`: preallocated readers and
writers of fixed variable lists, and the raw C calls they and the slave's step make.

fmpy's list wrappers (``setReal([..])``) build new ctypes arrays at every call: these hold their
value-reference and value arrays once and call the FMU's C functions untyped, with arguments
that are ctypes objects already, so that ctypes converts nothing per call.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Iterable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from cosim.engine.slave import as_index

if TYPE_CHECKING:
    from cosim.engine.fmu_slave import FmuSlave

__all__ = ["DiscreteReader", "RealAccess", "bare", "raw_args"]


class RealAccess:
    """Preallocated get/set of a fixed list of Real variables of an FMU (FMI 3.0 Float32 and
    Float64 alike: each C type is read into its own buffer and exchanged as float64), for the
    instance the slave has when it is made.

    ``get()`` returns a numpy view on the value buffer (valid until the next call).
    """

    def __init__(self, slave: FmuSlave, names: Sequence[str]) -> None:
        self.names = tuple(names)
        self._slave = slave
        by_call: dict[str, list[int]] = {}
        for i, n in enumerate(self.names):
            if slave.port(n).type != "Real":
                raise TypeError(f"{slave.name}.{n} is a {slave.port(n).type}, not a Real")
            by_call.setdefault(slave._fmi_type(n).call, []).append(i)
        self._n = len(self.names)
        self.values = np.zeros(self._n)
        # Model Exchange restarts its solver when an input changes: only it compares
        self._me = slave.interface == "me"
        # (indices or None, buffer, get arguments, get, set); one float64 group reads
        # straight into ``values``
        self._groups = []
        for call, idx in by_call.items():
            single = len(by_call) == 1 and call in ("Real", "Float64")
            buf = self.values if single else np.zeros(len(idx), dtype=(
                np.float32 if call == "Float32" else np.float64))
            args = raw_args(slave, [self.names[i] for i in idx], buf)
            self._groups.append((None if single else as_index(idx), buf, args,
                                 bare(slave, f"Get{call}"), bare(slave, f"Set{call}")))
        only = self._groups[0] if len(self._groups) == 1 else None
        self._single = (only[2], only[4]) if only and only[0] is None and not self._me else None

    def get(self) -> np.ndarray:
        """Current values (a view on the internal buffer)."""
        for idx, buf, args, get, _ in self._groups:
            status = get(*args)
            if status > 1:
                self._slave._raise("GetReal", status)
            if idx is not None:
                self.values[idx] = buf
        return self.values

    def set(self, values: Iterable[float]) -> None:
        """Set the variables to ``values``."""
        s = self._slave
        if self._single is not None:  # Co-Simulation, one float64 call: no checks, no loop
            self.values[:] = values
            args, put = self._single
            status = put(*args)
            if status > 1:
                s._raise("SetReal", status)
            return
        if self._me:
            new = np.asarray(values, dtype=float)
            if not np.array_equal(new, self.values):
                s._inputs_changed = True  # Model Exchange restarts its solver then
            values = new
        self.values[:] = values
        for idx, buf, args, _, put in self._groups:
            if idx is not None:
                buf[:] = self.values[idx]
            status = put(*args)
            if status > 1:
                s._raise("SetReal", status)

    def writer_from(self, array: np.ndarray,
                    index: slice | np.ndarray) -> Callable[[], None] | None:
        """A function that sets the variables to ``array[index]`` as it is at each call, for
        one float64 Co-Simulation call (else None): a contiguous slice is copied through
        memoryviews made once, without numpy's indexing."""
        if self._single is None:
            return None
        args, put = self._single
        slave, values = self._slave, self.values
        if (isinstance(index, slice) and index.step in (None, 1) and array.ndim == 1
                and array.dtype == values.dtype and array.flags.c_contiguous):
            dst, src = memoryview(values), memoryview(array)[index]

            def write() -> None:
                dst[:] = src
                status = put(*args)
                if status > 1:
                    slave._raise("SetReal", status)
            return write

        def gather() -> None:
            values[:] = array[index]
            status = put(*args)
            if status > 1:
                slave._raise("SetReal", status)
        return gather


def raw_args(slave: FmuSlave, names: Sequence[str], buffer: np.ndarray) -> tuple:
    """The arguments of a raw get/set call of ``names`` (all of one FMI type) with
    ``buffer`` as the value array: ``(instance, value references, count, values[, count])``,
    each already a ctypes object of its C type, for :func:`bare`'s functions. The instance is
    the slave's handle object, which follows the instance when a restart or FMI 1.0's reset
    makes a new one.
    """
    kind = slave._fmi_type(names[0])
    refs = [slave.variable(n).valueReference for n in names]
    pointer = buffer.ctypes.data_as(ctypes.POINTER(kind.ctype))
    n = ctypes.c_size_t(len(names))
    return (slave._handle, (ctypes.c_uint * len(names))(*refs), n,
            pointer) + ((n,) if slave.fmi_version == 3 else ())


def bare(slave: FmuSlave, function: str) -> Callable[..., int]:
    """The FMU's C function ``function`` (``DoStep``: ``fmi2DoStep``, FMI 1.0's
    ``<modelIdentifier>_fmiDoStep``) without argument types: called with arguments that are
    ctypes objects already (:func:`raw_args`), it skips ctypes' conversions, half the cost of a
    call through fmpy's typed one. Returns the status (an ``int``: also where fmpy declares
    the wrong result type, as for FMI 1.0's ``fmiDoStep``)."""
    # a new function object: fmpy's keeps its argtypes
    return slave._fmu.dll[slave._c_name(slave._fmi_name(function))]


class DiscreteReader:
    """Preallocated reading of a fixed list of Integer and Boolean variables of an FMU (every
    FMI 2.0 and 3.0 integer type, Enumerations, Booleans), into an int64 array; the raw
    ``fmi2GetInteger``/``fmi2GetBoolean`` (``fmi3Get<Type>``) into ctypes buffers instead of
    fmpy's list wrappers. A call returns the same array, overwritten by the next call.
    """

    def __init__(self, slave: FmuSlave, names: Sequence[str]) -> None:
        self.names = tuple(names)
        self._slave = slave
        by_call: dict[str, list[int]] = {}
        for i, n in enumerate(self.names):
            port = slave.port(n)
            if port.type not in ("Integer", "Boolean"):
                raise TypeError(f"{slave.name}.{n} is a {port.type}, not an Integer or "
                                "Boolean")
            if slave.variable(n).shape:
                raise TypeError(f"{slave.name}.{n} is an array variable: read it with get()")
            by_call.setdefault(slave._fmi_type(n).call, []).append(i)
        self.values = np.zeros(len(self.names), dtype=np.int64)
        self._groups = []  # (indices, buffer, get arguments, get, call name)
        for call, idx in by_call.items():
            kind = slave._fmi_type(self.names[idx[0]])
            buf = np.zeros(len(idx), dtype=np.dtype(kind.ctype))
            self._groups.append((as_index(idx), buf,
                                 raw_args(slave, [self.names[i] for i in idx], buf),
                                 bare(slave, f"Get{call}"), f"Get{call}"))

    def __call__(self) -> np.ndarray:
        """The current values."""
        for idx, buf, args, get, call in self._groups:
            status = get(*args)
            if status > 1:
                self._slave._raise(call, status)
            self.values[idx] = buf
        return self.values
