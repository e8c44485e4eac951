"""Fuzzing the bag reader, ``af bag info`` and ``af bag repair`` (hypothesis, bounded in examples and time).

A small bag is cut at every record boundary class and bit-flipped in every record kind, and its metadata.yaml
replaced by hostile text. Every case must end in a counted rejection or a clear error (exit 2), never a
traceback, never a silently changed message, never unbounded memory: the cases run in one worker process
under an address-space limit (``RLIMIT_AS``), through the same functions as the commands.
"""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message

from af_bag.mcap_file import HEAD, MAGIC, McapFile
from af_bag.writer import BagWriter
from af_core.messages import type_name
from af_core.smoke import SMOKE_TOPIC_PREFIX, sample_messages
from helpers import PYTHON

FUZZ = settings(
    max_examples=30, deadline=10_000, suppress_health_check=[HealthCheck.function_scoped_fixture], database=None
)
MEMORY_HEADROOM = 1 << 30
"""Address space the worker may add to what it has after its imports (bytes): a file of about 100 KB that made
the reader allocate more would be the bug this suite looks for."""

WORKER = r"""
import contextlib, hashlib, io, json, resource, sys, traceback
from af_core import ros_env
ros_env.configure()
from af_bag.reader import read_raw
from af_core.cli import main
import af_bag.commands.bag, af_bag.info, af_bag.repair, rclpy.serialization  # imported before the limit

vm = next(int(line.split()[1]) * 1024 for line in open("/proc/self/status") if line.startswith("VmSize"))
resource.setrlimit(resource.RLIMIT_AS, (vm + int(sys.argv[1]), vm + int(sys.argv[1])))
print("ready", flush=True)

def read(bag):
    messages = read_raw(bag)
    digests = [hashlib.sha1(f"{m.topic} {m.log_time_ns}".encode() + m.data).hexdigest()[:12] for m in messages]
    return digests, messages.rejected

def command(*argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, out.getvalue() + err.getvalue()

for line in sys.stdin:
    bag = json.loads(line)
    reply = {}
    try:
        try:
            got, rejected = read(bag)
            reply["read"] = {"messages": got, "rejected": bool(rejected), "problem": rejected.describe()}
        except ValueError as error:  # BagError
            reply["read"] = {"error": str(error)}
        reply["info"] = command("bag", "info", bag)
        reply["repair"] = command("bag", "repair", bag)
        if reply["repair"][0] == 0:
            got, rejected = read(bag)
            reply["after_repair"] = {"messages": got, "rejected": rejected.describe()}
    except BaseException:
        reply["crash"] = traceback.format_exc()
    print(json.dumps(reply), flush=True)
"""


class Worker:
    """The worker process: one bag directory in, what reading, info and repair made of it out."""

    def __init__(self) -> None:
        self.popen = subprocess.Popen(
            [PYTHON, "-c", WORKER, str(MEMORY_HEADROOM)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        assert self.popen.stdout and self.popen.stdout.readline() == "ready\n", "the worker did not start"

    def run(self, bag: Path) -> dict:
        assert self.popen.stdin and self.popen.stdout
        self.popen.stdin.write(json.dumps(str(bag)) + "\n")
        self.popen.stdin.flush()
        line = self.popen.stdout.readline()
        assert line, f"the worker died (exit {self.popen.wait()}): out of memory or a crash"
        return json.loads(line)

    def stop(self) -> None:
        self.popen.kill()
        self.popen.wait()


@pytest.fixture(scope="module")
def worker():
    worker = Worker()
    yield worker
    worker.stop()


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> tuple[Path, list[tuple[str, int, int]]]:
    """A bag of 60 rounds of the smoke messages in 4 KiB chunks, and every record in it: ``(kind, start, end)``."""
    bag = tmp_path_factory.mktemp("corpus") / "bag"
    with BagWriter(bag, chunk_size=4_096) as writer:
        for index in range(60):
            for name, msg in sample_messages(index, index).items():
                writer.add_topic(f"{SMOKE_TOPIC_PREFIX}/{name}", type_name(msg))
                writer.write(f"{SMOKE_TOPIC_PREFIX}/{name}", serialize_message(msg), 1_000 + index)
    return bag, record_map(bag / "bag_0.mcap")


def record_map(path: Path) -> list[tuple[str, int, int]]:
    records = [("magic", 0, len(MAGIC))]
    with McapFile(path) as mcap:
        offset, footer_at, section = len(MAGIC), mcap.size - len(MAGIC), "data"
        while offset < footer_at:
            opcode, body, after = mcap.record_at(offset)
            name = mcap_name(opcode)
            if name == "chunk":
                (compression_length,) = struct.unpack_from("<I", body, 28)
                inner = offset + HEAD + 40 + compression_length
                records.append(("chunk head", offset, inner))
                while inner < after:
                    kind = body[inner - offset - HEAD]
                    (length,) = struct.unpack_from("<Q", body, inner - offset - HEAD + 1)
                    records.append((f"chunk {mcap_name(kind)}", inner, inner + HEAD + length))
                    inner += HEAD + length
            else:
                records.append((f"{section} {name}", offset, after))
            section = "summary" if name == "data_end" else section
            offset = after
        records.append(("magic at the end", footer_at, mcap.size))
    return records


def mcap_name(opcode: int) -> str:
    from mcap.opcode import Opcode

    return Opcode(opcode).name.lower()


def kinds(records: list[tuple[str, int, int]]) -> list[str]:
    return sorted({kind for kind, _, _ in records})


def fresh_copy(corpus, tmp_path: Path) -> Path:
    bag = tmp_path / "case"
    shutil.rmtree(bag, ignore_errors=True)
    shutil.copytree(corpus[0], bag)
    return bag


@pytest.fixture(scope="module")
def messages(worker, corpus, tmp_path_factory) -> list:
    """The corpus's messages as the worker reads them: a digest of topic, log time and data each."""
    return worker.run(fresh_copy(corpus, tmp_path_factory.mktemp("original")))["read"]["messages"]


def check_outcome(reply: dict, messages: list, bag: Path) -> None:
    """What every case must end in: no crash, exit 0 or 2, nothing changed without a count, a clean repair."""
    assert "crash" not in reply, reply["crash"]
    read = reply["read"]
    if "error" in read:
        assert str(bag) in read["error"]
    elif not read["rejected"]:
        assert read["messages"] == messages, "a damaged bag read without a rejection gave other messages"
    else:
        assert all(m in messages for m in read["messages"])
    for name in ("info", "repair"):
        code, text = reply[name]
        assert code in (0, 2) and "Traceback" not in text, (name, code, text)
        if code == 2:
            assert str(bag) in text, text
    assert not list(bag.glob("*.repairing")) and not list(bag.glob("*.tmp"))
    if reply["repair"][0] == 0:
        after = reply["after_repair"]
        assert after["rejected"] == "", after["rejected"]  # a repaired bag passes every check
        assert all(m in messages for m in after["messages"])


@st.composite
def cuts(draw, records):
    kind = draw(st.sampled_from(kinds(records)))
    chosen = draw(st.sampled_from([r for r in records if r[0] == kind]))
    where = draw(st.sampled_from(["start", "inside the head", "after the head", "middle", "last byte"]))
    _, start, end = chosen
    offset = {
        "start": start,
        "inside the head": start + 1 + draw(st.integers(0, 7)),
        "after the head": start + HEAD,
        "middle": (start + end) // 2,
        "last byte": end - 1,
    }[where]
    return min(max(offset, 0), end)


@st.composite
def flips(draw, records):
    kind = draw(st.sampled_from(kinds(records)))
    _, start, end = draw(st.sampled_from([r for r in records if r[0] == kind]))
    return draw(st.integers(start, end - 1)), draw(st.integers(0, 7))


def test_the_record_map_covers_every_kind(corpus):
    found = set(kinds(corpus[1]))
    for kind in ("chunk message", "chunk schema", "chunk channel", "data message_index", "data data_end"):
        assert kind in found
    assert {"summary chunk_index", "summary statistics", "summary footer", "data header"} <= found


@FUZZ
@given(data=st.data())
def test_truncation_at_every_record_boundary_class(worker, corpus, messages, tmp_path, data):
    offset = data.draw(cuts(corpus[1]), label="cut at")
    bag = fresh_copy(corpus, tmp_path)
    with open(bag / "bag_0.mcap", "r+b") as handle:
        handle.truncate(offset)
    check_outcome(worker.run(bag), messages, bag)


@FUZZ
@given(data=st.data())
def test_bit_flips_in_every_record_kind(worker, corpus, messages, tmp_path, data):
    offset, bit = data.draw(flips(corpus[1]), label="flip")
    bag = fresh_copy(corpus, tmp_path)
    with open(bag / "bag_0.mcap", "r+b") as handle:
        handle.seek(offset)
        byte = handle.read(1)[0]
        handle.seek(offset)
        handle.write(bytes([byte ^ (1 << bit)]))
    check_outcome(worker.run(bag), messages, bag)


HOSTILE_NAMES = ["../bag_0.mcap", "/etc/hostname", "", "a\0b", "outside.mcap", "sub/../../x.mcap", "."]
HOSTILE_VALUES = ["1e999", "-1", "18446744073709551616", "[1, 2]", "{a: b}", "null", "!!python/object:os.system x"]


def alias_bomb(depth: int) -> str:
    lines = ["a0: &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, depth)]
    return "\n".join(lines) + f"\nrosbag2_bagfile_information: *a{depth - 1}\n"


@st.composite
def hostile_metadata(draw, text: str) -> str:
    kind = draw(st.sampled_from(["name", "value", "aliases", "nesting", "junk", "text"]))
    if kind == "name":
        return text.replace("bag_0.mcap", draw(st.sampled_from(HOSTILE_NAMES)))
    if kind == "value":
        lines = text.splitlines()
        number = draw(st.integers(0, len(lines) - 1))
        key = lines[number].split(":")[0]
        lines[number] = f"{key}: {draw(st.sampled_from(HOSTILE_VALUES))}"
        return "\n".join(lines)
    if kind == "aliases":
        return alias_bomb(draw(st.integers(2, 12)))
    if kind == "nesting":
        depth = draw(st.integers(10, 20_000))
        return "rosbag2_bagfile_information: " + "[" * depth + "]" * depth
    if kind == "junk":
        return draw(st.binary(max_size=2_000)).decode("latin-1")
    return draw(st.text(max_size=2_000))


@FUZZ
@given(data=st.data())
def test_hostile_metadata(worker, corpus, messages, tmp_path, data):
    bag = fresh_copy(corpus, tmp_path)
    outside = tmp_path / "outside.mcap"
    shutil.copy(bag / "bag_0.mcap", outside)
    (bag / "outside.mcap").unlink(missing_ok=True)
    (bag / "outside.mcap").symlink_to(outside)
    text = data.draw(hostile_metadata((bag / "metadata.yaml").read_text()), label="metadata")
    (bag / "metadata.yaml").write_bytes(text.encode("utf-8", "surrogateescape"))
    reply = worker.run(bag)
    assert "crash" not in reply, reply["crash"]
    if "error" not in reply["read"]:  # metadata says which topics there are: fewer, never other messages
        assert all(m in messages for m in reply["read"]["messages"])
    assert reply["info"][0] in (0, 2) and "Traceback" not in reply["info"][1], reply["info"]
    if "outside" in text or "../" in text or "/etc/" in text:
        assert reply["info"][0] == 2, reply["info"]
    # repair rebuilds metadata.yaml from the files; a symlink out of the bag is refused, never followed
    assert reply["repair"][0] == 2 and "outside the bag directory" in reply["repair"][1], reply["repair"]
