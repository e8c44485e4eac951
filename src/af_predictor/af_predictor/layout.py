"""The network's input and output layout as data: which numbers sit where, by name.

Input: ``window`` hand positions (x, y, z each) in the chosen frame, then a one-hot object type in the
multi-object study. Output: effect (3) in the same frame, one-hot action, action angle (degrees, 1), object
initial position (3). A layout is stored in every model file, so a model is never fed a vector it was not
trained on.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from af_core.study import STUDIES, STUDY_ACTIONS, STUDY_OBJECTS
from af_frame.settings import WindowSettings

MULTI_OBJECTS: tuple[str, ...] = ("sphere", "vertical_cylinder", "horizontal_cylinder")
"""The multi-object study's objects in the order of the one-hot input, which model files fix."""


@dataclass(frozen=True)
class Layout:
    """Names and slices of the input and output vectors of one study.

    ``object_input`` is true in the multi-object study, where the object type is part of the input (thesis 4.6.2).
    """

    study: str
    actions: tuple[str, ...]
    objects: tuple[str, ...]
    window: int = WindowSettings.length
    object_input: bool = False

    def __post_init__(self) -> None:
        if self.study not in STUDIES:
            raise ValueError(f"unknown study {self.study!r}: expected one of {STUDIES}")
        if not self.actions or len(set(self.actions)) != len(self.actions):
            raise ValueError(f"actions must be distinct and not empty, got {self.actions}")
        if not self.objects or len(set(self.objects)) != len(self.objects):
            raise ValueError(f"objects must be distinct and not empty, got {self.objects}")
        if self.window < 1:
            raise ValueError(f"window must be at least 1 sample, got {self.window}")

    # Input blocks.
    @property
    def hand(self) -> slice:
        return slice(0, 3 * self.window)

    @property
    def object_onehot(self) -> slice:
        start = 3 * self.window
        return slice(start, start + (len(self.objects) if self.object_input else 0))

    @property
    def n_inputs(self) -> int:
        return self.object_onehot.stop

    # Output blocks.
    @property
    def effect(self) -> slice:
        return slice(0, 3)

    @property
    def action(self) -> slice:
        return slice(3, 3 + len(self.actions))

    @property
    def angle(self) -> slice:
        return slice(self.action.stop, self.action.stop + 1)

    @property
    def position(self) -> slice:
        return slice(self.angle.stop, self.angle.stop + 3)

    @property
    def n_outputs(self) -> int:
        return self.position.stop

    @property
    def input_names(self) -> list[str]:
        names = [f"hand{i}_{axis}" for i in range(self.window) for axis in "xyz"]
        if self.object_input:
            names += [f"object_{name}" for name in self.objects]
        return names

    @property
    def output_names(self) -> list[str]:
        return (
            [f"effect_{axis}" for axis in "xyz"]
            + [f"action_{name}" for name in self.actions]
            + ["angle_deg"]
            + [f"object_{axis}" for axis in "xyz"]
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "study": self.study,
            "actions": list(self.actions),
            "objects": list(self.objects),
            "window": self.window,
            "object_input": self.object_input,
            "input_names": self.input_names,
            "output_names": self.output_names,
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Layout:
        try:
            layout = cls(
                study=str(data["study"]),
                actions=tuple(str(a) for a in data["actions"]),
                objects=tuple(str(o) for o in data["objects"]),
                window=int(data["window"]),
                object_input=bool(data["object_input"]),
            )
        except (KeyError, TypeError) as error:
            raise ValueError(f"bad layout {data!r}: missing or malformed field ({error})") from None
        # Names are derived; a stored list that disagrees means the file was written by something else.
        for key in ("input_names", "output_names"):
            if key in data and list(data[key]) != getattr(layout, key):
                raise ValueError(f"layout {key} {data[key]} do not match the layout's own {getattr(layout, key)}")
        return layout

    @classmethod
    def from_json(cls, text: str) -> Layout:
        return cls.from_dict(json.loads(text))


def study_layout(study: str, actions: tuple[str, ...] | None = None, objects: tuple[str, ...] | None = None) -> Layout:
    """The thesis layout of ``study`` ("single": 15 -> 11, "multi": 18 -> 12), optionally with other names."""
    if study == "single":
        return Layout("single", actions or STUDY_ACTIONS["single"], objects or STUDY_OBJECTS["single"])
    if study == "multi":
        return Layout("multi", actions or STUDY_ACTIONS["multi"], objects or MULTI_OBJECTS, object_input=True)
    raise ValueError(f"unknown study {study!r}: expected one of {STUDIES}")
