"""Inspect and repair bags.

  af bag info BAG     files, topics, types, counts, duration and the trials recorded (TrialEvent START/END)
  af bag repair BAG   complete a bag whose recorder was killed: rebuild summaries, indexes and metadata.yaml

Examples:
  af bag info out/quick/bags/multi-fixed-test-000 --all-trials
  af bag repair out/bag_live"""

from __future__ import annotations

import argparse

from af_core.arguments import existing_dir
from af_core.cli import UsageError

HELP = "inspect (info) or repair a recorded bag"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="bag_command", metavar="ACTION", required=True, help="what to do with the bag")
    info = sub.add_parser("info", help="files, topics, counts, duration and trials of a bag")
    info.add_argument("bag", type=existing_dir, help="bag directory (with metadata.yaml)")
    info.add_argument("--all-trials", action="store_true", help="list every trial (default: the first 20)")
    repair = sub.add_parser("repair", help="rebuild summaries, indexes and metadata.yaml after a crash")
    repair.add_argument("bag", type=existing_dir, help="bag directory (its .mcap files; metadata.yaml is rewritten)")


def run(args: argparse.Namespace) -> int:
    from af_bag.errors import BagError
    from af_core import ros_env

    ros_env.configure()  # the ament index (message definitions) must be reachable
    try:
        if args.bag_command == "info":
            from af_bag.info import bag_info, format_info

            print(format_info(bag_info(args.bag), max_trials=None if args.all_trials else 20))
        else:
            from af_bag.repair import repair

            report = repair(args.bag)
            for f in report.files:
                why = f" (was: {f.problem})" if f.problem else ""
                print(f"  {f.path}: {f.status}, {f.message_count} messages{why}")
                if f.rejected:
                    print(f"    rejected {f.rejected.describe()}")
            rejected = sum(f.rejected.messages for f in report.files)
            left_out = f" ({rejected} rejected, left out)" if rejected else ""
            print(f"{args.bag}: valid bag, {report.metadata.message_count} messages{left_out}, metadata.yaml written")
    except BagError as error:
        raise UsageError(str(error)) from None
    return 0
