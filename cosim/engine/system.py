"""A co-simulation system: named slaves, checked connections by variable name, parameter values,
and SSP import/export."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from cosim.engine.slave import Port, Slave
from cosim.engine.suggest import did_you_mean
from cosim.errors import EngineError

__all__ = ["Connection", "ConnectionSpecError", "System"]


def _an(word: str) -> str:
    return f"{'an' if word[:1] in 'aeiou' else 'a'} {word}"


class ConnectionSpecError(EngineError, ValueError):
    """A connection or parameter refers to a wrong variable (name, causality, type, unit)."""


@dataclass(frozen=True)
class Connection:
    """``source_slave.source_var -> target_slave.target_var``."""

    source: str
    source_var: str
    target: str
    target_var: str

    def __str__(self) -> str:
        return f"{self.source}.{self.source_var} -> {self.target}.{self.target_var}"


class System:
    """Slaves, connections and parameter values.

    Variables are addressed as ``"slave.variable"`` (slave names contain no dot).
    """

    def __init__(self) -> None:
        self.slaves: dict[str, Slave] = {}
        self.connections: list[Connection] = []
        self.values: dict[str, dict[str, object]] = {}

    # -------------------------------------------------------------- building
    def add(self, name: str, slave: Slave) -> Slave:
        """Add ``slave`` under ``name`` and return it."""
        if not name or "." in name or not name.isprintable():
            raise ValueError(f"slave name {name!r} must be non-empty and contain no '.'")
        if name in self.slaves:
            raise ValueError(f"a slave named {name!r} is already in the system")
        slave.name = name
        self.slaves[name] = slave
        self.values[name] = {}
        return slave

    def resolve(self, full_name: str) -> tuple[str, Port]:
        """``"slave.variable"`` -> (slave name, port); KeyError naming close matches."""
        slave_name, dot, var = full_name.partition(".")
        if not dot or not var:
            raise KeyError(f"{full_name!r} is not of the form 'slave.variable'")
        if slave_name not in self.slaves:
            raise KeyError(f"no slave {slave_name!r} in the system (have "
                           f"{', '.join(self.slaves) or 'none'})"
                           f"{did_you_mean(slave_name, self.slaves)}")
        return slave_name, self.slaves[slave_name].port(var)

    def connect(self, source: str, target: str) -> Connection:
        """Connect an output to an input, checking existence, causality, type and unit."""
        src_slave, src = self.resolve(source)
        dst_slave, dst = self.resolve(target)
        if src.causality != "output":
            raise ConnectionSpecError(f"{source} is {_an(src.causality)}, not an output: only "
                                      "outputs can drive a connection")
        if dst.causality != "input":
            raise ConnectionSpecError(f"{target} is {_an(dst.causality)}, not an input: only "
                                      "inputs can be driven by a connection")
        if src.type != dst.type:
            raise ConnectionSpecError(f"{source} is {src.type} but {target} is {dst.type}")
        if src.unit and dst.unit and src.unit != dst.unit:
            raise ConnectionSpecError(f"unit clash: {source} is in {src.unit}, {target} in "
                                      f"{dst.unit}")
        for c in self.connections:
            if (c.target, c.target_var) == (dst_slave, dst.name):
                raise ConnectionSpecError(f"{target} is already driven by "
                                          f"{c.source}.{c.source_var}")
        conn = Connection(src_slave, src.name, dst_slave, dst.name)
        self.connections.append(conn)
        return conn

    def set(self, full_name: str, value: object) -> None:
        """Give a parameter or input its value (applied at initialization). After a run it is
        the value of the next run: the slave returns to its start state first (as the next
        run would make it anyway), so that a parameter can be set again."""
        slave_name, port = self.resolve(full_name)
        if port.causality not in ("parameter", "input"):
            raise ConnectionSpecError(f"{full_name} is {_an(port.causality)}; only parameters "
                                      "and inputs can be set")
        slave = self.slaves[slave_name]
        if slave.started:
            slave.restart()
        self.values[slave_name][port.name] = value
        slave.set({port.name: value})

    def connections_into(self, slave: str) -> list[Connection]:
        """The connections that drive inputs of ``slave``."""
        return [c for c in self.connections if c.target == slave]

    def close(self) -> None:
        """Terminate every slave."""
        for slave in self.slaves.values():
            slave.terminate()

    # -------------------------------------------------------------- SSP
    @classmethod
    def from_ssp(cls, path: str | Path, **fmu_options: object) -> System:
        """Load a system from an ``.ssp`` archive or ``.ssd`` file (FMU components only)."""
        from cosim.engine.fmu_slave import FmuSlave
        from cosim.engine.ssp import read_ssp

        description = read_ssp(path)
        system = cls()
        system.ssp_description = description
        for comp in description.components:
            system.add(comp.name, FmuSlave(comp.source, name=comp.name, **fmu_options))
        for comp in description.components:
            for var, value in comp.parameters.items():
                system.set(f"{comp.name}.{var}", value)
        for c in description.connections:
            system.connect(f"{c.start_element}.{c.start_connector}",
                           f"{c.end_element}.{c.end_connector}")
        return system

    def to_ssp(self, path: str | Path, name: str = "cablecam",
               stop_time: float | None = None, step: float | None = None) -> Path:
        """Write the system (FMU slaves only) as an SSP 1.0 archive."""
        from cosim.engine.fmu_slave import FmuSlave
        from cosim.engine.ssp import SspComponent, SspConnection, SspSystemDescription, write_ssp

        files: dict[str, Path] = {}  # archive source -> FMU file; one copy per distinct FMU
        comps = []
        for slave_name, slave in self.slaves.items():
            if not isinstance(slave, FmuSlave):
                raise ValueError(f"slave {slave_name!r} is not an FMU and cannot go into an SSP "
                                 "(export Python slaves as FMUs first)")
            fmu_path = slave.path.resolve()
            source = next((s for s, p in files.items() if p == fmu_path), None)
            if source is None:
                source = f"resources/{fmu_path.name}"
                if source in files:
                    source = f"resources/{slave_name}_{fmu_path.name}"
                files[source] = fmu_path
            comps.append(SspComponent(slave_name, source, dict(self.values[slave_name])))
        conns = tuple(SspConnection(c.source, c.source_var, c.target, c.target_var)
                      for c in self.connections)
        description = SspSystemDescription(name, tuple(comps), conns,
                                           None if stop_time is None else (0.0, stop_time),
                                           step)
        return write_ssp(path, description, files)
