"""The generic co-simulation engine: the slave protocol, FMU slaves (FMI 1.0/2.0/3.0
Co-Simulation and Model Exchange with its solvers), systems of slaves with checked
connections, the master and its result (a structured array that knows its units,
:mod:`cosim.engine.result`), SSP and OSP system structures (with their function slaves),
runners for other engines (libcosim, Ecos) and the pythonfmu export of any slave.

It knows nothing of cable robots: nothing here imports :mod:`cosim.robot`, :mod:`cosim.control`,
:mod:`cosim.loop`, :mod:`fmus` or :mod:`analysis` (an import-linter contract).
"""

from cosim.engine.fmu_slave import FmuError, FmuSlave
from cosim.engine.master import AlgebraicLoopError, Master, SimulationError, write_csv
from cosim.engine.result import Result, RunInfo
from cosim.engine.slave import Port, PySlave, Slave, SlaveError
from cosim.engine.system import Connection, ConnectionSpecError, System

__all__ = ["AlgebraicLoopError", "Connection", "ConnectionSpecError", "FmuError", "FmuSlave",
           "Master", "Port", "PySlave", "Result", "RunInfo", "SimulationError", "Slave",
           "SlaveError", "System", "write_csv"]
