"""The view-adaptive baseline: a subnetwork regresses a rotation about z and a translation, applies them to the
egocentric window, and the thesis's MLP predicts from the turned window; trained end to end (after the
view-adaptive networks of Zhang et al., VA-RNN / VA-CNN, 2017-2019, with the thesis's MLP as the main network).

One ensemble member is a pair of networks of its seed. Inputs and targets are min-max scaled as for the other
kinds (the scalers live in the module, because the rotation acts on metres):

1. ``view``: scaled input (n_inputs) -> hidden ``VIEW_HIDDEN`` -> 5 numbers: a direction ``(a, b)`` whose angle
   ``theta = atan2(b, a)`` is the rotation (counter-clockwise about z) and a translation ``TRANSLATION_SCALE``
   times the other three, metres; it starts at the identity (direction (1, 0), no translation).
2. the window's samples ``p`` become ``R(theta) p + t`` and go, scaled again, with the object one-hot through
   the thesis's MLP;
3. the predicted effect, a displacement in the turned frame, is turned back by ``R(-theta)`` into the window's
   frame; the angle, object position and action need no turning.

Training is torch autograd with Adam on the sum of the members' MSE losses (each member's gradient is its own),
each member shuffling with its own seed's generator, as ``af_predictor.train`` does for the MLP kinds.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch
from torch import nn

from af_predictor.layout import Layout
from af_predictor.model import Ensemble, MinMaxScaler
from af_predictor.train import TrainConfig, Trained, shuffle_generators

VIEW_HIDDEN: tuple[int, ...] = (16, 16)
TRANSLATION_SCALE = 0.1
"""Metres per unit of the subnetwork's translation outputs."""
VIEW_PREFIX = "view_"
"""Prefix of the subnetwork's arrays in the model file (``view_w0``, ...)."""


class ViewAdaptiveEnsemble(nn.Module):
    """``len(seeds)`` view-adaptive members, with ``Ensemble``'s interface: ``forward`` (S, B, n_inputs) scaled
    -> (S, B, n_outputs) scaled, ``predict``, ``arrays`` and ``load_arrays``."""

    def __init__(
        self,
        layout: Layout,
        seeds: Sequence[int],
        hidden: Sequence[int],
        x_scaler: MinMaxScaler,
        y_scaler: MinMaxScaler,
    ):
        super().__init__()
        self.layout = layout
        self.mlp = Ensemble(layout.n_inputs, layout.n_outputs, seeds, hidden)
        self.view = Ensemble(layout.n_inputs, 5, seeds, VIEW_HIDDEN)
        with torch.no_grad():  # start at the identity, so that training starts from the plain EF network
            self.view.weights[-1].mul_(0.01)
            self.view.biases[-1].zero_()
            self.view.biases[-1][..., 0] = 1.0
        hand, effect = layout.hand, layout.effect
        self.register_buffer("x_lo", torch.tensor(x_scaler.lo[hand], dtype=torch.float32).view(layout.window, 3))
        self.register_buffer("x_span", torch.tensor(x_scaler.span[hand], dtype=torch.float32).view(layout.window, 3))
        self.register_buffer("y_lo", torch.tensor(y_scaler.lo[effect], dtype=torch.float32))
        self.register_buffer("y_span", torch.tensor(y_scaler.span[effect], dtype=torch.float32))

    @property
    def seeds(self) -> tuple[int, ...]:
        return self.mlp.seeds

    @property
    def size(self) -> int:
        return self.mlp.size

    def view_transform(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """cos, sin (S, B, 1) of the regressed rotation and the translation (S, B, 3), metres, of scaled ``x``."""
        out = self.view(x)
        norm = torch.sqrt(out[..., 0:1] ** 2 + out[..., 1:2] ** 2 + 1e-12)
        return out[..., 0:1] / norm, out[..., 1:2] / norm, TRANSLATION_SCALE * out[..., 2:5]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        layout = self.layout
        cos, sin, shift = self.view_transform(x)
        hand = x[..., layout.hand].unflatten(-1, (layout.window, 3)) * self.x_span + self.x_lo  # (S, B, W, 3) m
        c, s = cos.unsqueeze(-1), sin.unsqueeze(-1)
        px, py = hand[..., 0:1], hand[..., 1:2]
        turned = torch.cat([c * px - s * py, s * px + c * py, hand[..., 2:3]], dim=-1) + shift.unsqueeze(-2)
        scaled = ((turned - self.x_lo) / self.x_span).flatten(-2)
        y = self.mlp(torch.cat([scaled, x[..., layout.hand.stop :]], dim=-1))
        effect = y[..., layout.effect] * self.y_span + self.y_lo  # in the turned frame, m
        ex, ey = effect[..., 0:1], effect[..., 1:2]
        back = torch.cat([cos * ex + sin * ey, -sin * ex + cos * ey, effect[..., 2:3]], dim=-1)
        return torch.cat([(back - self.y_lo) / self.y_span, y[..., layout.effect.stop :]], dim=-1)

    def predict(self, x: torch.Tensor) -> torch.Tensor:
        """The same input (B, n_inputs) through every member: (S, B, n_outputs), no gradient."""
        with torch.no_grad():
            return self.forward(x.unsqueeze(0).expand(self.size, -1, -1))

    def rotation_deg(self, x: torch.Tensor) -> np.ndarray:
        """The rotation (S, B) in degrees each member applies to the scaled inputs ``x`` (B, n_inputs)."""
        with torch.no_grad():
            cos, sin, _ = self.view_transform(x.unsqueeze(0).expand(self.size, -1, -1))
        return np.degrees(np.arctan2(sin[..., 0].numpy(), cos[..., 0].numpy()))

    def arrays(self) -> dict[str, np.ndarray]:
        """The MLP's arrays (``w0``, ``b0``, ...) and the subnetwork's (``view_w0``, ...), float32."""
        return self.mlp.arrays() | {VIEW_PREFIX + name: a for name, a in self.view.arrays().items()}

    def load_arrays(self, named: dict[str, np.ndarray]) -> None:
        """Inverse of :meth:`arrays`; raises ``ValueError`` naming a missing or mis-shaped array."""
        self.mlp.load_arrays({k: v for k, v in named.items() if not k.startswith(VIEW_PREFIX)})
        self.view.load_arrays({k[len(VIEW_PREFIX) :]: v for k, v in named.items() if k.startswith(VIEW_PREFIX)})


def view_array_shapes(layout: Layout, seeds: int) -> dict[str, tuple[int, ...]]:
    """The shapes of the subnetwork's arrays in a model file of ``seeds`` members, by name."""
    sizes = [layout.n_inputs, *VIEW_HIDDEN, 5]
    shapes = {}
    for i in range(len(sizes) - 1):
        shapes[f"{VIEW_PREFIX}w{i}"] = (seeds, sizes[i], sizes[i + 1])
        shapes[f"{VIEW_PREFIX}b{i}"] = (seeds, 1, sizes[i + 1])
    return shapes


def train_view_adaptive(
    X: np.ndarray,
    Y: np.ndarray,
    layout: Layout,
    config: TrainConfig | None = None,
    on_epoch: Callable[[int, np.ndarray], None] | None = None,
) -> Trained:
    """Train ``len(config.seeds)`` view-adaptive members on raw inputs ``X`` (N, n_inputs) and targets ``Y``
    (N, n_outputs) of ``layout`` (``config`` None: the thesis's); ``on_epoch(epoch, loss)`` after each epoch
    with the members' mean losses (S,)."""
    config = TrainConfig() if config is None else config
    X, Y = np.asarray(X), np.asarray(Y)
    if X.ndim != 2 or Y.ndim != 2 or len(X) != len(Y) or len(X) == 0:
        raise ValueError(f"training arrays have shapes {X.shape} and {Y.shape}: expected (N>0, in) and (N, out)")
    x_scaler, y_scaler = MinMaxScaler.fit(X), MinMaxScaler.fit(Y)
    network = ViewAdaptiveEnsemble(layout, config.seeds, config.hidden, x_scaler, y_scaler)
    data = torch.from_numpy(np.hstack([x_scaler.transform(X), y_scaler.transform(Y)]))
    n_in, n = X.shape[1], len(X)
    generators = shuffle_generators(config.seeds)
    optimiser = torch.optim.Adam(network.parameters(), lr=config.lr, fused=True)
    history = np.zeros((config.epochs, network.size))
    for epoch in range(config.epochs):
        order = torch.stack([torch.randperm(n, generator=g) for g in generators])  # (S, N)
        total = torch.zeros(network.size)
        for start in range(0, n, config.batch_size):
            batch = data[order[:, start : start + config.batch_size]]  # (S, b, in + out)
            loss = ((network(batch[..., :n_in]) - batch[..., n_in:]) ** 2).mean(dim=(1, 2))  # (S,)
            optimiser.zero_grad(set_to_none=True)
            loss.sum().backward()
            optimiser.step()
            total += loss.detach() * batch.shape[1]
        history[epoch] = (total / n).numpy()
        if on_epoch is not None:
            on_epoch(epoch, history[epoch])
    return Trained(network, x_scaler, y_scaler, config, history)
