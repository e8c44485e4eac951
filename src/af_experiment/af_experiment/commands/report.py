"""Rebuild the report of an 'af experiment' directory from its results.json and its bags.

Nothing is recorded, trained or evaluated again: the accuracies and errors come from DIR/results.json, the
depth-perception tables, camera frames and trajectories from the test bags under DIR/bags. Writes
DIR/report.md, DIR/report.html (one self-contained file: every figure embedded), the figures under
DIR/figures (PNG at 300 dpi, SVG and PDF) and DIR/results.json again, and prints the headline table.

Examples:
  af report out/quick            # after 'af experiment --profile quick'; then open out/quick/report.html
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from af_core.cli import UsageError

HELP = "rebuild an experiment's report (Markdown, self-contained HTML, figures) from results.json and the bags"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir", metavar="DIR", help="directory of an 'af experiment' run (holds results.json)")


def run(args: argparse.Namespace) -> int:
    from af_experiment.experiment import Experiment, profile_from_settings
    from af_experiment.report import headline_table, missing_bags, rebuild_report

    out = Path(args.dir)
    path = out / "results.json"
    if not path.is_file():
        raise UsageError(f"{out} has no results.json: expected the directory of an 'af experiment' run")
    try:
        results = json.loads(path.read_text())
        profile, sources, frames = profile_from_settings(results["settings"])
        if not isinstance(results["runs"], list) or not isinstance(results["minutes"], (int, float)):
            raise ValueError("'runs' must be a list and 'minutes' a number")
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as error:
        raise UsageError(f"{path} is not the results file of an 'af experiment' run ({error!s})") from None
    experiment = Experiment(profile, out, sources, frames)
    for bag in missing_bags(experiment):
        print(f"af report: no bag {bag}: its study's perception tables and trajectories are left out", file=sys.stderr)
    written = rebuild_report(experiment, results)
    print("\n".join(headline_table(written["runs"])))
    print(f"report: {out / 'report.md'} ({out / 'report.html'}); figures: {out / 'figures'}")
    return 0
