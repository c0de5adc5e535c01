"""A run's result: the master's structured array with what the run knew about its variables.

:class:`Result` IS the numpy structured array a run has always returned (``time`` first, one
field per recorded ``slave.variable``; ``result["time"]``, ``result.dtype.names``,
``len(result)``, slicing and numpy functions work as before), a subclass that also carries
:class:`RunInfo`: the slaves, the communication step, each variable's unit and how the run
ended. Slicing and boolean masks keep that information; a field (``result["slave.x"]``) is a
plain float, int or bool array, so that arithmetic and reductions give plain values.

For a notebook it adds :meth:`Result.to_pandas` (pandas is an optional extra:
``pip install "cablecam[pandas]"``), :meth:`Result.plot` (one axis per unit) and an HTML
summary (``_repr_html_``).
"""

from __future__ import annotations

import html
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from cosim.engine.suggest import did_you_mean

if TYPE_CHECKING:  # pandas and matplotlib load only when asked for
    import pandas as pd
    from matplotlib.figure import Figure

__all__ = ["PANDAS_HINT", "Result", "RunInfo", "as_result", "import_pandas", "match_names",
           "summary_html"]

PANDAS_HINT = 'pip install "cablecam[pandas]"'
"""How to get the optional pandas dependency (the error of :func:`import_pandas` says it)."""


@dataclass(frozen=True)
class RunInfo:
    """What a run knew about its result.

    Attributes
    ----------
    slaves : dict
        Slave name -> what it is (its class, and an FMU's file and FMI version), in the
        system's order; also the slaves nothing was recorded of.
    units : dict
        Recorded variable -> its unit symbol (``""`` when the slave declares none).
    step : float or None
        The base communication step (s).
    algorithm : str
        The coupling scheme (``gauss-seidel`` or ``jacobi``).
    failure : str or None
        Why the run stopped part-way (the :class:`~cosim.engine.master.SimulationError`'s
        text), or None.
    terminated : tuple or None
        ``(slave, time)`` when a slave ended the run itself, else None.
    """

    slaves: Mapping[str, str] = field(default_factory=dict)
    units: Mapping[str, str] = field(default_factory=dict)
    step: float | None = None
    algorithm: str = ""
    failure: str | None = None
    terminated: tuple[str, float] | None = None


_NO_INFO = RunInfo()


class Result(np.ndarray):
    """The structured array of a run (``time`` first), with its :class:`RunInfo`.

    Make one with :func:`as_result`; :meth:`cosim.engine.master.Master.run` returns one.
    """

    _info: RunInfo

    def __array_finalize__(self, obj: Any) -> None:
        # views, slices, masks and copies carry the run's information on
        self._info = getattr(obj, "_info", _NO_INFO)

    def __getitem__(self, key: Any) -> Any:
        out = super().__getitem__(key)
        if isinstance(out, Result) and (out.dtype.names or ("",))[0] != "time":
            # a field (plain numbers, plain reductions), or fields without time: no run's rows
            return out.view(np.ndarray)
        return out

    def __reduce__(self) -> tuple:
        # pickled (a sweep's workers, SimulationError across processes) with its information
        rebuild, args, state = super().__reduce__()
        return rebuild, args, (state, self._info)

    def __setstate__(self, state: tuple) -> None:
        array_state, self._info = state
        super().__setstate__(array_state)

    # -------------------------------------------------------------- information
    @property
    def info(self) -> RunInfo:
        """The slaves, step, units and outcome of the run."""
        return self._info

    @property
    def units(self) -> dict[str, str]:
        """Recorded variable -> unit symbol (``""``: none declared); ``time`` is in s."""
        return {"time": "s", **{n: self._info.units.get(n, "") for n in self.variables()}}

    def variables(self, *patterns: str) -> list[str]:
        """The recorded variables (all but ``time``) that ``patterns`` name, in record order.

        Parameters
        ----------
        *patterns : str
            Variable names or glob patterns (:func:`match_names`: ``*`` any text, ``?`` one
            character; brackets are literal, so ``"plant.cable[*].sag"`` takes every cable).
            None: every variable.

        Raises
        ------
        KeyError
            A pattern matches no recorded variable (with the closest names).
        """
        return match_names(tuple(n for n in self.dtype.names or () if n != "time"), patterns)

    def with_info(self, **changes: Any) -> Result:
        """A view of the same rows with the :class:`RunInfo` fields ``changes`` replaced."""
        out = self.view(Result)
        out._info = replace(self._info, **changes)
        return out

    # -------------------------------------------------------------- for a notebook
    def to_pandas(self, unit_level: bool = False) -> pd.DataFrame:
        """The result as a DataFrame: time (s) as the index, named ``time``, one column per
        recorded variable with its numpy type.

        Parameters
        ----------
        unit_level : bool
            Columns as a MultiIndex ``(variable, unit)`` (levels named ``variable`` and
            ``unit``) instead of the variable names.

        Returns
        -------
        pandas.DataFrame
            ``df.attrs["units"]`` maps ``time`` and every variable to its unit symbol
            (``""``: none declared) in either case.

        Raises
        ------
        ImportError
            pandas is not installed (``pip install "cablecam[pandas]"``).
        """
        pandas = import_pandas("Result.to_pandas()")
        names = self.variables()
        units = self.units
        df = pandas.DataFrame({n: self[n] for n in names},
                              index=pandas.Index(self["time"], name="time"))
        if unit_level:
            df.columns = pandas.MultiIndex.from_tuples([(n, units[n]) for n in names],
                                                       names=["variable", "unit"])
        df.attrs["units"] = units
        return df

    def plot(self, *names: str, series: Mapping[str, tuple[Any, str]] | None = None,
             title: str | None = None) -> Figure:
        """Plot variables against time: one axis per unit, one legend entry per variable.

        Parameters
        ----------
        *names : str
            Variables or glob patterns (as :meth:`variables`); none: every variable.
        series : dict, optional
            Curves computed from the result besides the recorded ones: label ->
            ``(values, unit)``, one value per row; drawn first.
        title : str, optional
            The figure's title.

        Returns
        -------
        matplotlib.figure.Figure
            Made with pyplot (in a notebook end the line with ``;`` or assign it, else it is
            shown twice).

        Raises
        ------
        KeyError
            A name matches no recorded variable.
        ValueError
            The result has no rows, or a series has not one value per row.
        """
        import matplotlib.pyplot as plt

        if len(self) == 0:
            raise ValueError("the result has no rows to plot (the run failed in "
                             "initialization)" if self._info.failure else
                             "the result has no rows to plot")
        curves: list[tuple[str, str, np.ndarray, bool]] = []  # label, unit, values, discrete
        for label, (values, unit) in (series or {}).items():
            values = np.asarray(values, dtype=float)
            if values.shape != (len(self),):
                raise ValueError(f"series {label!r} has shape {values.shape}; it needs one "
                                 f"value per row ({len(self)})")
            curves.append((label, unit or "", values, False))
        picked = self.variables(*names) if names or not curves else []
        if not picked and not curves:
            raise ValueError("the result records no variable to plot (only time): give the "
                             "run a record=[...] list")
        units = self.units
        for n in picked:
            column = self[n]
            curves.append((n, units[n], column.astype(float), column.dtype.kind in "biu"))
        groups: dict[str, list[tuple[str, np.ndarray, bool]]] = {}
        for label, unit, values, discrete in curves:
            groups.setdefault(unit, []).append((label, values, discrete))
        fig, axes = plt.subplots(len(groups), 1, sharex=True, squeeze=False,
                                 figsize=(8.0, 1.0 + 2.2 * len(groups)), layout="constrained")
        t = self["time"]
        for ax, (unit, members) in zip(axes[:, 0], groups.items(), strict=True):
            for label, values, discrete in members:
                # Integers and Booleans hold their value between communication points
                ax.plot(t, values, label=label, drawstyle="steps-post" if discrete else "default")
            ax.set_ylabel(unit or "(no unit)")
            ax.grid(True, alpha=0.3)
            ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small",
                      ncols=1 + (len(members) - 1) // 12)
        axes[-1, 0].set_xlabel("time (s)")
        if title:
            fig.suptitle(title)
        return fig

    def _repr_html_(self) -> str | None:
        if (self.dtype.names or ("",))[0] != "time" or self.ndim != 1:
            return None  # made by a numpy function, not rows of a run: the text repr
        return summary_html(self)


def as_result(array: np.ndarray, info: RunInfo | None = None) -> Result:
    """``array`` (a structured array, ``time`` first) as a :class:`Result`; a Result keeps
    its information unless ``info`` replaces it.

    Raises
    ------
    ValueError
        ``array`` is no structured array with ``time`` as its first field.
    """
    names = getattr(getattr(array, "dtype", None), "names", None)
    if not names or names[0] != "time":
        raise ValueError("a result is a structured array with 'time' as its first field; got "
                         + (f"fields {list(names)}" if names else f"{type(array).__name__} "
                            "without fields"))
    out = np.asarray(array).view(Result) if not isinstance(array, Result) else array.view(Result)
    if info is not None:
        out._info = info
    return out


def match_names(names: tuple[str, ...] | list[str], patterns: tuple[str, ...] | list[str]
                ) -> list[str]:
    """The ``names`` that ``patterns`` match, in the order of ``names`` (each once); no
    patterns: all.

    A pattern is a name, or a glob: ``*`` matches any text, ``?`` one character; everything
    else, brackets too, is literal (``cable[*].sag`` is every cable's sag, where
    :mod:`fnmatch` would read ``[*]`` as a character set).

    Raises
    ------
    KeyError
        A pattern matches nothing (with the closest names).
    """
    if not patterns:
        return list(names)
    chosen: set[str] = set()
    for pattern in patterns:
        if "*" in pattern or "?" in pattern:
            parts = (".*" if c == "*" else "." if c == "?" else re.escape(c) for c in pattern)
            rx = re.compile("".join(parts))
            found = {n for n in names if rx.fullmatch(n)}
        else:
            found = {pattern} & set(names)
        if not found:
            hint = (" (time is the x axis, not a variable)" if pattern == "time"
                    else did_you_mean(pattern, names))
            raise KeyError(f"no recorded variable matches {pattern!r}{hint}")
        chosen |= found
    return [n for n in names if n in chosen]


def import_pandas(what: str) -> Any:
    """The pandas module; ImportError saying how to install it when it is missing."""
    try:
        import pandas
    except ImportError as exc:
        raise ImportError(f"{what} needs pandas, an optional dependency: "
                          f"{PANDAS_HINT}") from exc
    return pandas


# ------------------------------------------------------------------ the HTML summary
_INDEX = re.compile(r"\[\d+\]")


def _grouped(names: list[str], units: Mapping[str, str]) -> list[str]:
    """``names`` with their units, the ones that differ only by an index folded into one
    pattern (``cable[*].sag (4) [m]``, the pattern :meth:`Result.plot` takes)."""
    groups: dict[tuple[str, str], int] = {}
    for n in names:
        key = (_INDEX.sub("[*]", n), units.get(n, ""))
        groups[key] = groups.get(key, 0) + 1
    out = []
    for (pattern, unit), count in groups.items():
        text = html.escape(pattern) + (f" ({count})" if count > 1 else "")
        out.append(text + (f" [{html.escape(unit)}]" if unit else ""))
    return out


def _number(x: float) -> str:
    return f"{x:.6g}"


def summary_html(result: Result, heading: str = "Co-simulation result",
                 failure: bool = True) -> str:
    """A compact HTML summary of ``result``: rows and steps, time span, how the run ended
    (the failure only with ``failure``: a caller may show it itself), and per slave what it
    is and its recorded variables with their units."""
    info = result.info
    rows = len(result)
    parts = [f"<div><strong>{html.escape(heading)}</strong>: {rows} rows"]
    if rows:
        t = result["time"]
        parts.append(f", t = {_number(float(t[0]))} to {_number(float(t[-1]))} s")
        if info.step:  # the steps the rows span (not rows - 1: a slice may skip rows)
            steps = round(float(t[-1] - t[0]) / info.step)
            parts.append(f": {steps} communication step{'s' * (steps != 1)} of "
                         f"{_number(info.step)} s")
    if info.algorithm:
        parts.append(f" ({html.escape(info.algorithm)})")
    parts.append("</div>")
    if info.failure and failure:
        parts.append(f"<div><strong>failed</strong>: {html.escape(info.failure)}</div>")
    elif info.terminated:
        slave, when = info.terminated
        parts.append(f"<div>ended by slave {html.escape(slave)} at t = {_number(when)} s"
                     "</div>")
    variables = result.variables()
    units = result.units
    by_slave: dict[str, list[str]] = {s: [] for s in info.slaves}
    for n in variables:
        by_slave.setdefault(n.partition(".")[0], []).append(n)
    parts.append("<table><thead><tr><th>slave</th><th>what</th><th>recorded (unit)</th></tr>"
                 "</thead><tbody>")
    for slave, names in by_slave.items():
        local = [n.partition(".")[2] for n in names]
        shown = _grouped(local, {n.partition(".")[2]: units[n] for n in names})
        cell = ", ".join(shown) if len(shown) <= 8 else (
            f"<details><summary>{len(names)} variables</summary>{', '.join(shown)}</details>")
        parts.append(f"<tr><td>{html.escape(slave)}</td>"
                     f"<td>{html.escape(info.slaves.get(slave, ''))}</td><td>{cell}</td></tr>")
    parts.append("</tbody></table>")
    return "".join(parts)
