"""Where the studies place their objects, and the error for trial inputs outside the studies: no physics, no
splines, so the observer scene (twelve cameras and detectors) imports it without :mod:`af_sim.actions`."""

from __future__ import annotations

from af_core.study import SETTINGS, STUDY_ACTIONS

FIXED_POSITION = {"single": (0.47, 0.0), "multi": (0.516, 0.0)}
"""Fixed-setting object position (x, y) per study, m; z is the object's resting height."""
DISC_CENTRE = (0.47, 0.0)
"""The centre of the variable setting's disc (x, y), m."""


class TrialInputError(ValueError):
    """A trial input outside what the studies define; the message names the accepted values."""


def check_choice(kind: str, value: str, accepted: tuple[str, ...], context: str = "") -> None:
    if value not in accepted:
        raise TrialInputError(f"unknown {kind} {value!r}{context}: expected one of {', '.join(accepted)}")


def placement_centre(study: str, setting: str | None = None) -> tuple[float, float]:
    """Where ``study`` sets its objects in ``setting`` (x, y), m: the fixed position, or the centre of the
    variable disc. ``setting`` None or "": the study's fixed position (the single study fixes push and poke and
    varies the grasps about the same point)."""
    check_choice("study", study, tuple(STUDY_ACTIONS))
    if setting:
        check_choice("setting", setting, SETTINGS)
    return DISC_CENTRE if setting == "variable" else FIXED_POSITION[study]
