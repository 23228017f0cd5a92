"""The tag logger's queue between zenoh's callbacks and its writer: bounded, and it drops the oldest."""

from __future__ import annotations

import threading
from collections import deque
from typing import Generic, TypeVar

__all__ = ["DropOldestQueue"]

T = TypeVar("T")


class DropOldestQueue(Generic[T]):
    """A bounded, thread-safe queue that drops its oldest item when full, and counts the drops."""

    def __init__(self, capacity: int) -> None:
        """An empty queue of at most ``capacity`` items.

        Raises:
            ValueError: capacity below 1.
        """
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self._items: deque[T] = deque(maxlen=capacity)
        self._lock = threading.Lock()
        self._dropped = 0
        self._received = 0

    def put(self, item: T) -> None:
        """Append ``item``; if the queue is full the oldest item is dropped (and counted)."""
        with self._lock:
            if len(self._items) == self._items.maxlen:
                self._dropped += 1
            self._items.append(item)  # a full deque with maxlen drops from the left by itself
            self._received += 1

    def drain(self) -> list[T]:
        """Every item queued, oldest first, leaving the queue empty."""
        with self._lock:
            items = list(self._items)
            self._items.clear()
        return items

    @property
    def dropped(self) -> int:
        """Items dropped since the queue was made."""
        return self._dropped

    @property
    def received(self) -> int:
        """Items put since the queue was made (dropped ones included)."""
        return self._received
