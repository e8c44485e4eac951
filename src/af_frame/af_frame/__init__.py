"""Action Frame and egocentric frame construction (pure numpy) and the transformer node.

The library modules import numpy only (no rclpy): :mod:`af_frame.frames` builds frames, :mod:`af_frame.windows`
cuts network input windows as :mod:`af_frame.settings` says, :mod:`af_frame.samples` handles missing and noisy
samples, :mod:`af_frame.observers` holds the viewpoint geometry, :mod:`af_frame.assembly` turns per-tick
detections into windows, and :mod:`af_frame.synthetic` makes test trajectories. :mod:`af_frame.transformer_node` is
the ROS adapter.
"""

from af_frame.errors import (
    DegenerateVelocityError,
    FrameError,
    MissingSamplesError,
    NoEntryError,
    TooShortError,
)
from af_frame.frames import Frame, action_frame, effect_in_frame, egocentric_frame, vicinity_entry
from af_frame.observers import ObserverView, observer_rotation, observer_views, to_observer_frame
from af_frame.samples import fill_short_gaps, object_origin
from af_frame.settings import WindowSettings
from af_frame.windows import FrameWindows, Window, frame_windows, window

__all__ = [
    "DegenerateVelocityError",
    "Frame",
    "FrameError",
    "FrameWindows",
    "MissingSamplesError",
    "NoEntryError",
    "ObserverView",
    "TooShortError",
    "Window",
    "WindowSettings",
    "action_frame",
    "effect_in_frame",
    "egocentric_frame",
    "fill_short_gaps",
    "frame_windows",
    "object_origin",
    "observer_rotation",
    "observer_views",
    "to_observer_frame",
    "vicinity_entry",
    "window",
]
