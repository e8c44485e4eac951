"""Message stamps (``builtin_interfaces/Time``: ``sec``, ``nanosec``) as integer nanoseconds or seconds, and back.

Stamps are compared and used as keys as integer nanoseconds (exact); seconds are for arithmetic on time spans.
The message type is imported only where a stamp is built, so ROS-free code can read stamps of any object with
``sec`` and ``nanosec``.
"""

from __future__ import annotations

from typing import Any

NS_PER_S = 1_000_000_000


def to_ns(stamp: Any) -> int:
    """Nanoseconds of ``stamp`` (anything with ``sec`` and ``nanosec``)."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def to_seconds(stamp: Any) -> float:
    """Seconds of ``stamp`` (anything with ``sec`` and ``nanosec``)."""
    return to_ns(stamp) * 1e-9


def from_ns(ns: int) -> Any:
    """A ``builtin_interfaces/Time`` of ``ns`` nanoseconds."""
    from builtin_interfaces.msg import Time

    sec, nanosec = divmod(int(ns), NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def seconds_to_ns(seconds: float) -> int:
    """Nanoseconds of ``seconds``: the whole seconds exactly, the fraction rounded to the nearest nanosecond."""
    whole = int(seconds)
    return whole * NS_PER_S + int(round((seconds - whole) * 1e9))


def from_seconds(seconds: float) -> Any:
    """A ``builtin_interfaces/Time`` of ``seconds`` (:func:`seconds_to_ns`)."""
    return from_ns(seconds_to_ns(seconds))
