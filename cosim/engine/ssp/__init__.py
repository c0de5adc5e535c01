"""SSP 1.0 (System Structure and Parameterization): read and write flat systems of FMUs.

Independent of the master's classes: :func:`read_ssp` turns an ``.ssp`` archive (or a bare
``.ssd`` file) into an :class:`SspSystemDescription`, :func:`write_ssp` writes one back, and
:func:`validate_ssd` checks a ``SystemStructure.ssd`` against fmpy's bundled SSP 1.0 schema.

Supported subset (anything else raises ``ValueError`` naming the element):

* one flat system: FMU components (``application/x-fmu-sharedlibrary``, co-simulation)
  directly in the top-level system; no nested systems, no SSD/SSP components, no signal
  dictionaries;
* connections between component connectors without transformations; a connection must run
  from an FMU output to an FMU input of the same type;
* parameter bindings on a component or on the system, with inline ``ssv:ParameterSet`` values
  or an external ``.ssv`` file (``source=``, resolved against the SSD), with ``prefix``; no
  parameter mappings, no ``sourceBase="component"``; Real, Integer, Boolean and String values
  (no Enumeration or Binary), no unit conversion.

Connections to the system's own connectors (system-level inputs/outputs) are dropped with an
:class:`SspWarning`: the master only runs closed systems, and an FMU input fed from outside
keeps its start value. Binding names that match no variable are ignored with a warning too,
as the standard says (a typo in a parameter file thus only warns).

The step size is not part of SSP 1.0; it is stored in a top-level annotation of type
``org.cablecam.master`` (``<cc:Master stepSize="..."/>``), which third-party tools ignore.

By job: :mod:`~cosim.engine.ssp.description` (the dataclasses and the standard's names),
:mod:`~cosim.engine.ssp.files` (the SSD in an archive or a folder),
:mod:`~cosim.engine.ssp.variables` (FMU variables and parameter values, shared by reading and
writing), :mod:`~cosim.engine.ssp.validate`, :mod:`~cosim.engine.ssp.read` and
:mod:`~cosim.engine.ssp.write`.
"""

from cosim.engine.ssp.description import (
    NS,
    SSD_NAME,
    ParameterValue,
    SspComponent,
    SspConnection,
    SspSystemDescription,
    SspWarning,
)
from cosim.engine.ssp.read import read_ssp
from cosim.engine.ssp.validate import validate_ssd
from cosim.engine.ssp.write import write_ssp

__all__ = [
    "NS",
    "SSD_NAME",
    "ParameterValue",
    "SspComponent",
    "SspConnection",
    "SspSystemDescription",
    "SspWarning",
    "read_ssp",
    "validate_ssd",
    "write_ssp",
]
