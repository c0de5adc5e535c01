"""OSP system structures (``OspSystemStructure.xml``, libcosim's native configuration): read one
into a :class:`~cosim.engine.system.System` with its run settings, write a System back as one.

What is read, and how it maps onto our engine (libcosim's rules, from its configuration parser
and fixed-step algorithm, so that the same file runs the same here):

* ``Simulators/Simulator``: an :class:`~cosim.engine.fmu_slave.FmuSlave` per simulator,
  ``source`` a path or ``file:`` URI relative to the xml file.
* ``stepSize``: the simulator's rate, a whole number of base steps. libcosim takes the whole
  part of ``stepSize / BaseStepSize`` (at least 1; both first truncated to integer
  nanoseconds) and only warns when something is left over (OSP's own crane case has 2.03e-4 s
  on a 1e-4 s base). By default so do we, with an :class:`OspWarning` and the message in
  :attr:`OspSystemStructure.notes`; ``strict=True`` refuses such a step size instead.
* ``InitialValues``: Real, Integer, Boolean and String values, set on the slave before
  initialization (:meth:`~cosim.engine.system.System.set`).
* ``Connections``: a ``VariableConnection`` runs from whichever of its two variables is an
  output (or calculated parameter), as in libcosim; a ``SignalConnection`` joins a variable and
  a function's signal (``in``/``in[i]`` into the function, ``out`` from it).
* ``Functions``: ``LinearTransformation`` (factor, offset; libcosim's defaults 1 and 0) and
  ``Sum`` (``inputCount``), as the function slaves of :mod:`cosim.engine.functions`: no delay
  of their own, every input and the output must be connected (libcosim refuses otherwise).
  They come first in the System (as the master's Jacobi order puts them); their rate is the
  least common multiple of their targets' rates (libcosim's decimation factor).
* ``BaseStepSize`` (libcosim's default 0.1 s), ``StartTime`` (0), ``EndTime`` (none),
  ``Algorithm``: ``fixedStep`` only; ``ecco`` (libcosim's adaptive energy-based step) is
  refused by name.

Refused with :class:`OspError`, naming the line: vector sums and variable or signal groups
(they need OSP model descriptions), unknown elements and functions, connections to unknown
variables, a missing FMU (:class:`OspSourceNotFound`, also a ``FileNotFoundError``).

libcosim's fixed-step algorithm is Jacobi-like: every slave steps from the outputs of the last
communication point. Our master reproduces it with ``algorithm="jacobi"``
(:attr:`OspSystemStructure.master_algorithm`): values from the outputs of the step's start
even where a slave's outputs follow its own new inputs at once, functions first, and with
rates a connection carried only where both its ends are due, as libcosim does
(:mod:`cosim.engine.master`). The crane agrees with libcosim to 3e-13 of each variable's
magnitude (the times and steps handed to the FMUs differ in the last bits: libcosim computes
them from integer nanoseconds), the Reference-FMU case of ``tests/test_osp.py`` to the last
bit. Gauss-Seidel is no order for the crane: its FMUs declare no output dependencies, so its
loop through the Sum is algebraic. As libcosim (which sets its slaves up with no stop time),
:meth:`OspSystemStructure.master` tells the FMUs no stop time: the crane's FMUs refuse a step
that ends past theirs, and a last step from ``start + k * step`` can end an ulp beyond it.
Where rates differ, libcosim's observers show a
slave's outputs only once its long step is finished, our recorder its outputs as soon as it
stepped: compare the two at the points where every slave is due (multiples of
``lcm(rates)``).

By job: :mod:`~cosim.engine.osp.structure` (:class:`OspSystemStructure`, the errors, the
namespace and libcosim's nanoseconds, shared by reading and writing),
:mod:`~cosim.engine.osp.read` (with :func:`function_rates`) and :mod:`~cosim.engine.osp.write`.
"""

from cosim.engine.osp.read import DEFAULT_BASE_STEP, function_rates, read_osp_system_structure
from cosim.engine.osp.structure import (
    NAMESPACE,
    OspError,
    OspSourceNotFound,
    OspSystemStructure,
    OspWarning,
)
from cosim.engine.osp.write import write_osp_system_structure

__all__ = [
    "DEFAULT_BASE_STEP",
    "NAMESPACE",
    "OspError",
    "OspSourceNotFound",
    "OspSystemStructure",
    "OspWarning",
    "function_rates",
    "read_osp_system_structure",
    "write_osp_system_structure",
]
