"""Record topics of the running graph into a rosbag2-compatible mcap bag (runs the recorder node).

By default everything under /af/ except images is recorded, with /tf, /tf_static, /robot_description, /clock and
/diagnostics; --images adds sensor_msgs/Image topics. Log times are receive times on the wall clock, or with
--use-sim-time on the sim's /clock, the time base of the header stamps (what 'af up --record' does).
Ctrl-C (SIGINT) or SIGTERM finishes the bag; after a SIGKILL, 'af bag repair BAG' completes it.

Examples:
  af record -o out/bag_live
  af record -o out/bag_images --images --split-on-trial --duration 60
  af record -o out/bag_sim --use-sim-time      # log times on the sim's clock"""

from __future__ import annotations

import argparse

from af_core.arguments import float_in, new_output_dir
from af_core.topics import RECORDED_BY_DEFAULT

HELP = "record the running graph's /af/ topics and the standard ones (TF, robot model, clock) into a rosbag2 mcap bag"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-o", "--output", default="", help="bag directory to create (default: af_<date>-<time>)")
    parser.add_argument(
        "--topics",
        default=RECORDED_BY_DEFAULT,
        help=f"comma-separated topic patterns (default '{RECORDED_BY_DEFAULT}')",
    )
    parser.add_argument("--exclude", default="", help="comma-separated topic patterns not to record")
    parser.add_argument("--images", action="store_true", help="also record sensor_msgs/Image topics")
    parser.add_argument(
        "--max-bag-size", type=float_in(0), default=0.0, metavar="MB", help="split files past this size (0: never)"
    )
    parser.add_argument("--split-on-trial", action="store_true", help="start a new file at every trial START")
    parser.add_argument(
        "--duration", type=float_in(0), default=0.0, metavar="S", help="stop after S seconds (0: at Ctrl-C)"
    )
    parser.add_argument(
        "--use-sim-time",
        action="store_true",
        help="log times on /clock (the sim's time, as the header stamps) instead of the wall clock",
    )


def run(args: argparse.Namespace) -> int:
    from rclpy.parameter import Parameter

    from af_bag.recorder_node import RecorderNode
    from af_core.node import run as run_node

    if args.output:
        new_output_dir(args.output, "--output")
    overrides = [
        Parameter("output", value=args.output),
        Parameter("topics", value=args.topics),
        Parameter("exclude", value=args.exclude),
        Parameter("images", value=args.images),
        Parameter("max_bag_size_mb", value=float(args.max_bag_size)),
        Parameter("split_on_trial", value=args.split_on_trial),
        Parameter("duration", value=float(args.duration)),
        Parameter("use_sim_time", value=args.use_sim_time),
    ]
    return run_node(lambda: RecorderNode(overrides), ["af-record"])
