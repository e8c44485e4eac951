"""Self-observation training of the whole seed ensemble at once (thesis 4.6: MSE, Adam, min-max scaling).

Member ``s`` sees exactly what the network of seed ``seeds[s]`` trained alone would see: its own
``nn.Linear``-default initialisation from that seed, and its own shuffling per epoch from a generator seeded
with that seed. The ensemble loss is the sum of the members' MSE losses, so each member's gradient is its own
loss's gradient, and Adam is element-wise, so one optimiser over the stacked parameters steps every member
exactly as its own optimiser would. :func:`train_reference` is that lone network, for tests and benchmarks.

:func:`train_study` stacks the ensembles of several data sets of one layout (a study's sources and frames) into
one batch of members (``af_predictor.stack``, the step written out by hand; ``af_predictor.schedule``, which rows
each member sees): one step then advances every model of the study.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from torch import nn

from af_predictor.model import THESIS_HIDDEN, THESIS_SEEDS, Ensemble, MinMaxScaler, reference_network
from af_predictor.names import HELD_OUT_EVERY
from af_predictor.schedule import BatchSchedule
from af_predictor.stack import StackedMLP

EPOCHS = {"single": 4000, "multi": 5000}


@dataclass(frozen=True)
class TrainConfig:
    """Training options; the defaults are the thesis's (epochs per study in ``EPOCHS``)."""

    epochs: int = EPOCHS["single"]
    batch_size: int = 64
    lr: float = 1e-3
    seeds: tuple[int, ...] = THESIS_SEEDS
    hidden: tuple[int, ...] = THESIS_HIDDEN

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch_size < 1 or not self.lr > 0:
            raise ValueError(f"epochs, batch size and lr must be positive, got {self}")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be distinct and not empty, got {self.seeds}")
        if not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"hidden layer sizes must be positive, got {self.hidden}")

    def to_dict(self) -> dict:
        return {key: list(value) if isinstance(value, tuple) else value for key, value in asdict(self).items()}


@dataclass
class Trained:
    """A trained ensemble with the scalers fitted on its training set; ``loss`` (epochs, S) is the mean
    scaled training MSE of each member per epoch. Where held-out windows were given, ``held_out_mse`` (K, S, out)
    is each member's mean squared error per output in raw units on them after the epochs ``held_out_epochs``
    (K,), counted from 1; otherwise both are None."""

    ensemble: Ensemble
    x_scaler: MinMaxScaler
    y_scaler: MinMaxScaler
    config: TrainConfig
    loss: np.ndarray = field(repr=False)
    held_out_epochs: np.ndarray | None = field(default=None, repr=False)
    held_out_mse: np.ndarray | None = field(default=None, repr=False)


def shuffle_generators(seeds: Sequence[int]) -> list[torch.Generator]:
    """One generator per seed for the per-epoch sample order."""
    return [torch.Generator().manual_seed(int(seed)) for seed in seeds]


def train_ensemble(
    X: np.ndarray,
    Y: np.ndarray,
    config: TrainConfig = TrainConfig(),
    on_epoch: Callable[[int, np.ndarray], None] | None = None,
) -> Trained:
    """Train ``len(config.seeds)`` members on raw inputs ``X`` (N, in) and targets ``Y`` (N, out).

    ``on_epoch(epoch, loss)`` is called after each epoch with the members' mean losses (S,).
    """
    report = None if on_epoch is None else lambda epoch, loss: on_epoch(epoch, loss[0])
    return train_study([(X, Y)], config, report)[0]


def held_out_epochs(epochs: int, every: int = HELD_OUT_EVERY) -> np.ndarray:
    """(K,) the epochs (from 1) after which the held-out windows are evaluated: every ``every``-th and the last."""
    return np.unique(np.append(np.arange(every, epochs + 1, every), epochs))


def _held_out_mse(ensemble: Ensemble, y_scaler: MinMaxScaler, xs: torch.Tensor, Y: np.ndarray) -> np.ndarray:
    """(S, out) each member's mean squared error per output, raw units, on scaled inputs ``xs`` (N, in) with raw
    targets ``Y`` (N, out)."""
    outputs = y_scaler.inverse(ensemble.predict(xs).numpy())
    return ((outputs - Y) ** 2).mean(axis=1)


def train_study(
    datasets: Sequence[tuple[np.ndarray, np.ndarray]],
    config: TrainConfig = TrainConfig(),
    on_epoch: Callable[[int, np.ndarray], None] | None = None,
    held_out: Sequence[tuple[np.ndarray, np.ndarray] | None] | None = None,
    every: int = HELD_OUT_EVERY,
) -> list[Trained]:
    """Train one ensemble of ``len(config.seeds)`` members per data set ``(X (N_m, in), Y (N_m, out))``, all
    of them as one stacked batch; the data sets may differ in size but not in ``in`` and ``out``.

    Each result is what :func:`train_ensemble` on that data set alone gives (and each member what its seed
    alone gives). ``on_epoch(epoch, loss)`` is called after each epoch with the mean losses (M, S).
    ``held_out``: per data set its held-out windows ``(X (K_m, in), Y (K_m, out))`` or None; each given one is
    evaluated after the epochs of :func:`held_out_epochs` (``every``), which changes no training step.
    """
    arrays = [(np.asarray(X), np.asarray(Y)) for X, Y in datasets]
    if not arrays:
        raise ValueError("no data sets to train on")
    held_out = list(held_out) if held_out is not None else [None] * len(arrays)
    if len(held_out) != len(arrays):
        raise ValueError(f"{len(held_out)} held-out sets for {len(arrays)} data sets: expected one (or None) each")
    if every < 1:
        raise ValueError(f"held-out evaluations every {every} epochs: expected at least 1")
    for X, Y in arrays:
        if X.ndim != 2 or Y.ndim != 2 or len(X) != len(Y) or len(X) == 0:
            raise ValueError(f"training arrays have shapes {X.shape} and {Y.shape}: expected (N>0, in) and (N, out)")
        if (X.shape[1], Y.shape[1]) != (arrays[0][0].shape[1], arrays[0][1].shape[1]):
            raise ValueError(
                f"every data set of a study needs the same input and output sizes: got {X.shape[1]} -> "
                f"{Y.shape[1]} beside {arrays[0][0].shape[1]} -> {arrays[0][1].shape[1]}"
            )
    scalers = [(MinMaxScaler.fit(X), MinMaxScaler.fit(Y)) for X, Y in arrays]
    n_in, n_out = arrays[0][0].shape[1], arrays[0][1].shape[1]
    ensembles = [Ensemble(n_in, n_out, config.seeds, config.hidden) for _ in arrays]
    seeds = len(config.seeds)
    schedule = BatchSchedule([len(X) for X, _ in arrays], seeds, config.batch_size, n_out)
    stack = StackedMLP(
        (n_in, *config.hidden, n_out),
        [seeds] * len(arrays),
        schedule.rows,
        [torch.cat([e.weights[i].detach() for e in ensembles]) for i in range(len(ensembles[0].weights))],
        [torch.cat([e.biases[i].detach() for e in ensembles]) for i in range(len(ensembles[0].biases))],
        config.lr,
    )
    # every data set's scaled rows back to back, inputs and targets side by side; a member's rows index into its
    # own data set's block
    scaled = [np.hstack([xs.transform(X), ys.transform(Y)]) for (X, Y), (xs, ys) in zip(arrays, scalers, strict=True)]
    data = torch.from_numpy(np.concatenate(scaled))
    generators = [g for _ in arrays for g in shuffle_generators(config.seeds)]
    history = np.zeros((config.epochs, len(arrays), seeds))
    checks = held_out_epochs(config.epochs, every)
    check_index = {int(e): k for k, e in enumerate(checks)}
    tested = {
        m: (torch.from_numpy(scalers[m][0].transform(pair[0])), np.asarray(pair[1], dtype=np.float64))
        for m, pair in enumerate(held_out)
        if pair is not None
    }
    tested_mse = {m: np.zeros((len(checks), seeds, n_out)) for m in tested}
    losses = torch.zeros(schedule.steps, stack.size)
    step_losses, row_weights = list(losses), list(schedule.row_weight)
    with torch.no_grad():
        for epoch in range(config.epochs):
            for k, rows in enumerate(schedule.epoch_index(generators)):
                torch.index_select(data, 0, rows, out=stack.batch)
                stack.step(row_weights[k], schedule.groups[k], out=step_losses[k])
            history[epoch] = (losses * schedule.loss_factor).sum(dim=0).view(len(arrays), seeds).numpy()
            if on_epoch is not None:
                on_epoch(epoch, history[epoch])
            for m, (xs, Y) in tested.items() if epoch + 1 in check_index else ():
                ensembles[m].load_arrays(stack.arrays(m))
                tested_mse[m][check_index[epoch + 1]] = _held_out_mse(ensembles[m], scalers[m][1], xs, Y)
    results = []
    for m, (ensemble, (x_scaler, y_scaler)) in enumerate(zip(ensembles, scalers, strict=True)):
        ensemble.load_arrays(stack.arrays(m))
        trained = Trained(ensemble, x_scaler, y_scaler, config, history[:, m])
        if m in tested:
            trained.held_out_epochs, trained.held_out_mse = checks, tested_mse[m]
        results.append(trained)
    return results


def train_reference(xs: np.ndarray, ys: np.ndarray, seed: int, config: TrainConfig) -> nn.Sequential:
    """One network of ``seed`` trained alone, the plain way, on already scaled ``xs`` (N, in), ``ys`` (N, out)."""
    xs_t, ys_t = torch.from_numpy(np.asarray(xs, np.float32)), torch.from_numpy(np.asarray(ys, np.float32))
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        network = reference_network(xs_t.shape[1], ys_t.shape[1], config.hidden)
    optimiser = torch.optim.Adam(network.parameters(), lr=config.lr, fused=True)
    (generator,) = shuffle_generators([seed])
    loss_fn = nn.MSELoss()
    for _ in range(config.epochs):
        order = torch.randperm(len(xs_t), generator=generator)
        for start in range(0, len(xs_t), config.batch_size):
            index = order[start : start + config.batch_size]
            loss = loss_fn(network(xs_t[index]), ys_t[index])
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
    return network
