"""Hostile configuration files for 'af up CONFIG' and 'af graph CONFIG': a corpus and fuzzing of the loader, under
a memory limit. Every case is a ConfigError with a message (exit 2 at the command line), never a traceback, never
memory that grows with what the file expands to (docs/reliability.md)."""

from __future__ import annotations

import os
import subprocess
import sys
from datetime import timedelta
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from af_core import launcher
from af_core.launcher import config

AF = str(Path(sys.prefix) / "bin" / "af")
FUZZ = settings(
    max_examples=200,
    deadline=timedelta(seconds=5),
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)


def billion_laughs(levels: int = 9) -> str:
    """Nine levels of ten aliases each over ten strings: 10^10 strings once expanded, from under 1 kB."""
    lines = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for level in range(1, levels + 1):
        lines.append(f"a{level}: &a{level} [{', '.join([f'*a{level - 1}'] * 10)}]")
    return "\n".join(lines) + f"\nlauncher:\n  ros__parameters:\n    observers: *a{levels}\n"


CORPUS = {
    "billion_laughs.yaml": (billion_laughs().encode(), "aliases"),
    "recursive_alias.yaml": (b"launcher: &x\n  ros__parameters: *x\n", "aliases"),
    "python_tag.yaml": (b"launcher: !!python/object/apply:os.system ['touch pwned']\n", "tag"),
    "binary_tag.yaml": (b"launcher:\n  ros__parameters:\n    model: !!binary aGVsbG8=\n", "tag"),
    "local_tag.yaml": (b"launcher: !mine {}\n", "tag !mine"),
    "nested_10000_deep.yaml": (b"[" * 10_000 + b"]" * 10_000, "nesting deeper than 64"),
    "latin1.yaml": ("launcher:\n  ros__parameters:\n    log_dir: caf\u00e9\n".encode("latin-1"), "not UTF-8 text"),
    "binary.yaml": (bytes(range(256)) * 4, "not UTF-8 text"),
    "nul_bytes.yaml": (b"launcher:\0\0\0", "not YAML"),
    "elf.yaml": (b"\x7fELF\x02\x01\x01" + b"\0" * 64, "not YAML|not UTF-8"),
    "a_list.yaml": (b"- 1\n- 2\n", "expected a mapping"),
}


@pytest.mark.parametrize("name", sorted(CORPUS))
def test_every_hostile_config_of_the_corpus_is_refused_with_a_message(tmp_path, memory_limit, name):
    content, message = CORPUS[name]
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(launcher.ConfigError, match=message):
        launcher.build_graph(launcher.GraphDescription.from_file(path, {}))
    assert not (tmp_path / "pwned").exists()


def test_paths_that_are_no_config_file_are_refused_unread(tmp_path, memory_limit):
    os.mkfifo(tmp_path / "fifo")
    with open(tmp_path / "huge.yaml", "wb") as sparse:
        sparse.truncate(config.MAX_CONFIG_BYTES + 1)
    for path, message in [
        (Path("/dev/zero"), "not a regular file"),
        (tmp_path / "fifo", "not a regular file"),
        (tmp_path, "is a directory"),
        (tmp_path / "huge.yaml", "larger than"),
        (tmp_path / "absent.yaml", "does not exist"),
    ]:
        with pytest.raises(launcher.ConfigError, match=message):
            config.load_config(path)


def test_plain_tags_and_anchors_without_aliases_still_load(tmp_path):
    path = tmp_path / "graph.yaml"
    path.write_text("launcher: &l\n  ros__parameters:\n    trials: !!int 2\n    model: !!str ''\n")
    assert config.load_config(path) == {"launcher": {"trials": 2, "model": ""}}


@pytest.mark.parametrize("command", ["up", "graph"])
def test_the_commands_exit_2_with_one_line(tmp_path, command):
    path = tmp_path / "laughs.yaml"
    path.write_text(billion_laughs())
    result = subprocess.run([AF, command, str(path)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stderr
    assert "aliases (*name) are not accepted" in result.stderr and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) <= 4, result.stderr  # the message and YAML's position lines


def _refused_or_loaded(path: Path, content: bytes) -> None:
    path.write_bytes(content)
    try:
        launcher.build_graph(launcher.GraphDescription.from_file(path, {}))
    except launcher.ConfigError as error:
        assert str(error)


@FUZZ
@given(content=st.binary(max_size=1024))
def test_fuzz_random_bytes(tmp_path, memory_limit, content):
    _refused_or_loaded(tmp_path / "fuzz.yaml", content)


YAML_PIECES = st.sampled_from(
    [
        "launcher:", "  ros__parameters:", "    observers: [0, 90]", "    trials: 3", "&a", "*a", "!!binary",
        "!!python/name:os.system", "<<: *a", "[", "]", "{", "}", "- ", ": ", "'", '"', "\\x00", "\t", "\n",
        "sim_node:", "/**:", "    seed: 1e999", "    model: ~", "? ", "%YAML 1.1", "---", "...", "\u00e9", "|",
    ]
)  # fmt: skip


@FUZZ
@given(pieces=st.lists(YAML_PIECES, max_size=40))
def test_fuzz_yaml_shaped_text(tmp_path, memory_limit, pieces):
    _refused_or_loaded(tmp_path / "fuzz.yaml", " ".join(pieces).encode())
