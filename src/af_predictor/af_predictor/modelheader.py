"""The model file's header alone: its format, version and metadata, read without the weights (and without numpy or
torch), for what only needs to know what a model is (the launcher: does it recognise early?).

:mod:`af_predictor.modelfile` reads whole files with these same checks.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any

FORMAT = "af_predictor model"
FORMAT_VERSION = "2"
LEGACY_MAGIC = b"AFMODEL\0"
"""How files of format version 1 (JSON header and raw arrays of the project's own) began."""

MAX_HEADER_BYTES = 1 << 20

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


def read_header(path: str | Path) -> dict[str, Any]:
    """The decoded metadata of the model file at ``path`` (``frame``, ``source``, ``extra``, ...), from its header
    only; raises :class:`ModelFileError` naming the file."""
    path = Path(path)
    try:
        with path.open("rb") as file:
            head = file.read(8)
            length = struct.unpack_from("<Q", head)[0] if len(head) == 8 else 0
            raw = head + file.read(min(length, MAX_HEADER_BYTES + 1))
    except OSError as error:
        raise ModelFileError(f"cannot read model file {path}: {error.strerror or error}") from None
    return decode_metadata(path, parse_header(path, raw)["__metadata__"])


def prefix_lengths(path: str | Path) -> list[int]:
    """The sample counts of the early-recognition ensembles the model file at ``path`` holds (``af train
    --early``); empty for a model without them."""
    prefixes = read_header(path)["extra"].get("prefixes", [])
    return [int(k) for k in prefixes] if isinstance(prefixes, list) else []
