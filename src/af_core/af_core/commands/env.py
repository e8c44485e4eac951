"""Print the environment of the project's ROS 2 processes as shell exports.

Nodes and af commands set it themselves. Use it for your own rclpy scripts or tools in the same graph. With
AF_DDS_LOOPBACK=0 set, the loopback profile is left out (for graphs across machines).

Examples:
  af env --domain 42
  eval "$(.venv/bin/af env)"
"""

from __future__ import annotations

import argparse
import os
import shlex

from af_core import ros_env
from af_core.arguments import int_in

HELP = "print the ROS 2 environment of the project's processes as shell exports"

SHOWN = ("RMW_IMPLEMENTATION", "AMENT_PREFIX_PATH", *ros_env.PROFILE_VARIABLES, "ROS_DOMAIN_ID")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--domain", type=int_in(0, 232), help="also export this ROS_DOMAIN_ID (0..232)")


def run(args: argparse.Namespace) -> int:
    environ = ros_env.configure(dict(os.environ))
    if args.domain is not None:
        environ["ROS_DOMAIN_ID"] = str(args.domain)
    for name in SHOWN:
        if name in environ:
            print(f"export {name}={shlex.quote(environ[name])}")
    for name in ros_env.DISCOVERY_OVERRIDES if ros_env.loopback_enabled(environ) else ():
        print(f"unset {name}")
    return 0
