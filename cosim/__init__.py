"""cablecam.cosim: what runs in the co-simulation loop.

Sub-packages, one layer each (imports run one way, checked by the import-linter contracts in
``pyproject.toml``):

- :mod:`cosim.engine`: the generic co-simulation engine (slave protocol, FMU slaves, system,
  master, SSP, runners for other engines, pythonfmu export of any slave); knows no robot;
- :mod:`cosim.robot`: the camera robot (geometry, kinematics, statics, tension distribution,
  planners, time scaling);
- :mod:`cosim.control`: loop elements as plug-ins (controllers, observers, filters,
  estimators, disturbances);
- :mod:`cosim.loop`: the options schema, a loop assembled from elements, the plant wrapper and
  the export of a loop as SSP.

The engine's classes are importable from here (``from cosim import System, FmuSlave, Master,
PySlave``); ``Plant`` too, imported on first use so that the engine never loads the domain.
"""

from cosim.engine import (
    AlgebraicLoopError,
    Connection,
    ConnectionSpecError,
    FmuError,
    FmuSlave,
    Master,
    Port,
    PySlave,
    SimulationError,
    Slave,
    SlaveError,
    System,
    write_csv,
)
from cosim.errors import CablecamError

__all__ = ["AlgebraicLoopError", "CablecamError", "Connection", "ConnectionSpecError", "FmuError",
           "FmuSlave", "Master", "Plant", "Port", "PySlave", "SimulationError", "Slave",
           "SlaveError", "System", "write_csv"]


def __getattr__(name: str) -> object:
    if name == "Plant":
        from cosim.loop.plant import Plant

        return Plant
    raise AttributeError(f"module 'cosim' has no attribute {name!r}")
