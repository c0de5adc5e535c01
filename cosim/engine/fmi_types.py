"""The FMI variable types of FMI 1.0, 2.0 and 3.0: which port type each one is for the master,
which get/set function pair reads and writes it, its C type and how a Python value is made from it.

FMI 1.0 and 2.0 share their table but for the Boolean: ``fmiBoolean`` is a ``char`` in FMI 1.0,
an ``int`` in 2.0. FMI 1.0 and 2.0 read an Enumeration with ``fmi[2]GetInteger``; FMI 3.0
with ``fmi3GetInt64``; FMI 3.0 ``Float32`` is a Real port read through ``fmi3GetFloat32``.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from dataclasses import dataclass

__all__ = ["FmiType", "fmi_type"]


@dataclass(frozen=True)
class FmiType:
    """How one FMI type is exchanged.

    Attributes
    ----------
    port : str
        The master's port type: ``Real``, ``Integer``, ``Boolean``, ``String`` or ``Binary``.
    call : str
        Suffix of the get/set functions (``fmi3GetFloat32`` -> ``Float32``; fmpy's
        ``getFloat32``/``setFloat32``).
    ctype : type or None
        The C value type of the raw functions (None for String and Binary).
    python : callable
        Makes the Python value from what fmpy's getter returns.
    """

    port: str
    call: str
    ctype: type | None
    python: Callable[[object], object]


def _bytes(value: object) -> bytes:
    return b"" if value is None else bytes(value)


def _text(value: object) -> str:
    """fmpy's FMI 2.0 getString gives bytes, its FMI 3.0 one str."""
    if value is None:
        return ""
    return value.decode("utf-8", errors="replace") if isinstance(value, bytes) else str(value)


_FMI2 = {
    "Real": FmiType("Real", "Real", ctypes.c_double, float),
    "Integer": FmiType("Integer", "Integer", ctypes.c_int, int),
    "Enumeration": FmiType("Integer", "Integer", ctypes.c_int, int),
    "Boolean": FmiType("Boolean", "Boolean", ctypes.c_int, bool),
    "String": FmiType("String", "String", None, _text),
}
# fmiBoolean is a (signed) char in FMI 1.0: raw buffers of one byte per value
_FMI1 = {**_FMI2, "Boolean": FmiType("Boolean", "Boolean", ctypes.c_int8, bool)}
_INTS = {"Int8": ctypes.c_int8, "UInt8": ctypes.c_uint8, "Int16": ctypes.c_int16,
         "UInt16": ctypes.c_uint16, "Int32": ctypes.c_int32, "UInt32": ctypes.c_uint32,
         "Int64": ctypes.c_int64, "UInt64": ctypes.c_uint64}
_FMI3 = {
    "Float32": FmiType("Real", "Float32", ctypes.c_float, float),
    "Float64": FmiType("Real", "Float64", ctypes.c_double, float),
    **{name: FmiType("Integer", name, ctype, int) for name, ctype in _INTS.items()},
    "Enumeration": FmiType("Integer", "Int64", ctypes.c_int64, int),
    "Boolean": FmiType("Boolean", "Boolean", ctypes.c_bool, bool),
    "String": FmiType("String", "String", None, _text),
    "Binary": FmiType("Binary", "Binary", None, _bytes),
}


_TABLES = {1: _FMI1, 2: _FMI2, 3: _FMI3}


def fmi_type(fmi_version: int, type_name: str) -> FmiType | None:
    """The exchange of the model-description type ``type_name`` (fmpy's ``Variable.type``) in
    FMI ``fmi_version``; None for what is not a value (an FMI 3.0 Clock)."""
    return _TABLES[fmi_version].get(type_name)
