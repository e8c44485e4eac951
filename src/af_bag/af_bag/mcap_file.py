"""One mcap file read with every length and CRC checked: what the reader, ``af bag info`` and repair read through.

Every record's length is compared with the bytes the file still has before the record is read, so a length near
2**64 or a file cut short is a counted problem, never an allocation. The CRCs a file carries (non-zero) are
compared: the summary CRC when the summary is loaded, each chunk's CRC before its records are used, the
data-section CRC in a full check. A chunk that fails is skipped and counted, with the messages its message
indexes say it held, and reading goes on with the next chunk; in a streaming read (repair of a file without
summary) a record whose framing is broken is skipped up to the next chunk that passes its CRC.

Records are parsed with the ``mcap`` library's record classes, from the bounded bytes of one record each.
"""

from __future__ import annotations

import heapq
import itertools
import mmap
import os
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Message,
    MessageIndex,
    Metadata,
    Schema,
    Statistics,
)

from af_bag.errors import BagError

MAGIC = b"\x89MCAP0\r\n"
HEAD = 9  # opcode (1 byte) and record length (8)
FOOTER_BYTES = HEAD + 20
DATA_END_BYTES = HEAD + 4
MAX_CHUNK_BYTES = 1 << 30
"""The largest decompressed chunk accepted (rosbag2 writes about 768 KiB, this project 64 KiB)."""

_PARSERS = {
    Opcode.HEADER: Header.read,
    Opcode.SCHEMA: Schema.read,
    Opcode.CHANNEL: Channel.read,
    Opcode.CHUNK: Chunk.read,
    Opcode.MESSAGE_INDEX: MessageIndex.read,
    Opcode.CHUNK_INDEX: ChunkIndex.read,
    Opcode.STATISTICS: Statistics.read,
    Opcode.METADATA: Metadata.read,
    Opcode.DATA_END: DataEnd.read,
    Opcode.FOOTER: Footer.read,
}
_SKIPPED = {Opcode.ATTACHMENT, Opcode.ATTACHMENT_INDEX, Opcode.METADATA_INDEX, Opcode.SUMMARY_OFFSET}


class Corrupt(Exception):
    """A record that cannot be trusted: cut short, a length past the file, a CRC mismatch, a body that does not
    parse. Internal: the reading functions count it or turn it into a :class:`BagError`."""


@dataclass
class Rejections:
    """What a read skipped: chunks that failed (CRC, framing, parse), the messages they held (from their message
    indexes), other records that failed, bytes skipped to resynchronise, and one line per problem."""

    chunks: int = 0
    messages: int = 0
    records: int = 0
    skipped_bytes: int = 0
    problems: list[str] = field(default_factory=list)

    def __bool__(self) -> bool:
        return bool(self.chunks or self.messages or self.records or self.skipped_bytes)

    def add(self, other: Rejections) -> None:
        self.chunks += other.chunks
        self.messages += other.messages
        self.records += other.records
        self.skipped_bytes += other.skipped_bytes
        self.problems += other.problems

    def describe(self) -> str:
        """One line: ``12 message(s) in 1 chunk(s) that failed their check ...`` (empty when nothing was rejected)."""
        if not self:
            return ""
        parts = [f"{self.messages} message(s) in {self.chunks} chunk(s) that failed their check"] if self.chunks else []
        if self.messages and not self.chunks:
            parts.append(f"{self.messages} message(s) rejected")
        if self.records:
            parts.append(f"{self.records} other corrupt record(s)")
        if self.skipped_bytes:
            parts.append(f"{self.skipped_bytes} unreadable byte(s) skipped")
        first = f"; first: {self.problems[0]}" if self.problems else ""
        return ", ".join(parts) + first


@dataclass
class Summary:
    """The summary section of a complete file (its CRC checked) and where its data section ends."""

    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    statistics: Statistics | None
    chunk_indexes: list[ChunkIndex]
    data_end: int  # offset of the DataEnd record
    data_crc: int  # 0: the writer stored none


def parse(opcode: int, body: bytes | memoryview) -> McapRecord:
    """The record of kind ``opcode`` in ``body`` (its bytes after the 9-byte head); raises :class:`Corrupt`."""
    stream = ReadDataStream(BytesIO(body))
    try:
        if opcode == Opcode.MESSAGE:
            record = Message.read(stream, len(body))
        else:
            record = _PARSERS[Opcode(opcode)](stream)
    except (McapError, struct.error, ValueError, KeyError) as error:  # ValueError: bad UTF-8, unknown opcode
        raise Corrupt(f"{_name(opcode)} record does not parse ({type(error).__name__})") from None
    if stream.count > len(body):
        raise Corrupt(f"{_name(opcode)} record longer than its length field")
    return record


def _name(opcode: int) -> str:
    try:
        return Opcode(opcode).name.lower()
    except ValueError:
        return f"unknown (opcode {opcode:#04x})"


class McapFile:
    """A memory-mapped mcap file; use as a context manager. Raises :class:`BagError` for what is not mcap at all."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        try:
            with open(self.path, "rb") as handle:
                size = os.fstat(handle.fileno()).st_size
                if size < len(MAGIC) + HEAD:
                    raise BagError(f"{self.path}: {size} bytes, too short to be an mcap file")
                self._map = mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ)
        except OSError as error:
            raise BagError(f"{self.path}: cannot be read ({error.strerror or error})") from None
        self.size = size
        self.buf = self._map  # slices are copies of what they cover, so closing never meets a live view
        if self.buf[: len(MAGIC)] != MAGIC:
            self.close()
            raise BagError(f"{self.path}: not an mcap file (no mcap magic at its start)")

    def close(self) -> None:
        self._map.close()

    def crc(self, start: int, end: int, value: int = 0) -> int:
        """The CRC32 of bytes ``start:end``, read a block at a time (files can be larger than memory)."""
        for block in range(start, end, 1 << 20):
            value = zlib.crc32(self.buf[block : min(block + (1 << 20), end)], value)
        return value

    def __enter__(self) -> McapFile:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def record_at(self, offset: int, end: int | None = None) -> tuple[int, bytes, int]:
        """``(opcode, body, next offset)`` of the record at ``offset``; its length is checked against ``end``."""
        end = self.size if end is None else end
        if offset < 0 or end - offset < HEAD:
            raise Corrupt(f"record at byte {offset} cut short ({max(end - offset, 0)} of its 9 head bytes)")
        opcode = self.buf[offset]
        (length,) = struct.unpack_from("<Q", self.buf, offset + 1)
        if length > end - offset - HEAD:
            raise Corrupt(
                f"{_name(opcode)} record at byte {offset} claims {length} bytes, {end - offset - HEAD} remain "
                "(cut short or corrupt)"
            )
        start = offset + HEAD
        return opcode, self.buf[start : start + length], start + length

    def header(self) -> Header:
        """The Header record; raises :class:`BagError` when it is missing or corrupt."""
        try:
            opcode, body, _ = self.record_at(len(MAGIC))
            if opcode != Opcode.HEADER:
                raise Corrupt(f"first record is {_name(opcode)}, not header")
            return parse(opcode, body)  # type: ignore[return-value]
        except Corrupt as error:
            raise BagError(f"{self.path}: not an mcap file (no valid header: {error})") from None

    def summary(self) -> Summary:
        """The summary, CRC-checked; raises :class:`Corrupt` saying why the file is not complete."""
        footer_at = self.size - len(MAGIC) - FOOTER_BYTES
        if footer_at < len(MAGIC) or self.buf[self.size - len(MAGIC) :] != MAGIC:
            raise Corrupt("no footer (cut short?)")
        opcode, body, _ = self.record_at(footer_at)
        if opcode != Opcode.FOOTER or len(body) != 20:
            raise Corrupt("no footer (cut short?)")
        footer: Footer = parse(opcode, body)  # type: ignore[assignment]
        if footer.summary_start == 0:
            raise Corrupt("no summary section")
        start = footer.summary_start
        if not len(MAGIC) + DATA_END_BYTES <= start <= footer_at:
            raise Corrupt(f"summary start {start} outside the file's {self.size} bytes")
        if footer.summary_crc:
            crc = self.crc(footer_at, footer_at + HEAD + 16, self.crc(start, footer_at))
            if crc != footer.summary_crc:
                raise Corrupt(f"summary CRC mismatch (stored {footer.summary_crc:#010x}, computed {crc:#010x})")
        data_end = start - DATA_END_BYTES
        opcode, body, _ = self.record_at(data_end, start)
        if opcode != Opcode.DATA_END:
            raise Corrupt("no data end record before the summary")
        data_crc = parse(opcode, body).data_section_crc  # type: ignore[attr-defined]
        schemas, channels, indexes, statistics = {}, {}, [], None
        offset = start
        while offset < footer_at:
            opcode, body, offset = self.record_at(offset, footer_at)
            if opcode in _SKIPPED:
                continue
            record = parse(opcode, body)
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, ChunkIndex):
                if record.chunk_start_offset + record.chunk_length > data_end:
                    raise Corrupt(f"chunk index points past the data section (offset {record.chunk_start_offset})")
                indexes.append(record)
            elif isinstance(record, Statistics):
                statistics = record
        return Summary(schemas, channels, statistics, indexes, data_end, data_crc)

    def data_crc_matches(self, summary: Summary) -> bool:
        """Whether the data section's CRC is right (True when the writer stored none)."""
        return not summary.data_crc or self.crc(0, summary.data_end) == summary.data_crc

    def chunk_records(self, offset: int, end: int | None = None) -> tuple[list[McapRecord], int]:
        """The records inside the chunk at ``offset`` (CRC checked) and the offset after it; raises Corrupt."""
        opcode, body, after = self.record_at(offset, end)
        if opcode != Opcode.CHUNK:
            raise Corrupt(f"record at byte {offset} is {_name(opcode)}, not the chunk its index names")
        chunk: Chunk = parse(opcode, body)  # type: ignore[assignment]
        data = _decompress(chunk)
        if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
            raise Corrupt(f"chunk at byte {offset}: CRC mismatch")
        records, inner = [], 0
        view = memoryview(data)
        while inner < len(data):
            if len(data) - inner < HEAD:
                raise Corrupt(f"chunk at byte {offset}: record cut short inside it")
            kind = data[inner]
            (length,) = struct.unpack_from("<Q", data, inner + 1)
            if length > len(data) - inner - HEAD:
                raise Corrupt(f"chunk at byte {offset}: inner {_name(kind)} record claims {length} bytes")
            body = view[inner + HEAD : inner + HEAD + length]
            inner += HEAD + length
            if kind in (Opcode.MESSAGE, Opcode.SCHEMA, Opcode.CHANNEL):
                records.append(parse(kind, body))
        return records, after

    def indexed_count(self, index: ChunkIndex, channel_ids: set[int] | None) -> int:
        """How many messages (of ``channel_ids``; None: all) the message indexes of a chunk list (0 if unreadable)."""
        count = 0
        for channel_id, offset in index.message_index_offsets.items():
            if channel_ids is not None and channel_id not in channel_ids:
                continue
            try:
                opcode, body, _ = self.record_at(offset)
                if opcode == Opcode.MESSAGE_INDEX:
                    count += len(parse(opcode, body).records)  # type: ignore[attr-defined]
            except Corrupt:
                pass
        return count

    def messages(
        self, summary: Summary, channel_ids: set[int] | None, rejected: Rejections
    ) -> Iterator[tuple[Channel, Message]]:
        """Messages of ``channel_ids`` (None: all) in log-time order, chunk by chunk; failing chunks are counted."""
        indexes = sorted(summary.chunk_indexes, key=lambda c: (c.message_start_time, c.chunk_start_offset))
        if channel_ids is not None:
            indexes = [c for c in indexes if channel_ids & c.message_index_offsets.keys()]
        pending: list[tuple[int, int, Message]] = []
        order = itertools.count()
        for position, index in enumerate(indexes):
            try:
                records, after = self.chunk_records(index.chunk_start_offset, summary.data_end)
                if after != index.chunk_start_offset + index.chunk_length:
                    raise Corrupt(f"chunk at byte {index.chunk_start_offset}: length differs from its index")
            except Corrupt as error:
                self.reject_chunk(rejected, str(error), self.indexed_count(index, channel_ids))
                records = []
            for record in records:
                if not isinstance(record, Message):
                    continue
                if channel_ids is not None and record.channel_id not in channel_ids:
                    continue
                if record.channel_id not in summary.channels:
                    rejected.messages += 1
                    rejected.problems.append(f"{self.path}: message on unknown channel {record.channel_id}")
                    continue
                heapq.heappush(pending, (record.log_time, next(order), record))
            # Later chunks start no earlier than the next one: what is older than it can go out now.
            horizon = indexes[position + 1].message_start_time if position + 1 < len(indexes) else None
            while pending and (horizon is None or pending[0][0] < horizon):
                message = heapq.heappop(pending)[2]
                yield summary.channels[message.channel_id], message

    def reject_chunk(self, rejected: Rejections, problem: str, messages: int) -> None:
        rejected.chunks += 1
        rejected.messages += messages
        rejected.problems.append(f"{self.path}: {problem}")

    def check(self) -> tuple[Summary | None, Rejections, str]:
        """A full check: ``(summary or None, rejections, why the file is not complete or "")``."""
        rejected = Rejections()
        try:
            summary = self.summary()
        except Corrupt as error:
            return None, rejected, str(error)
        for _ in self.messages(summary, None, rejected):
            pass
        if rejected:
            return summary, rejected, rejected.problems[0].removeprefix(f"{self.path}: ")
        if not self.data_crc_matches(summary):
            rejected.records += 1  # every chunk passed: the damage is in a record outside the chunks
            rejected.problems.append(f"{self.path}: data section CRC mismatch outside every chunk")
            return summary, rejected, "data section CRC mismatch"
        return summary, rejected, ""

    def stream(self, rejected: Rejections) -> Iterator[McapRecord]:
        """Every readable record of the data section in file order, chunks opened (for repair).

        Skips chunks that fail and, where a record's framing is broken, everything up to the next chunk that
        passes its CRC. Afterwards :attr:`end_problem` says why reading stopped before a data end record ("" when
        it reached one with a matching CRC).
        """
        self.end_problem = "no footer"
        offset = len(MAGIC)
        trusted_chunk = False  # message indexes after a chunk that failed (or was no chunk) count as rejected
        while offset < self.size:
            try:
                opcode, body, after = self.record_at(offset)
            except Corrupt as error:
                resume = self._next_good_chunk(offset + 1)
                if resume is None:
                    self.end_problem = f"truncated ({error})"
                    return
                rejected.skipped_bytes += resume - offset
                rejected.problems.append(f"{self.path}: {error}; skipped to the chunk at byte {resume}")
                offset, trusted_chunk = resume, False
                continue
            if opcode == Opcode.CHUNK:
                try:
                    records, _ = self.chunk_records(offset)
                except Corrupt as error:
                    self.reject_chunk(rejected, str(error), 0)
                    trusted_chunk = False
                else:
                    trusted_chunk = True
                    yield from records
            elif opcode == Opcode.MESSAGE_INDEX:
                if not trusted_chunk:
                    try:
                        rejected.messages += len(parse(opcode, body).records)  # type: ignore[attr-defined]
                    except Corrupt:
                        rejected.records += 1
            elif opcode == Opcode.DATA_END:
                crc = parse(opcode, body).data_section_crc  # type: ignore[attr-defined]
                computed = self.crc(0, offset)
                self.end_problem = "" if not crc or crc == computed else "data section CRC mismatch"
                if self.end_problem and not rejected:
                    rejected.records += 1
                return
            elif opcode in _SKIPPED:
                trusted_chunk = False
            else:
                trusted_chunk = False
                try:
                    if opcode == Opcode.FOOTER:
                        raise Corrupt("footer without data end record")
                    yield parse(opcode, body)
                except Corrupt as error:
                    rejected.records += 1
                    rejected.problems.append(f"{self.path}: record at byte {offset}: {error}")
            offset = after

    def _next_good_chunk(self, start: int) -> int | None:
        """The offset of the next chunk after ``start`` whose framing and CRC are right, or None."""
        chunk_opcode = bytes([Opcode.CHUNK])
        while (found := self._map.find(chunk_opcode, start)) != -1:
            start = found + 1
            try:
                if not self._plausible_chunk(found):
                    continue
                self.chunk_records(found)
            except Corrupt:
                continue
            return found
        return None

    def _plausible_chunk(self, offset: int) -> bool:
        """Whether the bytes at ``offset`` frame a chunk with a CRC (cheap checks before reading it)."""
        fields = offset + HEAD
        if self.size - fields < 40:
            return False
        (length,) = struct.unpack_from("<Q", self.buf, offset + 1)
        crc, name_length = struct.unpack_from("<II", self.buf, fields + 24)
        if crc == 0 or name_length > 8 or self.size - fields < 40 + name_length:
            return False
        (data_length,) = struct.unpack_from("<Q", self.buf, fields + 32 + name_length)
        return length == 40 + name_length + data_length and length <= self.size - fields


def _decompress(chunk: Chunk) -> bytes:
    if chunk.uncompressed_size > MAX_CHUNK_BYTES:
        raise Corrupt(f"chunk claims {chunk.uncompressed_size} bytes uncompressed (at most {MAX_CHUNK_BYTES})")
    if chunk.compression == "":
        if len(chunk.data) != chunk.uncompressed_size:
            raise Corrupt("uncompressed chunk whose size field differs from its data")
        return chunk.data
    try:
        if chunk.compression == "zstd":
            import zstandard

            data = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
        elif chunk.compression == "lz4":
            import lz4.frame

            data = lz4.frame.decompress(chunk.data)
        else:
            raise Corrupt(f"chunk compression {chunk.compression!r} unknown (expected '', zstd or lz4)")
    except ImportError:
        raise Corrupt(f"chunk compression {chunk.compression!r} needs a package not installed here") from None
    except Corrupt:
        raise
    except Exception as error:  # the decompressors raise their own error types
        raise Corrupt(f"chunk does not decompress ({type(error).__name__})") from None
    if len(data) != chunk.uncompressed_size:
        raise Corrupt("chunk decompresses to another size than it claims")
    return data
