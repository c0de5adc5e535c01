"""Loop elements as plug-ins: the base class (:mod:`cosim.control.element`), the parameter
schema (:mod:`cosim.control.parameters`) and signal vocabulary (:mod:`cosim.control.signals`),
and the elements that come with cablecam: the PD modified feed-forward controller (eq. 10,
:mod:`~cosim.control.feedforward`), the disturbance observer (eqs. 11-13,
:mod:`~cosim.control.observer`), disturbances (:mod:`~cosim.control.disturbances`), the Q
filter (:mod:`~cosim.control.filters`) and the position estimate from the winches
(:mod:`~cosim.control.estimation`)."""

from cosim.control.element import ROLES, Equilibrium, LoopContext, LoopElement, load_element
from cosim.control.parameters import ParameterError, Schema, parameter
from cosim.control.signals import SIGNALS, Signal

__all__ = ["ROLES", "SIGNALS", "Equilibrium", "LoopContext", "LoopElement", "ParameterError",
           "Schema", "Signal", "load_element", "parameter"]
