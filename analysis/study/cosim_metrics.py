"""Metrics of a co-simulation result as small expressions over its recorded variables.

An expression is Python-like arithmetic (``+ - * / **``, numbers, parentheses) over recorded
variables, named as in the result (``ball.h``, ``plant.platform.r[1]``; a name that is not
Python, e.g. ``"a.der(x)"``, in quotes) and ``time``, reduced to one number by one of
:data:`REDUCTIONS`::

    final(ball.h)                       # the last value
    max(abs(ball.v))                    # the largest speed
    rms(a.x - b.x)                      # the RMS of a difference
    integral(plant.energy.mechanical)   # over time (trapezoidal)

Means, RMS and standard deviations are over the communication points (equally spaced in time).
Nothing is evaluated with ``eval``: the parsed tree is walked, and anything else is refused by
name when the config is read.
"""

from __future__ import annotations

import ast
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import trapezoid

from cosim.errors import AnalysisError

__all__ = ["ELEMENTWISE", "REDUCTIONS", "Metric", "MetricError", "parse_metric"]

#: functions that make one number of a series
REDUCTIONS: dict[str, Callable[[np.ndarray, np.ndarray], float]] = {
    "final": lambda t, x: x[-1],
    "initial": lambda t, x: x[0],
    "max": lambda t, x: np.max(x),
    "min": lambda t, x: np.min(x),
    "mean": lambda t, x: np.mean(x),
    "rms": lambda t, x: np.sqrt(np.mean(np.square(x))),
    "std": lambda t, x: np.std(x),
    "integral": lambda t, x: trapezoid(x, t),
}
#: functions applied value by value
ELEMENTWISE: dict[str, Callable[[np.ndarray], np.ndarray]] = {"abs": np.abs, "sqrt": np.sqrt}
_BINARY = {ast.Add: np.add, ast.Sub: np.subtract, ast.Mult: np.multiply,
           ast.Div: np.divide, ast.Pow: np.power}
_UNARY = {ast.USub: np.negative, ast.UAdd: np.positive}


class MetricError(AnalysisError, ValueError):
    """An expression that cannot be a metric; the message names the part that is wrong."""


@dataclass(frozen=True)
class Metric:
    """A parsed metric: its ``name`` (the results column), ``text`` and the ``variables`` it
    reads (``slave.variable`` names, in order of appearance)."""

    name: str
    text: str
    tree: ast.Expression
    variables: tuple[str, ...]

    def evaluate(self, result: np.ndarray) -> float:
        """The metric of a structured result (``time`` and the variables as fields)."""
        if len(result) == 0:
            raise MetricError(f"metric {self.name}: the result has no row")
        t = np.asarray(result["time"], dtype=float)
        value = _eval(self.tree.body, result, t)
        if np.ndim(value) != 0:
            raise MetricError(f"metric {self.name} = {self.text!r} is a series, not one "
                              f"number: reduce it with one of {', '.join(REDUCTIONS)}")
        return float(value)


def _variable(node: ast.AST) -> str | None:
    """The recorded name a node stands for (``a.b[1]`` or a quoted name), else None."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.Name) and node.id == "time":
        return "time"
    if isinstance(node, ast.Attribute | ast.Subscript):
        return ast.unparse(node)
    return None


def _check(node: ast.AST, where: str, found: list[str]) -> bool:
    """Walk ``node``; collect the variables; return whether it is reduced to one number."""
    name = _variable(node)
    if name is not None:
        found.append(name)
        return False
    if isinstance(node, ast.Constant) and isinstance(node.value, int | float) \
            and not isinstance(node.value, bool):
        return True
    if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
        left = _check(node.left, where, found)
        right = _check(node.right, where, found)
        return left and right
    if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
        return _check(node.operand, where, found)
    if isinstance(node, ast.Call):
        fname = node.func.id if isinstance(node.func, ast.Name) else ast.unparse(node.func)
        if fname not in REDUCTIONS and fname not in ELEMENTWISE:
            raise MetricError(f"{where}: unknown function {fname}(); known: "
                              f"{', '.join([*REDUCTIONS, *ELEMENTWISE])}")
        if len(node.args) != 1 or node.keywords:
            raise MetricError(f"{where}: {fname}() takes one argument")
        inner = _check(node.args[0], where, found)
        if fname in REDUCTIONS:
            if inner:
                raise MetricError(f"{where}: {ast.unparse(node)} reduces what is already one "
                                  "number")
            return True
        return inner
    if isinstance(node, ast.Name):
        raise MetricError(f"{where}: {node.id!r} is no recorded variable: name variables as "
                          "slave.variable (or \"quoted\"), or time")
    raise MetricError(f"{where}: {ast.unparse(node)!r} is not allowed (arithmetic + - * / **, "
                      f"numbers, variables and the functions {', '.join(REDUCTIONS)}, "
                      f"{', '.join(ELEMENTWISE)})")


def parse_metric(name: str, text: str) -> Metric:
    """Parse the metric ``name = text``; MetricError naming what is wrong."""
    where = f"metrics.{name} = {text!r}"
    if not isinstance(text, str):
        raise MetricError(f"{where}: give an expression as text, e.g. \"final(ball.h)\"")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise MetricError(f"{where}: not an expression ({exc.msg})") from None
    found: list[str] = []
    if not _check(tree.body, where, found):
        raise MetricError(f"{where}: a series, not one number: reduce it with one of "
                          f"{', '.join(REDUCTIONS)} (e.g. final(...))")
    return Metric(name, text, tree, tuple(dict.fromkeys(v for v in found if v != "time")))


def _eval(node: ast.AST, result: np.ndarray, t: np.ndarray) -> np.ndarray | float:
    name = _variable(node)
    if name is not None:
        return np.asarray(result[name], dtype=float)
    if isinstance(node, ast.Constant):
        return float(node.value)
    if isinstance(node, ast.BinOp):
        return _BINARY[type(node.op)](_eval(node.left, result, t),
                                      _eval(node.right, result, t))
    if isinstance(node, ast.UnaryOp):
        return _UNARY[type(node.op)](_eval(node.operand, result, t))
    fname = node.func.id
    arg = _eval(node.args[0], result, t)
    if fname in REDUCTIONS:
        return REDUCTIONS[fname](t, np.broadcast_to(arg, t.shape))
    return ELEMENTWISE[fname](arg)
