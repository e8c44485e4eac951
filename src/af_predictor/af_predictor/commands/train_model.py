"""Train the predictive network ensemble on self-observation data (the actor's view of the training split).

Every seed's network is trained at once as one stack; each member is the network its seed would give trained
alone ('af experiment' stacks a study's sources and frames the same way). The model file records the frame,
source, layout, scalers, seeds and training configuration, the SHA-256 of the training arrays and a digest of
each training window, so that 'af eval' can leave the training windows out of what it evaluates.

--split study (default) trains on the study's training split of the input's trials (single-object study: a
random 80 % per action, seeded by --split-seed; multi-object study: the last 80 % by trial id); --split train
takes every trial of the input (separate training and test inputs, as 'af experiment' records them).

--test-bags records the held-out RMSE of the angle and effect outputs over the epochs (thesis figure 13): the
actor's view (0 degrees) of those bags' trials, evaluated every --test-every epochs and after the last; the model
file keeps it (extra "rmse_epochs") and 'af eval' copies it into its results. It changes no training step.

Examples:
  af train --bags out/quick/bags/multi-fixed-train-000 --split train --frame af --source depth --out af.afmodel
  af train --trials single100.jsonl --frame ef --epochs 300 --seeds 7,13 --out ef.afmodel
  af train --bags bags/multi-fixed-train-000 --split train --frame ef --test-bags bags/multi-fixed-test-000 --out m
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

from af_core.arguments import existing_dir, float_in, int_in, int_list, new_output_file
from af_core.cli import UsageError
from af_core.study import STUDIES
from af_predictor.commands.data import add_input_arguments, load_dataset
from af_predictor.names import FRAME_KINDS, HELD_OUT_EVERY

if TYPE_CHECKING:
    from af_predictor.dataset import Dataset
    from af_predictor.train import TrainConfig

HELP = "train the predictor ensemble from bags or simulated trials into a model file"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_input_arguments(parser)
    parser.add_argument(
        "--split", choices=("study", "train"), default="study", help="which trials to train on (default study; above)"
    )
    parser.add_argument(
        "--frame",
        choices=FRAME_KINDS,
        required=True,
        help="representation to train in: af, ef (the thesis's), or a baseline made from the same windows: ef-rot "
        "(EF, training windows turned about z), hand-af (AF axes, origin at the hand at the vicinity entry), pca "
        "(x along the window's principal horizontal direction), view-adaptive (a subnetwork learns the frame)",
    )
    parser.add_argument("--source", choices=("sim", "depth"), default="sim", help="perception source (default sim)")
    parser.add_argument("--study", choices=STUDIES, help="study layout (default: the one the trials declare)")
    parser.add_argument("--out", required=True, metavar="MODEL", help="model file to write (must not exist)")
    parser.add_argument("--epochs", type=int_in(1), help="epochs (default: the thesis's, 4000 single / 5000 multi)")
    parser.add_argument("--seeds", type=int_list, help="comma-separated seeds (default: the thesis's ten)")
    parser.add_argument("--batch-size", type=int_in(1), default=64, help="minibatch size (default 64)")
    parser.add_argument("--hidden", type=int_list, help="hidden layer sizes (default: the thesis's 16,16,16)")
    parser.add_argument("--lr", type=float_in(0, open_low=True), default=1e-3, help="Adam learning rate (default 1e-3)")
    parser.add_argument(
        "--split-seed", type=int_in(0), default=None, help="seed of the single-object study's random split (default 0)"
    )
    parser.add_argument(
        "--early",
        action="store_true",
        help="also train the early-recognition ensembles that predict after 1..4 samples past the vicinity entry "
        "(one per prefix length; not for pca and view-adaptive, whose frame needs the whole window)",
    )
    parser.add_argument(
        "--test-bags",
        nargs="+",
        type=existing_dir,
        metavar="BAG",
        help="held-out bags whose actor-view windows are evaluated during training (the RMSE over the epochs, above)",
    )
    parser.add_argument(
        "--test-every",
        type=int_in(1),
        help=f"epochs between two evaluations on --test-bags (default {HELD_OUT_EVERY})",
    )
    parser.add_argument("--threads", type=int_in(1), default=1, help="torch CPU threads (default 1: fastest here)")


def check_split_seed(args: argparse.Namespace) -> int:
    """The split seed; UsageError where it cannot matter (--split train: no split is drawn)."""
    if args.split_seed is not None and args.split != "study":
        raise UsageError(f"--split-seed {args.split_seed} with --split {args.split}: only the study split is drawn")
    return args.split_seed or 0


@dataclass
class _Job:
    """One model to train: the parsed options, its training split, the trials' setting, the configuration, the
    split seed, what the network is fitted on (the training split, turned copies of it for augmented kinds) and
    the held-out windows evaluated over the epochs (None without --test-bags)."""

    args: argparse.Namespace
    train: Dataset
    setting: str
    config: TrainConfig
    split_seed: int
    fit: Dataset
    held_out: Dataset | None = None


def _prepare(args: argparse.Namespace) -> _Job:
    from af_predictor.kinds import augmented, kind
    from af_predictor.model import THESIS_HIDDEN, THESIS_SEEDS
    from af_predictor.train import EPOCHS, TrainConfig

    split_seed = check_split_seed(args)
    if args.test_every is not None and not args.test_bags:
        raise UsageError(f"--test-every {args.test_every} without --test-bags: there is nothing to evaluate")
    new_output_file(args.out, "--out")
    data, setting, dropped = load_dataset(args, args.frame, args.source, args.study, split_seed, args.split)
    if dropped:
        print(f"left out windows: {dict(dropped)}", file=sys.stderr)
    train = data.training()
    if len(train) == 0:
        raise UsageError("the input has no training samples from the actor's viewpoint (0 degrees)")
    try:
        config = TrainConfig(
            epochs=EPOCHS[data.layout.study] if args.epochs is None else args.epochs,
            batch_size=args.batch_size,
            lr=args.lr,
            seeds=args.seeds or THESIS_SEEDS,
            hidden=args.hidden or THESIS_HIDDEN,
        )
    except ValueError as error:
        raise UsageError(str(error)) from None
    fit = augmented(train) if kind(args.frame).augment else train
    return _Job(args, train, setting, config, split_seed, fit, _held_out(args, train, split_seed))


def _held_out(args: argparse.Namespace, train: Dataset, split_seed: int) -> Dataset | None:
    """The actor-view windows of --test-bags, or None without it; UsageError where there are none or where one
    is a training window."""
    from af_core.topics import ACTOR_VIEWPOINT
    from af_predictor.kinds import kind

    if not args.test_bags:
        return None
    if kind(args.frame).learned:
        raise UsageError(f"--test-bags: the held-out RMSE is recorded for the MLP kinds, not for {args.frame}")
    source = argparse.Namespace(**{**vars(args), "bags": args.test_bags, "trials": None})
    data, _, _ = load_dataset(source, args.frame, args.source, train.layout.study, split_seed, "train")
    held_out = data.subset(data.viewpoint_deg == ACTOR_VIEWPOINT)
    bags = " ".join(map(str, args.test_bags))
    if len(held_out) == 0:
        raise UsageError(f"--test-bags {bags}: no {args.frame} windows from the actor's viewpoint (0 degrees)")
    if set(held_out.window_digests()) & set(train.window_digests()):
        raise UsageError(f"--test-bags {bags}: holds training windows; pass bags of other trials")
    return held_out


def _groups(jobs: Sequence[_Job]) -> list[tuple[list[_Job], bool, TrainConfig]]:
    """The jobs trained together, whether they are a learned-frame kind, and their configuration: the kinds
    without augmentation as one stack, the augmented MLP kinds as another, each learned kind alone. An augmented
    kind trains ``ceil(epochs / copies)`` epochs over its turned copies: as many optimiser steps and windows seen
    as the other kinds' epochs over the training windows."""
    from af_predictor.kinds import AUGMENT_COPIES, kind

    config = jobs[0].config
    fewer = replace(config, epochs=math.ceil(config.epochs / AUGMENT_COPIES))
    plain = [job for job in jobs if not kind(job.args.frame).augment]
    turned = [job for job in jobs if kind(job.args.frame).augment and not kind(job.args.frame).learned]
    learned = [([job], True, fewer) for job in jobs if kind(job.args.frame).learned]
    return [(group, False, c) for group, c in ((plain, config), (turned, fewer)) if group] + learned


def _progress(config: TrainConfig, what: str):
    """A tqdm bar over ``config.epochs`` and the ``on_epoch`` callback that advances it."""
    from tqdm import tqdm

    bar = tqdm(total=config.epochs, desc=what, unit="epoch")

    def on_epoch(epoch: int, loss) -> None:
        bar.update()
        if epoch % 20 == 0 or epoch == config.epochs - 1:
            bar.set_postfix(loss=f"{loss.mean():.2e}", refresh=False)

    return bar, on_epoch


def _fit(jobs: Sequence[_Job]) -> None:
    """Train every job's ensemble (the MLP kinds as stacks, ``train_study``; a learned kind alone,
    ``train_view_adaptive``), the early-recognition ensembles of the jobs that ask for them, and write each
    model file."""
    from af_predictor.early import prefix_dataset, prefix_lengths
    from af_predictor.kinds import kind
    from af_predictor.train import train_study
    from af_predictor.view_adaptive import train_view_adaptive

    for job in jobs:
        if job.config != jobs[0].config or job.train.layout != jobs[0].train.layout:
            raise UsageError(f"models trained together need one layout and configuration: {job.args.out} differs")
    trained: dict[int, Any] = {}
    prefixes: dict[int, dict[int, Any]] = {id(job): {} for job in jobs}
    for group, learned, config in _groups(jobs):
        for job in group:
            augment = f" in {len(job.fit)} turned copies" if job.fit is not job.train else ""
            print(
                f"training {len(config.seeds)} seeds on {len(job.train)} samples{augment} ({job.train.layout.n_inputs}"
                f" -> {job.train.layout.n_outputs}, {job.train.frame}, {job.train.source}, {job.train.layout.study}), "
                f"{config.epochs} epochs"
            )
        if len(group) > 1:
            print(f"{len(group)} models as one stack of {len(group) * len(config.seeds)} members")
        bar, on_epoch = _progress(config, "epochs")
        started = time.perf_counter()
        if learned:
            (job,) = group
            results = [train_view_adaptive(job.fit.X, job.fit.Y, job.fit.layout, config, on_epoch)]
        else:
            held_out = [None if job.held_out is None else (job.held_out.X, job.held_out.Y) for job in group]
            results = train_study(
                [(job.fit.X, job.fit.Y) for job in group],
                config,
                on_epoch,
                held_out,
                jobs[0].args.test_every or HELD_OUT_EVERY,
            )
        bar.close()
        print(f"trained in {time.perf_counter() - started:.1f} s")
        trained |= {id(job): result for job, result in zip(group, results, strict=True)}
        early = [job for job in group if job.args.early and kind(job.args.frame).early]
        for k in prefix_lengths(jobs[0].train.layout) if early else ():
            bar, on_epoch = _progress(config, f"{k} of {jobs[0].train.layout.window} samples")
            data = [prefix_dataset(job.fit, k) for job in early]
            results = train_study([(d.X, d.Y) for d in data], config, on_epoch)
            for job, result, cut in zip(early, results, data, strict=True):
                prefixes[id(job)][k] = (result, cut.layout)
            bar.close()
        if early:
            print(f"early-recognition ensembles (1..{jobs[0].train.layout.window - 1} samples) trained")
    for job in jobs:
        _save(job, trained[id(job)], prefixes[id(job)])


def _save(job: _Job, trained, prefixes: dict) -> None:
    """Write ``job``'s model file: the ``trained`` ensemble, and by prefix length (trained ensemble, layout) its
    early-recognition ensembles."""
    import numpy as np

    from af_predictor.modelfile import PredictorModel, save_model
    from af_predictor.rmse_history import KEY as RMSE_KEY
    from af_predictor.rmse_history import rmse_history

    train = job.train
    model = PredictorModel.from_training(
        trained, train.layout, train.frame, train.source, train.sha256(), len(train), job.setting
    )
    model.extra["split_seed"] = job.split_seed
    if trained.held_out_mse is not None:
        history = rmse_history(trained.held_out_epochs, trained.held_out_mse, train.layout, len(job.held_out))
        model.extra[RMSE_KEY] = history
        print(
            f"held-out RMSE after {history['epochs'][-1]} epochs ({history['windows']} windows): angle "
            f"{np.mean(history['angle_rmse_deg'][-1]):.2f} deg, effect {np.mean(history['effect_rmse_cm'][-1]):.2f} cm"
        )
    model.extra["train_windows"] = train.window_digests()
    if job.fit is not train:
        model.extra["augmented_copies"] = len(job.fit) // len(train)
    for k, (result, layout) in prefixes.items():
        model.prefixes[k] = PredictorModel.from_training(
            result, layout, train.frame, train.source, train.sha256(), len(train), job.setting
        )
    path = save_model(model, job.args.out)
    loss = trained.loss[-1]
    print(f"model: {path}; final scaled MSE {loss.min():.2e}..{loss.max():.2e}")


def _configure(threads: int) -> None:
    from af_predictor.model import configure_torch

    try:
        configure_torch(threads)
    except ValueError as error:
        raise UsageError(str(error)) from None


def run(args: argparse.Namespace) -> int:
    _configure(args.threads)
    _fit([_prepare(args)])
    return 0


def run_together(argvs: Sequence[list[str]]) -> int:
    """``af train`` for several argument lists at once, their models trained as one stack (``af experiment``
    trains a study's sources and frames so); every list must give the same layout and training options."""
    parser = argparse.ArgumentParser(prog="af train")
    add_arguments(parser)
    jobs = [_prepare(parser.parse_args(argv)) for argv in argvs]
    _configure(jobs[0].args.threads)
    _fit(jobs)
    return 0
