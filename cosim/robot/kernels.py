"""The loop elements' compiled per-step arithmetic: ``libcablekernels``
(``fmus/kernels/kernels.c``, built by :func:`fmus.kernels_library`) loaded once through ctypes.

In the robot layer, the lowest of the domain layers, so that every element can use it: one
pose's tension distribution (:mod:`cosim.robot.pose`), the observer's filters
(:mod:`cosim.control.filters`, :mod:`cosim.control.observer`). Arrays are passed as ctypes
arrays without declared argument types (ctypes' conversion would cost more than the call): the
wrappers only ever pass arrays of the sizes ``kernels.h`` declares. An element's whole step
(``pk_observer_element``, ``pk_feedforward_element``) reads and writes the element's value array
in place at offsets fixed in ``setup`` (:func:`address`), one call without arguments per step;
the library names the slots of those offsets (:func:`layout`), so an element binds its ports to
them by name (:class:`cosim.control.compiled_step.CompiledStep`).
"""

from __future__ import annotations

import ctypes
import os
from collections.abc import Sequence
from functools import cache

import numpy as np

from fmus import kernels_library

__all__ = ["ABI_VERSION", "address", "doubles", "ints", "layout", "library"]

ABI_VERSION = 3
"""The array layouts of ``fmus/kernels/kernels.h`` this package reads (``PK_ABI_VERSION``)."""


@cache
def library() -> ctypes.CDLL:
    """The built library, its ABI checked (``$CABLECAM_KERNELS_LIBRARY`` names another build,
    e.g. a sanitized one)."""
    lib = ctypes.CDLL(os.environ.get("CABLECAM_KERNELS_LIBRARY") or str(kernels_library()))
    if lib.pk_abi_version() != ABI_VERSION:
        raise ImportError(f"libcablekernels ABI {lib.pk_abi_version()} != {ABI_VERSION} of "
                          f"{__name__}: rebuild with fmus.kernels_library(rebuild=True)")
    for name in ("pk_geometry", "pk_filter", "pk_observer", "pk_observer_element"):
        getattr(lib, name).restype = None
    lib.pk_layout.restype = ctypes.c_char_p
    return lib


@cache
def layout(kernel: str) -> dict[str, int]:
    """The slots of ``kernel``'s layout of offsets, in order, by name: their sizes in doubles
    (0: an integer switch rather than an offset), as ``kernels.h`` declares them
    (``PK_OBSERVER_SLOTS`` etc.); KeyError for a kernel without one."""
    text = library().pk_layout(kernel.encode())
    if text is None:
        raise KeyError(f"libcablekernels has no layout for {kernel!r}")
    return {name: int(size) for name, size in (slot.split(":") for slot in text.decode().split())}


@cache
def _array_type(n: int) -> type[ctypes.Array]:
    return ctypes.c_double * n


def doubles(n: int, values: Sequence[float] = (), what: str = "") -> ctypes.Array:
    """A C array of n doubles, holding ``values`` when given (a wrong count is an error that
    names ``what``, never zero-filled)."""
    if (values or what) and len(values) != n:
        raise ValueError(f"{what or 'an array'} needs {n} values, got {len(values)}")
    return _array_type(n)(*values)


def ints(values: Sequence[int]) -> ctypes.Array:
    """A C array of ints holding ``values`` (a kernel's layout of offsets)."""
    return (ctypes.c_int * len(values))(*values)


def address(values: np.ndarray) -> ctypes.c_void_p:
    """The address of a float64 array's first element, for a kernel that reads and writes the
    array in place at every step (it must outlive the kernel's use and never be reallocated,
    as a loop element's value array)."""
    if values.dtype != np.float64 or not values.flags.c_contiguous:
        raise ValueError("a kernel reads contiguous float64 arrays only")
    return ctypes.c_void_p(values.ctypes.data)
