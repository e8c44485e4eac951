"""Hostile model files: a corpus built here (each file the smallest of its kind of attack) and fuzzing of the
reader, all under a memory limit. Every case ends in ModelFileError with a message or a loaded model: never a
traceback of another kind, never an allocation the file's size does not pay for (docs/reliability.md)."""

from __future__ import annotations

import json
import os
import pickle
import struct
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from af_predictor.layout import study_layout
from af_predictor.model import Ensemble, MinMaxScaler
from af_predictor.modelfile import (
    ModelFileError,
    PredictorModel,
    arrays_sha256,
    load_model,
    save_model,
)
from af_predictor.modelheader import LEGACY_MAGIC, MAX_FILE_BYTES, prefix_lengths
from af_predictor.train import TrainConfig

torch.set_num_threads(1)

FUZZ = settings(
    max_examples=150,
    deadline=timedelta(seconds=5),  # a hostile example that costs seconds of CPU fails the test
    derandomize=True,  # the same examples in CI as here
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def tiny_model(seeds=(7, 13), hidden=(4, 4)) -> PredictorModel:
    """An untrained two-seed model of the single-object layout (15 -> 11): a valid file in a few kB."""
    layout = study_layout("single")
    config = TrainConfig(epochs=1, seeds=seeds, hidden=hidden)
    return PredictorModel(
        ensemble=Ensemble(layout.n_inputs, layout.n_outputs, seeds, hidden),
        x_scaler=MinMaxScaler(np.zeros(layout.n_inputs), np.ones(layout.n_inputs)),
        y_scaler=MinMaxScaler(np.zeros(layout.n_outputs), np.ones(layout.n_outputs)),
        layout=layout,
        frame="af",
        source="sim",
        config=config,
        data_sha256="0" * 64,
        setting="fixed",
        extra={"n_train": 1},
    )


@pytest.fixture(scope="module")
def valid(tmp_path_factory) -> bytes:
    return save_model(tiny_model(), tmp_path_factory.mktemp("model") / "m.afmodel").read_bytes()


def split(raw: bytes) -> tuple[dict, bytes]:
    (length,) = struct.unpack_from("<Q", raw)
    return json.loads(raw[8 : 8 + length]), raw[8 + length :]


def join(header: dict, data: bytes) -> bytes:
    text = json.dumps(header).encode()
    return struct.pack("<Q", len(text)) + text + data


def with_metadata(raw: bytes, **changes) -> bytes:
    """``raw`` with metadata entries replaced (structured ones given as Python values, stored as JSON text)."""
    header, data = split(raw)
    for key, value in changes.items():
        header["__metadata__"][key] = value if isinstance(value, str) else json.dumps(value)
    return join(header, data)


def with_config(raw: bytes, **changes) -> bytes:
    header, _ = split(raw)
    config = json.loads(header["__metadata__"]["train_config"])
    return with_metadata(raw, train_config={**config, **changes})


def with_tensor(raw: bytes, name: str, **changes) -> bytes:
    header, data = split(raw)
    header[name].update(changes)
    return join(header, data)


def nan_weights(raw: bytes) -> bytes:
    """A file whose checksum is right but whose first weight is NaN (an honest writer of a diverged training)."""
    from safetensors.numpy import load, save

    header, _ = split(raw)
    arrays = load(raw)
    arrays["w0"] = arrays["w0"].copy()
    arrays["w0"][0, 0, 0] = np.nan
    meta = dict(header["__metadata__"], arrays_sha256=arrays_sha256(arrays))
    return save(arrays, metadata=meta)


class Payload:
    """Unpickling this calls ``open(path, "w")``: a file appears if anything unpickles."""

    def __init__(self, path: Path):
        self.path = path

    def __reduce__(self):
        return (open, (str(self.path), "w"))


def corpus(valid: bytes, tmp_path: Path) -> dict[str, tuple[bytes, str]]:
    """Every hostile file by name: (its bytes, what the error says)."""
    header, data = split(valid)
    pack = struct.Struct("<Q").pack
    return {
        "empty": (b"", "truncated"),
        "seven_bytes": (b"\x01" * 7, "truncated"),
        "header_of_2^64-1_bytes": (pack(2**64 - 1) + b"{}", "declares a header of 18446744073709551615 bytes"),
        "header_beyond_the_file": (pack(4000) + b"{}", "truncated"),
        "header_not_utf8": (pack(4) + b"\xff\xfe{[", "header is not JSON"),
        "header_nested_100000_deep": (pack(100_000) + b"[" * 100_000, "header is not JSON"),
        "header_a_list": (pack(2) + b"[]", "not an af_predictor model file"),
        "foreign_safetensors": (
            join({"a": {"dtype": "F32", "shape": [1], "data_offsets": [0, 4]}}, b"\0" * 4),
            "not an af_predictor model file",
        ),  # fmt: skip
        "old_format": (LEGACY_MAGIC + pack(2) + b"{}", "old format .* train it again with 'af train'"),
        "pickle_payload": (pickle.dumps(Payload(tmp_path / "pwned")), "not an af_predictor model file"),
        "torch_save_zip": (b"PK\x03\x04" + b"\0" * 60, "not an af_predictor model file"),
        "version_99": (with_metadata(valid, version="99"), "format version '99'"),
        "metadata_not_text": (
            join({**header, "__metadata__": {**header["__metadata__"], "seeds": 5}}, data),
            "metadata 'seeds' is missing or not a string",
        ),  # fmt: skip
        "metadata_not_json": (with_metadata(valid, layout="{"), "metadata 'layout' is not JSON"),
        "hidden_16x4096": (with_config(valid, hidden=[4096] * 16), "17 layers. needs 38 arrays, the file has 10"),
        "hidden_10^6_wide": (with_config(valid, hidden=[1_000_000]), "hidden layer sizes must be 1 to 16 integers"),
        "hidden_of_floats": (with_config(valid, hidden=[4.0, 4.0]), "hidden layer sizes must be"),
        "seeds_100000": (with_config(valid, seeds=list(range(100_000))), "seeds must be 1 to 256 integers"),
        "seeds_differ": (with_metadata(valid, seeds=[1, 2]), "differ from the training seeds"),
        "window_10^9": (
            with_metadata(valid, layout={**json.loads(header["__metadata__"]["layout"]), "window": 10**9}),
            "layout window must be",
        ),  # fmt: skip
        "unknown_train_option": (with_config(valid, dropout=0.5), "unexpected keyword"),
        "shape_10^9_squared": (with_tensor(valid, "w0", shape=[10**9, 10**9]), "corrupt tensor table"),
        "shape_2^64": (with_tensor(valid, "b0", shape=[2**64]), "corrupt tensor table"),
        "shape_a_string": (with_tensor(valid, "w1", shape="abc"), "corrupt tensor table"),
        "shape_negative": (with_tensor(valid, "w1", shape=[-1, 4]), "corrupt tensor table"),
        "offsets_beyond_the_data": (with_tensor(valid, "x_lo", data_offsets=[0, 10**12]), "corrupt tensor table"),
        "dtype_unknown": (with_tensor(valid, "y_hi", dtype="Q64"), "dtype 'Q64', not F32 or F64"),
        "dtype_float16": (with_tensor(valid, "y_hi", dtype="F16", shape=[44]), "dtype 'F16'"),
        "dtype_bfloat16": (with_tensor(valid, "y_hi", dtype="BF16", shape=[44]), "dtype 'BF16'"),
        "dtype_float8": (with_tensor(valid, "y_hi", dtype="F8_E4M3", shape=[88]), "dtype 'F8_E4M3'"),
        "flipped_data_byte": (valid[:-1] + bytes([valid[-1] ^ 1]), "checksum"),
        "truncated_data": (valid[:-8], "corrupt tensor table"),
        "nan_weights": (nan_weights(valid), "non-finite"),
        "extra_a_list": (with_metadata(valid, extra=[1]), "extra is not a mapping"),
        "prefixes_of_text": (with_metadata(valid, extra={"prefixes": ["a"]}), "prefixes must be 1 to 4 integers"),
        "prefixes_of_null": (with_metadata(valid, extra={"prefixes": [None]}), "prefixes must be"),
        "prefixes_beyond_the_window": (with_metadata(valid, extra={"prefixes": [9]}), "prefixes must be"),
    }


# What the header alone refuses (the launcher reads no more): the corpus's files up to their metadata.
HEADER_CASES = {"empty", "seven_bytes", "header_of_2^64-1_bytes", "header_beyond_the_file", "header_not_utf8",
                "header_nested_100000_deep", "header_a_list", "foreign_safetensors", "old_format", "pickle_payload",
                "torch_save_zip", "version_99", "metadata_not_text", "metadata_not_json", "window_10^9",
                "extra_a_list", "prefixes_of_text", "prefixes_of_null", "prefixes_beyond_the_window", "dtype_unknown",
                "dtype_float16", "dtype_bfloat16", "dtype_float8"}  # fmt: skip


def test_every_hostile_file_of_the_corpus_is_refused_with_a_message(valid, tmp_path, memory_limit):
    for name, (content, message) in corpus(valid, tmp_path).items():
        path = tmp_path / f"{name}.afmodel"
        path.write_bytes(content)
        with pytest.raises(ModelFileError, match=message) as caught:
            load_model(path)
        assert str(path) in str(caught.value), name
    assert not (tmp_path / "pwned").exists(), "a pickle payload was executed"


def test_the_header_reader_refuses_every_hostile_header_and_reads_no_weights(valid, tmp_path, memory_limit):
    # The launcher asks a model file only for its early ensembles (prefix_lengths): every defect of the header is
    # a ModelFileError naming the file, never a traceback; defects of the weights alone are the full reader's.
    hostile = corpus(valid, tmp_path)
    assert HEADER_CASES <= set(hostile)
    for name, (content, message) in hostile.items():
        path = tmp_path / f"{name}.afmodel"
        path.write_bytes(content)
        if name in HEADER_CASES:
            with pytest.raises(ModelFileError, match=message) as caught:
                prefix_lengths(path)
            assert str(path) in str(caught.value), name
        else:
            assert prefix_lengths(path) == [], name
    assert not (tmp_path / "pwned").exists(), "a pickle payload was executed"


def test_paths_that_are_no_model_file_are_refused_unread(tmp_path, memory_limit):
    os.mkfifo(tmp_path / "fifo")  # opening it for reading would wait for a writer forever
    with open(tmp_path / "huge.afmodel", "wb") as sparse:
        sparse.truncate(MAX_FILE_BYTES + 1)
    for path, message in [
        (Path("/dev/zero"), "not a regular file"),
        (tmp_path / "fifo", "not a regular file"),
        (tmp_path, "is a directory"),
        (tmp_path / "huge.afmodel", "larger than"),
        (tmp_path / "absent.afmodel", "cannot read model file"),
    ]:
        for reader in (load_model, prefix_lengths):
            with pytest.raises(ModelFileError, match=message):
                reader(path)


def test_af_eval_exits_2_with_one_line_naming_a_hostile_file(valid, tmp_path, capsys):
    from af_core import cli

    hostile = corpus(valid, tmp_path)
    (tmp_path / "t.jsonl").write_text("")  # the input must exist: the model file is what is refused
    paths = [Path("/dev/zero"), tmp_path]
    for name in ("hidden_16x4096", "header_of_2^64-1_bytes", "shape_10^9_squared", "nan_weights", "old_format"):
        paths.append(tmp_path / f"{name}.afmodel")
        paths[-1].write_bytes(hostile[name][0])
    for path in paths:
        argv = ["eval", "--model", str(path), "--trials", str(tmp_path / "t.jsonl"), "--out", str(tmp_path / "out")]
        assert cli.main(argv) == 2, path
        err = capsys.readouterr().err
        assert err.startswith("af eval: error: ") and str(path) in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "out").exists()


def test_the_memory_limit_bites(memory_limit):
    # The fixture is what turns "gigabytes from a tiny file" into a failing test.
    with pytest.raises(MemoryError):
        np.ones(2 * memory_limit, dtype=np.uint8)


def _load_or_refuse(path: Path, content: bytes) -> None:
    path.write_bytes(content)
    try:
        load_model(path)
    except ModelFileError as error:
        assert str(path) in str(error)


@FUZZ
@given(content=st.binary(max_size=2048))
def test_fuzz_random_bytes(tmp_path, memory_limit, content):
    _load_or_refuse(tmp_path / "fuzz.afmodel", content)


@FUZZ
@given(data=st.data())
def test_fuzz_mutated_valid_file(valid, tmp_path, memory_limit, data):
    raw = bytearray(valid)
    for _ in range(data.draw(st.integers(1, 8))):
        raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
    cut = data.draw(st.integers(0, len(raw)))
    _load_or_refuse(tmp_path / "fuzz.afmodel", bytes(raw[:cut] if data.draw(st.booleans()) else raw))


# Not subnormal: configure_torch (run by af eval above) flushes them to zero process-wide.
JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_subnormal=False) | st.text(max_size=10),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=20,
)


@FUZZ
@given(key=st.sampled_from(["layout", "actions", "objects", "seeds", "train_config", "extra"]), value=JSON)
def test_fuzz_metadata_values(valid, tmp_path, memory_limit, key, value):
    _load_or_refuse(tmp_path / "fuzz.afmodel", with_metadata(valid, **{key: json.dumps(value)}))


@FUZZ
@given(
    name=st.sampled_from(["w0", "b0", "w2", "x_lo", "y_hi"]),
    dtype=st.sampled_from(["F32", "F64", "F16", "BF16", "I64", "U8", "BOOL", "X"]),
    shape=st.lists(st.integers(-2, 2**40), max_size=4) | JSON,
    offsets=st.lists(st.integers(-2, 2**40), max_size=3) | JSON,
)
def test_fuzz_tensor_table(valid, tmp_path, memory_limit, name, dtype, shape, offsets):
    _load_or_refuse(tmp_path / "fuzz.afmodel", with_tensor(valid, name, dtype=dtype, shape=shape, data_offsets=offsets))


SAFETENSORS_DTYPES = {"F64": 8, "I64": 8, "U64": 8, "C64": 8, "F32": 4, "I32": 4, "U32": 4, "F16": 2, "BF16": 2,
                     "I16": 2, "U16": 2, "F8_E4M3": 1, "F8_E5M2": 1, "F8_E8M0": 1, "I8": 1, "U8": 1, "BOOL": 1,
                     "F6_E2M3": 1, "F6_E3M2": 1, "F4": 1}  # fmt: skip


@FUZZ
@given(name=st.sampled_from(["w0", "b1", "x_hi", "y_lo"]), dtype=st.sampled_from(sorted(SAFETENSORS_DTYPES)))
def test_fuzz_dtype_of_the_right_byte_count(valid, tmp_path, memory_limit, name, dtype):
    # Every dtype safetensors knows, with a shape that covers the tensor's bytes exactly, so the parser accepts it.
    header, _ = split(valid)
    start, end = header[name]["data_offsets"]
    shape = [(end - start) // SAFETENSORS_DTYPES[dtype]]
    _load_or_refuse(tmp_path / "fuzz.afmodel", with_tensor(valid, name, dtype=dtype, shape=shape))


@FUZZ
@given(hidden=st.lists(st.integers(0, 10**6), max_size=20), seeds=st.lists(st.integers(-1, 2**64), max_size=300))
def test_fuzz_architecture(valid, tmp_path, memory_limit, hidden, seeds):
    _load_or_refuse(tmp_path / "fuzz.afmodel", with_config(valid, hidden=hidden, seeds=seeds))
