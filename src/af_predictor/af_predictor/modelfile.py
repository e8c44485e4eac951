"""The model file: one file with the ensemble's weights and everything needed to use them safely.

Layout (all integers little-endian)::

    8 bytes   magic b"AFMODEL\\0"
    8 bytes   header length H (uint64)
    H bytes   UTF-8 JSON header: format version, metadata, and per array its dtype, shape, offset and size
    ...       the arrays' raw bytes, back to back ("<f4" weights, "<f8" scaler bounds)

Loading parses JSON and copies raw numbers, nothing else: no pickle, so a file can never run code. The header
also carries the SHA-256 of the array bytes, so a truncated or altered file is refused with a clear message.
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

from af_predictor.layout import Layout
from af_predictor.model import Ensemble, MinMaxScaler
from af_predictor.train import TrainConfig, Trained

MAGIC = b"AFMODEL\0"
FORMAT_VERSION = 1
_DTYPES = ("<f4", "<f8")
_MAX_HEADER = 1 << 24  # a header is a few kB; anything this large is not a model file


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


def _metadata(model: PredictorModel) -> dict[str, Any]:
    return {
        "frame": model.frame,
        "source": model.source,
        "study": model.layout.study,
        "setting": model.setting,
        "layout": model.layout.to_dict(),
        "actions": list(model.layout.actions),
        "objects": list(model.layout.objects),
        "seeds": list(model.config.seeds),
        "train_config": model.config.to_dict(),
        "data_sha256": model.data_sha256,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "extra": model.extra,
    }


def save_model(model: PredictorModel, path: str | Path) -> Path:
    """Write ``model`` to ``path`` (written to a temporary name first, so a crash never leaves half a file)."""
    arrays = dict(model.ensemble.arrays())
    arrays.update(x_lo=model.x_scaler.lo, x_hi=model.x_scaler.hi, y_lo=model.y_scaler.lo, y_hi=model.y_scaler.hi)
    table, blobs, offset = {}, [], 0
    for name, array in arrays.items():
        dtype = "<f4" if name[0] in "wb" else "<f8"
        blob = np.ascontiguousarray(array, dtype=dtype).tobytes()
        table[name] = {"dtype": dtype, "shape": list(array.shape), "offset": offset, "nbytes": len(blob)}
        blobs.append(blob)
        offset += len(blob)
    data = b"".join(blobs)
    header = {
        "format": "af_predictor model",
        "version": FORMAT_VERSION,
        "metadata": _metadata(model),
        "arrays": table,
        "data_sha256": hashlib.sha256(data).hexdigest(),
    }
    encoded = json.dumps(header, sort_keys=True).encode()
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(MAGIC + struct.pack("<Q", len(encoded)) + encoded + data)
    tmp.replace(path)
    return path


def read_model_file(path: str | Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The header and the arrays of a model file, checked for integrity; raises :class:`ModelFileError`."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as error:
        raise ModelFileError(f"cannot read model file {path}: {error.strerror or error}") from None
    if raw[: len(MAGIC)] != MAGIC:
        raise ModelFileError(f"{path} is not an af_predictor model file (it does not start with {MAGIC!r})")
    if len(raw) < len(MAGIC) + 8:
        raise ModelFileError(f"model file {path} is truncated (no header length)")
    (length,) = struct.unpack_from("<Q", raw, len(MAGIC))
    start = len(MAGIC) + 8
    if length > _MAX_HEADER or start + length > len(raw):
        raise ModelFileError(f"model file {path} is truncated (header of {length} bytes, file of {len(raw)})")
    try:
        header = json.loads(raw[start : start + length].decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ModelFileError(f"model file {path} has a corrupt header: {error}") from None
    if not isinstance(header, dict) or header.get("version") != FORMAT_VERSION:
        found = header.get("version") if isinstance(header, dict) else None
        raise ModelFileError(f"model file {path} has format version {found!r}, this reader reads {FORMAT_VERSION}")
    data = raw[start + length :]
    if hashlib.sha256(data).hexdigest() != header.get("data_sha256"):
        raise ModelFileError(f"model file {path} is truncated or corrupt (array data checksum mismatch)")
    arrays = {}
    for name, spec in header.get("arrays", {}).items():
        try:
            dtype, shape, offset, nbytes = spec["dtype"], tuple(spec["shape"]), spec["offset"], spec["nbytes"]
            if dtype not in _DTYPES or offset + nbytes > len(data):
                raise ValueError(f"dtype {dtype} at {offset}+{nbytes} of {len(data)}")
            arrays[name] = np.frombuffer(data, dtype=dtype, count=nbytes // np.dtype(dtype).itemsize, offset=offset)
            arrays[name] = arrays[name].reshape(shape).copy()
        except (KeyError, TypeError, ValueError) as error:
            raise ModelFileError(f"model file {path}: bad entry for array {name!r} ({error})") from None
    return header, arrays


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
    try:
        meta = header["metadata"]
        layout = Layout.from_dict(meta["layout"])
        config = TrainConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in meta["train_config"].items()})
        ensemble = Ensemble(layout.n_inputs, layout.n_outputs, config.seeds, config.hidden)
        ensemble.load_arrays(arrays)
        x_scaler = MinMaxScaler(arrays["x_lo"], arrays["x_hi"])
        y_scaler = MinMaxScaler(arrays["y_lo"], arrays["y_hi"])
        if x_scaler.lo.shape != (layout.n_inputs,) or y_scaler.lo.shape != (layout.n_outputs,):
            raise ValueError("scaler bounds do not match the layout")
        model = PredictorModel(
            ensemble=ensemble,
            x_scaler=x_scaler,
            y_scaler=y_scaler,
            layout=layout,
            frame=str(meta["frame"]),
            source=str(meta["source"]),
            config=config,
            data_sha256=str(meta["data_sha256"]),
            setting=str(meta["setting"]),
            extra=dict(meta["extra"]),
        )
    except (KeyError, TypeError, ValueError) as error:
        raise ModelFileError(f"model file {path} has inconsistent contents: {error}") from None
    _check(path, "frame kind", model.frame, expect_frame)
    _check(path, "source", model.source, expect_source)
    _check(path, "study", layout.study, expect_study)
    _check_known(path, "objects", layout.objects, expect_objects)
    _check_known(path, "actions", layout.actions, expect_actions)
    return model
