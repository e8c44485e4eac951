"""The one exception of af_bag: a bag (or a request about one) that cannot be honoured."""

from __future__ import annotations


class BagError(ValueError):
    """A missing, corrupt or truncated bag, or a message type that cannot be resolved.

    The message names the file or directory and what was wrong; the ``af`` commands print it as one line and
    exit with code 2.
    """
