"""The loop's Python slaves (trajectory, controller, observer) as FMI 2.0 Co-Simulation FMUs,
so the closed loop can ship as an SSP and run in third-party masters."""

from cosim.export.build import FMU_CLASSES, export_fmus

__all__ = ["FMU_CLASSES", "export_fmus"]
