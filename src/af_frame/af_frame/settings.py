"""How windows are cut and frames built, with the thesis's defaults: the one home of the window settings that the
library functions, the transformer node and the predictor's layout take their defaults from."""

from __future__ import annotations

from dataclasses import dataclass

from af_frame import checks
from af_frame.errors import FrameError


@dataclass(frozen=True)
class WindowSettings:
    """How windows are cut and how much missing data they tolerate.

    ``length``: samples per window (the thesis uses 5). ``vicinity``: metres around the object whose first
    valid sample starts the window. ``max_gap``: longest run of consecutive missing samples that is filled by
    interpolation. ``max_filled``: most filled samples one window may hold. ``min_speed``: m/s, smallest
    horizontal entry speed that gives an Action Frame.
    """

    length: int = 5
    vicinity: float = 0.20
    max_gap: int = 2
    max_filled: int = 2
    min_speed: float = 0.01

    def __post_init__(self) -> None:
        checks.count("window length", self.length, 1)
        checks.positive("vicinity", self.vicinity, "m")
        checks.count("max_gap", self.max_gap, 0)
        checks.count("max_filled", self.max_filled, 0)
        checks.positive("min_speed", self.min_speed, "m/s")
        if self.max_filled >= self.length:
            raise FrameError(
                f"max_filled must be smaller than the window length {self.length}, got {self.max_filled}: "
                "a window needs at least one measured sample"
            )
