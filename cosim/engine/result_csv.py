"""A structured result written as CSV in the FMI cross-check style, column by column.

The text is what :class:`csv.writer` with ``QUOTE_NONNUMERIC`` gives for the row values as
Python numbers (names quoted, ``"`` doubled, floats as ``repr``, integers and booleans as
integers, rows ended by ``\\r\\n``), but each column is converted at once: ``tolist()`` and
``map(repr, ...)`` over a column spare the per-row, per-value calls and checks of the
writer, which leaves the float formatting itself as the cost.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

__all__ = ["write_csv"]

_ROWS_PER_CHUNK = 4096  # rows joined at once: bounded memory for long runs
_EOL = "\r\n"  # csv.writer's default line terminator, kept for byte-identical files


def _quoted(text: object) -> str:
    return '"' + str(text).replace('"', '""') + '"'


def _column_text(column: np.ndarray) -> Iterable[str]:
    """The CSV fields of one column: the text csv.writer writes for each value."""
    kind = column.dtype.kind
    if kind == "f":
        return map(repr, column.tolist())  # repr of a Python float: shortest round trip
    if kind in "iub":
        return map(str, column.astype(np.int64).tolist())
    if kind == "c":
        return map(str, column.tolist())
    fmt: Callable[[object], str] = _quoted  # text and anything else: quoted, as csv does
    return map(fmt, column.tolist())


def write_csv(path: str | Path, result: np.ndarray) -> Path:
    """Write a structured result as CSV in the FMI cross-check style: ``time`` first, names
    quoted exactly as in the model description, full-precision numbers.

    Parameters
    ----------
    path : str or Path
        The CSV file (its folder is made when missing).
    result : numpy structured array
        One field per column, in the order written.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = result.dtype.names
    if names is None:
        raise TypeError(f"write_csv needs a structured array (named fields), got dtype "
                        f"{result.dtype}")
    with path.open("w", newline="") as f:
        f.write(",".join(map(_quoted, names)) + _EOL)
        for start in range(0, len(result), _ROWS_PER_CHUNK):
            chunk = result[start:start + _ROWS_PER_CHUNK]
            rows = zip(*(_column_text(chunk[n]) for n in names), strict=True)
            f.write(_EOL.join(map(",".join, rows)) + _EOL)
    return path
