"""Evaluate a model file from every viewpoint, as the thesis reports it, on windows it was not trained on.

By default it evaluates the input's test split: every window that is not of one of the model's training
trials (the model file lists them). Separate test bags are evaluated whole; the model's own data set gives
its study test split. It prints how many windows of how many it evaluated and why it left any out (windows
the transformer could not complete, the model's training trials). --split study evaluates the study's test
split of the input, --split test the whole input; both are refused (exit 2) where they would evaluate a
training window.

Writes DIR/results.json (the results structure, with "windows": what was evaluated; with the calibration and
early-recognition figures; with bags, early accuracy against the time before contact from the sim's world
states; with "rmse_epochs", the held-out RMSE over the training epochs, where 'af train --test-bags' recorded
it), DIR/results.csv (long form), DIR/predictions.csv (per window the ensemble's
prediction, probability, members' disagreement and out-of-range flag) and DIR/results.png (rows accuracy,
angle RMSE, effect RMSE; a column per object; mean and std over the ensemble's seeds). DIR may exist; its
results files are replaced.

Examples:
  af eval --model out/quick/models/multi-fixed-depth-af.afm --bags out/quick/bags/multi-fixed-test-000 --out /tmp/ev
  af eval --model af.afmodel --trials single100.jsonl --out out/eval_af
"""

from __future__ import annotations

import argparse

from af_core.arguments import existing_file, output_dir
from af_core.cli import UsageError
from af_core.files import write_atomic
from af_core.topics import REPORT_AXIS_DEG
from af_predictor.commands.data import add_input_arguments, load_dataset

FORMS = ("accuracy_all_trials", "accuracy", "coverage")
"""What the summary shows per viewpoint: the accuracy over all test trials, over the windows made, the coverage."""
HELP = "evaluate a model per viewpoint, action and object on its held-out windows (JSON, CSV and figures)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", required=True, type=existing_file, help="model file written by 'af train'")
    add_input_arguments(parser)
    parser.add_argument(
        "--split",
        choices=("study", "test"),
        default=None,
        help="study: the study's test split of the input; test: all of it (default: every window that is not "
        "of the model's training trials)",
    )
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


def _before_contact(args: argparse.Namespace, model, data):
    """Seconds before contact (N, window) of each window's early predictions, from the bags' world states
    (:mod:`af_predictor.contact`); None for a model without early ensembles, or for trial files (no world states)."""
    import numpy as np

    from af_predictor.contact import from_bags

    if not model.prefixes or not args.bags:
        return None
    length = model.layout.window
    found = from_bags(args.bags, length)
    missing = np.full(length, np.nan)
    keys = zip(data.trial_id.tolist(), data.viewpoint_deg.tolist(), strict=True)
    return np.stack([found.get((t, v, data.source), missing) for t, v in keys]) if len(data) else None


def run(args: argparse.Namespace) -> int:
    import json

    from af_predictor.evaluate import evaluate, write_csv, write_predictions
    from af_predictor.held_out import SelectionError, select
    from af_predictor.model import configure_torch
    from af_predictor.modelfile import ModelFileError, load_model
    from af_predictor.plots import plot_results
    from af_predictor.rmse_history import KEY as RMSE_KEY

    output_dir(args.out, "--out", create=False)
    configure_torch()
    try:
        model = load_model(args.model)
    except ModelFileError as error:
        raise UsageError(str(error)) from None
    split_seed = int(model.extra.get("split_seed", 0))
    data, setting, dropped = load_dataset(args, model.frame, model.source, model.layout.study, split_seed, "test")
    if data.layout != model.layout:
        raise UsageError(f"the data's layout {data.layout.to_dict()} is not the model's {model.layout.to_dict()}")
    try:
        selection = select(data, dropped, model, args.split, split_seed)
    except SelectionError as error:
        raise UsageError(str(error)) from None
    out = output_dir(args.out, "--out")
    print(selection.summary(), flush=True)
    results = evaluate(model, selection.data, setting, _before_contact(args, model, selection.data))
    results["windows"] = selection.to_json()
    if RMSE_KEY in model.extra:  # the held-out RMSE over the training epochs, from 'af train --test-bags'
        results[RMSE_KEY] = model.extra[RMSE_KEY]
    write_atomic(out / "results.json", json.dumps(results, indent=1, allow_nan=False) + "\n")
    write_csv(results, out / "results.csv")
    write_predictions(model, selection.data, out / "predictions.csv")
    plot_results(results, out / "results.png")
    print(_summary(results))
    print(f"results: {out / 'results.json'}, {out / 'results.csv'}, {out / 'results.png'}")
    return 0
