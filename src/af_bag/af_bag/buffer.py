"""A queue bounded in bytes between the subscription callbacks and the writer thread.

A full queue drops the new message and counts it (per topic): the callbacks never block the executor, and
the loss is reported, never silent.
"""

from __future__ import annotations

import threading
from collections import Counter, deque
from typing import Any


class WriteBuffer:
    def __init__(self, max_bytes: int):
        if max_bytes <= 0:
            raise ValueError(f"queue size must be positive, got {max_bytes} bytes")
        self.max_bytes = max_bytes
        self.dropped: Counter[str] = Counter()
        self.peak_bytes = 0
        self._items: deque[tuple[str, int, Any]] = deque()
        self._bytes = 0
        self._closed = False
        self._ready = threading.Condition()

    def put(self, topic: str, size: int, item: Any) -> bool:
        """Queue ``item`` (``size`` bytes) unless that would exceed the bound; False means it was dropped."""
        with self._ready:
            if self._closed or self._bytes + size > self.max_bytes:
                self.dropped[topic] += 1
                return False
            self._items.append((topic, size, item))
            self._bytes += size
            self.peak_bytes = max(self.peak_bytes, self._bytes)
            self._ready.notify()
        return True

    def get(self, timeout: float) -> tuple[str, Any] | None:
        """The oldest item, or None after ``timeout`` seconds without one (or when closed and drained)."""
        with self._ready:
            if not self._items and not self._closed:
                self._ready.wait(timeout)
            if not self._items:
                return None
            topic, size, item = self._items.popleft()
            self._bytes -= size
            return topic, item

    def close(self) -> None:
        """Accept nothing more; :meth:`get` still returns what is queued."""
        with self._ready:
            self._closed = True
            self._ready.notify_all()

    @property
    def closed(self) -> bool:
        return self._closed

    def __len__(self) -> int:
        return len(self._items)
