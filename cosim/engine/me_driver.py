"""Model Exchange, FMI 1.0, 2.0 and 3.0: integrating an FMU between communication points, with
events.

Between ``t`` and ``t + h`` the driver integrates the continuous states (fmpy's CVode, scipy's
``solve_ivp`` or fixed-step RK4) and stops at every event on the way:

- state events: an event indicator changes sign (CVode's and scipy's root finding; RK4
  bisects its own step to the crossing and stops just after it);
- time events: the ``nextEventTime`` the FMU announced is an end of an integration segment;
- step events: ``completedIntegratorStep`` asks for event mode;
- discrete inputs (and tunable parameters) set between steps are applied in event mode at the
  start of the next step; continuous inputs are set directly and restart CVode.

At each event: event mode, the event iteration (``newDiscreteStates``/``updateDiscreteStates``
until no new discrete states are needed), back to continuous-time mode, solver restart. When the
FMU asks to terminate, :class:`~cosim.engine.slave.SlaveTerminated` says when. FMI 1.0 has no
modes: its event iteration is ``fmiEventUpdate`` until ``iterationConverged``, its
``upcomingTimeEvent`` the time event, and ``fmiCompletedIntegratorStep`` is called after every
completed step (the standard has no flag to skip it).
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable
from typing import Protocol

import numpy as np

from cosim.engine.slave import SlaveTerminated

__all__ = ["SOLVERS", "ModelExchangeDriver"]

SOLVERS = ("cvode", "scipy", "rk4")
# the raw model functions by FMI version (fmpy's names): get x, set x, dx/dt, event indicators,
# nominals of x, set time
_FUNCTIONS = {
    1: ("fmi1GetContinuousStates", "fmi1SetContinuousStates", "fmi1GetDerivatives",
        "fmi1GetEventIndicators", "fmi1GetNominalContinuousStates", "fmi1SetTime"),
    2: ("fmi2GetContinuousStates", "fmi2SetContinuousStates", "fmi2GetDerivatives",
        "fmi2GetEventIndicators", "fmi2GetNominalsOfContinuousStates", "fmi2SetTime"),
    3: ("fmi3GetContinuousStates", "fmi3SetContinuousStates",
        "fmi3GetContinuousStateDerivatives", "fmi3GetEventIndicators",
        "fmi3GetNominalsOfContinuousStates", "fmi3SetTime"),
}
_BISECTIONS = 60  # RK4 state-event location: the step interval shrinks to dt / 2**60


class _Host(Protocol):
    """What the driver needs of its FmuSlave (errors carry the FMU's messages)."""

    name: str
    fmi_version: int
    component: object

    def raw(self, function: str) -> Callable: ...
    def _call(self, function: str, *args: object) -> object: ...
    def _raise(self, function: str, status: int, since: int = 0) -> None: ...
    def _error(self, message: str) -> Exception: ...


def _close(a: float, b: float) -> bool:
    """Equal as time instants (a relative 1e-10: communication points are sums of steps)."""
    return abs(a - b) <= 1e-10 * max(1.0, abs(a), abs(b))


class ModelExchangeDriver:
    """Integrates one initialized Model Exchange instance, handling its events.

    Parameters
    ----------
    host : FmuSlave
        The slave whose instance this drives (its raw functions and error reporting).
    n_states, n_indicators : int
        Numbers of continuous states and event indicators.
    needs_completed_step : bool
        The model description's ``needsCompletedIntegratorStep``.
    solver : {"cvode", "scipy", "rk4"}
        Integrator.
    rtol : float
        Relative tolerance (CVode, scipy).
    max_step : float, optional
        Largest integrator step; for RK4 the fixed step (default: one step per segment).
    method : str
        scipy's ``solve_ivp`` method.
    """

    def __init__(self, host: _Host, n_states: int, n_indicators: int,
                 needs_completed_step: bool, solver: str = "cvode", rtol: float = 1e-8,
                 max_step: float | None = None, method: str = "DOP853") -> None:
        if solver not in SOLVERS:
            raise ValueError(f"unknown Model Exchange solver {solver!r}; use one of {SOLVERS}")
        self.host, self.solver = host, solver
        self.nx, self.nz = n_states, n_indicators
        self.rtol, self.max_step, self.method = rtol, max_step, method
        self.needs_completed_step = needs_completed_step
        self.x, self.dx, self.z = np.zeros(self.nx), np.zeros(self.nx), np.zeros(self.nz)
        dptr = ctypes.POINTER(ctypes.c_double)
        self.px, self.pdx = self.x.ctypes.data_as(dptr), self.dx.ctypes.data_as(dptr)
        self.pz = self.z.ctypes.data_as(dptr)
        get_x, set_x, get_dx, get_z, nominals, set_t = _FUNCTIONS[host.fmi_version]
        self.get_x, self.set_x = host.raw(get_x), host.raw(set_x)
        self.get_dx = host.raw(get_dx)
        self.get_z = host.raw(get_z) if self.nz else None
        self.get_nominals, self.set_t = host.raw(nominals), host.raw(set_t)
        self.comp = host.component
        self.next_event: float | None = None  # the FMU's nextEventTime, if defined
        self.restart = True  # the solver must (re)start from the FMU's current states
        self.events = 0  # events handled (state, time, step, input), for reports
        self._cvode = None
        self._stop_time = _cvode_stop_time()

    # -------------------------------------------------------------- raw model calls
    def _check(self, status: int, function: str) -> None:
        if status > 1:
            self.host._raise(function, status)

    def set_time(self, t: float) -> None:
        """``SetTime``."""
        self._check(self.set_t(self.comp, t), "SetTime")

    def read_states(self) -> np.ndarray:
        """The FMU's continuous states (a view on the driver's buffer)."""
        if self.nx:
            self._check(self.get_x(self.comp, self.px, self.nx), "GetContinuousStates")
        return self.x

    def write_states(self, x: np.ndarray) -> None:
        """Give the FMU the continuous states ``x``."""
        if self.nx:
            self.x[:] = x
            self._check(self.set_x(self.comp, self.px, self.nx), "SetContinuousStates")

    def derivatives(self) -> np.ndarray:
        """dx/dt at the FMU's current time and states (a view on the buffer)."""
        self._check(self.get_dx(self.comp, self.pdx, self.nx), "GetDerivatives")
        return self.dx

    def indicators(self) -> np.ndarray:
        """The event indicators now (a view on the buffer)."""
        if self.nz:
            self._check(self.get_z(self.comp, self.pz, self.nz), "GetEventIndicators")
        return self.z

    def nominals(self) -> np.ndarray:
        """Nominal magnitudes of the states (a new array)."""
        out = np.zeros(self.nx)
        status = self.get_nominals(self.comp, out.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                                   self.nx)
        self._check(status, "GetNominalsOfContinuousStates")
        return out

    def rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        """dx/dt at (t, x): sets time and states, a new array."""
        self.set_time(t)
        self.write_states(x)
        return self.derivatives().copy()

    def _z_at(self, t: float, x: np.ndarray) -> np.ndarray:
        self.set_time(t)
        self.write_states(x)
        return self.indicators().copy()

    # -------------------------------------------------------------- events
    def event_iteration(self, t: float) -> None:
        """In event mode at ``t``: update discrete states until none are needed, then enter
        continuous-time mode. Raises SlaveTerminated if the FMU asks to end."""
        h = self.host
        for _ in range(1000):
            needed, terminate, defined, next_time = self._update_discrete_states()
            if terminate:
                raise SlaveTerminated(f"{h.name} asked to terminate at t = {t:.6g} s", t)
            if not needed:
                break
        else:
            raise h._error(f"the event iteration at t = {t:.6g} s did not settle in 1000 "
                           "updates")
        self.next_event = float(next_time) if defined else None
        if h.fmi_version > 1:
            h._call("enterContinuousTimeMode")
        self.events += 1
        self.restart = True

    def _update_discrete_states(self) -> tuple[bool, bool, bool, float]:
        """One update of the event iteration: (another needed, terminate, next time event
        defined, its time)."""
        h = self.host
        if h.fmi_version == 1:
            converged, _, _, terminate, defined, next_time = h._call("eventUpdate")
            return not converged, terminate, defined, next_time
        update = "newDiscreteStates" if h.fmi_version == 2 else "updateDiscreteStates"
        needed, terminate, _, _, defined, next_time = h._call(update)
        return needed, terminate, defined, next_time

    def enter_event_mode(self, t: float) -> None:
        """Leave continuous-time mode at ``t`` for an event (FMI 1.0: only the time)."""
        self.set_time(t)
        if self.host.fmi_version > 1:
            self.host._call("enterEventMode")

    def _completed_step(self, t: float) -> bool:
        """``completedIntegratorStep`` at t; True if the FMU asks for event mode."""
        if not self.needs_completed_step:
            return False
        if self.host.fmi_version == 1:  # fmpy gives callEventUpdate alone
            return bool(self.host._call("completedIntegratorStep"))
        enter, terminate = self.host._call("completedIntegratorStep")
        if terminate:
            raise SlaveTerminated(f"{self.host.name} asked to terminate at t = {t:.6g} s", t)
        return bool(enter)

    # -------------------------------------------------------------- stepping
    def step(self, t: float, h: float) -> None:
        """Integrate from ``t`` to ``t + h``, handling every event on the way."""
        t_end = t + h
        stuck = 0  # events that did not move time: a chattering model
        while not _close(t, t_end) and t < t_end:
            t_stop, time_event = t_end, False
            if self.next_event is not None and (self.next_event < t_end
                                                or _close(self.next_event, t_end)):
                t_stop, time_event = max(t, min(self.next_event, t_end)), True
            t_new, state_event = self._integrate(t, t_stop)
            step_event = self._completed_step(t_new)
            time_event = time_event and _close(t_new, t_stop)
            stuck = stuck + 1 if t_new - t <= 1e-12 * max(1.0, abs(t)) else 0
            if stuck > 100:
                raise self.host._error(f"100 events in a row at t = {t_new:.6g} s without "
                                       "time advancing (a chattering model)")
            t = t_new
            if state_event or time_event or step_event:
                self.enter_event_mode(t)
                self.event_iteration(t)
        self.set_time(t_end)

    def _integrate(self, t: float, t_stop: float) -> tuple[float, bool]:
        """From t toward t_stop; returns where it stopped and whether at a state event."""
        if self.nx == 0 and self.nz == 0:
            self.set_time(t_stop)
            return t_stop, False
        if self.solver == "cvode":
            return self._cvode_step(t, t_stop)
        if self.solver == "scipy":
            return self._scipy_step(t, t_stop)
        return self._rk4_step(t, t_stop)

    def _cvode_step(self, t: float, t_stop: float) -> tuple[float, bool]:
        if self._cvode is None:
            self._cvode = _make_cvode(self, t)
        elif self.restart:
            self._cvode.reset(t)
        self.restart = False
        if self._stop_time is not None:  # no right-hand side beyond the segment's end
            self._stop_time(self._cvode.cvode_mem, t_stop)
        try:
            _, roots, t_ret = self._cvode.step(t, t_stop)
        except Exception as exc:
            raise self.host._error(f"CVode failed between t = {t:.6g} and {t_stop:.6g} s "
                                   f"({exc})") from exc
        state_event = bool(np.any(roots))  # fmpy's own flag is also set at a stop time
        self.set_time(t_ret)
        if not state_event and not _close(t_ret, t_stop):
            raise self.host._error(f"CVode stopped at t = {t_ret:.6g} s instead of "
                                   f"{t_stop:.6g} s")
        return (t_ret, True) if state_event else (t_stop, False)

    def _scipy_step(self, t: float, t_stop: float) -> tuple[float, bool]:
        from scipy.integrate import solve_ivp

        x0 = self.read_states().copy()
        above = self._z_at(t, x0) > 0 if self.nz else None
        events = []
        for i in range(self.nz):
            def crossing(tt: float, xx: np.ndarray, i: int = i) -> float:
                return float(self._z_at(tt, xx)[i])

            crossing.terminal = True  # type: ignore[attr-defined]
            events.append(crossing)
        sol = solve_ivp(self.rhs, (t, t_stop), x0, method=self.method, rtol=self.rtol,
                        atol=self.rtol * 1e-3, max_step=self.max_step or np.inf,
                        events=events or None, dense_output=bool(events))
        if not sol.success:
            raise self.host._error(f"solve_ivp failed at t = {t:.6g} s: {sol.message}")
        if sol.status == 1:  # stopped at a root: move just past it, where the sign has changed
            t_ev = float(sol.t[-1])
            delta = 4 * np.finfo(float).eps * max(1.0, abs(t_ev))
            t_past, x_past = t_ev, sol.y[:, -1]
            for _ in range(60):
                if np.any((self._z_at(t_past, x_past) > 0) != above):
                    break
                t_past, x_past = t_ev + delta, sol.sol(t_ev + delta)
                delta *= 2
            self.set_time(t_past)
            self.write_states(x_past)
            return t_past, True
        self.set_time(t_stop)
        self.write_states(sol.y[:, -1])
        return t_stop, False

    def _rk4(self, t: float, x: np.ndarray, dt: float) -> np.ndarray:
        k1 = self.rhs(t, x)
        k2 = self.rhs(t + dt / 2, x + dt / 2 * k1)
        k3 = self.rhs(t + dt / 2, x + dt / 2 * k2)
        k4 = self.rhs(t + dt, x + dt * k3)
        return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    def _rk4_step(self, t: float, t_stop: float) -> tuple[float, bool]:
        span = t_stop - t
        n = max(1, math.ceil(span / (self.max_step or span) - 1e-9))
        dt = span / n
        x = self.read_states().copy()
        z = self._z_at(t, x) if self.nz else None
        for k in range(n):
            tk = t + k * dt
            x_new = self._rk4(tk, x, dt)
            if z is not None:
                z_new = self._z_at(tk + dt, x_new)
                if np.any((z > 0) != (z_new > 0)):
                    t_ev, x_ev = self._locate(tk, x, z, dt)
                    self.set_time(t_ev)
                    self.write_states(x_ev)
                    return t_ev, True
                z = z_new
            x = x_new
            if k < n - 1 and self._completed_step(tk + dt):
                self.set_time(tk + dt)
                self.write_states(x)
                return tk + dt, False  # a step event ends the segment here
        self.set_time(t_stop)
        self.write_states(x)
        return t_stop, False

    def _locate(self, t: float, x: np.ndarray, z: np.ndarray,
                dt: float) -> tuple[float, np.ndarray]:
        """Bisect the RK4 step from (t, x) to the first sign change of an indicator; the
        point returned is just after it (the FMU sees the crossed sign in event mode)."""
        lo, hi = 0.0, dt
        x_hi = self._rk4(t, x, hi)
        for _ in range(_BISECTIONS):
            if hi - lo <= 4 * np.finfo(float).eps * max(1.0, abs(t)):
                break
            mid = (lo + hi) / 2
            x_mid = self._rk4(t, x, mid)
            if np.any((z > 0) != (self._z_at(t + mid, x_mid) > 0)):
                hi, x_hi = mid, x_mid
            else:
                lo = mid
        return t + hi, x_hi


def _cvode_stop_time() -> Callable | None:
    """SUNDIALS' ``CVodeSetStopTime`` from fmpy's CVode library (fmpy does not bind it)."""
    try:
        from fmpy.sundials.libraries import sundials_cvode

        fn = sundials_cvode.CVodeSetStopTime
    except Exception:
        return None
    fn.argtypes = [ctypes.c_void_p, ctypes.c_double]
    fn.restype = ctypes.c_int
    return fn


def _make_cvode(driver: ModelExchangeDriver, t: float):
    """fmpy's CVode on the driver's FMU; its right-hand side and root function report a failed
    FMU call to CVode (instead of fmpy's silent 0), so the step fails with the FMU's message."""
    from fmpy.sundials import CVodeSolver

    d = driver

    class _Solver(CVodeSolver):
        def f(self, t, y, ydot, user_data):
            if d.set_t(d.comp, t) > 1:
                return -1
            if d.nx == 0:  # fmpy integrates one dummy state for a model without states
                ctypes.memset(_data(ydot), 0, self.nx * 8)
                return 0
            if d.set_x(d.comp, _data(y), d.nx) > 1 or d.get_dx(d.comp, _data(ydot), d.nx) > 1:
                return -1
            return 0

        def g(self, t, y, gout, user_data):
            if d.set_t(d.comp, t) > 1:
                return -1
            if d.nx and d.set_x(d.comp, _data(y), d.nx) > 1:
                return -1
            return -1 if d.get_z(d.comp, gout, d.nz) > 1 else 0

    class _NoInput:
        def apply(self, *args: object, **kwargs: object) -> None:
            return None

    def get_x(px, n):
        d._check(d.get_x(d.comp, px, n), "GetContinuousStates")

    def set_x(px, n):
        d._check(d.set_x(d.comp, px, n), "SetContinuousStates")

    def get_nominals(px, n):
        d._check(d.get_nominals(d.comp, px, n), "GetNominalsOfContinuousStates")

    solver = _Solver(nx=d.nx, nz=d.nz, get_x=get_x, set_x=set_x, get_dx=None, get_z=None,
                     get_nominals=get_nominals, set_time=d.set_time, input=_NoInput(),
                     startTime=t, maxStep=d.max_step or float("inf"), relativeTolerance=d.rtol,
                     maxNumSteps=100_000)
    return solver


def _data(vector) -> ctypes.POINTER(ctypes.c_double):
    from fmpy.sundials.nvector_serial import NV_DATA_S

    return NV_DATA_S(vector)
