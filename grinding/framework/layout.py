"""A flat vector's declared layout: named fields, their sizes and kinds, and the indices.

A block that keeps several quantities in one vector (its discrete state, a
joined input) declares them once, as a :class:`Layout` of (name, size,
kind) fields; every index, slice and total size is generated from it, so a
field is added, removed or resized in one place::

    STATE = Layout((("mode", 1), ("q_valid", 7), ("reset", 1, BOOL)))
    I = STATE.indices           # I.mode == 0, I.q_valid == slice(1, 8), I.reset == 8
    x = STATE.Zeros()           # a list of STATE.size floats
    x[I.reset] = True           # a bool field holds a bool while the block computes

A field of size 1 is indexed by an int (``x[I.mode]`` is a number), a vector
by a slice. A ``BOOL`` field is stored as 0.0 / 1.0 in Drake's state vector
(the vector is floats) and read back as a bool (:meth:`Layout.Read`); in a
block's own list it may hold True / False, which Python reads as 1 / 0 and
numpy writes as 1.0 / 0.0. Nothing here is a Drake system: the block keeps
its layout beside its ports (``layout.pairs`` is the (name, size) tuple
Drake's port builders and ``grinding.framework.selectors`` take).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from types import SimpleNamespace
from typing import NamedTuple

FLOAT = "float"
BOOL = "bool"
KINDS = (FLOAT, BOOL)


class Field(NamedTuple):
    """One field of a layout: its name, its size and what it holds (FLOAT or BOOL)."""

    name: str
    size: int
    kind: str = FLOAT


class Layout:
    """Named consecutive fields of a flat vector; the indices are generated.

    Args:
        fields: (name, size) or (name, size, kind) per field, in the vector's
            order; names unique, sizes >= 1, a BOOL field of size 1.

    Attributes:
        fields: The fields (:class:`Field`), in order.
        size: The vector's size (the sizes' sum).
        pairs: (name, size) of each field, for port declarations and selectors.
        indices: A namespace of name -> int (size 1) or slice (vectors).

    Raises:
        ValueError: For a repeated name, a size below 1 or an unknown kind.
    """

    def __init__(self, fields: Iterable[tuple]):
        self.fields = tuple(Field(*f) for f in fields)
        self._index: dict[str, int | slice] = {}
        start = 0
        for f in self.fields:
            if f.name in self._index:
                raise ValueError(f"layout: field '{f.name}' declared twice")
            if int(f.size) != f.size or f.size < 1:
                raise ValueError(f"layout: field '{f.name}' has size {f.size}, not >= 1")
            if f.kind not in KINDS:
                raise ValueError(f"layout: field '{f.name}' has kind '{f.kind}', not one of "
                                 f"{KINDS}")
            if f.kind == BOOL and f.size != 1:
                raise ValueError(f"layout: the bool field '{f.name}' has size {f.size}")
            self._index[f.name] = start if f.size == 1 else slice(start, start + f.size)
            start += f.size
        self.size = start
        self.pairs = tuple((f.name, f.size) for f in self.fields)
        self.indices = SimpleNamespace(**self._index)

    def __len__(self) -> int:
        return len(self.fields)

    def __iter__(self):
        return iter(self.fields)

    def __add__(self, other: Layout) -> Layout:
        """The fields of ``self`` followed by ``other``'s."""
        return Layout(self.fields + other.fields)

    @property
    def names(self) -> tuple[str, ...]:
        """The fields' names, in order."""
        return tuple(f.name for f in self.fields)

    def index(self, name: str) -> int | slice:
        """The field's index (size 1) or slice (a vector)."""
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"layout: no field '{name}' (fields: {', '.join(self.names)})") \
                from None

    def slice(self, name: str) -> slice:
        """The field's slice, whatever its size."""
        index = self.index(name)
        return index if isinstance(index, slice) else slice(index, index + 1)

    def Take(self, *names: str) -> Layout:
        """A layout of some of the fields, in the order named."""
        by_name = {f.name: f for f in self.fields}
        return Layout(by_name[n] for n in names)

    def Zeros(self) -> list[float]:
        """A list of ``size`` zeros."""
        return [0.0] * self.size

    def Read(self, x: Sequence[float]) -> dict:
        """The fields of ``x`` by name: a float (a bool for BOOL fields) or a list of
        floats. For reading and reports, not for a block's tick."""
        x = list(map(float, x))
        if len(x) != self.size:
            raise ValueError(f"layout: a vector of {len(x)} values, expected {self.size}")
        out = {}
        for f in self.fields:
            value = x[self._index[f.name]]
            out[f.name] = bool(value) if f.kind == BOOL else value
        return out

    def With(self, x: Sequence[float], **fields) -> list[float]:
        """A copy of ``x`` (as floats) with some fields replaced."""
        y = list(map(float, x))
        for name, value in fields.items():
            index = self.index(name)
            if isinstance(index, slice):
                values = list(map(float, value))
                if len(values) != index.stop - index.start:
                    raise ValueError(f"layout: field '{name}' takes "
                                     f"{index.stop - index.start} values, got {len(values)}")
                y[index] = values
            else:
                y[index] = float(value)
        return y
