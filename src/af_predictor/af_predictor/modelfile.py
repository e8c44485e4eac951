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
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from af_core.files import write_atomic
from af_predictor.kinds import FRAME_KINDS, VIEW_ADAPTIVE
from af_predictor.layout import Layout
from af_predictor.model import Ensemble, MinMaxScaler
from af_predictor.modelheader import (
    FORMAT,
    FORMAT_VERSION,
    ModelFileError,
    declared_prefixes,
    int_list,
    layout_window,
    read_file,
)
from af_predictor.train import TrainConfig, Trained
from af_predictor.view_adaptive import ViewAdaptiveEnsemble, view_array_shapes

MAX_SEEDS = 256
MAX_LAYERS = 16
MAX_WIDTH = 4096
MAX_NAMES = 1000
"""Most actions or objects a layout may name."""

_SCALERS = ("x_lo", "x_hi", "y_lo", "y_hi")


@dataclass
class PredictorModel:
    """A trained ensemble ready to predict: its layout, frame kind, data source, scalers and provenance."""

    ensemble: Ensemble | ViewAdaptiveEnsemble
    x_scaler: MinMaxScaler
    y_scaler: MinMaxScaler
    layout: Layout
    frame: str
    source: str
    config: TrainConfig
    data_sha256: str
    setting: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    prefixes: dict[int, PredictorModel] = field(default_factory=dict)
    """Early recognition (``af_predictor.early``): by ``k``, a plain MLP ensemble of the same kind that sees only
    the first ``k`` window samples (its layout's ``window`` is ``k``); empty when not trained."""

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


PREFIX = "p{k}_"
"""Prefix of the arrays of the early-recognition ensemble that sees ``k`` samples (``p1_w0``, ``p1_x_lo``, ...)."""


def _arrays(model: PredictorModel) -> dict[str, np.ndarray]:
    """The ensemble's parameters (float32) and the scalers' bounds (float64) of ``model``, by file name."""
    arrays = {name: np.ascontiguousarray(a, dtype="<f4") for name, a in model.ensemble.arrays().items()}
    for name, scaler in (("x", model.x_scaler), ("y", model.y_scaler)):
        arrays[f"{name}_lo"] = np.ascontiguousarray(scaler.lo, dtype="<f8")
        arrays[f"{name}_hi"] = np.ascontiguousarray(scaler.hi, dtype="<f8")
    return arrays


def save_model(model: PredictorModel, path: str | Path) -> Path:
    """Write ``model`` to ``path`` (written to a temporary name first, so a crash never leaves half a file)."""
    from safetensors.numpy import save

    arrays = _arrays(model)
    for k, prefix in model.prefixes.items():
        arrays |= {f"{PREFIX.format(k=k)}{name}": a for name, a in _arrays(prefix).items()}
    if model.prefixes:
        model.extra["prefixes"] = sorted(model.prefixes)
    return write_atomic(path, save(arrays, metadata=_metadata(model, arrays)))


def read_model_file(path: str | Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The header (``format``, ``version``, decoded ``metadata``, ``arrays``: dtype and shape by name) and the
    arrays of a model file, checked for integrity; raises :class:`ModelFileError`."""
    from safetensors import SafetensorError
    from safetensors.numpy import load

    path = Path(path)
    raw, meta = read_file(path)
    try:
        # safetensors checks every byte range against shape and dtype and that they tile the data section.
        arrays = load(raw)
    except (SafetensorError, ValueError, TypeError, OverflowError) as error:
        raise ModelFileError(f"model file {path} has a corrupt tensor table: {error}") from None
    if arrays_sha256(arrays) != meta["arrays_sha256"]:
        raise ModelFileError(f"model file {path} is truncated or corrupt (array data checksum mismatch)")
    table = {name: {"dtype": a.dtype.str, "shape": list(a.shape)} for name, a in arrays.items()}
    return {"format": FORMAT, "version": FORMAT_VERSION, "metadata": meta, "arrays": table}, arrays


def _architecture(meta: dict[str, Any]) -> tuple[Layout, TrainConfig]:
    """The layout and training settings of the metadata, within the limits; ValueError or TypeError if not."""
    layout = meta["layout"]
    layout_window(meta)
    for key in ("actions", "objects"):
        names = layout.get(key)
        if not isinstance(names, list) or len(names) > MAX_NAMES or not all(isinstance(n, str) for n in names):
            raise ValueError(f"layout {key} must be at most {MAX_NAMES} names")
    settings = meta["train_config"]
    if not isinstance(settings, dict):
        raise ValueError("train_config is not a mapping")
    seeds = int_list("seeds", settings.get("seeds"), MAX_SEEDS, 2**63 - 1)
    hidden = int_list("hidden layer sizes", settings.get("hidden"), MAX_LAYERS, MAX_WIDTH)
    config = TrainConfig(**{**settings, "seeds": tuple(seeds), "hidden": tuple(hidden)})
    if meta["seeds"] != seeds:
        raise ValueError(f"metadata seeds {str(meta['seeds'])[:80]} differ from the training seeds {seeds}")
    if layout.get("study") != meta["study"]:
        raise ValueError(f"metadata study {meta['study'][:20]!r} differs from the layout's")
    return Layout.from_dict(layout), config


def _check_arrays(layout: Layout, config: TrainConfig, frame: str, arrays: dict[str, np.ndarray]) -> None:
    """Every array the architecture needs (the view-adaptive kind's subnetwork too), of its dtype and shape and
    finite, and nothing else."""
    sizes = [layout.n_inputs, *config.hidden, layout.n_outputs]
    seeds = len(config.seeds)
    expected = {}
    for i in range(len(sizes) - 1):
        expected[f"w{i}"] = ("<f4", (seeds, sizes[i], sizes[i + 1]))
        expected[f"b{i}"] = ("<f4", (seeds, 1, sizes[i + 1]))
    if frame == VIEW_ADAPTIVE:
        expected |= {name: ("<f4", shape) for name, shape in view_array_shapes(layout, seeds).items()}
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


def _build(
    layout: Layout, config: TrainConfig, frame: str, arrays: dict[str, np.ndarray], meta: dict
) -> PredictorModel:
    """The model of ``arrays`` (checked first against the architecture; ``frame`` "" for an early-recognition
    ensemble, a plain MLP) with the metadata's provenance."""
    _check_arrays(layout, config, frame, arrays)
    x_scaler = MinMaxScaler(arrays["x_lo"], arrays["x_hi"])
    y_scaler = MinMaxScaler(arrays["y_lo"], arrays["y_hi"])
    if frame == VIEW_ADAPTIVE:
        ensemble = ViewAdaptiveEnsemble(layout, config.seeds, config.hidden, x_scaler, y_scaler)
    else:
        ensemble = Ensemble(layout.n_inputs, layout.n_outputs, config.seeds, config.hidden)
    ensemble.load_arrays({k: v for k, v in arrays.items() if k not in _SCALERS})
    return PredictorModel(
        ensemble=ensemble,
        x_scaler=x_scaler,
        y_scaler=y_scaler,
        layout=layout,
        frame=meta["frame"],
        source=meta["source"],
        config=config,
        data_sha256=meta["data_sha256"],
        setting=meta["setting"],
        extra=meta["extra"] if frame else {},
    )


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
        if meta["frame"] not in FRAME_KINDS:
            raise ValueError(f"unknown frame kind {meta['frame'][:20]!r}: expected one of {', '.join(FRAME_KINDS)}")
        prefixes = declared_prefixes(meta, layout.window)
        groups = {k: PREFIX.format(k=k) for k in prefixes}
        main = {n: a for n, a in arrays.items() if not any(n.startswith(p) for p in groups.values())}
        model = _build(layout, config, meta["frame"], main, meta)  # checks the arrays before building anything
        for k, prefix in groups.items():
            sub = {n[len(prefix) :]: a for n, a in arrays.items() if n.startswith(prefix)}
            model.prefixes[k] = _build(replace(layout, window=k), config, "", sub, meta)
    except (KeyError, TypeError, ValueError) as error:
        raise ModelFileError(f"model file {path} has inconsistent contents: {error}") from None
    _check(path, "frame kind", model.frame, expect_frame)
    _check(path, "source", model.source, expect_source)
    _check(path, "study", layout.study, expect_study)
    _check_known(path, "objects", layout.objects, expect_objects)
    _check_known(path, "actions", layout.actions, expect_actions)
    return model
