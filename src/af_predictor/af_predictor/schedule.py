"""Which rows every member of a stacked training run sees at each step of an epoch.

Group ``m`` (one data set, ``seeds`` members) has ``n_m`` samples; its data sit at rows ``offset_m ..
offset_m + n_m`` of the stacked arrays. Alone, a member of group ``m`` would take ``ceil(n_m / B)`` steps per
epoch over its own shuffled order, the last one on the remaining ``n_m mod B`` rows. Stacked, the epoch has as
many steps as the largest group needs; at step ``k`` a member gets exactly the rows it would get alone, and the
rows it lacks (a short last batch, or no batch at all) are filled with its first row and weighted 0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch


class BatchSchedule:
    """The fixed part of every epoch's schedule for groups of ``n_samples`` (M,) samples, ``seeds`` members
    each, batches of ``batch_size`` and ``n_outputs`` targets per row.

    - ``rows``: the rows of every step's batch, R = ``batch_size`` (or the largest group's size when that is
      smaller: one batch per epoch);
    - ``row_weight`` (K, S, R, 1) float32: ``2 / (b * n_outputs)`` on the ``b`` real rows of a member's batch
      at step ``k`` (the MSE's gradient factor), 0 on the others;
    - ``groups[k]``: the groups that have a batch at step ``k``;
    - ``loss_factor`` (K, S) float32: ``b / (2 n_m)``, turning ``sum(residual**2 * row_weight)`` of each step
      into that batch's share of the member's epoch mean loss.
    """

    def __init__(self, n_samples: Sequence[int], seeds: int, batch_size: int, n_outputs: int):
        self.n_samples = np.asarray(n_samples, dtype=np.int64)
        if self.n_samples.ndim != 1 or len(self.n_samples) == 0 or self.n_samples.min() < 1:
            raise ValueError(f"every group needs at least one sample, got {list(n_samples)}")
        self.seeds, self.batch_size = int(seeds), int(batch_size)
        B = self.batch_size
        steps_of = [math.ceil(n / B) for n in self.n_samples]
        self.steps = max(steps_of)
        self.rows = min(B, int(self.n_samples.max()))
        self.offsets = np.concatenate([[0], np.cumsum(self.n_samples)[:-1]])
        # per member: its group's sample count and row offset
        self.member_n = np.repeat(self.n_samples, self.seeds)
        self.member_offset = np.repeat(self.offsets, self.seeds)
        S, K = len(self.member_n), self.steps
        rows = np.clip(self.member_n[None, :] - np.arange(K)[:, None] * B, 0, B)  # (K, S): real rows b
        weight = np.zeros((K, S, self.rows, 1), dtype=np.float32)
        for k in range(K):
            for s in range(S):
                if rows[k, s]:
                    weight[k, s, : rows[k, s]] = np.float32(2.0 / (rows[k, s] * n_outputs))
        self.row_weight = torch.from_numpy(weight)
        self.loss_factor = torch.from_numpy((rows / (2.0 * self.member_n[None, :])).astype(np.float32))
        self.groups = [tuple(m for m, n in enumerate(steps_of) if k < n) for k in range(K)]

    def epoch_index(self, generators: Sequence[torch.Generator]) -> list[torch.Tensor]:
        """Per step ``k``, the (S * R,) int64 rows of the stacked arrays, member after member, for one epoch;
        member ``s`` draws its order from ``generators[s]`` (one ``randperm`` of its group's samples, as alone)."""
        S, K, R = len(self.member_n), self.steps, self.rows
        if len(generators) != S:
            raise ValueError(f"expected {S} generators (one per member), got {len(generators)}")
        index = torch.from_numpy(self.member_offset).unsqueeze(1).repeat(1, K * R)  # (S, K*R): pads at row 0
        for m, (n, offset) in enumerate(zip(self.n_samples.tolist(), self.offsets.tolist(), strict=True)):
            members = range(m * self.seeds, (m + 1) * self.seeds)
            orders = torch.stack([torch.randperm(n, generator=generators[s]) for s in members])
            index[members.start : members.stop, :n] = orders + offset
        return list(index.view(S, K, R).transpose(0, 1).reshape(K, S * R))
