"""Message stamps: seconds, and a stamp-keyed buffer.

The graph never trusts arrival order: a tracked estimate is matched to the camera frame with its
stamp (`StampBuffer`). What a push status says about stamps (`push_stamp`, `frame_stamp`) is
`push_answer`'s. Message types only (builtin_interfaces); no rclpy.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Generic, TypeVar

from builtin_interfaces.msg import Time

T = TypeVar("T")


def seconds(stamp: Time) -> float:
    """builtin_interfaces/Time -> seconds (float)."""
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_key(stamp: Time) -> tuple[int, int]:
    """An exact, hashable key for a stamp (floats would round two stamps together)."""
    return (stamp.sec, stamp.nanosec)


class StampBuffer(Generic[T]):
    """The last `capacity` items keyed by their stamp, oldest dropped first."""

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be at least 1, got {capacity}")
        self.capacity = capacity
        self._items: OrderedDict[tuple[int, int], T] = OrderedDict()

    def put(self, stamp: Time, item: T) -> None:
        self._items[stamp_key(stamp)] = item
        while len(self._items) > self.capacity:
            self._items.popitem(last=False)

    def get(self, stamp: Time) -> T | None:
        return self._items.get(stamp_key(stamp))

    def pop(self, stamp: Time) -> T | None:
        return self._items.pop(stamp_key(stamp), None)

    def __contains__(self, stamp: Time) -> bool:
        return stamp_key(stamp) in self._items

    def __len__(self) -> int:
        return len(self._items)

    def count_newer(self, seconds_: float, tolerance_s: float = 1e-6) -> int:
        """How many buffered items are stamped later than `seconds_`."""
        return sum(1 for sec, nsec in self._items if sec + nsec * 1e-9 > seconds_ + tolerance_s)
