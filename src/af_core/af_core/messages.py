"""Generic helpers for ROS 2 message objects (no rosidl_runtime_py on PyPI)."""

from __future__ import annotations

import math
from typing import Any


def to_dict(msg: Any) -> Any:
    """A message as plain Python data: nested dicts, lists, numbers and strings (for JSON and comparison)."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {name: to_dict(getattr(msg, name)) for name in msg.get_fields_and_field_types()}
    if isinstance(msg, (list, tuple)) or type(msg).__name__ == "array" or hasattr(msg, "tolist"):
        return [to_dict(item) for item in (msg.tolist() if hasattr(msg, "tolist") else msg)]
    if isinstance(msg, bytes):
        return list(msg)
    return msg


def type_name(msg_or_class: Any) -> str:
    """``pkg/msg/Type`` of a message instance or class, as rosbag2 and ``ros2 topic`` spell it."""
    cls = msg_or_class if isinstance(msg_or_class, type) else type(msg_or_class)
    package = cls.__module__.split(".")[0]
    return f"{package}/msg/{cls.__name__}"


def same_data(a: Any, b: Any) -> bool:
    """Equality of plain data (as :func:`to_dict` gives) in which NaN equals NaN."""
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same_data(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same_data(x, y) for x, y in zip(a, b, strict=True))
    return a == b
