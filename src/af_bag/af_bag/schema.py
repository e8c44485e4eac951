"""Message definitions for ``ros2msg`` schemas, type hashes and message classes, from the ament index.

rosbag2 embeds each topic type's ``.msg`` text followed, for every nested type, by a separator line of 80
``=``, a line ``MSG: pkg/Type`` and that type's text. Readers (rosbags, mcap_ros2, Foxglove) rebuild the types
from that text alone, so custom ``af_msgs`` types need nothing installed on the reading side.
"""

from __future__ import annotations

import importlib
import json
import re
from functools import cache
from pathlib import Path

from af_bag.errors import BagError

SEPARATOR = "=" * 80
PRIMITIVES = frozenset(
    "bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 int64 uint64 string wstring".split()
)
_TYPE_NAME = re.compile(r"^(?P<package>[A-Za-z][\w]*)/(?:msg/)?(?P<name>[A-Za-z]\w*)$")


def split_type_name(type_name: str) -> tuple[str, str]:
    """``("pkg", "Type")`` from ``pkg/msg/Type`` or ``pkg/Type``; raises :class:`BagError` for anything else."""
    match = _TYPE_NAME.match(type_name)
    if not match:
        raise BagError(f"bad message type name {type_name!r}: expected pkg/msg/Type")
    return match["package"], match["name"]


def _share_dir(package: str) -> Path:
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        return Path(get_package_share_directory(package))
    except (PackageNotFoundError, LookupError, KeyError) as error:
        raise BagError(f"unknown message package {package!r}: not in the ament index ({error})") from None


@cache
def msg_text(type_name: str) -> str:
    """The ``.msg`` file text of ``pkg/msg/Type``, as installed."""
    package, name = split_type_name(type_name)
    path = _share_dir(package) / "msg" / f"{name}.msg"
    try:
        return path.read_text()
    except FileNotFoundError:
        raise BagError(f"unknown message type {type_name!r}: {path} does not exist") from None


def nested_types(type_name: str) -> list[str]:
    """The non-primitive field types of ``type_name`` as ``pkg/msg/Type``, in field order, each once."""
    package, _ = split_type_name(type_name)
    found: list[str] = []
    for line in msg_text(type_name).splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        # Constants and default values only exist for primitive types, so the first token decides.
        base = re.sub(r"\[.*\]$", "", line.split()[0]).split("<=")[0]
        if base in PRIMITIVES:
            continue
        if base == "Header":  # ROS 1 shorthand, still accepted by rosidl
            full = "std_msgs/msg/Header"
        elif "/" in base:
            full = "{}/msg/{}".format(*split_type_name(base))
        else:
            full = f"{package}/msg/{base}"
        if full not in found:
            found.append(full)
    return found


@cache
def message_definition(type_name: str) -> str:
    """The full ``ros2msg`` definition of ``type_name``: its text, then every nested type (depth first, once)."""
    order: list[str] = []

    def visit(name: str) -> None:
        for dependency in nested_types(name):
            if dependency not in order:
                order.append(dependency)
                visit(dependency)

    visit(type_name)
    parts = [msg_text(type_name).rstrip("\n")]
    for dependency in order:
        package, name = split_type_name(dependency)
        parts.append(f"{SEPARATOR}\nMSG: {package}/{name}\n{msg_text(dependency).rstrip(chr(10))}")
    return "\n".join(parts) + "\n"


@cache
def type_hash(type_name: str) -> str:
    """The ``RIHS01_...`` type description hash rosidl generated for ``type_name`` ("" when not installed)."""
    package, name = split_type_name(type_name)
    path = _share_dir(package) / "msg" / f"{name}.json"
    try:
        hashes = json.loads(path.read_text())["type_hashes"]
    except (FileNotFoundError, KeyError, ValueError):
        return ""
    full = f"{package}/msg/{name}"
    return next((h["hash_string"] for h in hashes if h["type_name"] == full), "")


@cache
def message_class(type_name: str) -> type:
    """The generated Python class of ``pkg/msg/Type`` (``af_msgs.msg.Detection`` for ``af_msgs/msg/Detection``)."""
    package, name = split_type_name(type_name)
    try:
        return getattr(importlib.import_module(f"{package}.msg"), name)
    except (ImportError, AttributeError):
        raise BagError(f"unknown message type {type_name!r}: no Python class {package}.msg.{name} installed") from None
