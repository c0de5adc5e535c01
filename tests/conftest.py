"""Shared fixtures: the plant FMU (built once per session) and small drivers."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from cosim import Plant
from cosim.loop.plant import per_cable
from fmus import plant_fmu


@pytest.fixture(scope="session")
def plant_path():
    """The default CablePlatform FMU (50 node slots), built by the project."""
    return plant_fmu()


@pytest.fixture
def make_plant(plant_path):
    """Factory of initialized plants; all are closed at the end of the test."""
    made: list[Plant] = []

    def make(parameters: dict | None = None, fmu=None, initialize: bool = True) -> Plant:
        plant = Plant(parameters, fmu=fmu or plant_path)
        made.append(plant)
        if initialize:
            plant.initialize()
        return plant

    yield make
    for plant in made:
        plant.close()


def run_torques(plant: Plant, seconds: float, dtau: Callable[[float], np.ndarray],
                record: list[str], h: float = 1e-3) -> np.ndarray:
    """Hold the plant with its holding torques plus ``dtau(t)`` and record ``record`` each step
    (first row: the state before the first step)."""
    hold = np.array(plant.get(per_cable("motor[{i}].tau_hold")))
    access = plant.real_access(record)
    rows = [access.get().copy()]
    t = 0.0
    for _ in range(round(seconds / h)):
        plant.tau.set(hold + dtau(t))
        plant.advance(h)
        t += h
        rows.append(access.get().copy())
    return np.array(rows)
