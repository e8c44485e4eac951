"""Reading files whose contents are not trusted (model files, configurations): bounded, and YAML without the
features that let a few bytes cost memory or run constructors.

Both readers refuse before reading what is not a regular file (a directory, ``/dev/zero``, a FIFO) and anything
larger than the caller's limit, so a hostile path costs neither memory nor time.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Any

PLAIN_TAGS = frozenset(f"tag:yaml.org,2002:{name}" for name in ("str", "int", "float", "bool", "null", "seq", "map"))
"""The only explicit YAML tags accepted (what a ROS 2 parameter file can hold)."""
MAX_YAML_DEPTH = 64


def read_regular_file(path: Path, max_bytes: int) -> bytes:
    """The bytes of the regular file ``path`` of at most ``max_bytes``.

    Raises ``OSError`` when it cannot be opened or read, ``ValueError`` (its message continues a sentence that
    begins with the path) when it is not a regular file or is larger than ``max_bytes``.
    """
    # O_NONBLOCK: opening a FIFO planted at the path must not wait for a writer.
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise ValueError("is a directory, not a file")
        if not stat.S_ISREG(mode):
            raise ValueError("is not a regular file (a device, FIFO or socket)")
        chunks, left = [], max_bytes + 1
        while left and (chunk := os.read(fd, min(left, 1 << 20))):
            chunks.append(chunk)
            left -= len(chunk)
    finally:
        os.close(fd)
    data = b"".join(chunks)
    if len(data) > max_bytes:
        raise ValueError(f"is larger than the {max_bytes} bytes such a file may have")
    return data


def load_yaml(text: str) -> Any:
    """``text`` parsed as YAML with the safe loader, refusing aliases (``*name``: a few of them nested make a
    "billion laughs" document that expands to gigabytes once walked), explicit tags other than the plain
    ``PLAIN_TAGS`` and nesting deeper than ``MAX_YAML_DEPTH``. Raises ``yaml.YAMLError`` with the position."""
    import yaml
    from yaml.composer import ComposerError

    class Loader(yaml.SafeLoader):
        depth = 0

        def compose_node(self, parent, index):
            event = self.peek_event()
            if isinstance(event, yaml.AliasEvent):
                raise ComposerError(None, None, "YAML aliases (*name) are not accepted", event.start_mark)
            tag = getattr(event, "tag", None)
            if tag not in (None, "!") and tag not in PLAIN_TAGS:
                raise ComposerError(None, None, f"the YAML tag {tag} is not accepted", event.start_mark)
            if not isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
                return super().compose_node(parent, index)
            self.depth += 1
            if self.depth > MAX_YAML_DEPTH:
                raise ComposerError(None, None, f"nesting deeper than {MAX_YAML_DEPTH} levels", event.start_mark)
            try:
                return super().compose_node(parent, index)
            finally:
                self.depth -= 1

    return yaml.load(text, Loader=Loader)  # a SafeLoader subclass
