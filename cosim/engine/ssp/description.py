"""What an SSP describes, as the reader returns it and the writer takes it: a flat system of
FMU components, their connections, the default experiment and the step size; the standard's
namespaces and type names."""

from __future__ import annotations

import os
from dataclasses import dataclass, field

__all__ = ["ParameterValue", "SspComponent", "SspConnection", "SspSystemDescription",
           "SspWarning"]

ParameterValue = float | int | bool | str
FilePath = str | os.PathLike[str]

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
NS = {"ssd": SSD_NS, "ssc": SSC_NS, "ssv": SSV_NS}

SSD_NAME = "SystemStructure.ssd"
FMU_TYPE = "application/x-fmu-sharedlibrary"
PARAMETER_SET_TYPE = "application/x-ssp-parameter-set"
ANNOTATION_TYPE = "org.cablecam.master"
ANNOTATION_NS = "urn:org.cablecam:ssp:master"


class SspWarning(UserWarning):
    """Part of an SSP was left out (system-level connections, unmatched parameter names)."""


@dataclass(frozen=True)
class SspComponent:
    """An FMU instance of the system.

    Attributes
    ----------
    name : str
        Instance name, unique in the system.
    source : str
        FMU path inside the archive (``"resources/plant.fmu"``) when writing; when read, the
        absolute path of the FMU on disk.
    parameters : dict
        Start values by FMU variable name (float, int, bool or str, as the variable's type).
    """

    name: str
    source: str
    parameters: dict[str, ParameterValue] = field(default_factory=dict, hash=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "parameters", dict(self.parameters))


@dataclass(frozen=True)
class SspConnection:
    """``start_element.start_connector`` (an FMU output) feeds ``end_element.end_connector``
    (an FMU input)."""

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str

    def __str__(self) -> str:
        return (f"{self.start_element}.{self.start_connector} -> "
                f"{self.end_element}.{self.end_connector}")


@dataclass(frozen=True)
class SspSystemDescription:
    """A flat system of FMUs.

    Attributes
    ----------
    name : str
        Name of the system structure (also used for the top-level system).
    components : tuple of SspComponent
    connections : tuple of SspConnection
    default_experiment : (float, float) or None
        ``(start_time, stop_time)`` in s.
    step_size : float or None
        Communication step size of the master (s); kept in a cablecam annotation.
    """

    name: str
    components: tuple[SspComponent, ...]
    connections: tuple[SspConnection, ...] = ()
    default_experiment: tuple[float, float] | None = None
    step_size: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "components", tuple(self.components))
        object.__setattr__(self, "connections", tuple(self.connections))
        if self.default_experiment is not None:
            start, stop = self.default_experiment
            object.__setattr__(self, "default_experiment", (float(start), float(stop)))
