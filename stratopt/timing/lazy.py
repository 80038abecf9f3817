"""A sequence whose items are built from arrays when first read.

The retiming keeps a plan's per-segment quantities as arrays (:mod:`stratopt.timing.geometry`,
:mod:`stratopt.timing.profiles`, :mod:`stratopt.timing.retime`); reports, samplers and per-segment
back ends read them as objects. :class:`BuiltOnRead` gives those objects one at a time (each
built once, then kept), and a slice as a list.
"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from typing import Generic, TypeVar, overload

T = TypeVar("T")


class BuiltOnRead(Sequence[T], Generic[T], abc.ABC):
    """``Sequence`` of ``size`` items, item ``i`` built by :meth:`_build` on first read."""

    def __init__(self, size: int, items: Sequence[T | None] | None = None) -> None:
        self._items: list[T | None] = list(items) if items is not None else [None] * size

    @abc.abstractmethod
    def _build(self, i: int) -> T:
        """Item ``i`` (``0 <= i < len(self)``)."""

    def __len__(self) -> int:
        return len(self._items)

    @overload
    def __getitem__(self, index: int) -> T: ...

    @overload
    def __getitem__(self, index: slice) -> list[T]: ...

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        i = range(len(self._items))[index]
        item = self._items[i]
        if item is None:
            item = self._build(i)
            self._items[i] = item
        return item
