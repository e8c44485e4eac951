"""Pairing messages of several streams by their stamps, without ROS.

A detector needs the colour image, the depth image (and, for a moving camera, the camera pose) of the same
instant; they arrive on separate topics in any order. :class:`StampSynchroniser` keeps the latest ``pending``
items of each stream by stamp and hands out complete sets: an item of the first (lead) stream with, in every
other stream, the item of the same stamp or else the nearest one within ``tolerance_ns``. Each item is handed
out at most once; an item pushed out by ``pending`` newer ones of its stream is stale and reported as dropped.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from typing import Any


class StampSynchroniser:
    """Complete sets of items of ``streams`` (names; the first leads) by stamp (integer nanoseconds)."""

    def __init__(self, streams: Sequence[str], tolerance_ns: int = 0, pending: int = 10) -> None:
        if not streams or len(set(streams)) != len(streams):
            raise ValueError(f"streams must be distinct names, at least one, got {list(streams)}")
        if tolerance_ns < 0 or pending < 1:
            raise ValueError(f"tolerance_ns must be >= 0 and pending >= 1, got {tolerance_ns} and {pending}")
        self.tolerance_ns = int(tolerance_ns)
        self.pending = int(pending)
        self._items: dict[str, OrderedDict[int, Any]] = {name: OrderedDict() for name in streams}

    @property
    def streams(self) -> tuple[str, ...]:
        return tuple(self._items)

    def add(self, stream: str, stamp_ns: int, item: Any) -> int:
        """Keep ``item`` of ``stream`` at ``stamp_ns`` (an item of the same stamp is replaced); returns how many
        stale items of that stream were dropped to stay within ``pending``."""
        buffer = self._items[stream]
        buffer[stamp_ns] = item
        dropped = 0
        while len(buffer) > self.pending:
            buffer.popitem(last=False)
            dropped += 1
        return dropped

    def pop(self) -> dict[str, tuple[int, Any]] | None:
        """The oldest complete set, {stream: (stamp_ns, item)}, taken out of the synchroniser; None if none."""
        lead, *others = self._items
        for stamp in self._items[lead]:
            partners = {name: self._partner(self._items[name], stamp) for name in others}
            if all(key is not None for key in partners.values()):
                keys = {lead: stamp, **partners}
                return {name: (key, self._items[name].pop(key)) for name, key in keys.items()}
        return None

    def _partner(self, buffer: OrderedDict[int, Any], stamp: int) -> int | None:
        """The key in ``buffer`` equal to ``stamp``, or else the nearest within ``tolerance_ns``."""
        if stamp in buffer:
            return stamp
        if not self.tolerance_ns or not buffer:
            return None
        nearest = min(buffer, key=lambda key: abs(key - stamp))
        return nearest if abs(nearest - stamp) <= self.tolerance_ns else None
