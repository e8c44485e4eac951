"""Argument types and input/output checks shared by every ``af`` command (standard library only).

The types run while argparse parses, so a bad value ends in one line naming the option and what was expected
(exit 2) before any heavy module is imported. They create nothing: output paths are checked by
:func:`output_dir` and :func:`new_output_file` when a command starts its work.
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from pathlib import Path

from af_core import topics
from af_core.cli import UsageError


def _number(text: str, kind: type, what: str) -> float:
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def int_in(low: int, high: int | None = None) -> Callable[[str], int]:
    """An integer ``>= low`` (and ``<= high`` when given)."""

    def parse(text: str) -> int:
        value = int(_number(text, int, "an integer"))
        if value < low or (high is not None and value > high):
            bounds = f">= {low}" if high is None else f"in {low}..{high}"
            raise argparse.ArgumentTypeError(f"expected an integer {bounds}, got {text!r}")
        return value

    parse.__name__ = "integer"
    return parse


def float_in(low: float = -math.inf, high: float = math.inf, *, open_low: bool = False) -> Callable[[str], float]:
    """A finite number in ``[low, high]`` (``(low, high]`` with ``open_low``)."""

    def parse(text: str) -> float:
        value = float(_number(text, float, "a number"))
        if value < low or value > high or (open_low and value == low):
            bounds = f"{'>' if open_low else '>='} {low:g}" if high == math.inf else f"in {low:g}..{high:g}"
            raise argparse.ArgumentTypeError(f"expected a number {bounds}, got {text!r}")
        return value

    parse.__name__ = "number"
    return parse


finite_float = float_in()
"""Any finite number (no nan, no inf)."""


def int_list(text: str) -> tuple[int, ...]:
    """Comma-separated integers, at least one: ``7,13,26``."""
    try:
        values = tuple(int(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values:
        raise argparse.ArgumentTypeError(f"expected at least one integer, got {text!r}")
    return values


def name_list(text: str) -> tuple[str, ...]:
    """Comma-separated names, at least one: ``push,poke``."""
    names = tuple(part.strip() for part in text.split(",") if part.strip())
    if not names:
        raise argparse.ArgumentTypeError(f"expected comma-separated names, got {text!r}")
    return names


def viewpoints(text: str) -> list[int]:
    """'all' or viewpoints in degrees like ``0,30,-90`` (multiples of 30)."""
    try:
        return topics.parse_viewpoints(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def existing_file(text: str) -> Path:
    """A path to a readable regular file."""
    path = Path(text)
    if not path.exists():
        raise argparse.ArgumentTypeError(f"no such file: {text}")
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"expected a file, got a directory or special file: {text}")
    if not os.access(path, os.R_OK):
        raise argparse.ArgumentTypeError(f"file not readable: {text}")
    return path


def existing_dir(text: str) -> Path:
    """A path to an existing directory."""
    path = Path(text)
    if not path.exists():
        raise argparse.ArgumentTypeError(f"no such directory: {text}")
    if not path.is_dir():
        raise argparse.ArgumentTypeError(f"expected a directory, got a file: {text}")
    return path


def _check_writable(directory: Path, option: str, named: Path) -> None:
    """Create ``directory`` (and its parents) and check a file can be made in it; UsageError naming ``option``."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
        probe = directory / f".af-write-check-{os.getpid()}"
        probe.touch()
        probe.unlink()
    except OSError as error:
        raise UsageError(f"{option} {named}: cannot write there ({error.strerror or error})") from None


def output_dir(path: str | Path, option: str, create: bool = True) -> Path:
    """The output directory ``path`` of ``option``, created if needed and checked to be writable (UsageError
    naming the option otherwise: an existing file, an unwritable place). ``create`` False checks only what can
    be checked without creating anything (a command's first look, before its inputs are read)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UsageError(f"{option} {path}: expected a directory, but a file of that name exists")
    if not create:
        existing = next(p for p in (path, *path.absolute().parents) if p.exists())
        if not existing.is_dir():
            raise UsageError(f"{option} {path}: cannot write there ({existing} is a file)")
        _check_writable(existing, option, path)  # a probe file in the nearest existing directory, removed
        return path
    _check_writable(path, option, path)
    return path


def new_output_file(path: str | Path, option: str, overwrite: bool = False) -> Path:
    """The output file ``path`` of ``option``: it must not exist (unless ``overwrite`` and it is a file) and its
    directory, created if needed, must be writable (UsageError naming the option otherwise)."""
    path = Path(path)
    if path.is_dir():
        raise UsageError(f"{option} {path}: expected a file name, but a directory of that name exists")
    if path.exists() and not overwrite:
        raise UsageError(f"{option} {path}: the file exists; remove it or name another")
    _check_writable(path.parent, option, path)
    return path


def new_output_dir(path: str | Path, option: str) -> Path:
    """The directory ``path`` of ``option`` that a command will create: it must not exist yet and the place it
    goes must be writable (UsageError naming the option otherwise). Creates nothing but missing parents."""
    path = Path(path)
    if path.exists():
        raise UsageError(f"{option} {path}: it exists; remove it or name another")
    _check_writable(path.parent, option, path)
    return path
