"""Which element reads which signal from whom: the routing of a loop's signals.

The plant FMU writes the measured signals and the trajectory the reference signals; each
element input is routed from the latest element before it (in loop order) that writes its
signal, or else from the plant or the trajectory; the plant takes the last ``tau`` and
``F_ext`` written. A signal that nothing writes, or one overwritten before anyone reads it, is
an error naming both ends, found before anything is built (the options' validation calls
:func:`route`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from cosim.control.element import LoopElement
from cosim.loop.plant import per_axis, per_cable

__all__ = ["PLANT_INPUTS", "PLANT_OUTPUTS", "TRAJECTORY_OUTPUTS", "Route", "command_source",
           "route"]

PLANT_OUTPUTS = {
    "X": per_axis("platform.r[{k}]"), "V": per_axis("platform.v[{k}]"),
    "A": per_axis("platform.a[{k}]"), "motor.phi": per_cable("motor[{i}].phi"),
    "motor.omega": per_cable("motor[{i}].omega"),
    "cable.T_pulley": per_cable("cable[{i}].T_pulley"),
    "cable.T_platform": per_cable("cable[{i}].T_platform"),
}
"""The loop signals the plant FMU writes, as its variables."""

PLANT_INPUTS = {"tau": per_cable("motor[{i}].tau"), "F_ext": per_axis("platform.F_ext[{k}]")}
"""The loop signals the plant FMU takes, as its variables."""

TRAJECTORY_OUTPUTS = {key: [f"{key}[{k}]" for k in (1, 2, 3)]
                      for key in ("X_d", "V_d", "A_d", "J_d")}
"""The loop signals the trajectory generator writes, as its outputs."""


@dataclass(frozen=True)
class Route:
    """One signal from ``source`` (a slot, ``plant`` or ``traj``) to ``target`` (a slot or
    ``plant``); ``*_stem`` is the element's port stem (None for the plant and trajectory, whose
    variables are in the tables above)."""

    signal: str
    source: str
    source_stem: str | None
    target: str
    target_stem: str | None


def route(elements: Sequence[tuple[str, type[LoopElement]]]) -> list[Route]:
    """The routes of a loop with ``elements`` ((slot, class) in loop order).

    Raises
    ------
    ValueError
        An element reads a signal nothing before it writes, or overwrites one that nobody read.
    """
    # signal -> [source, stem, read yet]
    producers: dict[str, list] = {s: ["plant", None, True] for s in PLANT_OUTPUTS}
    producers.update({s: ["traj", None, True] for s in TRAJECTORY_OUTPUTS})
    routes = []
    slots = [slot for slot, _ in elements]
    for slot, cls in elements:
        for stem, sig in cls.signal_ports("inputs").items():
            src = producers.get(sig)
            if src is None:
                raise ValueError(f"{slot} ({cls.__qualname__}) reads the signal {sig!r}, which "
                                 "no element before it writes (nor the plant or the trajectory)"
                                 f"; the loop's elements in order: {', '.join(slots)}")
            src[2] = True
            routes.append(Route(sig, src[0], src[1], slot, stem))
        for stem, sig in cls.signal_ports("outputs").items():
            old = producers.get(sig)
            if old is not None and old[0] not in ("plant", "traj") and not old[2]:
                raise ValueError(f"{slot} overwrites the signal {sig!r} that {old[0]} writes "
                                 "before anyone reads it")
            producers[sig] = [slot, stem, False]
    for sig in PLANT_INPUTS:
        src = producers.get(sig)
        if src is not None and src[0] not in ("plant", "traj"):
            routes.append(Route(sig, src[0], src[1], "plant", None))
    return routes


def command_source(elements: Sequence[tuple[str, type[LoopElement]]]) -> tuple[str, str] | None:
    """(slot, stem) of the torque command the control elements send: the last controller or
    observer output of ``tau`` (disturbances added after it are not part of it)."""
    found = None
    for slot, cls in elements:
        if cls.role in ("controller", "observer"):
            for stem, sig in cls.signal_ports("outputs").items():
                if sig == "tau":
                    found = (slot, stem)
    return found
