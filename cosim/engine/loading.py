"""A system of FMUs from a path: an SSP archive, a bare SSD, an OSP system structure, or FMU files.

:func:`load_system` decides by the file name (``.ssp``, ``.ssd``, ``OspSystemStructure.xml`` /
any ``.xml``, ``.fmu``), builds the :class:`~cosim.engine.system.System` (connections checked as
they are made) and returns it with the system's own default experiment, so a command line or a
study can run it without knowing where it came from.

Default experiment:

- SSP/SSD: ``DefaultExperiment`` (start, stop) and the step from the cablecam annotation;
- OSP (:mod:`cosim.engine.osp`): ``StartTime``, ``EndTime``, ``BaseStepSize``, the
  simulators' ``stepSize`` as rates (the functions' derived from them), Jacobi as libcosim's
  ``fixedStep``;
- FMUs: each model description's ``DefaultExperiment``; the step is its ``stepSize`` (the
  output interval the model's author chose), else the FMI 3.0 ``fixedInternalStepSize``, else
  none (then :func:`default_step` gives fmpy's automatic output interval). Several FMUs: the
  earliest start, the latest stop, the smallest step.
"""

from __future__ import annotations

import math
import tempfile
import warnings
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from cosim.engine.connection_file import read_connection_file
from cosim.engine.fmu_slave import FmuError, FmuSlave
from cosim.engine.osp import OspWarning, read_osp_system_structure
from cosim.engine.slave import Port
from cosim.engine.ssp import SSD_NAME, SspWarning
from cosim.engine.ssp.read import extract_archive
from cosim.engine.system import System
from cosim.errors import EngineError

__all__ = ["LoadedSystem", "SystemFileError", "coerce_value", "connect_all", "default_step",
           "load_system", "set_values", "system_kind"]

KINDS = {".ssp": "ssp", ".ssd": "ssd", ".xml": "osp", ".fmu": "fmu"}
_TRUE, _FALSE = ("true", "1", "yes", "on"), ("false", "0", "no", "off")


class SystemFileError(EngineError, ValueError):
    """A system file that cannot be loaded: missing, of an unknown kind, unreadable, or
    naming a wrong variable; the message names the file and what is wrong."""


@dataclass
class LoadedSystem:
    """A system and what its file says about running it.

    Attributes
    ----------
    system : System
    kind : str
        ``ssp``, ``ssd``, ``osp`` or ``fmu``.
    sources : list of Path
        The files it was loaded from.
    start : float
        Start time (s).
    stop, step : float or None
        Stop time and base communication step (s), when the file gives them.
    rates : dict
        Slave -> multiple of the base step (OSP ``stepSize``).
    algorithm : str or None
        The master algorithm the file asks for (OSP: ``jacobi``, libcosim's ``fixedStep``),
        else None.
    notes : list of str
        What was left out while loading (SSP warnings), for ``info``.
    warnings : list of str
        What the file's own tool warns about and runs anyway (OSP: a ``stepSize`` that is no
        whole multiple of ``BaseStepSize``, rounded down as libcosim does).
    stop_time_defined : bool
        Whether the FMUs are told the stop time (False for OSP: libcosim tells them none).
    """

    system: System
    kind: str
    sources: list[Path]
    start: float = 0.0
    stop: float | None = None
    step: float | None = None
    rates: dict[str, int] = field(default_factory=dict)
    algorithm: str | None = None
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    stop_time_defined: bool = True
    _folder: tempfile.TemporaryDirectory | None = field(default=None, repr=False)

    def close(self) -> None:
        """Terminate every slave and remove the extracted archive (if any)."""
        try:
            self.system.close()
        finally:
            if self._folder is not None:
                self._folder.cleanup()
                self._folder = None


def system_kind(paths: Sequence[str | Path]) -> str:
    """The kind of system ``paths`` name (see :data:`KINDS`); SystemFileError otherwise."""
    if not paths:
        raise SystemFileError("no system given: name an .ssp, an .ssd, an "
                              "OspSystemStructure.xml or one or more .fmu files")
    kinds = [KINDS.get(Path(p).suffix.lower()) for p in paths]
    for p, k in zip(paths, kinds, strict=True):
        if k is None:
            raise SystemFileError(f"{p}: not a system file (give an .ssp, an .ssd, an "
                                  "OspSystemStructure.xml or .fmu files)")
    if len(paths) > 1 and set(kinds) != {"fmu"}:
        raise SystemFileError(f"{', '.join(map(str, paths))}: several files must all be FMUs "
                              "(an SSP or OSP file is one whole system)")
    return kinds[0]


def load_system(paths: Sequence[str | Path], *, connections: Iterable[tuple[str, str]] = (),
                connection_file: str | Path | None = None,
                parameters: Mapping[str, object] | None = None,
                interface: str = "auto") -> LoadedSystem:
    """Load the system that ``paths`` name and add the given connections and values.

    Parameters
    ----------
    paths : list of path
        One ``.ssp``, ``.ssd`` or OSP ``.xml`` file, or one or more ``.fmu`` files (each
        becomes a slave named after its file, ``BouncingBall.fmu`` -> ``BouncingBall``).
    connections : iterable of (str, str)
        More ``("slave.output", "slave.input")`` connections.
    connection_file : path, optional
        A TOML/JSON connection file (:mod:`cosim.engine.connection_file`).
    parameters : mapping, optional
        Start values by ``"slave.variable"`` (text is converted to the variable's type).
    interface : {"auto", "cs", "me"}
        FMU interface for FMUs and SSP components (auto: Co-Simulation when there is one).

    Raises
    ------
    SystemFileError
        Naming the file or the variable that is wrong.
    """
    kind = system_kind(paths)
    files = [Path(p) for p in paths]
    for f in files:
        if not f.is_file():
            raise SystemFileError(f"{f}: no such file" + (" (a missing FMU)" if kind == "fmu"
                                                          else ""))
    try:
        if kind in ("ssp", "ssd"):
            loaded = _ssp(files[0], kind, interface)
        elif kind == "osp":
            loaded = _osp(files[0], interface)
        else:
            loaded = _fmus(files, interface)
    except SystemFileError:
        raise
    except (FmuError, ValueError, KeyError, TypeError, OSError) as exc:
        text, named = _text(exc), ", ".join(map(str, files))
        raise SystemFileError(text if str(files[0]) in text else f"{named}: {text}") from exc
    try:
        extra = list(connections)
        values = dict(parameters or {})
        if connection_file is not None:
            cf = read_connection_file(connection_file)
            extra = cf.connections + extra
            values = {**cf.parameters, **values}
        connect_all(loaded.system, extra)
        set_values(loaded.system, values)
    except BaseException:
        loaded.close()
        raise
    return loaded


def _text(exc: BaseException) -> str:
    """An exception's message (a KeyError's without the quotes str() adds)."""
    return str(exc.args[0]) if isinstance(exc, KeyError) and exc.args else str(exc)


def _ssp(path: Path, kind: str, interface: str) -> LoadedSystem:
    folder = None
    if zipfile.is_zipfile(path):  # extracted here, so that closing the system removes it
        folder = tempfile.TemporaryDirectory(prefix="cablecam-ssp-")
        extract_archive(path, Path(folder.name))
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", SspWarning)
            system = System.from_ssp(path if folder is None
                                     else Path(folder.name) / SSD_NAME, interface=interface)
    except BaseException:
        if folder is not None:
            folder.cleanup()
        raise
    d = system.ssp_description
    start, stop = d.default_experiment if d.default_experiment else (0.0, None)
    notes = [str(w.message) for w in caught if issubclass(w.category, SspWarning)]
    return LoadedSystem(system, kind, [path], start, stop, d.step_size, notes=notes,
                        _folder=folder)


def _osp(path: Path, interface: str) -> LoadedSystem:
    with warnings.catch_warnings():  # the same messages are in osp.notes
        warnings.simplefilter("ignore", OspWarning)
        osp = read_osp_system_structure(path, interface=interface)
    return LoadedSystem(osp.system, "osp", [osp.path], osp.start, osp.stop, osp.step,
                        dict(osp.rates), osp.master_algorithm, warnings=list(osp.notes),
                        stop_time_defined=False)


def _slave_name(path: Path, taken: Mapping[str, object]) -> str:
    stem = path.stem.replace(".", "_") or "fmu"
    name, n = stem, 2
    while name in taken:
        name, n = f"{stem}_{n}", n + 1
    return name


def _fmus(files: list[Path], interface: str) -> LoadedSystem:
    system = System()
    starts, stops, steps = [], [], []
    try:
        for f in files:
            slave = FmuSlave(f, name=_slave_name(f, system.slaves), interface=interface)
            system.add(slave.name, slave)
            start, stop, step = _fmu_experiment(slave)
            starts.append(start)
            stops += [] if stop is None else [stop]
            steps += [] if step is None else [step]
    except BaseException:
        system.close()
        raise
    return LoadedSystem(system, "fmu", files, min(starts), max(stops, default=None),
                        min(steps, default=None))


def _fmu_experiment(slave: FmuSlave) -> tuple[float, float | None, float | None]:
    md = slave.model_description
    de = md.defaultExperiment
    start = float(de.startTime) if de is not None and de.startTime is not None else 0.0
    stop = float(de.stopTime) if de is not None and de.stopTime is not None else None
    step = float(de.stepSize) if de is not None and de.stepSize is not None else None
    if step is None and slave.interface == "cs":
        fixed = getattr(md.coSimulation, "fixedInternalStepSize", None)
        step = float(fixed) if fixed is not None else None
    return start, stop, step


def default_step(start: float, stop: float) -> float:
    """fmpy's automatic output interval for a run from ``start`` to ``stop`` (500 to 1000
    intervals of a round size), for a system whose files give no step."""
    from fmpy.simulation import auto_interval

    return float(auto_interval(stop - start))


def coerce_value(port: Port, value: object, where: str) -> object:
    """``value`` (a number, a bool or the text of one) as the Python value ``port``'s type
    takes; SystemFileError naming ``where`` and the type otherwise."""
    kind = port.type
    text = value.strip() if isinstance(value, str) else None
    try:
        if kind == "Real":
            if isinstance(value, bool):
                raise ValueError
            number = float(text if text is not None else value)
            if not math.isfinite(number):
                raise ValueError
            return number
        if kind == "Integer":
            if isinstance(value, bool) or (isinstance(value, float) and not value.is_integer()):
                raise ValueError
            return int(text if text is not None else value)
        if kind == "Boolean":
            if isinstance(value, bool):
                return value
            if text is not None and text.lower() in _TRUE + _FALSE:
                return text.lower() in _TRUE
            if value in (0, 1):
                return bool(value)
            raise ValueError
        if kind == "String":
            return str(value)
    except (TypeError, ValueError):
        pass
    expected = {"Real": "a finite number", "Integer": "a whole number",
                "Boolean": "true or false"}.get(kind, f"no value (a {kind} cannot be set here)")
    raise SystemFileError(f"{where} = {value!r}: {port.name} is {kind}, give {expected}")


def set_values(system: System, values: Mapping[str, object], where: str = "--set") -> None:
    """Give parameters and inputs their values, each converted to its variable's type;
    SystemFileError naming ``where`` and the variable otherwise."""
    for name, value in values.items():
        try:
            _, port = system.resolve(name)
            system.set(name, coerce_value(port, value, f"{where} {name}"))
        except SystemFileError:
            raise
        except (KeyError, ValueError, TypeError, FmuError) as exc:
            raise SystemFileError(f"{where} {name}: {_text(exc)}") from None


def connect_all(system: System, pairs: Iterable[tuple[str, str]],
                where: str = "connection") -> None:
    """Make each ``(source, target)`` connection; SystemFileError naming it otherwise."""
    for source, target in pairs:
        try:
            system.connect(source, target)
        except (KeyError, ValueError) as exc:
            raise SystemFileError(f"{where} {source} -> {target}: {_text(exc)}") from None
