"""What an OSP system structure is read into and written from: :class:`OspSystemStructure` (a
System with libcosim's run settings), the errors and warning, the file's namespace and
libcosim's integer-nanosecond time."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.engine.functions import FunctionSlave
from cosim.engine.master import Master
from cosim.engine.system import System
from cosim.errors import EngineError

__all__ = ["NAMESPACE", "OspError", "OspSourceNotFound", "OspSystemStructure", "OspWarning",
           "ns"]

NAMESPACE = "http://opensimulationplatform.com/MSMI/OSPSystemStructure"


class OspError(EngineError, ValueError):
    """An OSP system structure that cannot be read or written; the message names the file,
    the line and what is wrong."""


class OspSourceNotFound(OspError, FileNotFoundError):
    """A simulator's ``source`` names no file."""


class OspWarning(UserWarning):
    """Something libcosim accepts with a warning (a step size that is no whole multiple of
    the base step)."""


def ns(seconds: float) -> int:
    """Seconds as libcosim's integer nanoseconds: ``duration_cast`` of a double truncates
    toward zero (so 0.3 s is 299999999 ns)."""
    return int(seconds * 1e9)


@dataclass
class OspSystemStructure:
    """An OSP system structure read into our engine.

    Attributes
    ----------
    system : System
        The simulators (FMU slaves named as in the file) and the functions (function slaves
        under their own names, first), connected, initial values set.
    step : float
        The base step (s): ``BaseStepSize`` as libcosim runs it (integer nanoseconds).
    start : float
        ``StartTime`` (s), 0 when absent.
    stop : float or None
        ``EndTime`` (s), None when absent.
    rates : dict of str to int
        Every slave's rate, in base steps: simulators from ``stepSize`` (1 without one),
        functions the least common multiple of their targets' rates.
    algorithm : str
        The file's algorithm: ``"fixedStep"`` (the only one accepted).
    path : Path
        The file read.
    sources : dict of str to Path
        Each simulator's FMU file.
    notes : list of str
        What libcosim would warn about (step sizes rounded down to whole base steps).
    """

    system: System
    step: float
    start: float
    stop: float | None
    rates: dict[str, int]
    algorithm: str
    path: Path
    sources: dict[str, Path] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    #: the coupling scheme of our master that matches libcosim's fixed-step algorithm
    master_algorithm = "jacobi"

    @property
    def functions(self) -> dict[str, FunctionSlave]:
        """The function slaves by name."""
        return {n: s for n, s in self.system.slaves.items() if isinstance(s, FunctionSlave)}

    def master(self, algorithm: str | None = None, **options: object) -> Master:
        """A :class:`~cosim.engine.master.Master` with the file's base step and rates
        (``algorithm`` default: :attr:`master_algorithm`; ``options`` go to the Master). As
        libcosim, it tells the FMUs no stop time (``stop_time_defined=False`` unless given)."""
        options.setdefault("stop_time_defined", False)
        return Master(self.system, self.step, algorithm=algorithm or self.master_algorithm,
                      rates=self.rates, **options)

    def run(self, stop: float | None = None, record: Sequence[str] = (),
            algorithm: str | None = None, **options: object) -> np.ndarray:
        """Run from :attr:`start` to ``stop`` (default: :attr:`stop`) and return the recorded
        variables (``options`` go to :meth:`Master.run <cosim.engine.master.Master.run>`)."""
        stop = self.stop if stop is None else stop
        if stop is None:
            raise ValueError(f"{self.path} has no EndTime: give stop")
        return self.master(algorithm).run(stop, record=list(record), start_time=self.start,
                                          **options)

    def close(self) -> None:
        """Terminate every slave."""
        self.system.close()
