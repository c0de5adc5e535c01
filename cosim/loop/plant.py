"""The CablePlatform plant FMU as a ready slave: named signal groups and the equilibrium.

Variable names come from the FMU's variable table (``fmus/CablePlatform/variables.toml``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cosim.control.element import Equilibrium
from cosim.engine.fmu_slave import FmuSlave
from fmus import plant_fmu
from fmus.table import load_table, names

__all__ = ["CABLES", "Plant", "per_axis", "per_cable"]

CABLES = load_table().dims["i"]


def per_cable(pattern: str) -> list[str]:
    """Scalar names of a per-cable signal: ``per_cable("cable[{i}].sag")``."""
    return names(pattern)


def per_axis(pattern: str) -> list[str]:
    """Scalar names of a per-axis signal: ``per_axis("platform.r[{k}]")``."""
    return names(pattern)


EQUILIBRIUM_SIGNALS = {name: ("motor[{i}]." if name == "tau_hold" else "cable[{i}].") + name
                       for name in Equilibrium.model_fields}
"""The FMU variables of each field of the elements' :class:`~cosim.control.Equilibrium`."""


class Plant(FmuSlave):
    """The CablePlatform FMU (Co-Simulation) with the signals a caller needs by group.

    Parameters
    ----------
    parameters : dict, optional
        FMU start values by scalar name, e.g. ``{"cable.rho": 0.0456, "N_nodes": 5}``.
    fmu : Path, optional
        A CablePlatform FMU (default: the project's build, made on first use).
    name : str
        Instance name.
    """

    def __init__(self, parameters: dict | None = None, fmu: Path | None = None,
                 name: str = "plant", logging: bool = False) -> None:
        super().__init__(fmu or plant_fmu(), name=name, parameters=parameters, logging=logging)
        self.tau = self.real_access(per_cable("motor[{i}].tau"))
        self.F_ext = self.real_access(per_axis("platform.F_ext[{k}]"))
        self.r = self.real_access(per_axis("platform.r[{k}]"))
        self.v = self.real_access(per_axis("platform.v[{k}]"))

    def equilibrium(self) -> dict[str, np.ndarray]:
        """Per-cable tensions, lengths, sag and holding torques of the current state."""
        return {key: np.array(self.get(per_cable(pattern)), dtype=float)
                for key, pattern in EQUILIBRIUM_SIGNALS.items()}

    def hold(self) -> np.ndarray:
        """Apply the holding torques of the initial equilibrium; returns them."""
        tau = np.array(self.get(per_cable("motor[{i}].tau_hold")), dtype=float)
        self.tau.set(tau)
        return tau
