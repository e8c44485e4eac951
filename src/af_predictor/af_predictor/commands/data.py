"""Data-set loading shared by ``af train`` and ``af eval``: the input options and their checks."""

from __future__ import annotations

import argparse
import sys

from af_core.arguments import existing_dir, existing_file
from af_core.cli import UsageError
from af_predictor.names import EFFECT_TARGETS


def add_input_arguments(parser: argparse.ArgumentParser) -> None:
    """--bags or --trials: where the windows come from."""
    inputs = parser.add_mutually_exclusive_group(required=True)
    inputs.add_argument(
        "--bags", nargs="+", type=existing_dir, metavar="BAG", help="bag directories with windows and trial events"
    )
    inputs.add_argument(
        "--trials", type=existing_file, metavar="FILE", help="JSON lines of simulated trials ('af trial --json')"
    )
    parser.add_argument(
        "--effect-targets",
        choices=EFFECT_TARGETS,
        default=EFFECT_TARGETS[0],
        help="where depth windows' effect targets come from: the first and last perceived object positions "
        "(default, as the thesis's 6.2.3) or the simulator's poses; simulator-source data always use the simulator's",
    )


def load_records(args: argparse.Namespace, frame: str, source: str):
    """The input's records in ``frame`` from ``source`` (an ``af_predictor.sources.Source``), or UsageError."""
    from tqdm import tqdm

    from af_predictor.sources import records_from_bags, records_from_trials

    if args.trials and source != "sim":
        raise UsageError(f"--trials gives simulator-provided data (source 'sim'), not {source!r}: use --bags")
    try:
        if args.bags:
            found = records_from_bags(args.bags, frame, source, args.effect_targets)
        else:
            found = records_from_trials(args.trials, frame, progress=lambda it: tqdm(it, desc="trials", unit="trial"))
    except UnicodeDecodeError as error:
        if args.trials:
            raise UsageError(f"--trials {args.trials}: not a text file of JSON lines ('af trial --json')") from None
        raise UsageError(f"--bags {' '.join(map(str, args.bags))}: unreadable text in a bag ({error})") from None
    except ValueError as error:  # af_bag's BagError and malformed trials are ValueErrors naming the input
        raise UsageError(str(error)) from None
    if found.rejected:  # a corrupt chunk changes what is evaluated: never silently
        print(f"bags: rejected {found.rejected}", file=sys.stderr)
    if not found.records:
        inputs = " ".join(map(str, args.bags or [args.trials]))
        raise UsageError(
            f"{inputs}: no {frame} windows from source {source} with ground truth (left out: {dict(found.dropped)})"
        )
    return found


def load_dataset(args: argparse.Namespace, frame: str, source: str, study: str | None, split_seed: int, split: str):
    """The data set (an ``af_predictor.dataset.Dataset``) the options name, in ``frame`` from ``source``
    (``study`` None: the one the trials declare), split by ``split``, the trials' setting ("fixed",
    "variable", or "" when they do not say) and the count of the input's windows left out, by reason."""
    from af_core.study import STUDIES
    from af_predictor.dataset import build_dataset
    from af_predictor.layout import study_layout

    found = load_records(args, frame, source)
    if study is None:
        if len(found.studies) != 1:
            raise UsageError(f"the input declares studies {sorted(found.studies)}: pass --study {'|'.join(STUDIES)}")
        (study,) = found.studies
    try:
        data = build_dataset(
            found.records,
            study_layout(study),
            frame,
            source,
            split_seed,
            split,
            found.trials,
            found.observers,
            found.effect_targets,
        )
    except ValueError as error:
        raise UsageError(str(error)) from None
    return data, ",".join(sorted(found.settings)), found.dropped
