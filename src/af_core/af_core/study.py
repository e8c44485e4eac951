"""The study vocabulary: the names of the studies, settings, actions and objects (standard library only).

The simulator, the predictor, the experiment and every command line take them from here, without importing the
simulator (pybullet, scipy)."""

from __future__ import annotations

STUDIES = ("single", "multi")
SETTINGS = ("fixed", "variable")
ACTIONS = ("push", "poke", "move_away", "bring_to_mouth", "bring_left", "bring_right")
OBJECT_TYPES = ("vertical_cylinder", "sphere", "horizontal_cylinder")
STUDY_ACTIONS: dict[str, tuple[str, ...]] = {
    "single": ("push", "poke", "move_away", "bring_to_mouth"),
    "multi": ("push", "move_away", "bring_to_mouth", "bring_left", "bring_right"),
}
STUDY_OBJECTS: dict[str, tuple[str, ...]] = {"single": ("vertical_cylinder",), "multi": OBJECT_TYPES}
SAMPLE_INTERVALS = 20
"""Spline samples per action (thesis 4.3): 21 commanded configurations, P0 included, so every trial is 21 ticks."""
