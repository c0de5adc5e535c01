"""Function slaves: instantaneous computations between slaves (OSP's ``LinearTransformation``
and ``Sum``), as libcosim has them.

libcosim treats a function as a direct-feedthrough computation with no state and no time: after
every step it transfers the slaves' outputs into the functions, calculates them, and transfers
their outputs on to the slaves, all at the same communication point. A function therefore adds
no delay: ``A -> f -> B`` carries exactly the delay of a direct connection ``A -> B``.

Here a function is a :class:`~cosim.engine.slave.Slave` whose outputs are computed from its
inputs when they are read, and whose step does nothing. It keeps its values in no array the
master could copy into behind its back (:meth:`~cosim.engine.slave.Slave.real_array` is None),
so the master moves values in and out through its reader and writer, and reads its outputs
again after it set the inputs (as it does for an FMU). What that gives in each scheme:

* Gauss-Seidel: a function declares every output fed through from every input, so it is
  ordered after its sources and before its consumers: no delay of its own.
* Jacobi: the master sets every due slave's inputs, in its stepping order, before any slave
  steps, from the outputs of the step's start; a function (``instantaneous``) passes its new
  inputs on at once. Placed before its consumers in that order, it gets its inputs from the
  outputs at the start of the step, and its consumers read the result in the same transfer,
  as in libcosim; placed after them it would add one step of delay. The master's Jacobi order
  therefore puts functions first (:func:`cosim.engine.master_order.jacobi_order`).
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Callable, Iterable, Mapping, Sequence

import numpy as np

from cosim.engine.slave import Port, Slave, SlaveError

__all__ = ["FunctionSlave", "LinearTransformation", "Sum"]


class FunctionSlave(Slave):
    """A stateless Real function ``outputs = f(inputs)`` as a slave (module docstring).

    Parameters
    ----------
    inputs, outputs : sequence of str
        The Real input and output names; inputs start at 0.
    """

    can_get_state = True
    instantaneous = True

    def __init__(self, inputs: Sequence[str], outputs: Sequence[str]) -> None:
        self._ports = {n: Port(n, "Real", "input", "discrete", start=0.0) for n in inputs}
        for n in outputs:
            if n in self._ports:
                raise ValueError(f"variable {n!r} declared twice")
            self._ports[n] = Port(n, "Real", "output", "discrete")
        self._in = {n: i for i, n in enumerate(inputs)}
        self._out = {n: i for i, n in enumerate(outputs)}
        self._x = np.zeros(len(self._in))

    @abstractmethod
    def compute(self, x: np.ndarray) -> np.ndarray:
        """The outputs (in declaration order) from the inputs ``x`` (in declaration order)."""

    @property
    def kind(self) -> str:
        """The function's OSP element name (``LinearTransformation``, ``Sum``)."""
        return type(self).__name__

    # -------------------------------------------------------------- protocol
    @property
    def ports(self) -> Mapping[str, Port]:
        return self._ports

    def _input_index(self, names: Sequence[str]) -> np.ndarray:
        for n in names:
            if self.port(n).causality != "input":
                raise SlaveError(f"{self.name}: {n} is an output of a function and cannot be "
                                 "set")
        return np.array([self._in[n] for n in names], dtype=np.intp)

    def set(self, values: Mapping[str, object]) -> None:
        names = list(values)
        try:
            self._x[self._input_index(names)] = [float(v) for v in values.values()]
        except (TypeError, ValueError) as exc:
            raise SlaveError(f"{self.name}: inputs {names} take numbers, got "
                             f"{list(values.values())!r}") from exc

    def get(self, names: Sequence[str]) -> list:
        return [float(v) for v in self.real_reader(names)()]

    def real_reader(self, names: Sequence[str]) -> Callable[[], np.ndarray]:
        # computed at each read from the inputs as they are: the master reads again after it
        # set them (a function has no array of its own, so it is read like an FMU)
        picks = [(n in self._out, self._out[n] if n in self._out else self._in[n])
                 for n in (self.port(n).name for n in names)]
        outs = np.array([i for is_out, i in picks if is_out], dtype=np.intp)
        ins = np.array([i for is_out, i in picks if not is_out], dtype=np.intp)
        where_out = np.array([k for k, (is_out, _) in enumerate(picks) if is_out], dtype=np.intp)
        where_in = np.array([k for k, (is_out, _) in enumerate(picks) if not is_out],
                            dtype=np.intp)
        buf = np.zeros(len(picks))
        x = self._x

        def read() -> np.ndarray:
            if len(outs):
                buf[where_out] = self.compute(x)[outs]
            if len(ins):
                buf[where_in] = x[ins]
            return buf
        return read

    def real_writer(self, names: Sequence[str]) -> Callable[[Iterable[float]], None]:
        where, x = self._input_index([self.port(n).name for n in names]), self._x

        def write(values: Iterable[float]) -> None:
            x[where] = values
        return write

    def enter_initialization(self, start_time: float = 0.0,
                             stop_time: float | None = None) -> None:
        """Nothing to prepare: the outputs follow the inputs at every read."""

    def do_step(self, t: float, h: float) -> None:
        """Nothing to integrate: a function has no state and no time."""

    def get_state(self) -> object:
        return self._x.copy()

    def set_state(self, state: object) -> None:
        self._x[:] = state  # in place: the master's writers keep pointing at the array


class LinearTransformation(FunctionSlave):
    """``out = factor * in + offset`` (OSP's ``LinearTransformation``; libcosim's defaults:
    factor 1, offset 0)."""

    def __init__(self, factor: float = 1.0, offset: float = 0.0) -> None:
        super().__init__(["in"], ["out"])
        self.factor, self.offset = float(factor), float(offset)
        self._y = np.zeros(1)

    def compute(self, x: np.ndarray) -> np.ndarray:
        # one product, then one sum, as libcosim rounds them (offset + factor * in)
        self._y[0] = self.offset + self.factor * x[0]
        return self._y


class Sum(FunctionSlave):
    """``out = in[0] + ... + in[n-1]`` (OSP's ``Sum`` with ``inputCount`` n; inputs named
    ``in[0]`` ... as in OSP files)."""

    def __init__(self, input_count: int) -> None:
        if int(input_count) != input_count or input_count < 1:
            raise ValueError(f"a Sum needs a positive whole number of inputs, got "
                             f"{input_count!r}")
        self.input_count = int(input_count)
        super().__init__([f"in[{i}]" for i in range(self.input_count)], ["out"])
        self._y = np.zeros(1)

    def compute(self, x: np.ndarray) -> np.ndarray:
        # left to right, as libcosim's loop over the inputs adds them (the order decides the
        # last bits of a sum of floats)
        total = 0.0
        for v in x:
            total += v
        self._y[0] = total
        return self._y
