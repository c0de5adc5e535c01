"""Fixed-step co-simulation master: Gauss-Seidel (ordered by direct feed-through) or Jacobi,
multi-rate, values exchanged in initialization mode, optional step rollback, recording into
preallocated arrays.

Gauss-Seidel order: a slave whose output depends directly on its inputs (feed-through) steps
before the slaves it feeds, so they see the output computed from this step's inputs; a slave
without feed-through (its outputs are its state) steps after its consumers, so they use the
state at the start of the step (a sampled-data loop without a spurious delay). A cycle of
feed-through connections is an algebraic loop and is reported with its variables. Where the
second rule cannot hold for every pair (e.g. two state-output slaves feeding each other), the
classic Gauss-Seidel sequence results: the later slave sees the earlier one's new outputs.
Jacobi: every slave takes its inputs from the outputs at the start of the step, also where
an output depends directly on the slave's own inputs, which are set in the same transfer (as
libcosim reads a slave's outputs once per step); only an instantaneous slave (a function of
:mod:`cosim.engine.functions`) passes new inputs on at once, so that a consumer after it in
the order gets them in the same transfer (the default Jacobi order puts functions first).
Integers, Booleans and Strings too: they are read at the step's start. With rates,
a connection carries a value only at the points where both its ends are due (multiples of the
lcm of their rates, libcosim's rule): a fast slave fed by a slower one holds the value of
their last common point, not the slower one's output already computed past its own time.

Initialization (as the FMI standard means it, and as libcosim and Ecos do): every slave enters
initialization mode; then sweeps copy every connection's value into its input, slave by slave
in feed-through order (a feed-through slave before the slaves it feeds), until a sweep changes
no input (to ``init_tolerance``): a chain settles in one sweep (the second confirms it), an
algebraic loop (only runnable with ``order=`` or Jacobi) after as many as it needs, or the run
ends with :class:`InitializationError` naming the connections that did not settle. Then every
slave leaves initialization mode and the first step starts from consistent values.

Rollback (``rollback=True``) with rates: a slave is never asked to step from a time it is not
at. The run is cut into frames of ``lcm(rates)`` base steps (one base step without rates), at
whose start every slave is due; each frame begins with every slave's state saved. When any step
in the frame fails, every slave returns to the frame's start and the frame runs again as two
halves, each the same schedule at half the base step (every slave's own steps halved: a slave
of rate r steps r h / 2), recursively up to ``max_halvings`` times. The recorded communication
points stay those of the base step; a callback sees each of them once.

Per step the master does only what it planned once per run: the schedule (for each step of
a frame of ``lcm(rates)`` steps, the due slaves in order with their transfers), one move per
source and type into each slave (a numpy copy between Python slaves' value arrays, an FMU's
preallocated reader or writer otherwise) and one copy per slave into the preallocated record.
A slave read through a reader (an FMU) is read once per change, as libcosim reads a slave's
outputs once per step: after the master stepped it or set its inputs, and after each callback
(which may set inputs); a slave that changes another one's inputs behind the master's back
is not seen until that one steps.

Real-time pacing (``real_time_factor``): communication point ``t`` is due at wall time
``t * real_time_factor`` after the first step starts; the master sleeps until each point is
due. A point reached later than one paced step (``step * real_time_factor``) after it was due
is an overrun: the step that took it there made the run fall behind. The schedule then
restarts from that point (the run does not rush to catch up), so one slow step counts once and
``behind_s`` sums the time lost. Smaller delays (sleep jitter) are caught up by the next sleep.

The master in parts, after libcosim's: :class:`Master` holds the configuration and makes each
run's state (:class:`~cosim.engine.master_step.Run`, the last one ``Master.last_run``); the
orders are in :mod:`cosim.engine.master_order`, the transfers (moves, the one read per change)
in :mod:`cosim.engine.master_transfer`, the recording in :mod:`cosim.engine.master_record`,
initialization in :mod:`cosim.engine.master_init`, pacing and the progress bar in
:mod:`cosim.engine.master_pacing`, the schedule, the steps and rollback in
:mod:`cosim.engine.master_step`. A failure carries the slave it happened in
(:func:`~cosim.engine.master_init.blame`) up to the :class:`SimulationError` made of it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from cosim.engine.master_init import blamed, initialize
from cosim.engine.master_order import gauss_seidel_order, initialization_order, jacobi_order
from cosim.engine.master_pacing import progress_bar
from cosim.engine.master_record import Recorder
from cosim.engine.master_step import Due, Run, jacobi_snapshots, schedule
from cosim.engine.master_transfer import Outputs, read_once
from cosim.engine.result import Result, as_result
from cosim.engine.result_csv import write_csv
from cosim.engine.system import System
from cosim.errors import EngineError

__all__ = ["AlgebraicLoopError", "InitializationError", "Master", "SimulationError",
           "gauss_seidel_order", "initialization_order", "jacobi_order", "write_csv"]

ALGORITHMS = ("gauss-seidel", "jacobi")


class AlgebraicLoopError(EngineError, ValueError):
    """The connections close a loop of direct feed-through."""


class SimulationError(EngineError, RuntimeError):
    """A run failed part-way; ``result`` holds everything recorded up to the failure (the
    master's :class:`~cosim.engine.result.Result`, this error's text as its ``info.failure``),
    ``slave`` names the failing slave and ``messages`` holds its last log messages (also in
    the text)."""

    def __init__(self, message: str, result: np.ndarray, time: float, slave: str,
                 messages: Sequence[str] = ()) -> None:
        super().__init__(message)
        try:
            self.result: Result | np.ndarray = as_result(result).with_info(failure=message)
        except ValueError:  # no run's array (time first): kept as given
            self.result = result
        self.time, self.slave = time, slave
        self.messages = list(messages)

    def __reduce__(self) -> tuple:
        # a failed run crosses process boundaries (reproduce's workers): rebuild from all fields
        return type(self), (str(self), self.result, self.time, self.slave, self.messages)


class InitializationError(SimulationError):
    """Initialization failed: a slave refused, or connected values did not settle (``slave``
    is empty then and the message names the connections)."""


def _quoted(message: str, text: str) -> bool:
    """Whether ``text`` already quotes ``message``, also without the ``[status] category: ``
    an FMU's :meth:`~cosim.engine.slave.Slave.recent_messages` puts before each (its errors
    quote the bare text)."""
    body = message.split("] ", 1)[1] if message.startswith("[") and "] " in message else message
    return any(part in text for part in (message, body, body.split(": ", 1)[-1]))


class Master:
    """Runs a :class:`System` with a fixed communication step.

    Parameters
    ----------
    system : System
        The slaves and their connections.
    step : float
        Base communication step (s).
    algorithm : {"gauss-seidel", "jacobi"}
        Coupling scheme.
    rates : dict, optional
        Slave name -> integer multiple of ``step`` at which it steps (multi-rate).
    order : list of str, optional
        Explicit Gauss-Seidel order (default: from direct feed-through).
    rollback : bool
        If a step fails, return every slave to the start of its frame (``lcm(rates)`` base
        steps) and run the frame again as two halves at half the base step, each slave's own
        steps halved (module docstring), up to ``max_halvings`` times; needs every slave to
        get/set its state.
    max_halvings : int
        How deep a frame may be halved before the failure ends the run.
    init_tolerance : float
        A connected Real counts as settled in initialization when a sweep changes it by at most
        this, relative to ``max(1, |value|)``; other types must repeat exactly.
    max_init_sweeps : int
        Sweeps over the connections in initialization mode before :class:`InitializationError`.
    messages : int
        How many of the failing slave's last log messages an error carries.
    real_time_factor : float, optional
        Pace the run to the wall clock: one simulated second takes ``real_time_factor``
        seconds (1.0: real time, 2.0: half speed); None runs as fast as it can. After a run,
        ``overruns`` counts the steps that made it fall behind and ``behind_s`` the time lost
        (module docstring).
    stop_time_defined : bool
        Tell the slaves the run's stop time when they enter initialization (FMI's
        ``stopTimeDefined``; default). False tells them none, as libcosim does (OSP files): an
        FMU that refuses to step past its stop time then also takes a last step that ends an
        ulp beyond it (the step's start is ``start + k * step``).
    """

    def __init__(self, system: System, step: float, algorithm: str = "gauss-seidel",
                 rates: Mapping[str, int] | None = None, order: Sequence[str] | None = None,
                 rollback: bool = False, max_halvings: int = 4, init_tolerance: float = 1e-10,
                 max_init_sweeps: int = 100, messages: int = 10,
                 real_time_factor: float | None = None,
                 stop_time_defined: bool = True) -> None:
        if not (np.isfinite(step) and step > 0):
            raise ValueError(f"communication step {step!r} must be a positive number")
        if algorithm not in ALGORITHMS:
            raise ValueError(f"unknown algorithm {algorithm!r}; use one of {ALGORITHMS}")
        if not system.slaves:
            raise ValueError("the system has no slaves")
        if real_time_factor is not None and not (np.isfinite(real_time_factor)
                                                 and real_time_factor > 0):
            raise ValueError(f"real_time_factor {real_time_factor!r} must be a positive number "
                             "(1.0: real time) or None (as fast as possible)")
        if not (init_tolerance >= 0 and max_init_sweeps >= 2):
            raise ValueError(f"init_tolerance {init_tolerance!r} must be >= 0 and "
                             f"max_init_sweeps {max_init_sweeps!r} >= 2 (the second sweep "
                             "confirms the first)")
        self.system, self.step, self.algorithm = system, float(step), algorithm
        self.rates = dict.fromkeys(system.slaves, 1)
        for name, rate in (rates or {}).items():
            if name not in system.slaves:
                raise KeyError(f"rates names unknown slave {name!r}")
            if int(rate) != rate or rate < 1:
                raise ValueError(f"rate of {name!r} must be a positive integer, got {rate!r}")
            self.rates[name] = int(rate)
        if order is not None:
            if sorted(order) != sorted(system.slaves):
                raise ValueError(f"order {list(order)} must list every slave once: "
                                 f"{list(system.slaves)}")
            self.order = list(order)
        else:
            self.order = (gauss_seidel_order(system) if algorithm == "gauss-seidel"
                          else jacobi_order(system))
        self.init_order = initialization_order(system, self.order)
        if rollback:
            cannot = [f"{n!r} ({s.state_refusal})" for n, s in system.slaves.items()
                      if not s.can_get_state]
            if cannot:
                raise ValueError(f"rollback needs every slave to get/set its state; "
                                 f"{', '.join(cannot)} cannot")
        self.rollback, self.max_halvings = rollback, max_halvings
        #: base steps per rollback frame: every slave is due at a frame's start
        self.frame = math.lcm(*self.rates.values())
        self.init_tolerance, self.max_init_sweeps = float(init_tolerance), int(max_init_sweeps)
        self.messages = messages
        self.stop_time_defined = bool(stop_time_defined)
        self.real_time_factor = None if real_time_factor is None else float(real_time_factor)
        #: the state of the last run (None before the first)
        self.last_run: Run | None = None

    # the last run's results, kept here for the callers that read them off the master
    @property
    def rollbacks(self) -> int:
        """Frames the last run ran again as halves after a failed step."""
        return 0 if self.last_run is None else self.last_run.rollbacks

    @property
    def init_sweeps(self) -> int:
        """Initialization sweeps the last run took."""
        return 0 if self.last_run is None else self.last_run.init_sweeps

    @property
    def terminated(self) -> tuple[str, float] | None:
        """(slave, time) when a slave ended the last run early, else None."""
        return None if self.last_run is None else self.last_run.terminated

    @property
    def overruns(self) -> int:
        """Steps of the last run that made it fall behind the wall clock."""
        return 0 if self.last_run is None else self.last_run.overruns

    @property
    def behind_s(self) -> float:
        """The wall time those steps lost (s)."""
        return 0.0 if self.last_run is None else self.last_run.behind_s

    def run(self, stop_time: float, record: Sequence[str] = (), start_time: float = 0.0,
            csv_path: str | Path | None = None,
            callback: Callable[[float], bool | None] | None = None,
            progress: bool | None = None) -> Result:
        """Initialize every slave (values exchanged to a fixed point), step to ``stop_time``
        and return the recorded variables.

        Parameters
        ----------
        stop_time : float
            End of the run (a whole number of steps after ``start_time``).
        record : list of str
            ``"slave.variable"`` names to record at every communication point.
        csv_path : path, optional
            Also write the result as CSV (FMI cross-check style); written on failure too.
        callback : callable, optional
            Called as ``callback(t)`` after every communication point (once each, also when
            rollback repeats a frame); returning False stops the run.
        progress : bool, optional
            tqdm progress bar (default: on for long runs on a terminal).

        Returns
        -------
        Result
            The numpy structured array with ``time`` first (a
            :class:`~cosim.engine.result.Result`: it also knows the slaves, the step and the
            variables' units, and makes a DataFrame, a plot and an HTML summary). When a slave
            ends the simulation itself (:class:`~cosim.engine.slave.SlaveTerminated`), the run
            ends after that step, whose row is the last, and ``self.terminated`` (and
            ``result.info.terminated``) says ``(slave, time)``.

        Raises
        ------
        InitializationError
            A slave refused to initialize, or connected values did not settle.
        SimulationError
            A slave failed; ``.result`` holds what was recorded up to then, the message the
            failing slave's last log messages.
        """
        span = stop_time - start_time
        n_steps = round(span / self.step)
        if not np.isfinite(span) or span <= 0 or abs(n_steps * self.step - span) > 1e-9 * max(
                1.0, abs(span)):
            raise ValueError(f"stop_time - start_time = {span!r} s must be a positive whole "
                             f"number of steps of {self.step} s")
        recorder = Recorder(self.system, record, n_steps + 1, self.step, self.algorithm)
        run = self.last_run = Run(self, start_time, recorder)
        try:
            sweeps, moved = initialize(
                self.system, self.order, self.init_order, start_time,
                stop_time if self.stop_time_defined else None, self.init_tolerance,
                self.max_init_sweeps)
            if moved:
                shown = "; ".join(f"{c} changed from {a!r} to {b!r}" for c, a, b in moved[:5])
                more = f" (and {len(moved) - 5} more)" if len(moved) > 5 else ""
                raise InitializationError(
                    f"initialization did not settle in {self.max_init_sweeps} sweeps "
                    f"(tolerance {self.init_tolerance:g}): in the last sweep {shown}{more}; the "
                    "algebraic loop through these variables has no fixed point the sweeps "
                    "reach", recorder.result(), start_time, "")
            run.init_sweeps = sweeps
            outputs = self._read_once(recorder)
            snapshots = None if self.algorithm == "gauss-seidel" else []
            plan = self._phases(outputs, snapshots)
            recorder.attach(self.system, outputs)
        except InitializationError:
            raise
        except Exception as exc:
            slave = blamed(exc)
            raise self._error(InitializationError, f"initialization failed in slave {slave!r}: "
                              f"{exc}", recorder.result(), start_time, slave, exc) from exc
        recorder.sample(start_time)
        bar = progress_bar(progress, n_steps)
        try:
            run.steps(n_steps, plan, outputs,
                      jacobi_snapshots(self.system, outputs, snapshots or ()), callback, bar)
        except Exception as exc:  # a slave or our own bug: keep what was recorded
            result = recorder.result()
            if csv_path is not None:
                write_csv(csv_path, result)
            slave = blamed(exc)
            raise self._error(SimulationError, f"run failed at t = {run.t:.6g} s in slave "
                              f"{slave!r}: {exc}", result, run.t, slave, exc) from exc
        finally:
            if bar is not None:  # it moves in chunks of steps: the rest at the end
                bar.update(run.reported - bar.n)
                bar.close()
        result = recorder.result(run.terminated)
        if csv_path is not None:
            write_csv(csv_path, result)
        return result

    def _error(self, kind: type[SimulationError], message: str, result: np.ndarray, t: float,
               slave: str, exc: BaseException) -> SimulationError:
        """``kind`` with the failing slave's last log messages that ``exc`` does not already
        quote."""
        messages: list[str] = []
        if slave in self.system.slaves:
            try:
                messages = list(self.system.slaves[slave].recent_messages(self.messages))
            except Exception:  # a broken slave must not hide the first error
                messages = []
        text = str(exc)
        new = [m for m in messages if m and not _quoted(m, text)]
        if new:
            message += f" [last messages of {slave!r}: " + " | ".join(new) + "]"
        return kind(message, result, t, slave, messages)

    # the planning of a run, apart so that benchmarks/closed_loop.py can take parts out
    def _read_once(self, recorder: Recorder) -> dict[str, Outputs]:
        """One :class:`~cosim.engine.master_transfer.Outputs` per slave whose connected or
        recorded Reals are read through a reader (not a value array)."""
        return read_once(self.system, recorder.reads())

    def _phases(self, outputs: Mapping[str, Outputs], snapshots: list | None) -> list[list[Due]]:
        """The schedule of a run (:func:`~cosim.engine.master_step.schedule`)."""
        return schedule(self.system, self.order, self.rates, self.frame, outputs,
                        self.algorithm == "gauss-seidel", snapshots)
