"""Train the predictive network ensemble on self-observation data (the actor's view of the training split).

Every seed's network is trained at once as one vectorised ensemble; each member is the network its seed
would give trained alone. The model file records the frame, source, layout, scalers, seeds and training
configuration, and the SHA-256 of the training arrays."""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from dataclasses import dataclass

from tqdm import tqdm

from af_core.cli import UsageError
from af_predictor.commands.data import add_input_arguments, load_dataset
from af_predictor.dataset import Dataset
from af_predictor.layout import STUDIES
from af_predictor.model import THESIS_HIDDEN, THESIS_SEEDS, configure_torch
from af_predictor.modelfile import PredictorModel, save_model
from af_predictor.train import EPOCHS, TrainConfig, train_study

HELP = "train the predictor ensemble from bags or simulated trials into a model file"


def int_list(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values:
        raise argparse.ArgumentTypeError("expected at least one integer")
    return values


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_input_arguments(parser)
    parser.add_argument("--frame", choices=("af", "ef"), required=True, help="representation to train in")
    parser.add_argument("--source", choices=("sim", "depth"), default="sim", help="perception source (default sim)")
    parser.add_argument("--study", choices=STUDIES, help="study layout (default: the one the trials declare)")
    parser.add_argument("--out", required=True, metavar="MODEL", help="model file to write")
    parser.add_argument("--epochs", type=int, help="epochs (default: thesis, 4000 single / 5000 multi)")
    parser.add_argument("--seeds", type=int_list, default=THESIS_SEEDS, help="comma-separated seeds (thesis ten)")
    parser.add_argument("--batch-size", type=int, default=64, help="minibatch size (default 64)")
    parser.add_argument("--hidden", type=int_list, default=THESIS_HIDDEN, help="hidden layer sizes (default 16,16,16)")
    parser.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate (default 1e-3)")
    parser.add_argument("--split-seed", type=int, default=0, help="seed of the single-object random split")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1: fastest here)")


@dataclass
class _Job:
    """One model to train: the parsed options, its training split, the trials' setting and the configuration."""

    args: argparse.Namespace
    train: Dataset
    setting: str
    config: TrainConfig


def _prepare(args: argparse.Namespace) -> _Job:
    data, setting = load_dataset(args, args.frame, args.source, args.study, args.split_seed)
    train = data.training()
    if len(train) == 0:
        raise UsageError("the input has no training samples from the actor's viewpoint (0 degrees)")
    try:
        config = TrainConfig(
            epochs=EPOCHS[data.layout.study] if args.epochs is None else args.epochs,
            batch_size=args.batch_size,
            lr=args.lr,
            seeds=args.seeds,
            hidden=args.hidden,
        )
    except ValueError as error:
        raise UsageError(str(error)) from None
    return _Job(args, train, setting, config)


def _fit(jobs: Sequence[_Job]) -> None:
    """Train every job's ensemble as one stack (``train_study``) and write each model file."""
    config = jobs[0].config
    for job in jobs:
        print(
            f"training {len(config.seeds)} seeds on {len(job.train)} samples ({job.train.layout.n_inputs} -> "
            f"{job.train.layout.n_outputs}, {job.train.frame}, {job.train.source}, {job.train.layout.study}), "
            f"{config.epochs} epochs"
        )
        if job.config != config or job.train.layout != jobs[0].train.layout:
            raise UsageError(f"models trained together need one layout and configuration: {job.args.out} differs")
    if len(jobs) > 1:
        print(f"all {len(jobs)} models as one stack of {len(jobs) * len(config.seeds)} members")
    bar = tqdm(total=config.epochs, desc="epochs", unit="epoch")

    def on_epoch(epoch: int, loss) -> None:
        bar.update()
        if epoch % 20 == 0 or epoch == config.epochs - 1:
            bar.set_postfix(loss=f"{loss.mean():.2e}", refresh=False)

    started = time.perf_counter()
    results = train_study([(job.train.X, job.train.Y) for job in jobs], config, on_epoch=on_epoch)
    bar.close()
    print(f"trained in {time.perf_counter() - started:.1f} s")
    for job, trained in zip(jobs, results, strict=True):
        train = job.train
        model = PredictorModel.from_training(
            trained, train.layout, train.frame, train.source, train.sha256(), len(train), job.setting
        )
        model.extra["split_seed"] = job.args.split_seed
        path = save_model(model, job.args.out)
        loss = trained.loss[-1]
        print(f"model: {path}; final scaled MSE {loss.min():.2e}..{loss.max():.2e}")


def run(args: argparse.Namespace) -> int:
    try:
        configure_torch(args.threads)
    except ValueError as error:
        raise UsageError(str(error)) from None
    _fit([_prepare(args)])
    return 0


def run_together(argvs: Sequence[list[str]]) -> int:
    """``af train`` for several argument lists at once, their models trained as one stack (``af experiment``
    trains a study's sources and frames so); every list must give the same layout and training options."""
    parser = argparse.ArgumentParser(prog="af train")
    add_arguments(parser)
    jobs = [_prepare(parser.parse_args(argv)) for argv in argvs]
    configure_torch(jobs[0].args.threads)
    _fit(jobs)
    return 0
