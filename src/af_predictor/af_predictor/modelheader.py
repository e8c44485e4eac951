"""The model file's header alone: its format, version and metadata, read without the weights (and without numpy or
torch), for what only needs to know what a model is (the launcher: does it recognise early?).

:mod:`af_predictor.modelfile` reads whole files with these same checks.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any

from af_core.untrusted import read_regular_file

FORMAT = "af_predictor model"
FORMAT_VERSION = "2"
LEGACY_MAGIC = b"AFMODEL\0"
"""How files of format version 1 (JSON header and raw arrays of the project's own) began."""

MAX_FILE_BYTES = 16 << 20
"""A model of the thesis is about 40 kB; anything larger than this is not one of ours."""
MAX_HEADER_BYTES = 1 << 20
MAX_WINDOW = 1000

_TEXT_KEYS = ("format", "version", "frame", "source", "study", "setting", "created", "data_sha256", "arrays_sha256")
_JSON_KEYS = ("layout", "actions", "objects", "seeds", "train_config", "extra")
_DTYPES = ("F32", "F64")


class ModelFileError(ValueError):
    """A model file that cannot be read or does not match what the caller expects (the message says which)."""


def parse_header(path: Path, raw: bytes) -> dict[str, Any]:
    """The safetensors header of ``raw``, checked to be JSON of the size the file can hold."""
    if raw.startswith(LEGACY_MAGIC):
        raise ModelFileError(
            f"model file {path} has the old format (version 1, before safetensors), which this version does not "
            "read: train it again with 'af train' (af experiment redoes its model stages by itself)"
        )
    if len(raw) < 8:
        raise ModelFileError(f"{path} is not an af_predictor model file ({len(raw)} bytes: truncated, no header)")
    (length,) = struct.unpack_from("<Q", raw)
    if length > MAX_HEADER_BYTES:
        raise ModelFileError(
            f"{path} is not an af_predictor model file (it declares a header of {length} bytes, at most "
            f"{MAX_HEADER_BYTES} expected)"
        )
    if 8 + length > len(raw):
        raise ModelFileError(f"model file {path} is truncated (a header of {length} bytes in a file of {len(raw)})")
    try:
        header = json.loads(raw[8 : 8 + length].decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as error:
        raise ModelFileError(f"{path} is not an af_predictor model file (its header is not JSON: {error})") from None
    meta = header.get("__metadata__") if isinstance(header, dict) else None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ModelFileError(f"{path} is not an af_predictor model file (its header has no format {FORMAT!r})")
    if meta.get("version") != FORMAT_VERSION:
        found = str(meta.get("version"))[:20]
        raise ModelFileError(f"model file {path} has format version {found!r}, this reader reads {FORMAT_VERSION}")
    for name, entry in header.items():
        # Only the dtypes this format writes: numpy has no type for some of safetensors' (BF16, F8_*).
        if name != "__metadata__" and (not isinstance(entry, dict) or entry.get("dtype") not in _DTYPES):
            dtype = entry.get("dtype") if isinstance(entry, dict) else None
            found = str(dtype)[:20]
            raise ModelFileError(f"model file {path}: tensor {name[:40]!r} has dtype {found!r}, not F32 or F64")
    return header


def decode_metadata(path: Path, meta: dict[str, Any]) -> dict[str, Any]:
    """The header's ``__metadata__`` (strings only) decoded: the text keys as they are, the structured ones parsed
    from their JSON; raises :class:`ModelFileError` for a missing key or bad JSON."""
    missing = [key for key in (*_TEXT_KEYS, *_JSON_KEYS) if not isinstance(meta.get(key), str)]
    if missing:
        raise ModelFileError(f"model file {path}: metadata {missing[0]!r} is missing or not a string")
    decoded: dict[str, Any] = {key: meta[key] for key in _TEXT_KEYS}
    for key in _JSON_KEYS:
        try:
            decoded[key] = json.loads(meta[key])
        except (ValueError, RecursionError) as error:
            raise ModelFileError(f"model file {path}: metadata {key!r} is not JSON ({error})") from None
    return decoded


def read_file(path: str | Path) -> tuple[bytes, dict[str, Any]]:
    """The bytes of the model file at ``path`` (a regular file of at most ``MAX_FILE_BYTES``: a FIFO or a device
    is refused unread) and its decoded metadata; raises :class:`ModelFileError` naming the file."""
    path = Path(path)
    try:
        raw = read_regular_file(path, MAX_FILE_BYTES)
    except OSError as error:
        raise ModelFileError(f"cannot read model file {path}: {error.strerror or error}") from None
    except ValueError as error:
        raise ModelFileError(f"model file {path} {error}") from None
    return raw, decode_metadata(path, parse_header(path, raw)["__metadata__"])


def int_list(what: str, value: Any, most: int, largest: int) -> list[int]:
    """``value`` as a list of 1..``most`` integers in 1..``largest`` (seeds: 0..) or ValueError naming ``what``."""
    low = 0 if what == "seeds" else 1
    if (
        not isinstance(value, list)
        or not 1 <= len(value) <= most
        or not all(type(v) is int and low <= v <= largest for v in value)
    ):
        found = f"{len(value)} values" if isinstance(value, list) and len(value) > 8 else str(value)[:80]
        raise ValueError(f"{what} must be 1 to {most} integers in {low}..{largest}, got {found}")
    return value


def layout_window(meta: dict[str, Any]) -> int:
    """The window length (samples) the decoded metadata's layout declares; ValueError unless it is a mapping with an
    integer window in 1..``MAX_WINDOW``."""
    layout = meta["layout"]
    if not isinstance(layout, dict):
        raise ValueError("the layout is not a mapping")
    window = layout.get("window")
    if type(window) is not int or not 1 <= window <= MAX_WINDOW:
        raise ValueError(f"layout window must be an integer in 1..{MAX_WINDOW}, got {str(window)[:80]}")
    return window


def declared_prefixes(meta: dict[str, Any], window: int) -> list[int]:
    """The sample counts of the early-recognition ensembles the decoded metadata ``meta`` declares for a model of
    ``window`` samples (1..window-1; empty: none); ValueError naming what is wrong."""
    if not isinstance(meta["extra"], dict):
        raise ValueError("extra is not a mapping")
    prefixes = meta["extra"].get("prefixes", [])
    return int_list("prefixes", prefixes, window - 1, window - 1) if prefixes else []


def prefix_lengths(path: str | Path) -> list[int]:
    """The sample counts of the early-recognition ensembles the model file at ``path`` holds (``af train
    --early``); empty for a model without them. Raises :class:`ModelFileError` for a file that is not a model
    file or declares them wrongly (the weights are not checked: :func:`af_predictor.modelfile.load_model` does)."""
    path = Path(path)
    meta = read_file(path)[1]
    try:
        return declared_prefixes(meta, layout_window(meta))
    except ValueError as error:
        raise ModelFileError(f"model file {path} has inconsistent contents: {error}") from None
