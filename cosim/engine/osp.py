"""OSP system structures (``OspSystemStructure.xml``, libcosim's native configuration): read one
into a :class:`~cosim.engine.system.System` with its run settings, write a System back as one.

What is read, and how it maps onto our engine (libcosim's rules, from its configuration parser
and fixed-step algorithm, so that the same file runs the same here):

* ``Simulators/Simulator``: an :class:`~cosim.engine.fmu_slave.FmuSlave` per simulator,
  ``source`` a path or ``file:`` URI relative to the xml file.
* ``stepSize``: the simulator's rate, a whole number of base steps. libcosim takes the whole
  part of ``stepSize / BaseStepSize`` (at least 1; both first truncated to integer
  nanoseconds) and only warns when something is left over (OSP's own crane case has 2.03e-4 s
  on a 1e-4 s base). By default so do we, with an :class:`OspWarning` and the message in
  :attr:`OspSystemStructure.notes`; ``strict=True`` refuses such a step size instead.
* ``InitialValues``: Real, Integer, Boolean and String values, set on the slave before
  initialization (:meth:`~cosim.engine.system.System.set`).
* ``Connections``: a ``VariableConnection`` runs from whichever of its two variables is an
  output (or calculated parameter), as in libcosim; a ``SignalConnection`` joins a variable and
  a function's signal (``in``/``in[i]`` into the function, ``out`` from it).
* ``Functions``: ``LinearTransformation`` (factor, offset; libcosim's defaults 1 and 0) and
  ``Sum`` (``inputCount``), as the function slaves of :mod:`cosim.engine.functions`: no delay
  of their own, every input and the output must be connected (libcosim refuses otherwise).
  They come first in the System (as the master's Jacobi order puts them); their rate is the
  least common multiple of their targets' rates (libcosim's decimation factor).
* ``BaseStepSize`` (libcosim's default 0.1 s), ``StartTime`` (0), ``EndTime`` (none),
  ``Algorithm``: ``fixedStep`` only; ``ecco`` (libcosim's adaptive energy-based step) is
  refused by name.

Refused with :class:`OspError`, naming the line: vector sums and variable or signal groups
(they need OSP model descriptions), unknown elements and functions, connections to unknown
variables, a missing FMU (:class:`OspSourceNotFound`, also a ``FileNotFoundError``).

libcosim's fixed-step algorithm is Jacobi-like: every slave steps from the outputs of the last
communication point. Our master reproduces it with ``algorithm="jacobi"``
(:attr:`OspSystemStructure.master_algorithm`): values from the outputs of the step's start
even where a slave's outputs follow its own new inputs at once, functions first, and with
rates a connection carried only where both its ends are due, as libcosim does
(:mod:`cosim.engine.master`). The crane agrees with libcosim to 3e-13 of each variable's
magnitude (the times and steps handed to the FMUs differ in the last bits: libcosim computes
them from integer nanoseconds), the Reference-FMU case of ``tests/test_osp.py`` to the last
bit. Gauss-Seidel is no order for the crane: its FMUs declare no output dependencies, so its
loop through the Sum is algebraic. As libcosim (which sets its slaves up with no stop time),
:meth:`OspSystemStructure.master` tells the FMUs no stop time: the crane's FMUs refuse a step
that ends past theirs, and a last step from ``start + k * step`` can end an ulp beyond it.
Where rates differ, libcosim's observers show a
slave's outputs only once its long step is finished, our recorder its outputs as soon as it
stepped: compare the two at the points where every slave is due (multiples of
``lcm(rates)``).
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote, unquote, urlsplit

import numpy as np
from lxml import etree

from cosim.engine.functions import FunctionSlave, LinearTransformation, Sum
from cosim.engine.master import Master
from cosim.engine.slave import SlaveError
from cosim.engine.suggest import did_you_mean
from cosim.engine.system import System
from cosim.errors import EngineError

__all__ = ["NAMESPACE", "OspError", "OspSourceNotFound", "OspSystemStructure", "OspWarning",
           "function_rates", "read_osp_system_structure", "write_osp_system_structure"]

NAMESPACE = "http://opensimulationplatform.com/MSMI/OSPSystemStructure"
_TOP = ("StartTime", "EndTime", "BaseStepSize", "Algorithm", "Simulators", "Functions",
        "Connections", "EccoConfiguration")
_TYPES = ("Real", "Integer", "Boolean", "String")
#: libcosim's base step when the file gives none (its parser's default)
DEFAULT_BASE_STEP = 0.1


class OspError(EngineError, ValueError):
    """An OSP system structure that cannot be read or written; the message names the file,
    the line and what is wrong."""


class OspSourceNotFound(OspError, FileNotFoundError):
    """A simulator's ``source`` names no file."""


class OspWarning(UserWarning):
    """Something libcosim accepts with a warning (a step size that is no whole multiple of
    the base step)."""


def _ns(seconds: float) -> int:
    """Seconds as libcosim's integer nanoseconds: ``duration_cast`` of a double truncates
    toward zero (so 0.3 s is 299999999 ns)."""
    return int(seconds * 1e9)


@dataclass
class OspSystemStructure:
    """An OSP system structure read into our engine.

    Attributes
    ----------
    system : System
        The simulators (FMU slaves named as in the file) and the functions (function slaves
        under their own names, first), connected, initial values set.
    step : float
        The base step (s): ``BaseStepSize`` as libcosim runs it (integer nanoseconds).
    start : float
        ``StartTime`` (s), 0 when absent.
    stop : float or None
        ``EndTime`` (s), None when absent.
    rates : dict of str to int
        Every slave's rate, in base steps: simulators from ``stepSize`` (1 without one),
        functions the least common multiple of their targets' rates.
    algorithm : str
        The file's algorithm: ``"fixedStep"`` (the only one accepted).
    path : Path
        The file read.
    sources : dict of str to Path
        Each simulator's FMU file.
    notes : list of str
        What libcosim would warn about (step sizes rounded down to whole base steps).
    """

    system: System
    step: float
    start: float
    stop: float | None
    rates: dict[str, int]
    algorithm: str
    path: Path
    sources: dict[str, Path] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    #: the coupling scheme of our master that matches libcosim's fixed-step algorithm
    master_algorithm = "jacobi"

    @property
    def functions(self) -> dict[str, FunctionSlave]:
        """The function slaves by name."""
        return {n: s for n, s in self.system.slaves.items() if isinstance(s, FunctionSlave)}

    def master(self, algorithm: str | None = None, **options: object) -> Master:
        """A :class:`~cosim.engine.master.Master` with the file's base step and rates
        (``algorithm`` default: :attr:`master_algorithm`; ``options`` go to the Master). As
        libcosim, it tells the FMUs no stop time (``stop_time_defined=False`` unless given)."""
        options.setdefault("stop_time_defined", False)
        return Master(self.system, self.step, algorithm=algorithm or self.master_algorithm,
                      rates=self.rates, **options)

    def run(self, stop: float | None = None, record: Sequence[str] = (),
            algorithm: str | None = None, **options: object) -> np.ndarray:
        """Run from :attr:`start` to ``stop`` (default: :attr:`stop`) and return the recorded
        variables (``options`` go to :meth:`Master.run <cosim.engine.master.Master.run>`)."""
        stop = self.stop if stop is None else stop
        if stop is None:
            raise ValueError(f"{self.path} has no EndTime: give stop")
        return self.master(algorithm).run(stop, record=list(record), start_time=self.start,
                                          **options)

    def close(self) -> None:
        """Terminate every slave."""
        self.system.close()


# ------------------------------------------------------------------ reading
def _local(el: etree._Element) -> str:
    return etree.QName(el).localname


def _children(el: etree._Element) -> list[etree._Element]:
    return [c for c in el if isinstance(c.tag, str)]  # no comments or processing instructions


class _Reader:
    """One file's parse, with errors that name the file and line."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def error(self, el: etree._Element | None, message: str,
              kind: type[OspError] = OspError) -> OspError:
        where = f"{self.path}:{el.sourceline}" if el is not None and el.sourceline else \
            str(self.path)
        return kind(f"{where}: {message}")

    def attr(self, el: etree._Element, name: str, default: str | None = None) -> str:
        value = el.get(name, default)
        if value is None:
            raise self.error(el, f"<{_local(el)}> needs a {name!r} attribute")
        return value

    def number(self, el: etree._Element, text: str | None, what: str) -> float:
        try:
            value = float((text or "").strip())
        except ValueError:
            raise self.error(el, f"{what} {text!r} is not a number") from None
        if not math.isfinite(value):
            raise self.error(el, f"{what} {text!r} must be finite")
        return value

    def parse(self) -> etree._Element:
        if self.path.is_dir():
            self.path = self.path / "OspSystemStructure.xml"  # as libcosim finds it
        if not self.path.is_file():
            raise OspSourceNotFound(f"no OSP system structure at {self.path}")
        try:
            root = etree.parse(str(self.path)).getroot()
        except etree.XMLSyntaxError as exc:
            raise OspError(f"{self.path} is not well-formed XML: {exc}") from None
        if _local(root) != "OspSystemStructure":
            raise self.error(root, f"the root element is <{_local(root)}>, not "
                             "<OspSystemStructure>")
        for el in root.iter():
            if isinstance(el.tag, str) and etree.QName(el).namespace not in (None, NAMESPACE):
                raise self.error(el, f"<{_local(el)}> is in namespace "
                                 f"{etree.QName(el).namespace!r}, not {NAMESPACE!r}")
        return root


def _source_path(reader: _Reader, el: etree._Element, source: str) -> Path:
    """A simulator's ``source`` (a relative or ``file:`` URI reference) as a file path."""
    parts = urlsplit(source)
    if parts.scheme == "file":
        path = Path(unquote(parts.path))
    elif parts.scheme and len(parts.scheme) > 1:  # one letter: a Windows drive
        raise reader.error(el, f"source {source!r}: only files can be loaded here (no "
                           f"{parts.scheme!r} URIs)")
    else:
        path = Path(unquote(source))
    path = path if path.is_absolute() else reader.path.parent / path
    if not path.is_file():
        raise reader.error(el, f"simulator {el.get('name')!r}: its source {source!r} is not "
                           f"a file (looked for {path})", OspSourceNotFound)
    return path


def _initial_value(reader: _Reader, el: etree._Element) -> tuple[str, object]:
    variable = reader.attr(el, "variable")
    typed = _children(el)
    if len(typed) != 1 or _local(typed[0]) not in _TYPES:
        raise reader.error(el, f"initial value of {variable!r} needs one of <Real>, "
                           "<Integer>, <Boolean>, <String>")
    kind, text = _local(typed[0]), reader.attr(typed[0], "value")
    if kind == "Real":
        return variable, reader.number(typed[0], text, f"Real value of {variable!r}")
    if kind == "Integer":
        try:
            return variable, int(text.strip())
        except ValueError:
            raise reader.error(typed[0], f"Integer value of {variable!r} is {text!r}, not a "
                               "whole number") from None
    if kind == "Boolean":
        flag = text.strip().lower()
        if flag not in ("true", "false", "1", "0"):
            raise reader.error(typed[0], f"Boolean value of {variable!r} is {text!r}, not "
                               "true, false, 1 or 0")
        return variable, flag in ("true", "1")
    return variable, text


def _rate(reader: _Reader, el: etree._Element, name: str, step_size: float, base_ns: int,
          strict: bool, notes: list[str]) -> int:
    """libcosim's decimation factor: the whole part of the step over the base (at least 1)."""
    own_ns = _ns(step_size)
    rate, rest = divmod(own_ns, base_ns)
    if rest or rate < 1:
        rate = max(1, rate)
        message = (f"simulator {name!r}: stepSize {step_size!r} s is not a whole multiple of "
                   f"BaseStepSize {base_ns * 1e-9:g} s ({own_ns} ns on {base_ns} ns, each "
                   "truncated to whole nanoseconds as libcosim does)")
        if strict:
            raise reader.error(el, message + "; give a multiple of the base step")
        notes.append(message + f"; it steps every {rate} base steps ({rate * base_ns * 1e-9:g}"
                     " s), as libcosim does")
        warnings.warn(notes[-1], OspWarning, stacklevel=3)
    return rate


def _functions(reader: _Reader, el: etree._Element | None) -> dict[str, tuple[FunctionSlave,
                                                                              etree._Element]]:
    out: dict[str, tuple[FunctionSlave, etree._Element]] = {}
    for f in _children(el) if el is not None else []:
        kind, name = _local(f), reader.attr(f, "name")
        if name in out:
            raise reader.error(f, f"two functions are named {name!r}")
        if kind == "LinearTransformation":
            factor = reader.number(f, f.get("factor", "1"), f"factor of {name!r}")
            offset = reader.number(f, f.get("offset", "0"), f"offset of {name!r}")
            out[name] = (LinearTransformation(factor, offset), f)
        elif kind == "Sum":
            text = reader.attr(f, "inputCount")
            try:
                count = int(text)
            except ValueError:
                count = 0
            if count < 1:
                raise reader.error(f, f"Sum {name!r}: inputCount {text!r} is not a positive "
                                   "whole number")
            out[name] = (Sum(count), f)
        elif kind == "VectorSum":
            raise reader.error(f, f"function {name!r}: VectorSum is not supported (it needs "
                               "the simulators' OSP model descriptions); use Sum per element")
        else:
            raise reader.error(f, f"unknown function <{kind}> {name!r}: the OSP functions are "
                               "LinearTransformation and Sum (and VectorSum)")
    return out


def _endpoint(reader: _Reader, el: etree._Element, tag: str) -> etree._Element:
    found = [c for c in _children(el) if _local(c) == tag]
    if len(found) != 1:
        raise reader.error(el, f"<{_local(el)}> needs one <{tag}>")
    return found[0]


def _connect(reader: _Reader, el: etree._Element, system: System, source: str,
             target: str) -> None:
    try:
        system.connect(source, target)
    except (KeyError, ValueError) as exc:
        text = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
        raise reader.error(el, f"connection {source} -> {target}: {text}") from None


def read_osp_system_structure(path: str | Path, strict: bool = False,
                              **fmu_options: object) -> OspSystemStructure:
    """Read an ``OspSystemStructure.xml`` (or a folder holding one) into a System.

    Parameters
    ----------
    path : str or Path
        The file, or its folder (libcosim's convention).
    strict : bool
        Refuse a simulator ``stepSize`` that is not a whole multiple of ``BaseStepSize``
        (default: round it down to whole base steps with an :class:`OspWarning`, as libcosim
        does).
    **fmu_options
        Passed to every :class:`~cosim.engine.fmu_slave.FmuSlave` (e.g. ``logging=True``).

    Returns
    -------
    OspSystemStructure
        ``.system``, ``.step``, ``.start``, ``.stop``, ``.rates``, ``.algorithm`` (and
        ``.run()`` to run it as libcosim would).

    Raises
    ------
    OspError
        The file is malformed or asks for what is not supported (the message names the line).
    OspSourceNotFound
        A simulator's FMU is not there.
    """
    from cosim.engine.fmu_slave import FmuSlave

    reader = _Reader(Path(path))
    root = reader.parse()
    top: dict[str, etree._Element] = {}
    for el in _children(root):
        tag = _local(el)
        if tag not in _TOP:
            raise reader.error(el, f"unknown element <{tag}>{did_you_mean(tag, _TOP)}")
        if tag in top:
            raise reader.error(el, f"<{tag}> is given twice")
        top[tag] = el

    def seconds(tag: str, default: float | None) -> float | None:
        el = top.get(tag)
        return default if el is None else reader.number(el, el.text, tag)

    algorithm = (top["Algorithm"].text or "").strip() if "Algorithm" in top else "fixedStep"
    if algorithm == "ecco":
        raise reader.error(top["Algorithm"], "the ecco algorithm (libcosim's adaptive step "
                           "from the energy flow through power bonds) is not supported: our "
                           "master steps with a fixed step; use fixedStep")
    if algorithm != "fixedStep":
        raise reader.error(top["Algorithm"], f"unknown algorithm {algorithm!r}: libcosim's "
                           "are fixedStep and ecco, and only fixedStep is supported")
    base = seconds("BaseStepSize", DEFAULT_BASE_STEP)
    base_ns = _ns(base)
    if base_ns <= 0:
        raise reader.error(top.get("BaseStepSize"), f"BaseStepSize {base!r} s must be "
                           "positive (at least 1 ns)")
    start = seconds("StartTime", 0.0)
    stop = seconds("EndTime", None)
    if stop is not None and stop <= start:
        raise reader.error(top["EndTime"], f"EndTime {stop:g} s is not after StartTime "
                           f"{start:g} s")
    if "Simulators" not in top:
        raise reader.error(root, "no <Simulators>")

    system, notes = System(), []
    functions = _functions(reader, top.get("Functions"))
    for name, (function, _) in functions.items():  # first, as Jacobi transfers them
        system.add(name, function)
    rates: dict[str, int] = {}
    sources: dict[str, Path] = {}
    try:
        for el in _children(top["Simulators"]):
            if _local(el) != "Simulator":
                raise reader.error(el, f"<Simulators> holds <Simulator> elements, not "
                                   f"<{_local(el)}>")
            name = reader.attr(el, "name")
            if name in system.slaves:
                raise reader.error(el, f"simulator {name!r}: the name is taken (by "
                                   f"{'a function' if name in functions else 'a simulator'})")
            sources[name] = _source_path(reader, el, reader.attr(el, "source"))
            try:
                system.add(name, FmuSlave(sources[name], name=name, **fmu_options))
            except (ValueError, SlaveError) as exc:  # not loadable here (e.g. its FMI version)
                raise reader.error(el, f"simulator {name!r}: {exc}") from exc
            size = el.get("stepSize")
            rates[name] = 1 if size is None else _rate(
                reader, el, name, reader.number(el, size, f"stepSize of {name!r}"), base_ns,
                strict, notes)
            for values in (c for c in _children(el) if _local(c) == "InitialValues"):
                for iv in _children(values):
                    variable, value = _initial_value(reader, iv)
                    try:
                        system.set(f"{name}.{variable}", value)
                    except (KeyError, ValueError) as exc:
                        text = exc.args[0] if isinstance(exc, KeyError) else str(exc)
                        raise reader.error(iv, f"initial value of {name}.{variable}: "
                                           f"{text}") from None
        _read_connections(reader, top.get("Connections"), system, functions)
    except BaseException:
        system.close()  # the FMUs loaded so far
        raise
    rates = function_rates(system, rates)
    return OspSystemStructure(system, base_ns / 1e9, _ns(start) / 1e9, stop, rates, algorithm,
                              reader.path, sources, notes)


def function_rates(system: System, rates: Mapping[str, int]) -> dict[str, int]:
    """``rates`` (simulators' rates in base steps, 1 when not given) with every function
    slave's rate libcosim derives: the least common multiple of the rates of the slaves its
    output drives (1 when it drives none). A rate given for a function in ``rates`` is kept.
    In the order of ``system.slaves``."""
    out = {n: int(rates.get(n, 1)) for n in system.slaves}
    for name, slave in system.slaves.items():
        if isinstance(slave, FunctionSlave) and name not in rates:
            targets = [out[c.target] for c in system.connections if c.source == name]
            out[name] = math.lcm(*targets) if targets else 1
    return out


def _read_connections(reader: _Reader, el: etree._Element | None, system: System,
                      functions: Mapping[str, tuple[FunctionSlave, etree._Element]]) -> None:
    signals: dict[tuple[str, str], etree._Element] = {}
    for conn in _children(el) if el is not None else []:
        kind = _local(conn)
        if kind == "VariableConnection":
            ends = [c for c in _children(conn) if _local(c) == "Variable"]
            if len(ends) != 2:
                raise reader.error(conn, "a VariableConnection joins two <Variable>s")
            a, b = (f"{reader.attr(e, 'simulator')}.{reader.attr(e, 'name')}" for e in ends)
            if ends[0].get("simulator") in functions or ends[1].get("simulator") in functions:
                raise reader.error(conn, f"{a} -- {b}: a function is joined by a "
                                   "SignalConnection, not a VariableConnection")
            try:  # libcosim: from A when A is an output (or calculated parameter), else to A
                forward = system.resolve(a)[1].causality in ("output", "calculatedParameter")
            except KeyError as exc:
                raise reader.error(conn, f"connection {a} -- {b}: {exc.args[0]}") from None
            _connect(reader, conn, system, *((a, b) if forward else (b, a)))
        elif kind == "SignalConnection":
            var, sig = _endpoint(reader, conn, "Variable"), _endpoint(reader, conn, "Signal")
            function, signal = reader.attr(sig, "function"), reader.attr(sig, "name")
            variable = f"{reader.attr(var, 'simulator')}.{reader.attr(var, 'name')}"
            if function not in functions:
                raise reader.error(sig, f"unknown function {function!r} (have "
                                   f"{', '.join(functions) or 'none'})"
                                   f"{did_you_mean(function, functions)}")
            slave = functions[function][0]
            if signal not in slave.ports:
                raise reader.error(sig, f"function {function!r} ({slave.kind}) has no signal "
                                   f"{signal!r} (it has {', '.join(slave.ports)})")
            if (function, signal) in signals:
                raise reader.error(conn, f"{function}.{signal} is connected twice (also on "
                                   f"line {signals[function, signal].sourceline}); libcosim "
                                   "would use only the first")
            signals[function, signal] = conn
            pair = ((f"{function}.{signal}", variable) if slave.port(signal).causality
                    == "output" else (variable, f"{function}.{signal}"))
            _connect(reader, conn, system, *pair)
        elif kind in ("VariableGroupConnection", "SignalGroupConnection"):
            raise reader.error(conn, f"{kind} is not supported (it needs the simulators' OSP "
                               "model descriptions); connect the variables one by one")
        else:
            raise reader.error(conn, f"unknown connection <{kind}>")
    for name, (slave, f_el) in functions.items():  # libcosim refuses a loose end too
        loose = [s for s in slave.ports if (name, s) not in signals]
        if loose:
            raise reader.error(f_el, f"function {name!r}: signal(s) {', '.join(loose)} not "
                               "connected (libcosim needs every input and the output "
                               "connected)")


# ------------------------------------------------------------------ writing
def _seconds_text(ns: int) -> str:
    """The shortest decimal whose libcosim truncation to nanoseconds is ``ns``."""
    value = ns / 1e9
    while _ns(value) < ns:  # 0.3 s would truncate to 299999999 ns: nudge up an ulp
        value = math.nextafter(value, math.inf)
    return repr(value)


def _source_text(fmu: Path, folder: Path) -> str:
    """A simulator's source: relative to the file where it can be (URI-quoted), else a
    ``file:`` URI."""
    fmu = fmu.resolve()
    try:
        relative = os.path.relpath(fmu, folder.resolve())
    except ValueError:  # another drive
        return fmu.as_uri()
    return quote(Path(relative).as_posix())


def _value_element(kind: str, value: object, what: str) -> etree._Element:
    el = etree.Element(f"{{{NAMESPACE}}}{kind}")
    if kind == "Real":
        text = repr(float(value))
    elif kind == "Integer":
        text = str(int(value))
    elif kind == "Boolean":
        text = "true" if value else "false"
    elif kind == "String":
        text = str(value)
    else:
        raise OspError(f"{what} is a {kind}: OSP initial values are Real, Integer, Boolean or "
                       "String")
    el.set("value", text)
    return el


def write_osp_system_structure(system: System | OspSystemStructure, path: str | Path,
                               step: float | None = None,
                               rates: Mapping[str, int] | None = None,
                               start: float | None = None,
                               stop: float | None = None) -> Path:
    """Write ``system`` as an ``OspSystemStructure.xml`` that libcosim runs.

    FMU slaves become simulators (their files named relative to ``path``, their set values
    initial values, their rates ``stepSize``); :class:`~cosim.engine.functions.LinearTransformation`
    and :class:`~cosim.engine.functions.Sum` slaves become functions with signal connections;
    the other connections become variable connections.

    Parameters
    ----------
    system : System or OspSystemStructure
        What to write; an :class:`OspSystemStructure` brings its step, rates, start and stop
        (each overridden by an argument given here).
    path : str or Path
        The file to write (a folder: ``OspSystemStructure.xml`` in it).
    step : float
        Base step (s); required with a bare System.
    rates : dict, optional
        Slave name -> rate in base steps (default 1). Function rates are not written: libcosim
        derives them from their targets.
    start, stop : float, optional
        ``StartTime`` (default 0) and ``EndTime`` (default none).

    Returns
    -------
    Path of the file written.

    Raises
    ------
    OspError
        A slave is neither an FMU nor an OSP function, a function is not connected as OSP
        needs, or a value has no OSP type.
    """
    from cosim.engine.fmu_slave import FmuSlave

    if isinstance(system, OspSystemStructure):
        read = system
        system = read.system
        step = read.step if step is None else step
        rates = read.rates if rates is None else rates
        start = read.start if start is None else start
        stop = read.stop if stop is None else stop
    if step is None:
        raise ValueError("give step: the base step of the run (s)")
    base_ns = _ns(step)
    if base_ns <= 0:
        raise ValueError(f"step {step!r} s must be at least 1 ns")
    path = Path(path)
    if path.is_dir():
        path = path / "OspSystemStructure.xml"
    rates = dict(rates or {})
    unknown = sorted(set(rates) - set(system.slaves))
    if unknown:
        raise KeyError(f"rates name unknown slaves {unknown}")
    functions = {n: s for n, s in system.slaves.items() if isinstance(s, FunctionSlave)}
    for name, slave in system.slaves.items():
        if name not in functions and not isinstance(slave, FmuSlave):
            raise OspError(f"slave {name!r} is a {type(slave).__name__}, neither an FMU nor an "
                           "OSP function (LinearTransformation, Sum): export it as an FMU first")
        if name in functions and not isinstance(slave, LinearTransformation | Sum):
            raise OspError(f"function slave {name!r} is a {type(slave).__name__}: OSP files "
                           "have LinearTransformation and Sum only")

    def sub(parent: etree._Element, tag: str, text: str | None = None,
            **attrs: str) -> etree._Element:
        el = etree.SubElement(parent, f"{{{NAMESPACE}}}{tag}", attrs)
        if text is not None:
            el.text = text
        return el

    root = etree.Element(f"{{{NAMESPACE}}}OspSystemStructure", nsmap={None: NAMESPACE},
                         version="0.1")
    sub(root, "StartTime", _seconds_text(_ns(start or 0.0)))
    if stop is not None:
        sub(root, "EndTime", repr(float(stop)))
    sub(root, "BaseStepSize", _seconds_text(base_ns))
    sub(root, "Algorithm", "fixedStep")
    simulators = sub(root, "Simulators")
    for name, slave in system.slaves.items():
        if name in functions:
            continue
        rate = int(rates.get(name, 1))
        if rate != rates.get(name, 1) or rate < 1:
            raise ValueError(f"rate of {name!r} must be a positive integer, got "
                             f"{rates[name]!r}")
        el = sub(simulators, "Simulator", name=name,
                 source=_source_text(slave.path, path.parent),
                 stepSize=_seconds_text(rate * base_ns))
        values = sub(el, "InitialValues")
        for var, value in system.values[name].items():
            iv = sub(values, "InitialValue", variable=var)
            iv.append(_value_element(slave.port(var).type, value, f"{name}.{var}"))
    if functions:
        group = sub(root, "Functions")
        # the schema's order: every LinearTransformation before every Sum
        for kind in (LinearTransformation, Sum):
            for name, slave in functions.items():
                if isinstance(slave, kind) and kind is LinearTransformation:
                    sub(group, "LinearTransformation", name=name, factor=repr(slave.factor),
                        offset=repr(slave.offset))
                elif isinstance(slave, kind):
                    sub(group, "Sum", name=name, inputCount=str(slave.input_count))
    connections = sub(root, "Connections") if system.connections else None
    driven: set[tuple[str, str]] = set()
    for c in system.connections:
        if c.source in functions and c.target in functions:
            raise OspError(f"{c}: OSP joins functions to simulators only, not to each other")
        if c.source in functions:
            if (c.source, c.source_var) in driven:
                raise OspError(f"{c}: a function's output drives one variable in OSP (libcosim "
                               "uses only the first connection)")
            driven.add((c.source, c.source_var))
            conn = sub(connections, "SignalConnection")
            sub(conn, "Signal", function=c.source, name=c.source_var)
            sub(conn, "Variable", simulator=c.target, name=c.target_var)
        elif c.target in functions:
            conn = sub(connections, "SignalConnection")
            sub(conn, "Variable", simulator=c.source, name=c.source_var)
            sub(conn, "Signal", function=c.target, name=c.target_var)
            driven.add((c.target, c.target_var))
        else:
            conn = sub(connections, "VariableConnection")
            sub(conn, "Variable", simulator=c.source, name=c.source_var)
            sub(conn, "Variable", simulator=c.target, name=c.target_var)
    for name, slave in functions.items():
        loose = [s for s in slave.ports if (name, s) not in driven]
        if loose:
            raise OspError(f"function {name!r}: signal(s) {', '.join(loose)} not connected "
                           "(libcosim needs every input and the output connected)")
    path.parent.mkdir(parents=True, exist_ok=True)
    etree.ElementTree(root).write(str(path), xml_declaration=True, encoding="utf-8",
                                  pretty_print=True)
    return path
