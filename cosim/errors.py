"""The project's exception hierarchy: one base, one branch per layer.

Every error the project raises itself derives from :class:`CablecamError` (so a caller can
tell ours from a library's) and keeps the builtin base that says what kind of failure it is
(``ValueError`` for refused input, ``RuntimeError`` for a failing run or build), so that
``except ValueError`` keeps working. The classes live in the modules that raise them; this
module holds only the bases and imports nothing of the project (the lowest layer: the engine,
the domain layers, the analysis and the FMUs' build all import it)::

    CablecamError
    ├── EngineError       cosim.engine: SlaveError (FmuError), SimulationError
    │                     (InitializationError), AlgebraicLoopError, ConnectionSpecError,
    │                     ConnectionFileError, SystemFileError, OspError (OspSourceNotFound),
    │                     TbbMissing, MalformedXml
    ├── RobotError        cosim.robot: InfeasibleWrench, InfeasibleStatics, CableDynamicsError
    ├── ControlError      cosim.control: ParameterError
    ├── AnalysisError     analysis: ConfigError, MetricError
    └── BuildError        fmus.build (the FMUs' build; its only error)
"""

from __future__ import annotations

__all__ = ["AnalysisError", "CablecamError", "ControlError", "EngineError", "RobotError"]


class CablecamError(Exception):
    """Base of every error the project raises itself."""


class EngineError(CablecamError):
    """The generic co-simulation engine (:mod:`cosim.engine`) refused or failed."""


class RobotError(CablecamError):
    """The camera robot's models (:mod:`cosim.robot`): no equilibrium, an infeasible wrench,
    a failing cable model."""


class ControlError(CablecamError):
    """The loop elements (:mod:`cosim.control`) refused a parameter or an element."""


class AnalysisError(CablecamError):
    """The studies and the observer design (:mod:`analysis`) refused their input."""

