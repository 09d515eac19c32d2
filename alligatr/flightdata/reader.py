"""The flight file's reader: everything a flight saved, even one cut short.

A flight file is an MCAP file (:mod:`alligatr.flightdata.writer`). One closed cleanly ends
with a summary and a footer, and any MCAP reader opens it; one cut short by ``kill -9``, a
power cut or a full disk has neither, perhaps a torn last chunk, perhaps garbage after it.
:func:`read_flight` reads both the same way, front to back, without the summary: it walks
the top-level records itself (after the 8-byte magic: an opcode byte, a little-endian
uint64 length, the content) and hands each to ``mcap``'s :class:`~mcap.stream_reader.StreamReader`,
which checks its CRCs and decompresses it. A record that is damaged is skipped with a
warning and the walk goes on; a record that runs past the end of the file is the torn tail;
bytes that are not records are skipped to the next chunk that is whole, if there is one.

Each record's sequence number (one counter across channels, from 1) tells what is missing:
a gap in the numbers that no dropout record (the writer's account of what it dropped)
explains is warned about too.

Nothing in a damaged file raises: :class:`FlightFile` has what could be read and a warning
for each thing that could not. Only a path that is not a flight file at all raises
:class:`FlightFileError`.
"""

from __future__ import annotations

import bisect
import io
import itertools
import json
import os
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import orjson
from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader

from alligatr.errors import AlligatrError, describe_exception
from alligatr.flightdata.writer import DROPOUT

__all__ = ["FlightFile", "FlightFileError", "Record", "read_flight"]

MAGIC = b"\x89MCAP0\r\n"
_HEAD = struct.Struct("<BQ")  # a record's opcode and content length
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size and CRC, compression's
_U64 = struct.Struct("<Q")
_U32 = struct.Struct("<I")
#: The records the walk hands to StreamReader; the rest (indexes, statistics) it steps over.
_PARSED = {Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE, Opcode.CHUNK}
_KNOWN = {int(op) for op in Opcode}
_COMPRESSIONS = {b"", b"zstd", b"lz4"}


class FlightFileError(AlligatrError):
    """A path that is not a flight file at all; the message says what it is and what to do."""


@dataclass(frozen=True)
class Record:
    """One record of a flight.

    Attributes:
        sequence: Its number: one counter across the channels, from 1, in the order put.
        topic: Its channel.
        time_s: When it happened, on the run's clock, seconds (the MCAP log time).
        data: Its content, as the JSON decodes (non-finite floats were written as null).
    """

    sequence: int
    topic: str
    time_s: float
    data: dict[str, Any]


@dataclass
class FlightFile:
    """What a flight file holds.

    Attributes:
        path: The file, as given.
        records: Every record read, in file order.
        warnings: One line for each thing that could not be read:
            ``FILE: byte N: what was wrong; skipped``.
        complete: Whether the file was closed cleanly (its footer and closing magic read).
        schemas: Each topic's JSON Schema.
    """

    path: str
    records: list[Record] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    complete: bool = False
    schemas: dict[str, dict[str, Any]] = field(default_factory=dict)

    def topic(self, name: str) -> list[Record]:
        """The records on channel ``name``, in file order."""
        return [r for r in self.records if r.topic == name]

    def first(self, name: str) -> Record | None:
        """The first record on channel ``name``, or None."""
        return next((r for r in self.records if r.topic == name), None)


def read_flight(path: str | os.PathLike[str]) -> FlightFile:
    """Read a flight file, whole or cut short.

    Raises:
        FlightFileError: ``path`` does not exist, cannot be read, or is not an MCAP file
            (it does not start with MCAP's magic).
    """
    name = os.fspath(path)
    data = _load(name)
    flight = FlightFile(name)
    if not data.startswith(MAGIC):
        # a prefix of the magic: a flight file killed as it was created
        flight.warnings.append(f"{name}: byte 0: the file ends within MCAP's magic "
                               f"({len(data)} of 8 bytes): it holds no records")
        return flight
    _Walk(name, data, flight).run()
    _check_sequences(flight)
    return flight


def _load(name: str) -> bytes:
    try:
        with open(name, "rb") as f:
            data = f.read()
    except FileNotFoundError:
        raise FlightFileError(f"{name}: no such file (give the path of a flight file, the "
                              ".mcap a run records)") from None
    except IsADirectoryError:
        raise FlightFileError(f"{name} is a directory, not a flight file (give the path of "
                              "the .mcap file in it)") from None
    except OSError as exc:
        raise FlightFileError(f"cannot read {name}: {exc.strerror or exc}") from exc
    if not data:
        raise FlightFileError(f"{name} is empty, not a flight file (a recorder that died as "
                              "it created the file leaves one: there is nothing to read)")
    if not data.startswith(MAGIC) and not MAGIC.startswith(data):
        raise FlightFileError(f"{name} is not a flight file: it is {_what(data)}, and an MCAP "
                              "file starts with its magic, \\x89MCAP0 (give the .mcap file a "
                              "run records)")
    return data


def _what(data: bytes) -> str:
    """What a file that is not MCAP looks like, for the error."""
    head = data[:4096]
    try:
        text = head.decode()
    except UnicodeDecodeError:
        return f"{len(data)} bytes of binary data starting {data[:8]!r}"
    first = text.strip().splitlines()[0][:40] if text.strip() else ""
    return f"a text file (starting {first!r})"


class _Walk:
    """The walk over one file's top-level records, filling a :class:`FlightFile`."""

    def __init__(self, name: str, data: bytes, flight: FlightFile) -> None:
        self.name, self.data, self.flight = name, data, flight
        self.channels: dict[int, tuple[str, int]] = {}  # id -> (topic, schema id)
        self.schemas: dict[int, dict[str, Any] | None] = {}

    def warn(self, at: int, what: str) -> None:
        self.flight.warnings.append(f"{self.name}: byte {at}: {what}")

    def run(self) -> None:
        data, size = self.data, len(self.data)
        pos = len(MAGIC)
        damaged = False
        while pos < size:
            if pos + _HEAD.size > size:
                self.warn(pos, f"a record cut short after {size - pos} bytes (the flight "
                               "was cut short); skipped")
                return
            opcode, length = _HEAD.unpack_from(data, pos)
            end = pos + _HEAD.size + length
            if opcode not in _KNOWN or end > size:
                # past the end: the torn tail, unless whole chunks follow (a damaged length)
                if end > size and opcode in _KNOWN and _next_chunk(data, pos + 1) is None:
                    self.warn(pos, f"{_opname(opcode)} record of {_HEAD.size + length} bytes "
                                   f"runs past the end of the file ({size} bytes): the flight "
                                   "was cut short; skipped")
                    return
                pos = self.resync(pos, opcode)
                if pos == size:
                    return  # (the warning says it skipped to the end)
                damaged = True
                continue
            if opcode == Opcode.FOOTER:
                self.footer(end)
                return
            if opcode == Opcode.DATA_END and not damaged and not self.flight.warnings:
                self.check_data_crc(pos, data[pos + _HEAD.size:end])
            if opcode in _PARSED and not self.parse(pos, data[pos:end]):
                damaged = True
                if _record_at(data, end) is None:  # its length was damaged too
                    pos = self.resync(pos, opcode, quiet=True)
                    if pos == size:
                        return
                    continue
            if opcode == Opcode.HEADER and pos != len(MAGIC):
                self.warn(pos, "a second Header record; skipped")
            pos = end
        self.warn(pos, "the file ends without a footer (the recorder did not close it: it "
                       "was killed, lost power or filled the disk); records after this are "
                       "not in it")

    def resync(self, pos: int, opcode: int, *, quiet: bool = False) -> int:
        """Skip bytes that are not records to the next whole chunk (or the end)."""
        found = _next_chunk(self.data, pos + 1)
        end = len(self.data) if found is None else found
        if not quiet:
            what = ("zeros" if not any(self.data[pos:min(end, pos + 4096)])
                    else f"opcode 0x{opcode:02x}")
            to = ("to the end of the file" if found is None
                  else f"up to the next chunk, at byte {found}")
            self.warn(pos, f"{end - pos} bytes that are not MCAP records ({what}); skipped "
                           f"{to}")
        return end

    def footer(self, end: int) -> None:
        data, size = self.data, len(self.data)
        tail = data[end:end + len(MAGIC)]
        if tail != MAGIC:
            self.warn(end, "the footer is not followed by MCAP's closing magic (the file was "
                           "cut short as it was closed); all the records are read")
            return
        self.flight.complete = True
        if end + len(MAGIC) < size:
            self.warn(end + len(MAGIC), f"{size - end - len(MAGIC)} bytes after the closing "
                                        "magic; skipped")

    def check_data_crc(self, pos: int, content: bytes) -> None:
        if len(content) < _U32.size:
            return
        (expected,) = _U32.unpack_from(content)
        if expected and zlib.crc32(memoryview(self.data)[:pos]) != expected:
            self.warn(pos, "the data section's CRC does not match: a record outside the "
                           "chunks (a schema, a channel, an index) is damaged; read anyway")

    def parse(self, pos: int, record: bytes) -> bool:
        """Read one Schema, Channel, Message or Chunk record; warn and keep nothing if damaged."""
        try:
            parsed = list(_records(record))
        except Exception as exc:  # struct, CRC, compression, UTF-8 errors alike
            self.warn(pos, f"{_opname(record[0])} record of {len(record)} bytes is damaged "
                           f"({describe_exception(exc)}); skipped")
            return False
        unknown: dict[int, int] = {}
        undecoded: list[str] = []
        records = self.flight.records
        for r in parsed:
            if isinstance(r, Message):
                channel = self.channels.get(r.channel_id)
                if channel is None:
                    unknown[r.channel_id] = unknown.get(r.channel_id, 0) + 1
                    continue
                try:
                    content = orjson.loads(r.data)
                except orjson.JSONDecodeError as exc:
                    undecoded.append(f"sequence {r.sequence} on {channel[0]}: {exc}")
                    continue
                if not isinstance(content, dict):
                    undecoded.append(f"sequence {r.sequence} on {channel[0]}: a "
                                     f"{type(content).__name__}, not an object")
                    continue
                records.append(Record(r.sequence, channel[0], r.log_time / 1e9, content))
            elif isinstance(r, Schema):
                self.schema(pos, r)
            elif isinstance(r, Channel):
                self.channels[r.id] = (r.topic, r.schema_id)
                schema = self.schemas.get(r.schema_id)
                if schema is not None:
                    self.flight.schemas[r.topic] = schema
        for channel_id, count in unknown.items():
            self.warn(pos, f"{count} message{'s' if count > 1 else ''} on channel "
                           f"{channel_id}, which no Channel record before it defines; skipped")
        if undecoded:
            n = len(undecoded)
            self.warn(pos, f"{n} message{'s' if n > 1 else ''} whose data is not a JSON "
                           f"object ({undecoded[0]}{', ...' if n > 1 else ''}); skipped")
        return True

    def schema(self, pos: int, schema: Schema) -> None:
        if schema.id in self.schemas:
            return  # (repeated: the writer puts them outside the first chunk and in it)
        try:
            content = json.loads(schema.data) if schema.data else {}
        except ValueError as exc:
            self.warn(pos, f"schema {schema.name!r} is not JSON ({exc}); skipped")
            self.schemas[schema.id] = None
            return
        self.schemas[schema.id] = content if isinstance(content, dict) else None


def _records(record: bytes) -> Iterator[Any]:
    """The MCAP records in one top-level record (a chunk's, for a Chunk), CRCs checked."""
    reader = StreamReader(io.BytesIO(record), skip_magic=True, validate_crcs=True)
    try:
        yield from reader.records
    except EndOfFile:  # the record's end: StreamReader reads on until the stream ends
        return


def _opname(opcode: int) -> str:
    try:
        return f"a {Opcode(opcode).name.title().replace('_', '')}"
    except ValueError:
        return f"an unknown (0x{opcode:02x})"


def _record_at(data: bytes, pos: int) -> int | None:
    """``pos``'s record's end, if a record of a known kind starts there and fits; else None."""
    if pos == len(data):
        return pos
    if pos + _HEAD.size > len(data):
        return None
    opcode, length = _HEAD.unpack_from(data, pos)
    end = pos + _HEAD.size + length
    return end if opcode in _KNOWN and end <= len(data) else None


def _next_chunk(data: bytes, pos: int) -> int | None:
    """Where the next record that looks like a whole Chunk starts, at or after ``pos``.

    A Chunk's fields must add up to its length exactly, which random bytes almost never do;
    its CRC, checked as it is read, does the rest.
    """
    size, opcode = len(data), bytes([Opcode.CHUNK])
    at = data.find(opcode, pos)
    while at != -1:
        if _looks_like_chunk(data, at, size):
            return at
        at = data.find(opcode, at + 1)
    return None


def _looks_like_chunk(data: bytes, at: int, size: int) -> bool:
    head = at + _HEAD.size
    if head + _CHUNK_HEAD.size > size:
        return False
    length: int = _HEAD.unpack_from(data, at)[1]
    end = head + length
    if end > size:
        return False
    compression_length: int = _CHUNK_HEAD.unpack_from(data, head)[4]
    name_at = head + _CHUNK_HEAD.size
    if compression_length > 8 or name_at + compression_length + _U64.size > end:
        return False
    if data[name_at:name_at + compression_length] not in _COMPRESSIONS:
        return False
    records_length: int = _U64.unpack_from(data, name_at + compression_length)[0]
    return name_at + compression_length + _U64.size + records_length == end


def _check_sequences(flight: FlightFile) -> None:
    """Warn of each gap in the sequence numbers that no dropout record explains."""
    numbers = sorted({r.sequence for r in flight.records if r.sequence > 0})
    if not numbers:
        return
    spans: list[tuple[int, int]] = []
    for r in flight.records:
        if r.topic == DROPOUT:
            first, last = r.data.get("first_sequence"), r.data.get("last_sequence")
            if isinstance(first, int) and isinstance(last, int) and first <= last:
                spans.append((first, last))
    merged = _merge(spans)
    starts = [s for s, _ in merged]
    gaps = [(1, numbers[0] - 1)] if numbers[0] > 1 else []
    gaps += [(a + 1, b - 1) for a, b in itertools.pairwise(numbers) if b > a + 1]
    for lo, hi in gaps:
        for a, b in _uncovered(lo, hi, merged, starts):
            which = f"record {a} is" if a == b else f"records {a} to {b} are"
            flight.warnings.append(f"{flight.path}: {which} missing (no dropout record "
                                   "explains them)")


def _merge(spans: list[tuple[int, int]]) -> list[tuple[int, int]]:
    merged: list[tuple[int, int]] = []
    for s, e in sorted(spans):
        if merged and s <= merged[-1][1] + 1:
            merged[-1] = (merged[-1][0], max(merged[-1][1], e))
        else:
            merged.append((s, e))
    return merged


def _uncovered(lo: int, hi: int, merged: list[tuple[int, int]],
               starts: list[int]) -> list[tuple[int, int]]:
    """The parts of ``lo..hi`` that no span of ``merged`` (sorted, disjoint) covers."""
    out: list[tuple[int, int]] = []
    at = lo
    for s, e in merged[max(bisect.bisect_right(starts, lo) - 1, 0):]:
        if s > hi:
            break
        if e < at:
            continue
        if s > at:
            out.append((at, s - 1))
        at = e + 1
        if at > hi:
            return out
    out.append((at, hi))
    return out
