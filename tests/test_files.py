"""Files written whole or not at all (af_core.files), on a real full disk."""

from __future__ import annotations

import errno

import pytest

from af_core.files import write_atomic


def test_a_file_is_written_whole_and_leaves_no_temporary_file(tmp_path):
    path = write_atomic(tmp_path / "results.json", '{"a": 1}\n')
    assert path.read_text() == '{"a": 1}\n'
    write_atomic(path, b"\x00\x01")
    assert path.read_bytes() == b"\x00\x01"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.json"]


def test_a_full_disk_keeps_the_old_file_whole_and_names_the_file(small_disk):
    path = write_atomic(small_disk / "results.json", "old results\n")
    small_disk.fill(leave=16 * 1024)
    with pytest.raises(OSError) as raised:
        write_atomic(path, "x" * (1 << 20))
    assert raised.value.errno == errno.ENOSPC
    assert raised.value.filename == str(path)
    assert path.read_text() == "old results\n"
    assert sorted(p.name for p in small_disk.iterdir()) == ["filler", "results.json"]
