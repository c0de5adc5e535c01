"""Writing a System (or a read :class:`OspSystemStructure`) as an ``OspSystemStructure.xml``
that libcosim runs: FMU slaves as simulators, LinearTransformation and Sum slaves as functions
with signal connections."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path
from urllib.parse import quote

from lxml import etree

from cosim.engine.functions import FunctionSlave, LinearTransformation, Sum
from cosim.engine.osp.structure import NAMESPACE, OspError, OspSystemStructure, ns
from cosim.engine.system import System

__all__ = ["write_osp_system_structure"]


def _seconds_text(nanos: int) -> str:
    """The shortest decimal whose libcosim truncation to nanoseconds is ``nanos``."""
    value = nanos / 1e9
    while ns(value) < nanos:  # 0.3 s would truncate to 299999999 ns: nudge up an ulp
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
    base_ns = ns(step)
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
    sub(root, "StartTime", _seconds_text(ns(start or 0.0)))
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
