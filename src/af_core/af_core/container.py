"""Several nodes of the graph in one process: separate rclpy nodes, one executor, one heartbeat.

    python -m af_core.container KIND:NAME [KIND:NAME ...] --ros-args --params-file CONFIG --params-file NAME.yaml ...

Each ``KIND`` is a node kind of the ``af.nodes`` entry points whose declaration names its rclpy class
(``node_class``); the node is made under ``NAME`` and reads its parameters from the files as it would in its own
process (each file's sections apply by node name). ``af up`` starts one per observer with ``launcher: compose:
observer`` (docs/launch.md) and supervises it as one process: a death restarts all of its nodes.
"""

from __future__ import annotations

import importlib
import re
import sys
from collections.abc import Callable, Sequence
from typing import Any

from af_core import node as af_node
from af_core.declaration import node_kinds

USAGE = "usage: python -m af_core.container KIND:NAME [KIND:NAME ...] --ros-args ..."


def factories(members: Sequence[str]) -> list[Callable[[], Any]]:
    """A node factory per ``KIND:NAME``; raises ValueError naming a bad member and what was expected."""
    kinds = node_kinds()
    composable = sorted(name for name, kind in kinds.items() if kind.node_class)
    made: list[Callable[[], Any]] = []
    for member in members:
        kind_name, _, node_name = member.partition(":")
        kind = kinds.get(kind_name)
        if kind is None or not kind.node_class or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", node_name):
            raise ValueError(f"bad container member {member!r}: expected KIND:NAME with KIND one of {composable}")
        module, _, class_name = kind.node_class.partition(":")
        node_class = getattr(importlib.import_module(module), class_name)
        made.append(lambda cls=node_class, name=node_name: cls(name))
    return made


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    split = args.index("--ros-args") if "--ros-args" in args else len(args)
    members, ros_args = args[:split], args[split:]
    if any(m in ("-h", "--help") for m in members):
        print(f"{USAGE}\n\n{__doc__}")
        return 0
    if not members:
        print(f"error: no nodes given\n{USAGE}", file=sys.stderr)
        return 2
    try:
        made = factories(members)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return af_node.run_nodes(made, [sys.argv[0], *ros_args])


if __name__ == "__main__":
    raise SystemExit(main())
