"""The thesis's network (fully connected, ReLU hidden layers) as one vectorised ensemble, and its scaler.

All members share the architecture and are evaluated together: layer ``l`` holds weights (S, in, out) and
biases (S, 1, out), and a batch (S, B, in) goes through ``torch.baddbmm``. Member ``s`` is initialised exactly
as ``torch.manual_seed(seeds[s])`` followed by building ``reference_network`` would initialise it (the
``nn.Linear`` default), so every member is the network that seed would give when trained alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

THESIS_SEEDS: tuple[int, ...] = (7, 13, 26, 32, 48, 56, 5, 357, 9, 845)
THESIS_HIDDEN: tuple[int, ...] = (16, 16, 16)


def configure_torch(threads: int = 1) -> None:
    """Process-wide torch settings for these small networks: ``threads`` intra-op threads (16-wide layers gain
    nothing from more, and on a busy machine two threads spinning on two cores made an epoch 100x slower), and
    flushing denormal floats to zero (late in training, tiny Adam states otherwise slow every step)."""
    if threads < 1:
        raise ValueError(f"threads must be at least 1, got {threads}")
    torch.set_num_threads(threads)
    torch.set_flush_denormal(True)


@dataclass(frozen=True)
class MinMaxScaler:
    """Per-column min-max scaling to [0, 1]; ``lo``, ``hi`` (D,) float64 fitted on the training set.

    A constant column (``hi == lo``) is only shifted, so that it maps to 0 instead of dividing by zero.
    """

    lo: np.ndarray
    hi: np.ndarray

    @classmethod
    def fit(cls, data: np.ndarray) -> MinMaxScaler:
        data = np.asarray(data, dtype=np.float64)
        if data.ndim != 2 or len(data) == 0:
            raise ValueError(f"cannot fit a scaler to an array of shape {data.shape}: expected (N>0, D)")
        return cls(data.min(axis=0), data.max(axis=0))

    @property
    def span(self) -> np.ndarray:
        span = self.hi - self.lo
        return np.where(span > 0, span, 1.0)

    def transform(self, data: np.ndarray) -> np.ndarray:
        """(..., D) raw -> (..., D) scaled, float32."""
        return ((np.asarray(data, dtype=np.float64) - self.lo) / self.span).astype(np.float32)

    def inverse(self, data: np.ndarray) -> np.ndarray:
        """(..., D) scaled -> (..., D) raw, float64."""
        return np.asarray(data, dtype=np.float64) * self.span + self.lo


def reference_network(n_inputs: int, n_outputs: int, hidden: Sequence[int] = THESIS_HIDDEN) -> nn.Sequential:
    """One member as a plain ``nn.Sequential`` (Linear, ReLU, ..., Linear), initialised from torch's global RNG."""
    sizes = [n_inputs, *hidden, n_outputs]
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class Ensemble(nn.Module):
    """``len(seeds)`` independent networks n_inputs -> hidden... -> n_outputs evaluated as one batch.

    ``forward(x)``: x (S, B, n_inputs) -> (S, B, n_outputs), member ``s`` on its own batch ``x[s]``.
    """

    def __init__(self, n_inputs: int, n_outputs: int, seeds: Sequence[int], hidden: Sequence[int] = THESIS_HIDDEN):
        super().__init__()
        if not seeds:
            raise ValueError("an ensemble needs at least one seed")
        self.seeds = tuple(int(s) for s in seeds)
        self.hidden = tuple(int(h) for h in hidden)
        self.n_inputs, self.n_outputs = n_inputs, n_outputs
        members = []
        with torch.random.fork_rng(devices=[]):  # seeding must not disturb the caller's global RNG
            for seed in self.seeds:
                torch.manual_seed(seed)
                network = reference_network(n_inputs, n_outputs, hidden)
                members.append([m for m in network if isinstance(m, nn.Linear)])
        # nn.Linear stores (out, in); the batched product wants (in, out).
        self.weights = nn.ParameterList(
            nn.Parameter(torch.stack([m[i].weight.detach().T for m in members]).contiguous())
            for i in range(len(members[0]))
        )
        self.biases = nn.ParameterList(
            nn.Parameter(torch.stack([m[i].bias.detach()[None, :] for m in members]).contiguous())
            for i in range(len(members[0]))
        )

    @property
    def size(self) -> int:
        return len(self.seeds)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        last = len(self.weights) - 1
        for i, (weight, bias) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = torch.baddbmm(bias, x, weight)
            if i < last:
                x = torch.relu(x)
        return x

    def predict(self, x: torch.Tensor) -> torch.Tensor:
        """The same input (B, n_inputs) through every member: (S, B, n_outputs), no gradient."""
        with torch.no_grad():
            return self.forward(x.unsqueeze(0).expand(self.size, -1, -1))

    def member_state(self, index: int) -> dict[str, torch.Tensor]:
        """Member ``index`` as a ``reference_network`` state dict (for comparison and export)."""
        state = {}
        for i, (weight, bias) in enumerate(zip(self.weights, self.biases, strict=True)):
            state[f"{2 * i}.weight"] = weight[index].detach().T.clone()
            state[f"{2 * i}.bias"] = bias[index, 0].detach().clone()
        return state

    def arrays(self) -> dict[str, np.ndarray]:
        """The parameters as float32 arrays by name (``w0``, ``b0``, ...), for the model file."""
        named = {}
        for i, (weight, bias) in enumerate(zip(self.weights, self.biases, strict=True)):
            named[f"w{i}"] = weight.detach().cpu().numpy().astype(np.float32)
            named[f"b{i}"] = bias.detach().cpu().numpy().astype(np.float32)
        return named

    def load_arrays(self, named: dict[str, np.ndarray]) -> None:
        """Inverse of :meth:`arrays`; raises ``ValueError`` naming a missing or mis-shaped array."""
        with torch.no_grad():
            for prefix, params in (("w", self.weights), ("b", self.biases)):
                for i, param in enumerate(params):
                    name = f"{prefix}{i}"
                    if name not in named:
                        raise ValueError(f"array {name!r} is missing")
                    if tuple(named[name].shape) != tuple(param.shape):
                        raise ValueError(f"array {name!r} has shape {named[name].shape}, expected {tuple(param.shape)}")
                    param.copy_(torch.from_numpy(np.ascontiguousarray(named[name], dtype=np.float32)))
