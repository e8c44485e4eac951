"""Errors of frame and window construction. All are ``ValueError``s, so callers that only validate input can
catch ``ValueError``; the subclasses let a node count drops by reason."""


class FrameError(ValueError):
    """Input from which no frame or window can be built: wrong shapes, non-finite values, bad settings."""


class NoEntryError(FrameError):
    """The hand never comes within the vicinity of the object on a valid (measured) sample."""


class DegenerateVelocityError(FrameError):
    """The horizontal hand velocity at the vicinity entry is too small to give the Action Frame a direction, or
    there is no sample before the entry to estimate it from."""


class MissingSamplesError(FrameError):
    """Too many missing (NaN) samples where the window or the velocity estimate needs them."""


class TooShortError(FrameError):
    """The trajectory ends before the window does."""
