"""Data-set loading shared by ``af train`` and ``af eval``: the input options and their checks."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tqdm import tqdm

from af_core.cli import UsageError
from af_predictor.dataset import SPLITS, Dataset, build_dataset
from af_predictor.layout import STUDIES, study_layout
from af_predictor.sources import EFFECT_TARGETS, Source, records_from_bags, records_from_trials


def add_input_arguments(parser: argparse.ArgumentParser) -> None:
    inputs = parser.add_mutually_exclusive_group(required=True)
    inputs.add_argument("--bags", nargs="+", metavar="BAG", help="bag directories with windows and trial events")
    inputs.add_argument("--trials", metavar="FILE", help="JSON lines of simulated trials ('af trial --json')")
    parser.add_argument(
        "--effect-targets",
        choices=EFFECT_TARGETS,
        default=EFFECT_TARGETS[0],
        help="where depth windows' effect targets come from: the first and last perceived object positions "
        "(default, as the thesis's 6.2.3) or the simulator's poses; simulator-source data always use the simulator's",
    )
    parser.add_argument(
        "--split",
        choices=SPLITS,
        default=SPLITS[0],
        help="study: the study's train/test split of the input's trials (default); train or test: every trial is in "
        "that split (separate training and test inputs)",
    )


def _source(args: argparse.Namespace, frame: str, source: str) -> Source:
    paths = args.bags if args.bags else [args.trials]
    for path in paths:
        if not Path(path).exists():
            raise UsageError(f"no such {'bag directory' if args.bags else 'trials file'}: {path}")
    try:
        if args.bags:
            return records_from_bags(args.bags, frame, source, args.effect_targets)
        return records_from_trials(args.trials, frame, progress=lambda it: tqdm(it, desc="trials", unit="trial"))
    except ValueError as error:  # af_bag's BagError and malformed trials are ValueErrors naming the input
        raise UsageError(str(error)) from None


def load_dataset(
    args: argparse.Namespace, frame: str, source: str, study: str | None, split_seed: int
) -> tuple[Dataset, str]:
    """The data set the options name, in ``frame`` from ``source`` (``study`` None: the one the trials declare),
    and the trials' setting ("fixed", "variable", or "" when they do not say)."""
    if args.trials and source != "sim":
        raise UsageError(f"--trials gives simulator-provided data (source 'sim'), not {source!r}: use --bags")
    found = _source(args, frame, source)
    if not found.records:
        raise UsageError(
            f"no {frame} windows from source {source} with ground truth in the input (dropped: {dict(found.dropped)})"
        )
    if study is None:
        if len(found.studies) != 1:
            raise UsageError(f"the input declares studies {sorted(found.studies)}: pass --study {'|'.join(STUDIES)}")
        (study,) = found.studies
    if found.dropped:
        print(f"dropped windows: {dict(found.dropped)}", file=sys.stderr)
    try:
        data = build_dataset(
            found.records,
            study_layout(study),
            frame,
            source,
            split_seed,
            args.split,
            found.trials,
            found.observers,
            found.effect_targets,
        )
    except ValueError as error:
        raise UsageError(str(error)) from None
    return data, ",".join(sorted(found.settings))
