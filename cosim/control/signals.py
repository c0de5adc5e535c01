"""The loop's signal vocabulary: every signal a loop element may read or write, with its size,
unit and meaning.

A loop element declares its ports against these names (``inputs = {"omega": "motor.omega"}``);
the loop connects each input to the latest element upstream that writes the signal (or to the
plant or the trajectory, which write the measured and the reference signals), and the plant
takes the last ``tau`` and ``F_ext`` written. Which plant variable each measured signal is, is
the loop's business (:mod:`cosim.loop.assembly`).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["SIGNALS", "Signal", "signal"]


@dataclass(frozen=True)
class Signal:
    """A vector signal: ``size`` scalars named ``stem[1] .. stem[size]`` (just ``stem`` when
    ``size`` is 1) on an element's ports."""

    name: str
    size: int
    unit: str
    description: str


_TABLE = (
    # reference (the trajectory generator)
    ("X_d", 3, "m", "reference position of the platform"),
    ("V_d", 3, "m/s", "reference velocity"),
    ("A_d", 3, "m/s2", "reference acceleration"),
    ("J_d", 3, "m/s3", "reference jerk"),
    # measured (the plant)
    ("X", 3, "m", "platform position as measured (laser tracker)"),
    ("V", 3, "m/s", "platform velocity as measured"),
    ("A", 3, "m/s2", "platform acceleration as measured"),
    ("motor.phi", 4, "rad", "motor angles (winch encoders, 0 at the start)"),
    ("motor.omega", 4, "rad/s", "motor speeds (winch encoders)"),
    ("cable.T_pulley", 4, "N", "cable tensions at the pulleys (load cells)"),
    ("cable.T_platform", 4, "N", "cable tensions at the platform"),
    # between elements
    ("X_est", 3, "m", "platform position the controller works with (measured or estimated)"),
    ("T_cmd", 4, "N", "pulley-end cable tensions the controller commands (its feed-forward "
                      "load)"),
    ("T_model", 4, "N", "pulley-end cable tensions the controller's model expects now (with "
                        "cable.T_pulley, what the load cells see beyond the model)"),
    ("T_null", 4, "", "the null direction of the cable tensions the controller works with "
                      "(a change that leaves the platform force as it is)"),
    ("model.mass", 1, "kg", "platform mass with its payload in the controller's model "
                            "(nominal or estimated)"),
    ("model.cable_rho", 1, "kg/m", "cable linear density in the controller's model (nominal "
                                   "or estimated)"),
    # to the plant
    ("tau", 4, "N.m", "motor torque commands"),
    ("F_ext", 3, "N", "external force on the platform (wind, bumps)"),
)

SIGNALS: dict[str, Signal] = {row[0]: Signal(*row) for row in _TABLE}
"""Every loop signal by name."""


def signal(name: str) -> Signal:
    """The signal ``name``; KeyError listing the vocabulary when unknown."""
    try:
        return SIGNALS[name]
    except KeyError:
        from cosim.engine.suggest import did_you_mean

        raise KeyError(f"{name!r} is not a loop signal{did_you_mean(name, SIGNALS)}; the "
                       f"signals are {', '.join(SIGNALS)}") from None
