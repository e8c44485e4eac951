"""Inspect and repair bags.

  af bag info BAG     storage, files, start and end, topics (sorted, with types, counts and QoS) and the trials
                      recorded (TrialEvent START/END); BAG is a bag directory or a single .mcap file
  af bag repair BAG   complete a bag whose recorder was killed: rebuild summaries, indexes and metadata.yaml
  af bag export BAG   one table per topic (CSV or Parquet), one row per message, flattened
                      fields, for pandas: pandas.read_csv("OUT/af.observer_0.window.csv")

Examples:
  af bag info out/quick/bags/multi-fixed-test-000 --all-trials
  af bag info out/quick/bags/multi-fixed-test-000/multi-fixed-test-000_0.mcap
  af bag repair out/bag_live
  af bag export out/bag_live --topics '/af/observer_*/prediction,/af/trial_events' --out out/tables"""

from __future__ import annotations

import argparse
from pathlib import Path

from af_core.arguments import existing_dir, new_output_dir
from af_core.cli import UsageError

HELP = "inspect (info), repair or export (tables) a recorded bag"


def bag_path(text: str) -> Path:
    """A bag directory or a single ``.mcap`` file."""
    path = Path(text)
    if path.is_file() and path.suffix == ".mcap":
        return path
    if path.is_file():
        raise argparse.ArgumentTypeError(f"expected a bag directory or a .mcap file, got {text}")
    return existing_dir(text)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="bag_command", metavar="ACTION", required=True, help="what to do with the bag")
    info = sub.add_parser("info", help="files, topics, counts, duration and trials of a bag")
    info.add_argument("bag", type=bag_path, help="bag directory (with metadata.yaml) or a single .mcap file")
    info.add_argument("--all-trials", action="store_true", help="list every trial (default: the first 20)")
    repair = sub.add_parser("repair", help="rebuild summaries, indexes and metadata.yaml after a crash")
    repair.add_argument("bag", type=existing_dir, help="bag directory (its .mcap files; metadata.yaml is rewritten)")
    export = sub.add_parser("export", help="one table per topic, one row per message with flattened fields")
    export.add_argument("bag", type=bag_path, help="bag directory (with metadata.yaml) or a single .mcap file")
    export.add_argument("--topics", help="comma-separated topic patterns (default: every topic)")
    export.add_argument(
        "--format", choices=("csv", "parquet"), default="csv", help="csv, or parquet (typed columns) (default csv)"
    )
    export.add_argument("--out", required=True, help="new directory for the tables (<topic with dots>.csv)")
    export.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from af_bag.errors import BagError
    from af_core import ros_env

    ros_env.configure()  # the ament index (message definitions) must be reachable
    try:
        if args.bag_command == "export":
            return _export(args)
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


def _export(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from af_bag.export import export
    from af_bag.reader import open_bag, topic_matcher

    new_output_dir(args.out, "--out")
    wanted = topic_matcher(args.topics)
    total = sum(t.message_count for t in open_bag(args.bag).topics if wanted(t.name))
    with tqdm(total=total, unit="msg", disable=args.no_progress, desc="export") as bar:
        tables = export(args.bag, args.out, args.topics, args.format, progress=bar.update)
    for table in tables:
        print(f"  {table.topic}: {table.rows} rows -> {table.path}")
    print(f"{args.out}: {len(tables)} table(s), {sum(t.rows for t in tables)} rows")
    return 0
