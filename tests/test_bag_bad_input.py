"""Bad bags and bad requests through the real commands: exit code 2, one line naming the file, no traceback."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from helpers import PYTHON, write_smoke_bag

AF = str(Path(PYTHON).parent / "af")


def af(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([AF, *args], capture_output=True, text=True, timeout=60)


def assert_usage_error(result: subprocess.CompletedProcess, *names: str) -> None:
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    assert "Traceback" not in result.stderr + result.stdout
    for name in names:
        assert name in result.stderr, (name, result.stderr)


@pytest.fixture
def good_bag(tmp_path) -> Path:
    bag = tmp_path / "good"
    write_smoke_bag(bag, 200)
    return bag


@pytest.mark.parametrize("command", [["bag", "info"], ["replay"], ["bag", "repair"]])
def test_missing_directory(tmp_path, command):
    missing = tmp_path / "nowhere"
    assert_usage_error(af(*command, str(missing)), str(missing), "no such directory")


@pytest.mark.parametrize("command", [["bag", "info"], ["replay"]])
def test_directory_without_metadata(good_bag, command):
    (good_bag / "metadata.yaml").unlink()
    assert_usage_error(af(*command, str(good_bag)), str(good_bag / "metadata.yaml"), "missing", "af bag repair")


def test_metadata_that_is_not_rosbag2(good_bag):
    (good_bag / "metadata.yaml").write_text("just: [a, list\n")
    assert_usage_error(af("bag", "info", str(good_bag)), str(good_bag / "metadata.yaml"), "not rosbag2 metadata")


@pytest.mark.parametrize("command", [["bag", "info"], ["replay"]])
def test_truncated_storage_file(good_bag, command):
    path = good_bag / "good_0.mcap"
    os.truncate(path, path.stat().st_size // 2)
    assert_usage_error(af(*command, str(good_bag)), str(path), "af bag repair")


def test_corrupt_storage_file(good_bag):
    path = good_bag / "good_0.mcap"
    path.write_bytes(b"\x89MCAP0\r\n" + os.urandom(5000))
    assert_usage_error(af("bag", "info", str(good_bag)), str(path))
    result = af("bag", "repair", str(good_bag))
    assert result.returncode in (0, 2) and "Traceback" not in result.stderr  # random records: salvage or refuse


def test_repair_refuses_what_is_not_mcap(tmp_path):
    bag = tmp_path / "junk"
    bag.mkdir()
    assert_usage_error(af("bag", "repair", str(bag)), str(bag), "no .mcap files")
    (bag / "junk_0.mcap").write_bytes(b"this is no mcap file at all")
    assert_usage_error(af("bag", "repair", str(bag)), str(bag / "junk_0.mcap"), "not an mcap file")


def test_unknown_message_type(good_bag):
    metadata = good_bag / "metadata.yaml"
    metadata.write_text(metadata.read_text().replace("af_msgs/msg/Detection", "nope_msgs/msg/Thing"))
    assert_usage_error(af("replay", str(good_bag), "--wait", "0"), "nope_msgs/msg/Thing", "unknown message")


def test_replay_of_topics_the_bag_does_not_have(good_bag):
    assert_usage_error(af("replay", str(good_bag), "--topics", "/nothing/*", "--wait", "0"), str(good_bag), "/nothing")


def test_recorder_rejects_bad_parameters_and_existing_output(good_bag):
    node = [PYTHON, "-m", "af_bag.recorder_node", "--ros-args", "-p"]
    result = subprocess.run([*node, "depth:=0", "-p", "flush_period:=-1.0"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "bad parameter 'depth': must be >= 1, got 0" in result.stderr, result.stderr
    assert "bad parameter 'flush_period'" in result.stderr  # every bad parameter, in one line
    result = subprocess.run([*node, f"output:={good_bag}"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and f"{good_bag}: already exists" in result.stderr
    assert "Traceback" not in result.stderr
