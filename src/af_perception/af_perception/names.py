"""af_perception's choices and defaults (standard library only).

The node declarations (:mod:`af_perception.camera_declaration`, :mod:`af_perception.detector_declaration`) and
command lines take them from here without importing OpenCV, numba or pybullet."""

from __future__ import annotations

HsvBand = tuple[tuple[int, int, int], tuple[int, int, int]]
"""``((h_low, s_low, v_low), (h_high, s_high, v_high))`` in OpenCV's HSV (H 0..180, S and V 0..255)."""

RED_BANDS: tuple[HsvBand, ...] = (((0, 120, 60), (10, 255, 255)), ((170, 120, 60), (180, 255, 255)))
GREEN_BANDS: tuple[HsvBand, ...] = (((40, 120, 60), (85, 255, 255)),)
WRIST_BANDS: tuple[HsvBand, ...] = (((100, 4, 40), (140, 40, 170)),)
"""af_sim's dark grey (0.45, 0.45, 0.47): a faint blue that the robot's white and light grey parts, the table and
the floor (all exactly neutral, saturation 0) do not have."""
MIN_BLOB_PIXELS = 4
"""Connected colour regions smaller than this are noise."""

SHAPE_KINDS = ("none", "sphere", "vertical_cylinder", "horizontal_cylinder")
"""The object shape priors of :mod:`af_perception.shapes`."""

SOURCES = ("depth", "sim")
"""What a detector detects from: ``depth``, colour blobs in RGB-D images; ``sim``, the simulator's ground truth."""

PERCEPTIONS = ("model", "thesis")
"""``model``: the detector with shape priors and the hand model (:mod:`af_perception.detector`); ``thesis``: the
thesis's closest point per blob (:mod:`af_perception.thesis_detector`)."""

OBJECT_MEMORY_S = 2.0
"""Seconds the object's last seen position picks the acting hand (:class:`af_perception.detector.ObjectMemory`)."""

SENSORS = ("kinect", "ideal")
DEFAULT_SENSOR = "kinect"

DEFAULT_DOWNSAMPLE = 4
"""Default down-sampling factor (160 x 120); docs/perception.md has the error-versus-cost measurements."""
