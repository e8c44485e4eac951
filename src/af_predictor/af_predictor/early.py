"""Early recognition: a prediction after 1, 2, ... samples past the vicinity entry, before the window is full.

One network per prefix length (not one network with a mask): the ensemble that sees ``k`` samples is the
thesis's MLP with the inputs of the first ``k`` window samples (and the object one-hot), trained on the same
training windows cut to their first ``k`` samples, with the same seeds and settings; the full window (``k`` =
``layout.window``) is the model itself. A prediction after ``k`` samples therefore cannot depend on a later
sample (causal by construction). A mask would share one network between the prefix lengths but change the
thesis's network for the full window, which the AF/EF comparison rests on; five small networks cost about five
times the training time of one (af_predictor.stack trains each prefix length's models as one stack).

The pca and view-adaptive kinds have no early ensembles: their frame comes from the whole window, so a prefix
of it would depend on the samples after it.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from af_predictor.layout import Layout

if TYPE_CHECKING:
    from af_predictor.dataset import Dataset
    from af_predictor.modelfile import PredictorModel


def prefix_layout(layout: Layout, k: int) -> Layout:
    """``layout`` with windows of the first ``k`` samples (1 <= k <= layout.window)."""
    if not 1 <= k <= layout.window:
        raise ValueError(f"a prefix has 1 to {layout.window} samples, got {k}")
    return replace(layout, window=k)


def prefix_inputs(layout: Layout, X: np.ndarray, k: int) -> np.ndarray:
    """Inputs (N, layout.n_inputs) of full windows -> the inputs (N, prefix_layout(layout, k).n_inputs) of their
    first ``k`` samples: the hand columns of those samples and the object one-hot."""
    prefix_layout(layout, k)
    X = np.asarray(X)
    return np.concatenate([X[:, : 3 * k], X[:, layout.hand.stop :]], axis=1)


def prefix_dataset(data: Dataset, k: int) -> Dataset:
    """``data`` with every window cut to its first ``k`` samples (targets and metadata unchanged)."""
    return replace(data, layout=prefix_layout(data.layout, k), X=prefix_inputs(data.layout, data.X, k))


def prefix_lengths(layout: Layout) -> tuple[int, ...]:
    """The prefix lengths an early-recognition model trains ensembles for: 1 .. window - 1."""
    return tuple(range(1, layout.window))


def early_outputs(model: PredictorModel, X: np.ndarray) -> dict[int, np.ndarray]:
    """Every member's outputs (S, N, out) after ``k`` samples, by ``k`` (the model's prefix lengths and its full
    window), from full-window inputs ``X`` (N, n_inputs): the ensemble of ``k`` sees only the first ``k``."""
    from af_predictor.predict import member_outputs

    outputs = {k: member_outputs(sub, prefix_inputs(model.layout, X, k)) for k, sub in sorted(model.prefixes.items())}
    outputs[model.layout.window] = member_outputs(model, X)
    return outputs
