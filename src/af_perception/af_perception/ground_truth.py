"""The ``sim`` source: simulator positions through the same observer transform the depth detector uses."""

from __future__ import annotations

import numpy as np

from af_perception.detection import Detection
from af_perception.geometry import ObserverGeometry


def ground_truth(
    geometry: ObserverGeometry, viewpoint_deg: float, hand_world: np.ndarray, object_world: np.ndarray
) -> dict[str, Detection]:
    """Hand and object world positions (3,) as seen by the observer at ``viewpoint_deg``: always visible, 0 pixels."""
    points = geometry.world_to_observer(np.stack([hand_world, object_world]).astype(float), viewpoint_deg)
    nan = (float("nan"), float("nan"))
    return {name: Detection(True, point, 0, 0, nan) for name, point in zip(("hand", "object"), points, strict=True)}
