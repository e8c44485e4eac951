"""Look at the running graph's topics, as 'ros2 topic' does.

  af topic list [-t]          the topics of the graph, sorted (-t: with their types)
  af topic echo TOPIC         print each message as YAML, then '---' (--once, --count N, --no-arr)
  af topic hz TOPIC           the rate messages arrive at, every second, over the last --window messages

Runs in your ROS_DOMAIN_ID with the project's loopback DDS profile, so it sees the graph 'af up' started in the
same shell's domain. Subscriptions take the QoS the publishers offer (camera images are best effort, /tf_static
and /robot_description transient local). Ctrl-C stops echo and hz.

Examples:
  af topic list -t
  af topic echo /af/observer_0/prediction --once
  af topic echo /af/joint_states --no-arr --count 3
  af topic hz /af/world_state --window 50
"""

from __future__ import annotations

import argparse
import sys
import time

from af_core.arguments import float_in, int_in
from af_core.cli import UsageError

HELP = "list the graph's topics, echo a topic's messages or measure its rate (like 'ros2 topic')"


def topic_name(text: str) -> str:
    """An absolute ROS topic name."""
    if not text.startswith("/") or any(c.isspace() for c in text) or "//" in text or len(text) < 2:
        raise argparse.ArgumentTypeError(f"expected an absolute topic name like /af/world_state, got {text!r}")
    return text


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="topic_command", metavar="ACTION", required=True, help="what to do")
    listing = sub.add_parser("list", help="the graph's topics, sorted")
    listing.add_argument("-t", "--show-types", action="store_true", help="also print each topic's type")
    listing.add_argument(
        "--spin-time", type=float_in(0), default=2.0, metavar="S", help="seconds of discovery first (default 2)"
    )
    echo = sub.add_parser("echo", help="print the messages of a topic as YAML")
    echo.add_argument("topic", type=topic_name, help="topic name, like /af/world_state")
    echo.add_argument("--once", action="store_true", help="print one message, then exit")
    echo.add_argument("--count", type=int_in(1), metavar="N", help="print N messages, then exit")
    echo.add_argument("--no-arr", action="store_true", help="print arrays as their length only")
    echo.add_argument(
        "--timeout", type=float_in(0, open_low=True), metavar="S", help="give up after S seconds without the topic"
    )
    hz = sub.add_parser("hz", help="the rate of a topic's messages")
    hz.add_argument("topic", type=topic_name, help="topic name, like /af/world_state")
    hz.add_argument("--window", type=int_in(1), default=10000, metavar="N", help="messages averaged (default 10000)")
    hz.add_argument(
        "--duration", type=float_in(0), default=0.0, metavar="S", help="stop after S seconds (0: at Ctrl-C)"
    )
    hz.add_argument(
        "--timeout", type=float_in(0, open_low=True), metavar="S", help="give up after S seconds without the topic"
    )


def run(args: argparse.Namespace) -> int:
    from af_bag import introspect
    from af_bag.errors import BagError

    try:
        with introspect.graph_node() as node:
            if args.topic_command == "list":
                for name, types in introspect.topic_list(node, args.spin_time):
                    print(f"{name} [{', '.join(types)}]" if args.show_types else name)
                return 0
            type_name = introspect.wait_for_type(
                node,
                args.topic,
                args.timeout,
                lambda: print(f"WARNING: topic [{args.topic}] does not appear to be published yet", file=sys.stderr),
            )
            if args.topic_command == "echo":
                return _echo(node, args, type_name)
            return _hz(node, args, type_name)
    except TimeoutError:
        print(f"af topic: no publisher of {args.topic} within {args.timeout} s", file=sys.stderr)
        return 1
    except BagError as error:
        raise UsageError(str(error)) from None
    except KeyboardInterrupt:
        return 0


def _echo(node, args: argparse.Namespace, type_name: str) -> int:
    from af_bag import introspect

    wanted = 1 if args.once else args.count
    printed = [0]

    def on_message(msg) -> None:
        if wanted is None or printed[0] < wanted:
            print(introspect.echo_text(msg, args.no_arr), flush=True)
            printed[0] += 1

    introspect.subscribe(node, args.topic, type_name, on_message, raw=False)
    while wanted is None or printed[0] < wanted:
        introspect.spin_for(node, 0.1)
    return 0


def _hz(node, args: argparse.Namespace, type_name: str) -> int:
    from af_bag import introspect

    window = introspect.RateWindow(args.window)
    introspect.subscribe(node, args.topic, type_name, lambda _data: window.add(time.monotonic()), raw=True)
    started = time.monotonic()
    while not args.duration or time.monotonic() - started < args.duration:
        introspect.spin_for(node, 1.0)
        print(window.text() or "no new messages", flush=True)
    return 0
