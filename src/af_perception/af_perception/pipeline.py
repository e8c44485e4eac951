"""Perception of a whole trial without ROS: render every observer camera at every sample and detect.

The same library calls as the camera and detector nodes (scene mirror, renderer, one
:class:`~af_perception.observer_detector.ObserverDetector` per observer with the detector node's defaults, observer
transform), so offline numbers are the graph's numbers.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from af_perception import camera as camera_model
from af_perception.names import SOURCES
from af_perception.observer_detector import ObserverDetector, check_perception
from af_perception.render import Renderer
from af_perception.scene import SimScene
from af_perception.sensor import check_sensor, measure, sensor_rng
from af_perception.thesis_detector import PLACEHOLDER_STATUS


@dataclass(frozen=True, eq=False)
class ViewpointPerception:
    """One observer's view of one trial, observer frame, metres; ``T`` samples.

    ``hand`` and ``object`` (T, 3) are the perceived positions (NaN rows where not visible, or the thesis
    detector's placeholder), ``*_truth`` (T, 3) the simulator's positions in the same frame, ``*_visible`` (T,)
    bool (seen: false for a placeholder) and ``*_pixels`` (T,) blob sizes.
    """

    viewpoint_deg: int
    source: str
    hand: np.ndarray
    object: np.ndarray
    hand_truth: np.ndarray
    object_truth: np.ndarray
    hand_visible: np.ndarray
    object_visible: np.ndarray
    hand_pixels: np.ndarray
    object_pixels: np.ndarray

    def errors(self, target: str) -> np.ndarray:
        """(T,) distance between perceived and simulator position of ``target`` (hand|object), m; NaN if unseen
        (a placeholder included)."""
        distance = np.linalg.norm(getattr(self, target) - getattr(self, f"{target}_truth"), axis=1)
        return np.where(getattr(self, f"{target}_visible"), distance, np.nan)

    def to_json(self) -> dict:
        def rows(array):
            return [None if not np.isfinite(row).all() else row.tolist() for row in array]

        return {
            "viewpoint_deg": self.viewpoint_deg,
            "source": self.source,
            "frame": "observer (levelled, z up), m",
            "hand": rows(self.hand),
            "object": rows(self.object),
            "hand_truth": self.hand_truth.tolist(),
            "object_truth": self.object_truth.tolist(),
            "hand_visible": self.hand_visible.tolist(),
            "object_visible": self.object_visible.tolist(),
            "hand_pixels": self.hand_pixels.tolist(),
            "object_pixels": self.object_pixels.tolist(),
        }


def perceive_trial(
    scene: SimScene,
    result,
    viewpoints: Iterable[int],
    source: str = "depth",
    downsample: int = camera_model.DEFAULT_DOWNSAMPLE,
    follow_head: bool = True,
    perception: str = "model",
    sensor: str = "ideal",
    sensor_seed: int = 0,
) -> dict[int, ViewpointPerception]:
    """Every viewpoint's perception of ``result`` (an :class:`af_sim.trial.TrialResult`), keyed by viewpoint.

    ``source`` "depth" renders and detects; "sim" transforms the simulator positions (always visible).
    ``follow_head``: viewpoint 0's camera rides on the actor's head (:meth:`SimScene.camera_poses`).
    ``perception``: one of :data:`~af_perception.names.PERCEPTIONS`; ``sensor``: the depth sensor
    profile (:mod:`af_perception.sensor`), its noise drawn per (``sensor_seed``, the trial's seed, sample,
    viewpoint).
    """
    if source not in SOURCES:
        raise ValueError(f"source must be one of {', '.join(SOURCES)}, got {source!r}")
    check_perception(perception)
    check_sensor(sensor)
    viewpoints = list(viewpoints)
    hand_world = np.asarray(result.hand, dtype=float)
    object_world = np.asarray(result.object_positions, dtype=float)
    steps = len(hand_world)
    truth = {vp: (scene.geometry.world_to_observer(hand_world, vp),
                  scene.geometry.world_to_observer(object_world, vp)) for vp in viewpoints}  # fmt: skip
    shape = (len(viewpoints), steps)
    found = {name: np.full((*shape, 3), np.nan) for name in ("hand", "object")}
    visible = {name: np.zeros(shape, bool) for name in ("hand", "object")}
    pixels = {name: np.zeros(shape, np.int64) for name in ("hand", "object")}
    if source == "sim":
        for i, vp in enumerate(viewpoints):
            found["hand"][i], found["object"][i] = truth[vp]
            visible["hand"][i] = visible["object"][i] = True
    else:
        camera = camera_model.kinect(downsample)
        renderer = Renderer(scene.client, camera)
        detectors = [ObserverDetector(scene.study, perception) for _ in viewpoints]
        for t in range(steps):
            orientation = result.object_orientations[t]
            scene.apply(result.joint_names, result.joints[t], result.spec.object_type, (object_world[t], orientation))
            now_s = t * result.spec.sample_period
            for i, vp in enumerate(viewpoints):
                in_world, in_observer = scene.camera_poses(vp, follow_head)
                image = renderer.render(in_world)
                depth = measure(image.depth, camera, sensor, sensor_rng(sensor_seed, result.spec.seed, t, vp))
                detections = detectors[i].detect(
                    image.rgb, depth, camera, in_observer, now_s, object_type=result.spec.object_type
                )
                for name, detection in detections.items():
                    found[name][i, t] = detection.position
                    visible[name][i, t] = detection.visible and detection.status != PLACEHOLDER_STATUS
                    pixels[name][i, t] = detection.pixels
    return {
        vp: ViewpointPerception(
            vp,
            source,
            found["hand"][i],
            found["object"][i],
            truth[vp][0],
            truth[vp][1],
            visible["hand"][i],
            visible["object"][i],
            pixels["hand"][i],
            pixels["object"][i],
        )
        for i, vp in enumerate(viewpoints)
    }
