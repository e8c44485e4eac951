"""Evaluate a model file on the test split from every viewpoint, as the thesis reports it.

Writes DIR/results.json (the results structure), DIR/results.csv (long form) and DIR/results.png (rows
accuracy, angle RMSE, effect RMSE; a column per object; mean and std over the ensemble's seeds)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from af_core.cli import UsageError
from af_core.topics import REPORT_AXIS_DEG
from af_predictor.commands.data import add_input_arguments, load_dataset
from af_predictor.evaluate import evaluate, write_csv
from af_predictor.model import configure_torch
from af_predictor.modelfile import ModelFileError, load_model
from af_predictor.plots import plot_results

FORMS = ("accuracy_all_trials", "accuracy", "coverage")
"""What the summary shows per viewpoint: the accuracy over all test trials, over the windows made, the coverage."""
HELP = "evaluate a model per viewpoint, action and object (JSON, CSV and figures)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", required=True, help="model file written by 'af train'")
    add_input_arguments(parser)
    parser.add_argument("--out", required=True, metavar="DIR", help="directory for results.json, .csv and .png")


def _summary(results: dict) -> str:
    shown = (0, 90, 180)
    lines = [
        f"accuracy (mean over {len(results['seeds'])} seeds) at viewpoints {shown} deg, each as "
        "all test trials / windows made (coverage):"
    ]
    for obj in results["objects"]:
        for action in results["actions"]:
            cells = []
            for v in shown:
                i = REPORT_AXIS_DEG.index(v)
                every, made, coverage = (results[m][obj][action]["mean"][i] for m in FORMS)
                text = f"{'-':^20s}" if every is None else f"{every:5.3f} / {_text(made)} ({coverage:4.0%})"
                cells.append(text)
            lines.append(f"  {obj:20s} {action:15s} " + "  ".join(cells).rstrip())
    return "\n".join(lines)


def _text(value: float | None) -> str:
    return "  -  " if value is None else f"{value:5.3f}"


def run(args: argparse.Namespace) -> int:
    configure_torch()
    try:
        model = load_model(args.model)
    except ModelFileError as error:
        raise UsageError(str(error)) from None
    split_seed = int(model.extra.get("split_seed", 0))
    data, setting = load_dataset(args, model.frame, model.source, model.layout.study, split_seed)
    if data.layout != model.layout:
        raise UsageError(f"the data's layout {data.layout.to_dict()} is not the model's {model.layout.to_dict()}")
    if args.split != "test" and data.training().sha256() != model.data_sha256:
        print("warning: these data are not the model's training data; the test split may overlap it", file=sys.stderr)
    test = data.test()
    if len(test) == 0:
        raise UsageError("the input has no test samples")
    results = evaluate(model, test, setting)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(results, indent=1, allow_nan=False) + "\n")
    write_csv(results, out / "results.csv")
    plot_results(results, out / "results.png")
    print(_summary(results))
    print(f"results: {out / 'results.json'}, {out / 'results.csv'}, {out / 'results.png'}")
    return 0
