"""Print the graph 'af up' would start: nodes, executables, parameters, topics and types; starts nothing.

Takes the same configuration file and options as 'af up' and validates them the same way (exit 2 naming
the bad key). Parameters and topics come from each node kind's declaration (the af.nodes entry points).

Examples:
  af graph
  af graph my_graph.yaml --observers 0,180 --source depth
"""

from __future__ import annotations

import argparse

from af_core.commands import up

HELP = "print the nodes, parameters and topics 'af up' would start, without starting anything"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    up.add_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from af_core import launcher

    print(launcher.describe(up.graph_from(args)))
    return 0
