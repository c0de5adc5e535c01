"""One compiled step per loop element: a kernel of ``libcablekernels`` that reads an element's
inputs from its value array and writes its outputs there, its ports bound by name.

A kernel that works on an element's value array (``pk_observer_element``,
``pk_feedforward_element`` in ``fmus/kernels/kernels.h``) finds each port at an offset of an
integer layout. The library names that layout's slots and their sizes
(:func:`cosim.robot.kernels.layout`, made from the same table as the C enum), so an element
binds its port stems to slots by name, and every slot is checked when the step is made (each
bound, each stem there and of the slot's size): a port added, moved or renamed on either side is
an error at setup, never a kernel reading the wrong numbers.

The kernel is the law's one implementation in production; its Python version is a test oracle
(``tests/reference``). An element that computes a slot's values its own way writes them into a
port of its own (an output its ``step`` writes before the kernel runs, say) and binds the slot
to that port.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from functools import partial
from typing import TYPE_CHECKING, TypeAlias

from cosim.robot.kernels import address, ints, layout, library

if TYPE_CHECKING:
    from cosim.control.element import LoopElement

__all__ = ["LAYOUT", "VALUES", "Binding", "CompiledStep"]

Binding: TypeAlias = str | Sequence[str] | int | None
"""What a slot is bound to: a port stem, stems lying in a row in the value array (together the
slot's size), None for a port not read (offset -1), or, for a switch, its integer value."""


class _Placeholder:
    """Stands for an argument CompiledStep supplies: the bound layout or the value array."""

    def __init__(self, what: str) -> None:
        self.what = what

    def __repr__(self) -> str:
        return self.what


LAYOUT = _Placeholder("LAYOUT")
"""In a kernel's arguments: the layout of offsets, bound by name."""
VALUES = _Placeholder("VALUES")
"""In a kernel's arguments: the address of the element's value array."""


class CompiledStep:
    """A kernel's whole step on an element's value array, one call without arguments
    (:attr:`call`); its switches changed by name between steps (:meth:`switch`).

    Parameters
    ----------
    element : LoopElement
        The element whose value array (:attr:`~cosim.engine.slave.PySlave.value_array`) the
        kernel reads and writes; it must outlive the step.
    kernel : str
        The kernel's name in ``libcablekernels`` (one with a layout, ``pk_layout``).
    bindings : mapping
        Every slot of the kernel's layout by name -> a :data:`Binding`.
    arguments : sequence
        The kernel's arguments in order, with :data:`LAYOUT` and :data:`VALUES` where the
        bound layout and the value array go (the other arrays must outlive the step too).

    Raises
    ------
    ValueError
        A slot left unbound, a name that is no slot, a stem the element does not have, or one
        whose size is not the slot's.
    """

    def __init__(self, element: LoopElement, kernel: str, bindings: Mapping[str, Binding],
                 arguments: Sequence[object]) -> None:
        slots = layout(kernel)
        where = f"{type(element).__name__}'s {kernel}"
        missing, unknown = set(slots) - set(bindings), set(bindings) - set(slots)
        if missing or unknown:
            raise ValueError(f"{where}: slots {sorted(missing)} unbound, {sorted(unknown)} no "
                             f"slot of the kernel (its layout: {', '.join(slots)})")
        self._slots = list(slots)
        self._layout = ints([_offset(element, name, size, bindings[name], where)
                             for name, size in slots.items()])
        self._switches = {name for name, size in slots.items() if size == 0}
        self.kernel = kernel
        values = address(element.value_array)
        #: one step, the kernel's return value (undefined for a void kernel): the ctypes
        #: function with its arguments bound, no Python frame in between (a hot path keeps it)
        self.call: Callable[[], int] = partial(
            getattr(library(), kernel),
            *(self._layout if a is LAYOUT else values if a is VALUES else a for a in arguments))

    def offset(self, slot: str) -> int:
        """The bound offset (or switch value) of ``slot``."""
        return self._layout[self._slots.index(slot)]

    def switch(self, slot: str, value: int) -> None:
        """Set the switch ``slot`` (a size-0 slot) for the steps from now on."""
        if slot not in self._switches:
            raise KeyError(f"{self.kernel} has no switch {slot!r}: {sorted(self._switches)}")
        self._layout[self._slots.index(slot)] = int(value)


def _offset(element: LoopElement, slot: str, size: int, binding: Binding, where: str) -> int:
    """The layout entry of one slot: a switch's value, -1, or the offset of its stems, which
    must lie in a row and hold ``size`` doubles together."""
    if size == 0:
        if not isinstance(binding, int):
            raise ValueError(f"{where}: switch {slot!r} needs an integer, got {binding!r}")
        return int(binding)
    if binding is None:
        return -1
    if isinstance(binding, int):
        raise ValueError(f"{where}: slot {slot!r} takes port stems, got {binding!r}")
    stems = [binding] if isinstance(binding, str) else list(binding)
    try:
        positions = [element.index_of(n) for stem in stems for n in element.port_names(stem)]
    except KeyError as exc:
        raise ValueError(f"{where}: slot {slot!r}: {exc.args[0]}") from None
    first = positions[0] if positions else -1
    if positions != list(range(first, first + size)):
        raise ValueError(f"{where}: slot {slot!r} needs {size} values in a row; "
                         f"{', '.join(stems)} hold {len(positions)}"
                         + ("" if len(positions) != size else " apart"))
    return positions[0]

