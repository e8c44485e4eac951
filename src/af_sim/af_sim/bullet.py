"""pybullet without its banner: the one place the project imports pybullet and connects to it.

pybullet's C module prints its build time when it is imported, on stderr in this build and on stdout in
others, where it would land in front of an ``af`` command's own output (JSON a script parses). Import it from
here, and connect with :func:`connect`: both silence file descriptors 1 and 2 around the C calls. Python
exceptions are unaffected (they are printed after the descriptors are back).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """File descriptors 1 and 2 point at /dev/null inside the block; what C code printed there is dropped."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = (os.dup(1), os.dup(2))
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        ctypes.CDLL(None).fflush(None)  # C stdio buffers a pipe: empty it while it still points at /dev/null
        for fd, copy in zip((1, 2), saved, strict=True):
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)


with quiet():
    import pybullet


def connect(mode: int = pybullet.DIRECT, **options) -> int:
    """``pybullet.connect(mode, **options)``, quietly; returns the physics client id."""
    with quiet():
        return pybullet.connect(mode, **options)


__all__ = ["connect", "pybullet", "quiet"]
