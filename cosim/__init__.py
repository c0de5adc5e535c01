"""cablecam.cosim: everything that runs in the co-simulation loop (slaves, plant, master)."""

from cosim.fmu_slave import FmuError, FmuSlave
from cosim.master import AlgebraicLoopError, Master, SimulationError, write_csv
from cosim.plant import Plant
from cosim.slave import Port, PySlave, Slave, SlaveError
from cosim.system import Connection, ConnectionError, System

__all__ = ["AlgebraicLoopError", "Connection", "ConnectionError", "FmuError", "FmuSlave", "Master",
           "Plant", "Port", "PySlave", "SimulationError", "Slave", "SlaveError", "System",
           "write_csv"]
