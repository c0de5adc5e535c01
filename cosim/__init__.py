"""cablecam.cosim: everything that runs in the co-simulation loop (slaves, plant, master)."""

from cosim.plant import Plant
from cosim.slave import FmuError, FmuSlave

__all__ = ["FmuError", "FmuSlave", "Plant"]
