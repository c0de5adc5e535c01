"""Export any Python slave as an FMI 2.0 Co-Simulation FMU with pythonfmu, cached.

``export_slave_fmu(identifier, factory, argument, out_dir)`` builds ``out_dir/<identifier>.fmu``
(when missing or stale) whose slave is made, in whatever Python runs the FMU, by
``factory(argument)``: a :class:`SlaveFactory` with the FMU's parameters, a description, and
``make(values)`` returning the :class:`~cosim.engine.slave.PySlave` for the parameter values.
The FMU's inputs and outputs are that slave's ports (same names, units in the descriptions) and
``fmi2DoStep`` is the slave's ``do_step``; nothing of its logic is copied into the FMU, which
therefore runs in a Python that can import the factory (our master, and libcosim or Ecos driven
in-process through libcosimpy and ecospy).

Each FMU's slave module is a short generated subclass of :class:`WrappedSlaveFmu` under the
unique name ``identifier``: pythonfmu imports the slave by module name and every Python FMU in
one process shares ``sys.modules``, so two different FMUs must never share one. An FMU is stale
when the exporter's version, the generated module, this package's sources or the ``sources``
the caller names (the factory's own modules) changed: a content hash is stored next to it.

FMI details that matter to masters:

* parameters are ``fixed`` (set before or in initialization mode; SSP engines differ: Ecos
  applies its parameter set after ``fmi2EnterInitializationMode``), so the wrapped slave is
  (re)built lazily from the current parameter values whenever an output is read in
  initialization mode, and once more, for good, in ``exit_initialization_mode``;
* outputs are ``initial="exact"`` with the slave's start values; during initialization they
  already show the values at the start time;
* ModelStructure lists every output with the ``dependencies`` the Python slave declares as
  feed-through (pythonfmu writes none, which FMI reads as "depends on every input"); Gauss-Seidel
  masters order the slaves by it;
* invalid parameters are logged as an fmi2Error message naming the FMU and instance, and the
  first ``fmi2DoStep`` is refused (fmi2Discard): pythonfmu 0.7 mishandles Python exceptions (see
  ``_fail``), so none leaves. A slave that cannot be made at all (its factory's module does not
  import, the factory raises) is the same: ``fmi2Instantiate`` succeeds, every variable reads
  0 and takes any value, the traceback is logged with fmi2Error (then, and by the first step,
  which is refused). pythonfmu forwards messages
  only with logging on: :class:`~cosim.engine.fmu_slave.FmuSlave` turns it on for its FMUs.

pythonfmu's binary is patched in every FMU built here: it resets its Python state a second time
at process exit, in freed memory (``cosim/engine/pythonfmu_binary.py``).

``modules`` (module name -> file) puts Python files into the FMU's resources, which pythonfmu
puts on ``sys.path``: a plug-in loaded from a file path (a module name only the exporting
process knows) travels with the FMU so.
"""

from __future__ import annotations

import fcntl
import hashlib
import importlib
import importlib.metadata
import importlib.util
import shutil
import sys
import tempfile
import traceback
import zipfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar, Protocol
from xml.etree.ElementTree import Element

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from cosim.engine.pythonfmu_binary import patch_fmu
from cosim.engine.slave import PySlave

__all__ = [
    "FmuParameter",
    "SlaveFactory",
    "WrappedSlaveFmu",
    "export_slave_fmu",
    "hold_namespace",
    "resolve_factory",
]

_EXPORTER = "pythonfmu"
_ENGINE = Path(__file__).resolve().parent


@dataclass(frozen=True)
class FmuParameter:
    """One FMU parameter: name, FMI type (``Real``, ``Integer``, ``Boolean``, ``String``),
    default, one-line description and unit."""

    name: str
    type: str
    default: object
    description: str
    unit: str = ""


class SlaveFactory(Protocol):
    """What an exported FMU needs to know to make its slave."""

    description: str
    parameters: Sequence[FmuParameter]

    def make(self, values: dict[str, object]) -> PySlave:
        """The Python slave for these parameter values (ValueError when they are bad)."""


def resolve_factory(factory: str, argument: str) -> SlaveFactory:
    """``module:callable`` called with ``argument``."""
    module, _, name = factory.partition(":")
    return getattr(importlib.import_module(module), name)(argument)


_HELD: list[dict] = []


def hold_namespace(namespace: dict) -> None:
    """Keep one more reference to an FMU slave module's namespace.

    pythonfmu 0.7's binary, at every ``fmi2Instantiate``, re-executes the slave module's code
    in the module's namespace to find the class and then releases a reference to that namespace
    it never owned (``Py_DECREF`` of ``PyModule_GetDict``'s borrowed result). A module whose
    dict has few other owners (a short module without functions, like ours) has it freed after
    a few instantiations: the next one fails with "module has no attribute ..." and the process
    crashes in the garbage collector. The slave module calls this on every execution, which
    balances the stray release exactly.
    """
    _HELD.append(namespace)


_VARIABLE = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}
_CAST: dict[str, Callable[[object], object]] = {"Real": float, "Integer": int, "Boolean": bool,
                                                "String": str}


class WrappedSlaveFmu(Fmi2Slave):
    """An FMI 2.0 Co-Simulation slave around a :class:`~cosim.engine.slave.PySlave`.

    The generated subclass names a factory (``FACTORY``, ``"module:callable"``) and its
    ``ARGUMENT``; ``factory(argument)`` gives the :class:`SlaveFactory` (parameters, description,
    and how to build the Python slave from parameter values).
    """

    FACTORY: ClassVar[str] = ""
    ARGUMENT: ClassVar[str] = ""

    def __init__(self, **kwargs: object) -> None:
        super().__init__(**kwargs)
        self.author = "cablecam"
        self._error: str | None = None
        try:
            self._make()
        except Exception as exc:  # never into pythonfmu (see _fail): an instance that refuses
            self._broken(exc)

    def _make(self) -> None:
        """The factory, the slave for the default parameters and the FMU's variables."""
        self._factory = resolve_factory(self.FACTORY, self.ARGUMENT)
        self.description = self._factory.description
        self.PARAMETERS = tuple(self._factory.parameters)
        self._params = {p.name: p.default for p in self.PARAMETERS}
        self._start_time = 0.0
        self._dirty = True
        # in initialization mode (setup_experiment to its exit), new inputs recompute the
        # outputs at the start (PySlave.update_initial_outputs), as our master's exchange does
        self._initializing, self._inputs_changed = False, False
        self._slave = self._build()  # defaults: gives the ports and the start values
        for p in self.PARAMETERS:
            self.register_variable(_VARIABLE[p.type](
                p.name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                description=f"{p.description} [{p.unit}]" if p.unit else p.description,
                start=p.default, getter=self._param_getter(p.name),
                setter=self._param_setter(p.name, _CAST[p.type])))
        self._inputs = [n for n, port in self._slave.ports.items() if port.causality == "input"]
        self._outputs = [n for n, port in self._slave.ports.items()
                         if port.causality == "output"]
        for name in self._inputs:
            port = self._slave.ports[name]
            self.register_variable(Real(
                name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                description=f"[{port.unit}]" if port.unit else None, start=float(port.start),
                getter=self._value_getter(name), setter=self._input_setter(name)))
        for name in self._outputs:
            port = self._slave.ports[name]
            self.register_variable(Real(
                name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                initial=Fmi2Initial.exact, description=f"[{port.unit}]" if port.unit else None,
                getter=self._output_getter(name)))

    # ------------------------------------------------------------------ accessors
    def _param_getter(self, name: str) -> Callable[[], object]:
        return lambda: self._params[name]

    def _param_setter(self, name: str, cast: Callable[[object], object]) -> Callable:
        def setter(value: object) -> None:
            self._params[name] = cast(value)
            self._dirty = True
        return setter

    def _value_getter(self, name: str) -> Callable[[], object]:
        return lambda: self._slave.values[name]

    def _input_setter(self, name: str) -> Callable[[float], None]:
        def setter(value: float) -> None:
            self._slave.values[name] = float(value)
            self._inputs_changed = True
        return setter

    def _output_getter(self, name: str) -> Callable[[], float]:
        def getter() -> float:
            if self._dirty:  # a parameter changed in initialization mode: show its effect
                try:
                    self._slave = self._build()
                except Exception as exc:  # keep the last good outputs; reported at the step
                    self._dirty = False
                    self._fail("invalid parameters", exc)
            if self._initializing and self._inputs_changed:  # outputs at the start from them
                self._inputs_changed = False
                try:
                    self._slave.update_initial_outputs()
                except Exception as exc:  # reported at the step
                    self._fail("initial outputs failed", exc)
            return self._slave.values[name]
        return getter

    def _build(self) -> PySlave:
        """The Python slave for the current parameters, initialized at the start time, with
        the inputs carried over from the previous one."""
        slave = self._factory.make(dict(self._params))
        previous = getattr(self, "_slave", None)
        if previous is not None:
            for name in self._inputs:
                slave.values[name] = previous.values[name]
        slave.name = self.instance_name
        slave.initialize(self._start_time)
        self._dirty = False
        return slave

    # ------------------------------------------------------------------ FMI
    # No Python exception may leave these methods. pythonfmu 0.7 turns one into fmi2Fatal with
    # its text, but on that path it releases its references to the class, the instance and the
    # log queue, and again when the instance is freed: the process later crashes in the garbage
    # collector. So a failure is logged as an fmi2Error message, and the next fmi2DoStep
    # returns false (fmi2Discard), which masters report as a failed step.
    def _fail(self, what: str, exc: Exception) -> None:
        self._error = f"{self.modelName} instance {self.instance_name!r}: {what}: {exc}"
        self.log(self._error, Fmi2Status.error)

    def _broken(self, exc: Exception) -> None:
        """No slave: the variables of the model description read 0 and take any value (an
        error here would reach pythonfmu), the traceback is logged with fmi2Error now (passed
        on at the next call into the FMU) and again by the first step, which is refused."""
        self.vars.clear()  # what was registered before the failure means nothing now
        self._error = (f"{self.modelName} instance {self.instance_name!r}: cannot make its "
                       f"slave {self.FACTORY}({self.ARGUMENT!r}): {type(exc).__name__}: "
                       f"{exc}\n{traceback.format_exc().rstrip()}")
        self.log(self._error, Fmi2Status.error)
        # instance attributes: pythonfmu looks the methods up on the instance, so a working
        # slave keeps the class's and pays nothing for this
        self.get_real = lambda vrs: [0.0] * len(vrs)
        self.get_integer = lambda vrs: [0] * len(vrs)
        self.get_boolean = lambda vrs: [False] * len(vrs)
        self.get_string = lambda vrs: [""] * len(vrs)
        for kind in ("real", "integer", "boolean", "string"):
            setattr(self, f"set_{kind}", lambda vrs, values: None)
        self.setup_experiment = lambda *args, **kwargs: None
        self.exit_initialization_mode = lambda: None  # nothing to build; do_step refuses

    def setup_experiment(self, start_time: float, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        """fmi2SetupExperiment: the start time; the slave is built when initialization ends."""
        self._start_time = float(start_time)
        self._dirty = True
        self._initializing, self._inputs_changed = True, True

    def exit_initialization_mode(self) -> None:
        """fmi2ExitInitializationMode: build the slave from the final parameters and set its
        outputs at the start; a failure is logged and refuses every step after it."""
        try:
            self._slave = self._build()  # the final parameters, at the start time
            # the outputs at the start from the inputs set in initialization (as our master's
            # exchange: a controller starts from what it measures at rest)
            self._slave.update_initial_outputs()
            self._initializing = False
            self._error = None
        except Exception as exc:
            self._fail("initialization failed", exc)

    def do_step(self, current_time: float, step_size: float) -> bool:
        """fmi2DoStep: the Python slave's step; False (fmi2Error) after a failure, with the
        Python traceback in the log."""
        if self._error is not None:
            self.log(f"no step taken: {self._error}", Fmi2Status.error)
            return False
        try:
            self._slave.do_step(current_time, step_size)
        except Exception as exc:
            self._fail(f"step at t = {current_time:.6g} s failed", exc)
            return False
        return True
    def to_xml(self, model_options: dict[str, str] | None = None) -> Element:
        """pythonfmu's description plus each output's ``dependencies`` (1-based indices of
        the inputs it feeds through, as the Python slave declares)."""
        if self._error is not None and not self.vars:  # at export: never an empty FMU
            raise RuntimeError(self._error)
        root = super().to_xml({} if model_options is None else model_options)
        index = {v.name: i + 1 for i, v in enumerate(self.vars.values())}
        feed = self._slave.feedthrough()
        outputs = root.find("ModelStructure/Outputs")
        for unknown in [] if outputs is None else list(outputs):
            name = next(v.name for v in self.vars.values()
                        if index[v.name] == int(unknown.get("index")))
            unknown.set("dependencies", " ".join(str(index[i]) for i in self._inputs
                                                 if i in feed[name]))
        return root


def _slave_module(identifier: str, factory: str, argument: str) -> str:
    return (f'"""{identifier}: generated by cosim.engine.fmu_export; the slave is made by\n'
            f'{factory}({argument!r}), so the FMU needs the cablecam package (and that) in the '
            'Python that runs it."""\n\nfrom cosim.engine.fmu_export import WrappedSlaveFmu, '
            "hold_namespace\n\n# pythonfmu's binary drops a reference to this namespace at "
            "every instantiation\nhold_namespace(globals())\n\n\n"
            f"class {identifier}(WrappedSlaveFmu):\n    FACTORY = {factory!r}\n"
            f"    ARGUMENT = {argument!r}\n")


def _digest(source: str, sources: Sequence[Path], modules: Mapping[str, Path] = {}) -> str:
    h = hashlib.sha256()
    h.update(f"{_EXPORTER} {importlib.metadata.version(_EXPORTER)}\n{source}".encode())
    for path in [*sorted(_ENGINE.rglob("*.py")), *sorted(map(Path, sources))]:
        h.update(str(path.name).encode())
        h.update(path.read_bytes())
    for name in sorted(modules):  # a carried module by the name it is imported under
        h.update(f"module {name}\n".encode())
        h.update(Path(modules[name]).read_bytes())
    return h.hexdigest()


def _installed_builder():
    """``FmuBuilder`` of the installed pythonfmu.

    Every pythonfmu FMU carries a copy of the exporter's Python files in its resources and puts
    that folder on ``sys.path`` when loaded; if an FMU was loaded before pythonfmu was imported,
    ``sys.modules["pythonfmu"]`` is that copy (in a temporary folder that may be gone) and
    building with it yields an FMU without binaries. Then the installed package is imported
    afresh, and this module with it (its base class must be the builder's).
    """
    home = Path(importlib.metadata.distribution(_EXPORTER).locate_file(_EXPORTER)).resolve()
    loaded = sys.modules.get(_EXPORTER)
    if loaded is not None and Path(loaded.__file__).resolve().parent != home:
        stale = [k for k in sys.modules if k == _EXPORTER or k.startswith(f"{_EXPORTER}.")
                 or k == __name__]
        for key in stale:
            del sys.modules[key]
        spec = importlib.util.spec_from_file_location(
            _EXPORTER, home / "__init__.py", submodule_search_locations=[str(home)])
        package = importlib.util.module_from_spec(spec)
        sys.modules[_EXPORTER] = package
        spec.loader.exec_module(package)
    return importlib.import_module(f"{_EXPORTER}.builder").FmuBuilder


def _check_archive(fmu: Path, name: str, modules: Sequence[str] = ()) -> None:
    with zipfile.ZipFile(fmu) as archive:
        members = set(archive.namelist())
    wanted = [f"resources/{name}.py", "resources/slavemodule.txt", "modelDescription.xml",
              f"resources/{_EXPORTER}/__init__.py", *(f"resources/{m}.py" for m in modules)]
    missing = [m for m in wanted if m not in members]
    if not any(m.startswith("binaries/") and m.endswith(f"/{name}.so") for m in members):
        missing.append(f"binaries/<platform>/{name}.so")
    if missing:
        raise RuntimeError(f"pythonfmu built an incomplete FMU {fmu.name}: missing {missing}")


def _build(out_dir: Path, name: str, source: str, modules: Mapping[str, Path] = {}) -> Path:
    builder = _installed_builder()
    with tempfile.TemporaryDirectory(prefix=f".{name}-", dir=out_dir) as tmp:
        work = Path(tmp)
        script = work / f"{name}.py"
        script.write_text(source)
        carried = work / "carried"  # the builder copies each file under its own name
        carried.mkdir()
        files = [Path(shutil.copyfile(path, carried / f"{module}.py"))
                 for module, path in modules.items()]
        path_before = list(sys.path)
        sys.modules.pop(name, None)
        importlib.invalidate_caches()
        try:
            built = Path(builder.build_FMU(script, dest=work, project_files=files))
        finally:
            # the builder imports the script from its folder: forget both, so that a loaded
            # FMU imports its own copy from its resources
            sys.path[:] = path_before
            sys.modules.pop(name, None)
        patch_fmu(built)  # pythonfmu's binary touches freed memory at process exit
        _check_archive(built, name, list(modules))
        fmu = out_dir / f"{name}.fmu"
        built.replace(fmu)  # atomic: a concurrent reader never sees half an FMU
    return fmu


def export_slave_fmu(identifier: str, factory: str, argument: str, out_dir: str | Path,
                     sources: Sequence[Path] = (), rebuild: bool = False,
                     modules: Mapping[str, Path] | None = None) -> Path:
    """The FMU ``out_dir/<identifier>.fmu`` of the slave ``factory(argument)`` makes, built when
    missing or stale.

    Parameters
    ----------
    identifier : str
        Model identifier, module and class name of the FMU's slave: unique per kind of slave.
    factory : str
        ``"module:callable"`` returning a :class:`SlaveFactory` for ``argument``.
    argument : str
        What the factory is called with (e.g. the ``module:Class`` of a loop element).
    out_dir : path
        Where the FMUs are cached.
    sources : sequence of Path
        Files whose change makes the FMU stale (the factory's modules, data it reads).
    rebuild : bool
        Build even when the cached FMU is up to date.
    modules : dict, optional
        Python modules the FMU carries in its resources (importable there under these names,
        pythonfmu puts the folder on ``sys.path``): module name -> source file.
    """
    if sys.platform != "linux":
        raise RuntimeError("the exported FMUs are checked on Linux only (binaries/linux64)")
    if not identifier.isidentifier():
        raise ValueError(f"FMU identifier {identifier!r} must be a Python identifier")
    modules = dict(modules or {})
    bad = [m for m in modules if not m.isidentifier()]
    if bad:
        raise ValueError(f"carried module names {bad} must be Python identifiers")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / ".lock", "w") as lock:  # one builder at a time (parallel tests, workers)
        fcntl.flock(lock, fcntl.LOCK_EX)
        source = _slave_module(identifier, factory, argument)
        digest = _digest(source, sources, modules)
        fmu, stamp = out / f"{identifier}.fmu", out / f"{identifier}.fmu.sha256"
        if rebuild or not (fmu.is_file() and stamp.is_file()
                           and stamp.read_text().strip() == digest):
            _build(out, identifier, source, modules)
            stamp.write_text(digest + "\n")
    return fmu
