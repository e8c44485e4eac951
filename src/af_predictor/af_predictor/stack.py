"""The training step of a stack of MLPs written out by hand: forward, backward and Adam on preallocated buffers.

The stack holds ``S`` members, each a network in -> hidden... -> out with ReLU between the layers, grouped into
``M`` groups (one group per data set, its seeds). Layer ``l`` keeps weights ``(S, n_l, n_l+1)`` and biases
``(S, 1, n_l+1)``, views of one flat buffer (and their gradients of another), so a layer is one batched matrix
product per direction. A step is a fixed list of about 30 torch operations whatever ``S`` is, with no
allocation, where autograd, ``nn.Module`` calls and the optimiser spent most of a step on bookkeeping for these
18-16-16-16-12 networks: the arithmetic (the batched products) and the gathers of the batch rows are what is
left (docs/predictor.md).

Each member sees exactly what it would see alone:

- its batch rows come from its own index row; a member whose group has fewer samples (fewer or smaller batches)
  gets zero weight on the rows it lacks, so padding never reaches its loss or its gradient;
- the loss gradient is the MSE's, ``2 (prediction - target) / (b * out)`` for a batch of ``b`` rows;
- the backward pass is the one autograd would take (ReLU's backward is ``threshold_backward`` on its output);
- Adam is torch's fused Adam with one step count per group, and a group without a batch at this step is not
  stepped at all (its moments stay as they are, as they would for a network that has finished its epoch).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch


class StackedMLP:
    """Parameters, gradients, activations and optimiser of ``sum(group_sizes)`` members, for batches of up to
    ``batch_size`` rows.

    ``sizes`` (n_inputs, hidden..., n_outputs); ``weights`` and ``biases`` the initial values per layer,
    (S, n_l, n_l+1) and (S, 1, n_l+1), members of group ``g`` at ``group_slices[g]``.

    Memory is member-major: member ``s`` owns row ``s`` of ``flat`` (S, P), all its layers back to back, so a
    group is one contiguous block and one Adam tensor with its own step count; a layer is a view with batch
    stride P. Batched products write into contiguous buffers (torch falls back to one product per member for
    a strided output), from which the weight gradients are copied into their rows of ``flat_grad``.
    """

    def __init__(
        self,
        sizes: Sequence[int],
        group_sizes: Sequence[int],
        batch_size: int,
        weights: Sequence[torch.Tensor],
        biases: Sequence[torch.Tensor],
        lr: float,
        betas: tuple[float, float] = (0.9, 0.999),
        eps: float = 1e-8,
    ):
        self.sizes = tuple(int(n) for n in sizes)
        self.size = int(sum(group_sizes))
        self.batch_size = int(batch_size)
        bounds = [0]
        for count in group_sizes:
            bounds.append(bounds[-1] + int(count))
        self.group_slices = [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        S, B = self.size, self.batch_size
        pairs = list(zip(self.sizes[:-1], self.sizes[1:], strict=True))
        shapes = [(n_in, n_out) for n_in, n_out in pairs] + [(1, n_out) for _, n_out in pairs]
        width = sum(a * b for a, b in shapes)
        self.flat = torch.empty(S, width)
        self.flat_grad = torch.zeros(S, width)
        params, grads, offset = [], [], 0
        for rows, cols in shapes:
            params.append(self.flat[:, offset : offset + rows * cols].view(S, rows, cols))
            grads.append(self.flat_grad[:, offset : offset + rows * cols].view(S, rows, cols))
            offset += rows * cols
        for param, value in zip(params, [*weights, *biases], strict=True):
            param.copy_(value)
        layers = len(pairs)
        self.w, self.b = params[:layers], params[layers:]
        self.dw_rows, self.db = grads[:layers], grads[layers:]
        self.dw = [torch.empty(S, n_in, n_out) for n_in, n_out in pairs]
        self.w_t = [w.transpose(1, 2) for w in self.w]
        # the gathered batch: inputs and targets side by side, one row per member and batch row
        self.batch = torch.empty(S * B, self.sizes[0] + self.sizes[-1])
        self.x = self.batch.view(S, B, -1)[:, :, : self.sizes[0]]
        self.y = self.batch.view(S, B, -1)[:, :, self.sizes[0] :]
        # activations: every layer's output, hidden ones after their ReLU; delta: the loss gradient with respect
        # to each layer's output before its ReLU
        self.h = [torch.empty(S, B, n_out) for _, n_out in pairs]
        self.h_t = [a.transpose(1, 2) for a in [self.x, *self.h[:-1]]]
        self.delta = [torch.empty(S, B, n_out) for _, n_out in pairs]
        self.residual = torch.empty(S, B, self.sizes[-1])
        self._residual_rows, self._delta_rows = self.residual.view(S, -1), self.delta[-1].view(S, -1)
        # Adam: torch's fused kernel over one block per group, each with its own step count
        self.exp_avg = torch.zeros_like(self.flat)
        self.exp_avg_sq = torch.zeros_like(self.flat)
        self.steps = torch.zeros(len(self.group_slices))
        self.hyper = {"lr": lr, "beta1": betas[0], "beta2": betas[1], "eps": eps}
        self._adam_lists: dict[tuple[int, ...], tuple[list[torch.Tensor], ...]] = {}

    def _adam(self, groups: tuple[int, ...]) -> None:
        lists = self._adam_lists.get(groups)
        if lists is None:
            blocks = (self.flat, self.flat_grad, self.exp_avg, self.exp_avg_sq)
            lists = tuple([t[self.group_slices[g]] for g in groups] for t in blocks)
            lists += ([self.steps[g] for g in groups],)
            self._adam_lists[groups] = lists
        params, grads, exp_avgs, exp_avg_sqs, steps = lists
        torch._foreach_add_(steps, 1.0)
        torch._fused_adam_(
            params, grads, exp_avgs, exp_avg_sqs, [], steps,
            weight_decay=0.0, amsgrad=False, maximize=False, **self.hyper,
        )  # fmt: skip

    def step(self, row_weight: torch.Tensor, groups: tuple[int, ...], out: torch.Tensor) -> None:
        """One optimiser step on the batch already gathered into ``self.batch`` (S * B, in + out).

        ``row_weight`` (S, B, 1): ``2 / (b * out)`` on a member's ``b`` real rows, 0 elsewhere; ``groups``: the
        groups that have a batch at this step. Writes (S,) ``sum(residual**2 * row_weight)`` into ``out``: twice
        each member's batch MSE (0 for a member without a batch).
        """
        layers = len(self.w)
        inputs = self.x
        for i in range(layers):
            torch.baddbmm(self.b[i], inputs, self.w[i], out=self.h[i])
            if i < layers - 1:
                self.h[i].relu_()
            inputs = self.h[i]
        torch.sub(self.h[-1], self.y, out=self.residual)
        torch.mul(self.residual, row_weight, out=self.delta[-1])
        for i in range(layers - 1, -1, -1):
            torch.bmm(self.h_t[i], self.delta[i], out=self.dw[i])
            self.dw_rows[i].copy_(self.dw[i])
            torch.sum(self.delta[i], dim=1, keepdim=True, out=self.db[i])
            if i > 0:
                torch.bmm(self.delta[i], self.w_t[i], out=self.delta[i - 1])
                torch.ops.aten.threshold_backward.grad_input(
                    self.delta[i - 1], self.h[i - 1], 0.0, grad_input=self.delta[i - 1]
                )
        self._adam(groups)
        torch.linalg.vecdot(self._residual_rows, self._delta_rows, out=out)

    def arrays(self, group: int) -> dict[str, np.ndarray]:
        """The parameters of ``group``'s members as ``Ensemble.arrays`` names them (``w0``, ``b0``, ...)."""
        g = self.group_slices[group]
        named = {f"w{i}": w[g].numpy().copy() for i, w in enumerate(self.w)}
        return named | {f"b{i}": b[g].numpy().copy() for i, b in enumerate(self.b)}
