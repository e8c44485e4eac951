"""The model file: the ensemble's weights and everything needed to use them safely, as one safetensors file.

Layout (safetensors; all integers little-endian)::

    8 bytes   header length H (uint64)
    H bytes   UTF-8 JSON header: per tensor its dtype, shape and byte range in the data section, and
              "__metadata__" (strings only): format, version, provenance, the layout and training settings
    ...       the tensors' bytes: w0.., b0.. (F32), x_lo, x_hi, y_lo, y_hi (F64, the scaler bounds)

Reading trusts nothing in the file. It reads at most ``MAX_FILE_BYTES`` of a regular file, parses JSON and copies
numbers (the ``safetensors`` parser checks that every tensor's byte count is its shape times its dtype's size
and that the tensors tile the data section exactly), then checks the declared architecture against limits and
against the tensors' shapes *before* building anything. No pickle anywhere, so a file can never run code; the
metadata carries the SHA-256 of the tensors, so an altered file is refused. Every defect raises
:class:`ModelFileError` with a message naming the file.
"""

from __future__ import annotations

import hashlib
import json
import struct
from collections.abc import Iterable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from af_core.files import write_atomic
from af_core.untrusted import read_regular_file
from af_predictor.layout import Layout
from af_predictor.model import Ensemble, MinMaxScaler
from af_predictor.train import TrainConfig, Trained

FORMAT = "af_predictor model"
FORMAT_VERSION = "2"
LEGACY_MAGIC = b"AFMODEL\0"
"""How files of format version 1 (JSON header and raw arrays of the project's own) began."""

MAX_FILE_BYTES = 16 << 20
"""A model of the thesis is about 40 kB; anything larger than this is not one of ours."""
MAX_HEADER_BYTES = 1 << 20
MAX_SEEDS = 256
MAX_LAYERS = 16
MAX_WIDTH = 4096
MAX_WINDOW = 1000
MAX_NAMES = 1000
"""Most actions or objects a layout may name."""

_TEXT_KEYS = ("format", "version", "frame", "source", "study", "setting", "created", "data_sha256", "arrays_sha256")
_JSON_KEYS = ("layout", "actions", "objects", "seeds", "train_config", "extra")
_SCALERS = ("x_lo", "x_hi", "y_lo", "y_hi")
_DTYPES = ("F32", "F64")


class ModelFileError(ValueError):
    """A model file that cannot be read or does not match what the caller expects (the message says which)."""


@dataclass
class PredictorModel:
    """A trained ensemble ready to predict: its layout, frame kind, data source, scalers and provenance."""

    ensemble: Ensemble
    x_scaler: MinMaxScaler
    y_scaler: MinMaxScaler
    layout: Layout
    frame: str
    source: str
    config: TrainConfig
    data_sha256: str
    setting: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_training(
        cls, trained: Trained, layout: Layout, frame: str, source: str, data_sha256: str, n_train: int, setting: str
    ) -> PredictorModel:
        """Wrap a training result with its provenance (``data_sha256`` of the training arrays, their size)."""
        return cls(
            ensemble=trained.ensemble,
            x_scaler=trained.x_scaler,
            y_scaler=trained.y_scaler,
            layout=layout,
            frame=frame,
            source=source,
            config=trained.config,
            data_sha256=data_sha256,
            setting=setting,
            extra={"n_train": n_train, "final_loss": trained.loss[-1].tolist()},
        )


def arrays_sha256(arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 over every array's name, dtype, shape and bytes, in name order (independent of the file layout)."""
    digest = hashlib.sha256()
    for name in sorted(arrays):
        array = np.ascontiguousarray(arrays[name])
        digest.update(json.dumps([name, array.dtype.str, list(array.shape)]).encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def _metadata(model: PredictorModel, arrays: dict[str, np.ndarray]) -> dict[str, str]:
    """The safetensors metadata (strings only): text fields as they are, structured ones as JSON text."""
    structured = {
        "layout": model.layout.to_dict(),
        "actions": list(model.layout.actions),
        "objects": list(model.layout.objects),
        "seeds": list(model.config.seeds),
        "train_config": model.config.to_dict(),
        "extra": model.extra,
    }
    text = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "frame": model.frame,
        "source": model.source,
        "study": model.layout.study,
        "setting": model.setting,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "data_sha256": model.data_sha256,
        "arrays_sha256": arrays_sha256(arrays),
    }
    return {**text, **{key: json.dumps(value, sort_keys=True) for key, value in structured.items()}}


def save_model(model: PredictorModel, path: str | Path) -> Path:
    """Write ``model`` to ``path`` (written to a temporary name first, so a crash never leaves half a file)."""
    from safetensors.numpy import save

    arrays = {name: np.ascontiguousarray(a, dtype="<f4") for name, a in model.ensemble.arrays().items()}
    for name, scaler in (("x", model.x_scaler), ("y", model.y_scaler)):
        arrays[f"{name}_lo"] = np.ascontiguousarray(scaler.lo, dtype="<f8")
        arrays[f"{name}_hi"] = np.ascontiguousarray(scaler.hi, dtype="<f8")
    return write_atomic(path, save(arrays, metadata=_metadata(model, arrays)))


def _header(path: Path, raw: bytes) -> dict[str, Any]:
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


def _decode_metadata(path: Path, meta: dict[str, Any]) -> dict[str, Any]:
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


def read_model_file(path: str | Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The header (``format``, ``version``, decoded ``metadata``, ``arrays``: dtype and shape by name) and the
    arrays of a model file, checked for integrity; raises :class:`ModelFileError`."""
    from safetensors import SafetensorError
    from safetensors.numpy import load

    path = Path(path)
    try:
        raw = read_regular_file(path, MAX_FILE_BYTES)
    except OSError as error:
        raise ModelFileError(f"cannot read model file {path}: {error.strerror or error}") from None
    except ValueError as error:
        raise ModelFileError(f"model file {path} {error}") from None
    header = _header(path, raw)
    meta = _decode_metadata(path, header["__metadata__"])
    try:
        # safetensors checks every byte range against shape and dtype and that they tile the data section.
        arrays = load(raw)
    except (SafetensorError, ValueError, TypeError, OverflowError) as error:
        raise ModelFileError(f"model file {path} has a corrupt tensor table: {error}") from None
    if arrays_sha256(arrays) != meta["arrays_sha256"]:
        raise ModelFileError(f"model file {path} is truncated or corrupt (array data checksum mismatch)")
    table = {name: {"dtype": a.dtype.str, "shape": list(a.shape)} for name, a in arrays.items()}
    return {"format": FORMAT, "version": FORMAT_VERSION, "metadata": meta, "arrays": table}, arrays


def _int_list(what: str, value: Any, most: int, largest: int) -> list[int]:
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


def _architecture(meta: dict[str, Any]) -> tuple[Layout, TrainConfig]:
    """The layout and training settings of the metadata, within the limits; ValueError or TypeError if not."""
    layout = meta["layout"]
    if not isinstance(layout, dict):
        raise ValueError("the layout is not a mapping")
    window = layout.get("window")
    if type(window) is not int or not 1 <= window <= MAX_WINDOW:
        raise ValueError(f"layout window must be an integer in 1..{MAX_WINDOW}, got {str(window)[:80]}")
    for key in ("actions", "objects"):
        names = layout.get(key)
        if not isinstance(names, list) or len(names) > MAX_NAMES or not all(isinstance(n, str) for n in names):
            raise ValueError(f"layout {key} must be at most {MAX_NAMES} names")
    settings = meta["train_config"]
    if not isinstance(settings, dict):
        raise ValueError("train_config is not a mapping")
    seeds = _int_list("seeds", settings.get("seeds"), MAX_SEEDS, 2**63 - 1)
    hidden = _int_list("hidden layer sizes", settings.get("hidden"), MAX_LAYERS, MAX_WIDTH)
    config = TrainConfig(**{**settings, "seeds": tuple(seeds), "hidden": tuple(hidden)})
    if meta["seeds"] != seeds:
        raise ValueError(f"metadata seeds {str(meta['seeds'])[:80]} differ from the training seeds {seeds}")
    if layout.get("study") != meta["study"]:
        raise ValueError(f"metadata study {meta['study'][:20]!r} differs from the layout's")
    return Layout.from_dict(layout), config


def _check_arrays(layout: Layout, config: TrainConfig, arrays: dict[str, np.ndarray]) -> None:
    """Every array the architecture needs, of its dtype and shape and finite, and nothing else."""
    sizes = [layout.n_inputs, *config.hidden, layout.n_outputs]
    seeds = len(config.seeds)
    expected = {}
    for i in range(len(sizes) - 1):
        expected[f"w{i}"] = ("<f4", (seeds, sizes[i], sizes[i + 1]))
        expected[f"b{i}"] = ("<f4", (seeds, 1, sizes[i + 1]))
    for name in _SCALERS:
        expected[name] = ("<f8", (layout.n_inputs if name[0] == "x" else layout.n_outputs,))
    if set(arrays) != set(expected):
        extra, lacking = sorted(set(arrays) - set(expected)), sorted(set(expected) - set(arrays))
        raise ValueError(
            f"the declared architecture ({len(sizes) - 1} layers) needs {len(expected)} arrays, the file has "
            f"{len(arrays)} (missing {lacking[:4]}{'...' if len(lacking) > 4 else ''}, unexpected {extra[:4]})"
        )
    for name, (dtype, shape) in expected.items():
        array = arrays[name]
        if array.dtype.str != dtype or array.shape != shape:
            raise ValueError(f"array {name!r} is {array.dtype.str} {array.shape}, needs {dtype} {shape}")
        if not np.isfinite(array).all():
            raise ValueError(f"array {name!r} holds non-finite numbers")
    if (arrays["x_hi"] < arrays["x_lo"]).any() or (arrays["y_hi"] < arrays["y_lo"]).any():
        raise ValueError("scaler bounds have hi below lo")


def _check(path: Path, what: str, found: Any, expected: Any) -> None:
    if expected is not None and found != expected:
        raise ModelFileError(f"model {path} was trained for {what} {found!r}, but {expected!r} is expected here")


def _check_known(path: Path, what: str, known: Iterable[str], expected: Iterable[str] | None) -> None:
    if expected is None:
        return
    unknown = sorted(set(expected) - set(known))
    if unknown:
        raise ModelFileError(f"model {path} does not know the {what} {unknown}: it was trained on {list(known)}")


def load_model(
    path: str | Path,
    expect_frame: str | None = None,
    expect_source: str | None = None,
    expect_study: str | None = None,
    expect_objects: Iterable[str] | None = None,
    expect_actions: Iterable[str] | None = None,
) -> PredictorModel:
    """Load a model file; each ``expect_*`` given must match (objects and actions: be known to the model).

    Raises :class:`ModelFileError` naming the file and the mismatch or defect.
    """
    path = Path(path)
    header, arrays = read_model_file(path)
    meta = header["metadata"]
    try:
        layout, config = _architecture(meta)
        _check_arrays(layout, config, arrays)  # before anything is built from the declared sizes
        if not isinstance(meta["extra"], dict):
            raise ValueError("extra is not a mapping")
        ensemble = Ensemble(layout.n_inputs, layout.n_outputs, config.seeds, config.hidden)
        ensemble.load_arrays(arrays)
        model = PredictorModel(
            ensemble=ensemble,
            x_scaler=MinMaxScaler(arrays["x_lo"], arrays["x_hi"]),
            y_scaler=MinMaxScaler(arrays["y_lo"], arrays["y_hi"]),
            layout=layout,
            frame=meta["frame"],
            source=meta["source"],
            config=config,
            data_sha256=meta["data_sha256"],
            setting=meta["setting"],
            extra=meta["extra"],
        )
    except (KeyError, TypeError, ValueError) as error:
        raise ModelFileError(f"model file {path} has inconsistent contents: {error}") from None
    _check(path, "frame kind", model.frame, expect_frame)
    _check(path, "source", model.source, expect_source)
    _check(path, "study", layout.study, expect_study)
    _check_known(path, "objects", layout.objects, expect_objects)
    _check_known(path, "actions", layout.actions, expect_actions)
    return model
