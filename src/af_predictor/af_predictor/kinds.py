"""The predictor's frame kinds: the thesis's AF and EF, and the baselines made from the same windows.

Every kind is made from one of the two windows the transformer node publishes (its ``base``: ``af`` or ``ef``),
so every kind has a window exactly where its base has one and all kinds are compared on the same trials:

- ``af`` (base af): the Action Frame (thesis 4.5);
- ``ef`` (base ef): the egocentric frame (thesis 4.7.1);
- ``ef-rot`` (base ef): the EF, each training window replaced by ``AUGMENT_COPIES`` copies turned by random
  angles about z (what observers around the table would see);
- ``hand-af`` (base af): the AF's axes with the origin at the hand at the vicinity entry;
- ``pca`` (base ef): x along the window's own principal horizontal direction (``af_frame.canonical``);
- ``view-adaptive`` (base ef): the EF window turned and shifted by a learned subnetwork before the thesis's MLP,
  trained end to end on the augmented windows of ``ef-rot`` (``af_predictor.view_adaptive``).

The effect target is a displacement in the window's frame, so it turns with the window; the action angle and the
object position are world-frame parameters of the actor's action and stay as they are.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # numpy is imported where it is used: 'af train --help' reads the kinds' names from here
    import numpy as np

    from af_predictor.dataset import Dataset, Record


@dataclass(frozen=True)
class FrameKind:
    """One frame kind: its ``name``, the transformer window it is made from (``base``), whether its training
    windows are augmented by random rotations about z, whether a subnetwork learns the frame, and whether the
    first samples of its window are a window of that kind themselves (``early``: then early recognition is
    causal; a frame made from the whole window is not)."""

    name: str
    base: str
    augment: bool = False
    learned: bool = False
    early: bool = True


KINDS: dict[str, FrameKind] = {
    k.name: k
    for k in (
        FrameKind("af", "af"),
        FrameKind("ef", "ef"),
        FrameKind("ef-rot", "ef", augment=True),
        FrameKind("hand-af", "af"),
        FrameKind("pca", "ef", early=False),  # the principal direction comes from the whole window
        FrameKind("view-adaptive", "ef", augment=True, learned=True, early=False),
    )
}
FRAME_KINDS: tuple[str, ...] = tuple(KINDS)
VIEW_ADAPTIVE = "view-adaptive"
AUGMENT_COPIES = 8
"""Rotated copies of each training window of an augmented kind (angles uniform in [0, 360) degrees)."""
AUGMENT_SEED = 0


def kind(name: str) -> FrameKind:
    """The frame kind ``name``; ``ValueError`` naming the kinds there are for another name."""
    if name not in KINDS:
        raise ValueError(f"unknown frame kind {name!r}: expected one of {', '.join(FRAME_KINDS)}")
    return KINDS[name]


def window_in(name: str, hand: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The base window ``hand`` (W, 3) of kind ``name``'s base, in kind ``name``'s frame, and the rotation
    (3, 3) from the base frame into it (a displacement ``v`` of the base frame is ``rotation @ v`` there).
    Raises ``af_frame.FrameError`` (a ``ValueError``) where the window defines no such frame."""
    import numpy as np

    from af_frame.canonical import hand_centred, principal_rotation

    kind(name)
    hand = np.asarray(hand, dtype=float)
    if name == "hand-af":
        return hand_centred(hand), np.eye(3)
    if name == "pca":
        rotation = principal_rotation(hand)
        return hand @ rotation.T, rotation
    return hand, np.eye(3)


def derive(record: Record, name: str) -> Record:
    """``record`` (of kind ``name``'s base) as a record of kind ``name``: its window and effect in that frame."""
    base = kind(name).base
    if record.frame_kind != base:
        raise ValueError(f"a {name} record is made from a {base} window, got a {record.frame_kind} one")
    import numpy as np

    hand, rotation = window_in(name, record.hand)
    return replace(record, frame_kind=name, hand=hand, effect=rotation @ np.asarray(record.effect, dtype=float))


def rotate_about_z(vectors: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """``vectors`` (N, ..., 3) each turned by its angle ``angles`` (N,) radians about z (counter-clockwise)."""
    import numpy as np

    vectors = np.asarray(vectors, dtype=np.float64)
    shape = (len(angles),) + (1,) * (vectors.ndim - 2)
    c, s = np.cos(angles).reshape(shape), np.sin(angles).reshape(shape)
    x, y = vectors[..., 0], vectors[..., 1]
    return np.stack([c * x - s * y, s * x + c * y, vectors[..., 2]], axis=-1)


def augmented(data: Dataset, copies: int = AUGMENT_COPIES, seed: int = AUGMENT_SEED) -> Dataset:
    """``data`` with each sample replaced by ``copies`` copies turned by random angles about z through the
    object: the windows and effects an observer at that angle would see in its egocentric frame (the action
    angle, object position and object type stay). Angles from ``numpy.random.default_rng(seed)``."""
    if copies < 1:
        raise ValueError(f"copies must be at least 1, got {copies}")
    import numpy as np

    layout, n = data.layout, len(data)
    angles = np.random.default_rng(seed).uniform(0.0, 2.0 * np.pi, size=n * copies)
    X, Y = np.repeat(data.X, copies, axis=0), np.repeat(data.Y, copies, axis=0)
    hand = X[:, layout.hand].reshape(n * copies, layout.window, 3)
    X[:, layout.hand] = rotate_about_z(hand, angles).reshape(n * copies, -1)
    Y[:, layout.effect] = rotate_about_z(Y[:, layout.effect], angles)
    fields = ("trial_id", "viewpoint_deg", "action", "object", "split")
    return replace(data, X=X, Y=Y, **{name: np.repeat(getattr(data, name), copies) for name in fields})
