"""List the running graph's nodes, as 'ros2 node list' does.

Runs in your ROS_DOMAIN_ID with the project's loopback DDS profile, so it sees the graph 'af up' started in the
same domain: sim_node, camera_<k>, detector_<k>, af_transformer, af_predictor, af_recorder, af_foxglove_bridge.

Examples:
  af node list
  af node list --spin-time 5     # a graph still coming up on a loaded machine
"""

from __future__ import annotations

import argparse

from af_core.arguments import float_in

HELP = "list the running graph's nodes (like 'ros2 node list')"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="node_command", metavar="ACTION", required=True, help="what to do")
    listing = sub.add_parser("list", help="the graph's nodes, sorted, fully qualified")
    listing.add_argument(
        "--spin-time", type=float_in(0), default=2.0, metavar="S", help="seconds of discovery first (default 2)"
    )


def run(args: argparse.Namespace) -> int:
    from af_bag import introspect

    try:
        with introspect.graph_node() as node:
            for name in introspect.node_list(node, args.spin_time):
                print(name)
    except KeyboardInterrupt:
        pass
    return 0
