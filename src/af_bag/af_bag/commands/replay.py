"""Replay a recorded bag into the graph.

Every message is published again with its type, keeping the recorded relative timing scaled by --rate
(--rate 0: as fast as the subscribers take them). Publishers are reliable and wait for acknowledgements, so
subscribers with enough history lose nothing. Ends with a summary of what was sent.

Examples:
  af replay out/bag_live --rate 2
  af replay out/quick/bags/multi-fixed-test-000 --rate 0 --topics '/af/observer_0/*' --clock"""

from __future__ import annotations

import argparse
import sys

from af_core.arguments import existing_dir, float_in
from af_core.cli import UsageError

HELP = "publish the messages of a bag again, with their recorded timing"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", type=existing_dir, help="bag directory (with metadata.yaml)")
    parser.add_argument(
        "--rate", type=float_in(0), default=1.0, help="time scale (default 1; 2: twice as fast; 0: no waiting)"
    )
    parser.add_argument(
        "--topics", default=None, metavar="PATTERN", help="comma-separated topic patterns (default: every topic)"
    )
    parser.add_argument("--loop", action="store_true", help="start again at the end, until Ctrl-C")
    parser.add_argument("--clock", action="store_true", help="publish /clock from the recorded time")
    parser.add_argument(
        "--wait", type=float_in(0), default=5.0, metavar="S", help="seconds to wait for subscribers (default 5)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from af_bag.errors import BagError
    from af_bag.reader import open_bag
    from af_bag.replay import Replayer, format_summary
    from af_core import ros_env

    ros_env.configure()
    try:
        open_bag(args.bag)  # a bad bag is bad input, named before any node starts
    except BagError as error:
        raise UsageError(str(error)) from None
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    # Python's own SIGINT handling (KeyboardInterrupt) lets the replay stop between messages and report.
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("af_replay")
    try:
        replayer = Replayer(node, args.bag, topics=args.topics, clock=args.clock)
        missing = replayer.wait_for_subscribers(args.wait)
        if missing:
            print(f"no subscriber after {args.wait} s on: {', '.join(missing)} (replaying anyway)", file=sys.stderr)
        summary = replayer.run(rate=args.rate, loop=args.loop, progress=not args.no_progress)
    except BagError as error:
        raise UsageError(str(error)) from None
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(format_summary(summary))
    return 130 if summary.interrupted else 0
