"""The closed loop: the options schema (:mod:`cosim.loop.options`) and the plant's parameters
in it (:mod:`cosim.loop.plant_parameters`), a loop assembled from its elements around the plant
FMU (:mod:`cosim.loop.assembly`), the plant wrapper (:mod:`cosim.loop.plant`), a run's
headline metrics (:mod:`cosim.loop.summary`), and the export of a loop as SSP with its
elements as FMUs (:mod:`cosim.loop.ssp_export`, :mod:`cosim.loop.element_fmu`)."""

from cosim.loop.assembly import Loop, LoopRun, build_closed_loop, run_closed_loop, run_loop
from cosim.loop.options import LoopOptions

__all__ = ["Loop", "LoopOptions", "LoopRun", "build_closed_loop", "run_closed_loop", "run_loop"]
