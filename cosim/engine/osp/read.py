"""Reading an ``OspSystemStructure.xml`` into an :class:`OspSystemStructure`: simulators,
initial values, functions and connections checked as libcosim's parser checks them, errors
naming the line; the functions' rates as libcosim derives them."""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from pathlib import Path
from urllib.parse import unquote, urlsplit

from lxml import etree

from cosim.engine.functions import FunctionSlave, LinearTransformation, Sum
from cosim.engine.osp.structure import (
    NAMESPACE,
    OspError,
    OspSourceNotFound,
    OspSystemStructure,
    OspWarning,
    ns,
)
from cosim.engine.slave import SlaveError
from cosim.engine.suggest import did_you_mean
from cosim.engine.system import System

__all__ = ["DEFAULT_BASE_STEP", "function_rates", "read_osp_system_structure"]

_TOP = ("StartTime", "EndTime", "BaseStepSize", "Algorithm", "Simulators", "Functions",
        "Connections", "EccoConfiguration")
_TYPES = ("Real", "Integer", "Boolean", "String")
#: libcosim's base step when the file gives none (its parser's default)
DEFAULT_BASE_STEP = 0.1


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
    own_ns = ns(step_size)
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
    base_ns = ns(base)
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
    return OspSystemStructure(system, base_ns / 1e9, ns(start) / 1e9, stop, rates, algorithm,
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
