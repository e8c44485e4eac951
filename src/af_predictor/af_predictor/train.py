"""Self-observation training of the whole seed ensemble at once (thesis 4.6: MSE, Adam, min-max scaling).

Member ``s`` sees exactly what the network of seed ``seeds[s]`` trained alone would see: its own
``nn.Linear``-default initialisation from that seed, and its own shuffling per epoch from a generator seeded
with that seed. The ensemble loss is the sum of the members' MSE losses, so each member's gradient is its own
loss's gradient, and Adam is element-wise, so one optimiser over the stacked parameters steps every member
exactly as its own optimiser would. :func:`train_reference` is that lone network, for tests and benchmarks.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from torch import nn

from af_predictor.model import THESIS_HIDDEN, THESIS_SEEDS, Ensemble, MinMaxScaler, reference_network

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
    scaled training MSE of each member per epoch."""

    ensemble: Ensemble
    x_scaler: MinMaxScaler
    y_scaler: MinMaxScaler
    config: TrainConfig
    loss: np.ndarray = field(repr=False)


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
    X, Y = np.asarray(X), np.asarray(Y)
    if X.ndim != 2 or Y.ndim != 2 or len(X) != len(Y) or len(X) == 0:
        raise ValueError(f"training arrays have shapes {X.shape} and {Y.shape}: expected (N>0, in) and (N, out)")
    x_scaler, y_scaler = MinMaxScaler.fit(X), MinMaxScaler.fit(Y)
    xs = torch.from_numpy(x_scaler.transform(X))
    ys = torch.from_numpy(y_scaler.transform(Y))
    ensemble = Ensemble(X.shape[1], Y.shape[1], config.seeds, config.hidden)
    # fused: one kernel per step instead of a Python loop over parameters (same update up to rounding)
    optimiser = torch.optim.Adam(ensemble.parameters(), lr=config.lr, fused=True)
    generators = shuffle_generators(config.seeds)
    n, size = len(xs), ensemble.size
    history = np.zeros((config.epochs, size))
    for epoch in range(config.epochs):
        order = torch.stack([torch.randperm(n, generator=g) for g in generators])  # (S, N)
        total = torch.zeros(size)
        for start in range(0, n, config.batch_size):
            index = order[:, start : start + config.batch_size]  # (S, B)
            batch_loss = ((ensemble(xs[index]) - ys[index]) ** 2).mean(dim=(1, 2))  # (S,)
            optimiser.zero_grad(set_to_none=True)
            batch_loss.sum().backward()
            optimiser.step()
            total += batch_loss.detach() * index.shape[1]
        history[epoch] = (total / n).numpy()
        if on_epoch is not None:
            on_epoch(epoch, history[epoch])
    return Trained(ensemble, x_scaler, y_scaler, config, history)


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
