"""The master's recording: chosen variables at every communication point, into arrays
preallocated for the run; a numpy structured array (fmpy's convention) at the end, as a
:class:`~cosim.engine.result.Result` that knows the slaves and the variables' units."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np

from cosim.engine.fmu_slave import FmuSlave
from cosim.engine.master_transfer import Outputs
from cosim.engine.result import Result, RunInfo, as_result
from cosim.engine.slave import Slave
from cosim.engine.system import System

__all__ = ["Recorder", "describe"]


def describe(slave: Slave) -> str:
    """What ``slave`` is, for a result's summary: its class, and an FMU's file, FMI version
    and interface."""
    kind = type(slave).__name__
    if isinstance(slave, FmuSlave):
        version = slave.model_description.fmiVersion
        return f"{kind} {slave.path.name} (FMI {version}, {slave.interface})"
    return kind


class Recorder:
    """Preallocated recording of chosen variables; a numpy structured array at the end.

    Per slave and sample one copy: a slave that keeps its Reals in an array copies that array
    whole, an FMU read once per change (:class:`Outputs`) that one read whole (the chosen
    columns of both are taken out at the end); other Reals, Integers and Booleans by one
    preallocated reader per slave and kind."""

    def __init__(self, system: System, names: Sequence[str], rows: int,
                 step: float | None = None, algorithm: str = "") -> None:
        self.names = list(names)
        self.fields: list[tuple[str, type]] = [("time", np.float64)]
        groups: dict[tuple[str, bool], list[tuple[int, str]]] = {}
        units: dict[str, str] = {}
        for col, full in enumerate(self.names):
            slave, port = system.resolve(full)
            units[full] = port.unit or ""
            kind = {"Real": np.float64, "Integer": np.int64, "Boolean": np.bool_}.get(port.type)
            if kind is None:
                raise TypeError(f"{full} is a {port.type}: only Real, Integer and Boolean "
                                "variables can be recorded")
            self.fields.append((full, kind))
            groups.setdefault((slave, port.type == "Real"), []).append((col, port.name))
        self._groups = groups
        self._rows = rows
        #: what the result carries besides its rows (:class:`~cosim.engine.result.RunInfo`)
        self.info = RunInfo({n: describe(s) for n, s in system.slaves.items()}, units, step,
                            algorithm)
        # (block's flat memoryview, the array's memoryview, its length): a stable array (a
        # slave's own) copied whole into row n at [n * width, (n + 1) * width), half the cost
        # of numpy's block[n] = array
        self._arrays: list[tuple] = []
        # (refresh, flat block, the array's view, its length): an FMU's one read (Outputs)
        self._cached: list[tuple] = []
        self._reads: list[tuple] = []  # (block, reader)
        self._columns: list[tuple] = []  # (block, column of the block, record column)
        self.time = np.zeros(rows)
        self.count = 0

    def reads(self) -> dict[str, list[str]]:
        """The Real variables it records, by slave."""
        out: dict[str, list[str]] = {}
        for (name, real), cols in self._groups.items():
            if real:
                out.setdefault(name, []).extend(v for _, v in cols)
        return out

    def attach(self, system: System, outputs: Mapping[str, Outputs]) -> None:
        """Make the readers (after initialization; Reals of the slaves in ``outputs`` from
        their one read per change) and the blocks the samples go into."""
        rows = self._rows
        for (name, real), cols in self._groups.items():
            slave = system.slaves[name]
            variables = [v for _, v in cols]
            found = slave.real_array(variables) if real else None
            if found is not None and len(found[0]) <= max(64, 4 * len(cols)):
                array, where = found  # the whole array: one contiguous copy per sample
                block = np.zeros((rows, len(array)))
                picked = np.arange(len(array))[where]
                if array.ndim == 1 and array.dtype == block.dtype and array.flags.c_contiguous:
                    self._arrays.append((memoryview(block.reshape(-1)), memoryview(array),
                                         len(array)))
                else:
                    self._reads.append((block, lambda array=array: array))
            else:
                if real and name in outputs:  # its one read whole: no gather per sample
                    cached = outputs[name]
                    block = np.zeros((rows, len(cached.names)))
                    picked = np.array([cached.at[v] for v in variables])
                    self._cached.append((cached.get, memoryview(block.reshape(-1)),
                                         memoryview(cached.values), len(cached.names)))
                else:
                    read = (slave.real_reader(variables) if real
                            else slave.discrete_reader(variables))
                    block = np.zeros((rows, len(cols)))
                    picked = np.arange(len(cols))
                    self._reads.append((block, read))
            self._columns += [(block, int(j), col) for j, (col, _) in zip(picked, cols,
                                                                          strict=True)]

    def sample(self, t: float) -> None:
        """Record the chosen variables as they are now, as the row of time ``t``."""
        n = self.count
        for flat, array, width in self._arrays:
            flat[n * width:(n + 1) * width] = array
        for refresh, flat, array, width in self._cached:
            refresh()  # read if stale, into the array the view looks at
            flat[n * width:(n + 1) * width] = array
        for block, read in self._reads:
            block[n] = read()
        self.time[n] = t
        self.count = n + 1

    def result(self, terminated: tuple[str, float] | None = None) -> Result:
        """The rows recorded so far: ``time`` first, then the chosen variables (``terminated``:
        the slave that ended the run and when, if one did)."""
        out = np.zeros(self.count, dtype=self.fields)
        out["time"] = self.time[:self.count]
        for block, j, col in self._columns:
            out[self.names[col]] = block[:self.count, j]
        info = self.info if terminated is None else replace(self.info, terminated=terminated)
        return as_result(out, info)
