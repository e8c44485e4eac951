"""Integrity of bags end to end: CRCs checked wherever a bag is read, bad chunks skipped and counted, hostile
lengths, short files and metadata refused with one line (exit 2), and the recorder's failures told truthfully."""

from __future__ import annotations

import errno
import os
import struct
import subprocess
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message

from af_bag import reader, repair
from af_bag.errors import BagError
from af_bag.mcap_file import McapFile
from af_bag.recorder_node import trial_start_detector
from af_bag.recording import Recording
from af_bag.writer import BagWriter
from af_core.smoke import SMOKE_TOPIC_PREFIX, sample_messages
from af_msgs.msg import TrialEvent
from af_predictor.sources import records_from_bags
from helpers import PYTHON, write_smoke_bag

AF = str(Path(PYTHON).parent / "af")
WINDOWS = f"{SMOKE_TOPIC_PREFIX}/window"


def af(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([AF, *args], capture_output=True, text=True, timeout=60)


@pytest.fixture
def bag(tmp_path) -> Path:
    bag = tmp_path / "good"
    write_smoke_bag(bag, 300)  # 1500 messages in several 64 KiB chunks
    return bag


def flip_in_message(bag: Path, topic: str, number: int = 0) -> None:
    """Flip one bit in the payload (the last coordinate) of the ``number``-th message on ``topic``."""
    path = bag / f"{bag.name}_0.mcap"
    with McapFile(path) as mcap:
        summary = mcap.summary()
        (channel_id,) = [i for i, c in summary.channels.items() if c.topic == topic]
        index = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)[1]  # a chunk in the middle
        _, body, _ = mcap.record_at(index.message_index_offsets[channel_id])
        offset_in_chunk = struct.unpack_from("<Q", body, 6 + 16 * number + 8)[0]
        _, message, _ = mcap.record_at(index.chunk_start_offset + 49 + offset_in_chunk)
        target = index.chunk_start_offset + 49 + offset_in_chunk + len(message) + 9 - 3
    data = bytearray(path.read_bytes())
    data[target] ^= 0x10
    path.write_bytes(bytes(data))


def test_a_flipped_bit_in_a_window_is_rejected_and_counted_everywhere(bag):
    before = sum(1 for _ in reader.read_raw(bag, WINDOWS))
    flip_in_message(bag, WINDOWS)

    messages = reader.read_messages(bag, WINDOWS)
    after = [msg for _, msg, _ in messages]
    assert messages.rejected.chunks == 1 and 0 < messages.rejected.messages == before - len(after)
    assert "CRC mismatch" in messages.rejected.describe()

    everything = reader.read_raw(bag)
    readable = sum(1 for _ in everything)
    assert readable + everything.rejected.messages == 1500

    info = af("bag", "info", str(bag))
    assert info.returncode == 0 and "chunk(s) that failed their check" in info.stdout and "CRC mismatch" in info.stdout

    result = af("bag", "repair", str(bag))
    assert result.returncode == 0, result.stderr
    assert "good_0.mcap: repaired" in result.stdout and "(was: chunk at byte" in result.stdout
    assert "rejected, left out" in result.stdout
    assert (bag / "good_0.mcap.orig").exists()
    repaired = reader.read_raw(bag)
    assert sum(1 for _ in repaired) == readable and not repaired.rejected


def test_the_data_set_reader_reports_what_it_rejected(tmp_path):
    bag = tmp_path / "windows"
    with BagWriter(bag) as writer:  # the topics af train and af eval read
        writer.add_topic("/af/observer_0/window", "af_msgs/msg/FrameWindow")
        writer.add_topic("/af/trial_events", "af_msgs/msg/TrialEvent")
        for index in range(300):
            messages = sample_messages(index, index)
            writer.write("/af/observer_0/window", serialize_message(messages["window"]), 1_000 + index)
            writer.write("/af/trial_events", serialize_message(messages["trial_event"]), 1_000 + index)
    assert records_from_bags([bag], "af", "sim").rejected == ""
    flip_in_message(bag, "/af/observer_0/window")
    assert "in 1 chunk(s) that failed their check" in records_from_bags([bag], "af", "sim").rejected


def test_a_clean_bag_is_complete_and_has_its_data_crc(bag):
    with McapFile(bag / "good_0.mcap") as mcap:
        summary, rejected, problem = mcap.check()
        assert summary is not None and summary.data_crc != 0 and not rejected and problem == ""
    assert af("bag", "repair", str(bag)).stdout.count(": complete") == 1
    assert "rejected:  0 messages (every CRC matches)" in af("bag", "info", str(bag)).stdout


def test_salvage_goes_on_past_a_bad_chunk(bag):
    path = bag / "good_0.mcap"
    flip_in_message(bag, WINDOWS)
    (bag / "metadata.yaml").unlink()
    with McapFile(path) as mcap:
        cut = mcap.summary().data_end - 3000
    os.truncate(path, cut)  # a killed recording: no summary, the last chunk cut short

    report = repair.repair(bag)
    (file,) = report.files
    assert file.status == "repaired" and file.rejected.chunks == 1 and file.rejected.messages > 0
    # Chunks after the bad one are kept: nearly everything but that chunk.
    assert 1500 - 3 * file.rejected.messages < file.message_count < 1500 - file.rejected.messages
    assert file.problem.startswith("truncated")
    ids = [msg.trial_id for _, msg, _ in reader.read_messages(bag, f"{SMOKE_TOPIC_PREFIX}/detection")]
    assert ids[-1] > 200 and ids != list(range(len(ids)))  # a gap where the bad chunk was, then the rest


def test_a_chunk_length_near_two_to_the_64_is_counted_not_allocated(bag):
    path = bag / "good_0.mcap"
    with McapFile(path) as mcap:
        start = sorted(c.chunk_start_offset for c in mcap.summary().chunk_indexes)[1]
    data = bytearray(path.read_bytes())
    data[start + 1 : start + 9] = struct.pack("<Q", 2**64 - 2)
    path.write_bytes(bytes(data))
    result = af("bag", "info", str(bag))
    assert result.returncode == 0 and "claims 18446744073709551614 bytes" in result.stdout, result.stderr
    result = af("bag", "repair", str(bag))
    assert result.returncode == 0 and "skipped" in result.stdout and "Traceback" not in result.stderr


@pytest.mark.parametrize("content", [b"", b"\x89MCAP", b"\x89MCAP0\r\n", b"\x89MCAP0\r\n\x01" + b"\xff" * 8])
def test_very_short_files_are_clear_errors(bag, content):
    path = bag / "good_0.mcap"
    path.write_bytes(content)
    with pytest.raises(BagError, match=str(path)):
        reader.open_bag(bag)
    with pytest.raises(BagError, match=str(path)):
        repair.repair(bag)


def test_a_short_file_through_the_commands_is_exit_2(bag):
    path = bag / "good_0.mcap"
    path.write_bytes(b"\x89MCAP")
    for command in (["bag", "info"], ["bag", "repair"]):
        result = af(*command, str(bag))
        assert result.returncode == 2 and f"{path}: 5 bytes, too short" in result.stderr, result.stderr
        assert "Traceback" not in result.stderr


@pytest.mark.parametrize("name", ["../outside.mcap", "/etc/hostname", "link.mcap", "sub/../../x.mcap"])
def test_metadata_paths_stay_in_the_bag_directory(tmp_path, bag, name):
    (tmp_path / "outside.mcap").write_bytes((bag / "good_0.mcap").read_bytes())
    (bag / "link.mcap").symlink_to(tmp_path / "outside.mcap")
    metadata = bag / "metadata.yaml"
    metadata.write_text(metadata.read_text().replace("good_0.mcap", name))
    with pytest.raises(BagError, match="outside the bag directory"):
        reader.open_bag(bag)
    if name == "link.mcap":
        result = af("bag", "info", str(bag))
        assert result.returncode == 2 and "leads outside the bag directory" in result.stderr, result.stderr


def test_repair_refuses_a_symlink_out_of_the_bag(tmp_path, bag):
    os.replace(bag / "good_0.mcap", tmp_path / "elsewhere.mcap")
    (bag / "good_0.mcap").symlink_to(tmp_path / "elsewhere.mcap")
    result = af("bag", "repair", str(bag))
    assert result.returncode == 2 and "outside the bag directory" in result.stderr


def test_metadata_with_aliases_is_refused_at_once(bag):
    laughs = ["a: &a [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    laughs += [f"{chr(98 + i)}: &{chr(98 + i)} [{', '.join(['*' + chr(97 + i)] * 9)}]" for i in range(8)]
    (bag / "metadata.yaml").write_text("\n".join(laughs) + "\nrosbag2_bagfile_information: *i\n")
    result = subprocess.run(
        [AF, "bag", "info", str(bag)], capture_output=True, text=True, timeout=60, preexec_fn=_limit_memory
    )
    assert result.returncode == 2 and "aliases are not allowed" in result.stderr, result.stderr


def _limit_memory() -> None:
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))


class FullDisk:
    """A file object whose writes fail with ENOSPC once ``room`` bytes were written (a disk that fills up)."""

    def __init__(self, stream, room: int):
        self.stream, self.room = stream, room

    def write(self, data) -> int:
        if len(data) > self.room:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.room -= len(data)
        return self.stream.write(data)

    def __getattr__(self, name):
        return getattr(self.stream, name)

    def __enter__(self) -> FullDisk:
        return self

    def __exit__(self, *exc_info) -> None:
        self.stream.close()


def test_a_full_disk_while_recording_keeps_what_reached_it_and_says_so(tmp_path, monkeypatch):
    import af_bag.writer

    monkeypatch.setattr(af_bag.writer, "open", lambda path, mode: FullDisk(open(path, mode), 150_000), raising=False)
    data = serialize_message(sample_messages(0, 0)["detection"])
    recording = Recording(BagWriter(tmp_path / "full", chunk_size=16_384), max_queue_bytes=1 << 24, flush_period=0.05)
    recording.add_topic("/af/detection", "af_msgs/msg/Detection")
    for index in range(5_000):
        recording.submit("/af/detection", data, 1_000 + index)
    summary = recording.stop()
    assert summary.failed and "No space left on device" in summary.error
    assert "metadata.yaml written" in summary.error
    kept = reader.open_bag(tmp_path / "full").message_count
    assert 0 < kept == summary.recorded and kept + summary.dropped["/af/detection"] == 5_000  # nothing uncounted
    assert sorted(p.name for p in (tmp_path / "full").iterdir()) == ["full_0.mcap", "full_0.mcap.orig", "metadata.yaml"]


def test_a_malformed_trial_event_is_a_counted_drop_and_the_writer_goes_on(tmp_path):
    recording = Recording(
        BagWriter(tmp_path / "trials"),
        max_queue_bytes=1 << 20,
        flush_period=0.05,
        is_trial_start=trial_start_detector("/af/trial_events"),
    )
    recording.add_topic("/af/trial_events", "af_msgs/msg/TrialEvent")
    start = serialize_message(TrialEvent(event=TrialEvent.START, trial_id=1))
    recording.submit("/af/trial_events", start, 1)
    recording.submit("/af/trial_events", b"\x00\x01\x00\x00\xff\xff", 2)  # not a TrialEvent
    recording.submit("/af/trial_events", serialize_message(TrialEvent(event=TrialEvent.START, trial_id=2)), 3)
    summary = recording.stop()
    assert summary.malformed["/af/trial_events"] == 1 and not summary.failed
    assert summary.recorded == 2 and len(summary.metadata.files) == 2  # the second START still split


def test_repair_on_a_full_disk_leaves_no_temporary_file(bag, monkeypatch):
    path = bag / "good_0.mcap"
    (bag / "metadata.yaml").unlink()
    os.truncate(path, path.stat().st_size - 3000)
    original = path.read_bytes()
    monkeypatch.setattr(repair, "open", lambda p, mode: FullDisk(open(p, mode), 50_000), raising=False)
    with pytest.raises(BagError, match="No space left on device"):
        repair.repair(bag)
    assert sorted(p.name for p in bag.iterdir()) == ["good_0.mcap"] and path.read_bytes() == original


FULL_DISK_RECORDER = """
import os, resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # writes past the limit fail with EFBIG instead of killing
resource.setrlimit(resource.RLIMIT_FSIZE, (150_000, 150_000))
os.execv(sys.executable, [sys.executable, "-m", "af_bag.recorder_node", *sys.argv[1:]])
"""


def test_the_recorder_on_a_full_disk_exits_1_and_says_what_it_kept(processes, tmp_path):
    bag = tmp_path / "full"
    script = tmp_path / "full_disk.py"
    script.write_text(FULL_DISK_RECORDER)
    recorder = processes.start("recorder", [PYTHON, str(script), "--ros-args", "-p", f"output:={bag}"])
    processes.start(
        "talker", [PYTHON, "-m", "af_core.smoke", "talker", "--count", "100000", "--period", "0.002", "--timeout", "60"]
    )
    assert recorder.popen.wait(timeout=60) == 1, recorder.log_tail()  # it stops itself: the recording failed
    log = recorder.log_tail()
    assert "[Errno 27] File too large; stopping" in log
    assert "dropped (writer queue full, or not on disk after the write failed): " in log
    assert not list(bag.glob("*.repairing")) and not list(bag.glob("*.tmp"))
    # The salvaged copy fits under the limit or not, by a few KB: either way the summary says which.
    if "metadata.yaml written" not in log:
        assert "metadata.yaml not written" in log and f"run 'af bag repair {bag}' later" in log
        repair.repair(bag)
    assert reader.open_bag(bag).message_count > 100
