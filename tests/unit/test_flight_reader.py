"""alligatr.flightdata.reader: a flight file reads up to its damage, whatever the damage,
and says what it could not read."""

from __future__ import annotations

import json
import random
import time
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from support import wait_for

from alligatr.flightdata.reader import FlightFileError, read_flight
from alligatr.flightdata.writer import DROPOUT, DROPOUT_SCHEMA, DROPOUT_SCHEMA_NAME, FlightWriter

CHANNELS: dict[str, tuple[str, dict[str, Any]]] = {
    "/state": ("test.State", {"type": "object"}),
    "/event": ("test.Event", {"type": "object"}),
}
CHUNKS, PER_CHUNK = 4, 8
TOTAL = CHUNKS * PER_CHUNK


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> tuple[bytes, list[tuple[int, int]]]:
    """A closed flight of CHUNKS chunks of PER_CHUNK records (record i is sequence i + 1),
    and each chunk's (start, end) byte offsets."""
    path = tmp_path_factory.mktemp("flight") / "f.mcap"
    w = FlightWriter(path, CHANNELS, sync_s=60)  # a chunk at each urgent record, no other
    w.open()
    for c in range(CHUNKS):
        for k in range(PER_CHUNK):
            i = c * PER_CHUNK + k
            w.put("/state" if k % 2 else "/event", 0.1 * i,
                  {"i": i, "x": float("inf") if k == 3 else i / 7}, urgent=k == PER_CHUNK - 1)
        wait_for(lambda c=c: w.stats.written == (c + 1) * PER_CHUNK)  # type: ignore[misc]
    w.close()
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    chunks = sorted((ci.chunk_start_offset, ci.chunk_start_offset + ci.chunk_length)
                    for ci in summary.chunk_indexes)
    assert len(chunks) == CHUNKS
    return path.read_bytes(), chunks


def record_starts(data: bytes) -> list[int]:
    """Where each top-level record of a whole MCAP file starts."""
    starts, at = [], 8
    while at < len(data) - 8:
        starts.append(at)
        at += 9 + int.from_bytes(data[at + 1:at + 9], "little")
    assert at == len(data) - 8  # (the closing magic)
    return starts


def chunk_records(c: int) -> list[int]:
    return list(range(c * PER_CHUNK, (c + 1) * PER_CHUNK))


def flipped(data: bytes, at: int, n: int = 4) -> bytes:
    return data[:at] + bytes(b ^ 0x5A for b in data[at:at + n]) + data[at + n:]


# -- whole files


def test_a_closed_flight_reads_whole(tmp_path: Path,
                                    flight: tuple[bytes, list[tuple[int, int]]]) -> None:
    data, _ = flight
    path = tmp_path / "f.mcap"
    path.write_bytes(data)
    got = read_flight(path)
    assert got.warnings == []
    assert got.complete
    assert [r.data["i"] for r in got.records] == list(range(TOTAL))
    assert [r.sequence for r in got.records] == list(range(1, TOTAL + 1))
    assert got.records[3].data["x"] is None  # (inf, written as null)
    assert got.records[9].time_s == pytest.approx(0.9)
    assert got.records[9].topic == "/state"
    assert set(got.schemas) == {"/state", "/event", DROPOUT}
    assert got.path == str(path)


# -- cut short


def test_a_flight_cut_anywhere_keeps_every_chunk_before_the_cut(
        tmp_path: Path, flight: tuple[bytes, list[tuple[int, int]]]) -> None:
    data, chunks = flight
    path = tmp_path / "cut.mcap"
    # every byte of the last chunk and what follows it (the summary, the footer), and of each
    # record's opcode and length; every 5th elsewhere
    starts = record_starts(data)
    cuts = {at + k for at in starts for k in range(10)} | set(range(chunks[-1][0], len(data)))
    cuts |= set(range(8, len(data), 5))
    for cut in sorted(c for c in cuts if 8 <= c < len(data)):
        path.write_bytes(data[:cut])
        got = read_flight(path)
        whole = sum(1 for _, end in chunks if end <= cut)
        assert [r.data["i"] for r in got.records] == list(range(whole * PER_CHUNK)), cut
        assert not got.complete, cut
        assert got.warnings, cut  # a torn record, or at least the missing footer
        assert not any("missing" in w for w in got.warnings), cut
        assert all(w.startswith(f"{path}: byte ") for w in got.warnings), cut


def test_a_flight_cut_in_its_magic_holds_nothing(
        tmp_path: Path, flight: tuple[bytes, list[tuple[int, int]]]) -> None:
    data, _ = flight
    path = tmp_path / "cut.mcap"
    for cut in range(1, 8):
        path.write_bytes(data[:cut])
        got = read_flight(path)
        assert got.records == []
        assert got.warnings == [f"{path}: byte 0: the file ends within MCAP's magic ({cut} of "
                                "8 bytes): it holds no records"]


def test_a_cut_in_the_last_chunk_is_warned_as_the_torn_tail(
        tmp_path: Path, flight: tuple[bytes, list[tuple[int, int]]]) -> None:
    data, chunks = flight
    start, end = chunks[-1]
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[:(start + end) // 2])
    got = read_flight(path)
    assert got.warnings == [
        f"{path}: byte {start}: a Chunk record of {end - start} bytes runs past the end "
        f"of the file ({(start + end) // 2} bytes): the flight was cut short; skipped"]
    assert [r.data["i"] for r in got.records] == list(range((CHUNKS - 1) * PER_CHUNK))


def test_garbage_after_a_cut_is_skipped(
        tmp_path: Path, flight: tuple[bytes, list[tuple[int, int]]]) -> None:
    data, chunks = flight
    path = tmp_path / "cut.mcap"
    kept = list(range(2 * PER_CHUNK))
    path.write_bytes(data[:chunks[2][0]] + bytes(4096))  # a power cut: the new block is zeros
    got = read_flight(path)
    assert [r.data["i"] for r in got.records] == kept
    assert got.warnings == [f"{path}: byte {chunks[2][0]}: 4096 bytes that are not MCAP "
                            "records (zeros); skipped to the end of the file"]
    rng = random.Random(7)
    for _ in range(50):
        noise = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 3000)))
        path.write_bytes(data[:chunks[2][0]] + noise)
        got = read_flight(path)
        assert [r.data["i"] for r in got.records] == kept
        assert got.warnings


# -- damaged


def test_a_damaged_last_chunk_is_skipped_with_a_warning(
        tmp_path: Path, flight: tuple[bytes, list[tuple[int, int]]]) -> None:
    data, chunks = flight
    start, end = chunks[-1]
    path = tmp_path / "bad.mcap"
    path.write_bytes(flipped(data, (start + end) // 2))
    got = read_flight(path)
    assert len(got.warnings) == 1
    assert got.warnings[0].startswith(f"{path}: byte {start}: a Chunk record of "
                                      f"{end - start} bytes is damaged (")
    assert got.warnings[0].endswith("); skipped")
    assert [r.data["i"] for r in got.records] == list(range((CHUNKS - 1) * PER_CHUNK))
    assert got.complete  # (its footer is there)


def test_a_damaged_middle_chunk_is_skipped_and_the_later_ones_read(
        tmp_path: Path, flight: tuple[bytes, list[tuple[int, int]]]) -> None:
    data, chunks = flight
    start, end = chunks[1]
    path = tmp_path / "bad.mcap"
    path.write_bytes(flipped(data, end - 10))
    got = read_flight(path)
    assert [r.data["i"] for r in got.records] == chunk_records(0) + chunk_records(2) + \
        chunk_records(3)
    assert len(got.warnings) == 2
    assert got.warnings[0].startswith(f"{path}: byte {start}: a Chunk record")
    assert got.warnings[1] == (f"{path}: records {PER_CHUNK + 1} to {2 * PER_CHUNK} are "
                               "missing (no dropout record explains them)")


def test_a_damaged_first_chunk_leaves_the_others_decodable(
        tmp_path: Path, flight: tuple[bytes, list[tuple[int, int]]]) -> None:
    data, chunks = flight
    start, end = chunks[0]
    path = tmp_path / "bad.mcap"
    path.write_bytes(flipped(data, (start + end) // 2))
    got = read_flight(path)  # (the schemas and channels are outside it too)
    assert [r.data["i"] for r in got.records] == list(range(PER_CHUNK, TOTAL))
    assert set(got.schemas) == {"/state", "/event", DROPOUT}
    assert got.warnings[-1] == (f"{path}: records 1 to {PER_CHUNK} are missing (no dropout "
                                "record explains them)")


@pytest.mark.parametrize("length", [2**40, 100, 1])
def test_a_middle_chunk_whose_length_is_damaged_is_skipped_to_the_next_chunk(
        tmp_path: Path, flight: tuple[bytes, list[tuple[int, int]]], length: int) -> None:
    data, chunks = flight
    start, _ = chunks[1]
    path = tmp_path / "bad.mcap"
    path.write_bytes(data[:start + 1] + length.to_bytes(8, "little") + data[start + 9:])
    got = read_flight(path)
    assert [r.data["i"] for r in got.records] == chunk_records(0) + chunk_records(2) + \
        chunk_records(3)
    assert got.warnings[0].startswith(f"{path}: byte {start}: ")
    assert "missing" in got.warnings[-1]
    assert got.complete


def test_random_damage_never_raises(tmp_path: Path,
                                    flight: tuple[bytes, list[tuple[int, int]]]) -> None:
    data, _ = flight
    path = tmp_path / "bad.mcap"
    rng = random.Random(2024)
    for _ in range(300):
        damaged = bytearray(data)
        for _ in range(rng.randrange(1, 6)):
            at = rng.randrange(8, len(data))
            damaged[at] = rng.randrange(256)
        path.write_bytes(bytes(damaged))
        got = read_flight(path)
        assert {r.data["i"] for r in got.records} <= set(range(TOTAL))


# -- sequence numbers (files written with mcap's own Writer, for exact control)


def write_raw(path: Path, messages: list[tuple[str, int, bytes]]) -> None:
    """An MCAP file of (topic, sequence, payload), at 1 s per sequence."""
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="", library="test")
        ids = {}
        for topic, (name, schema) in {**CHANNELS,
                                      DROPOUT: (DROPOUT_SCHEMA_NAME, DROPOUT_SCHEMA)}.items():
            schema_id = w.register_schema(name, "jsonschema", json.dumps(schema).encode())
            ids[topic] = w.register_channel(topic, "json", schema_id)
        for topic, sequence, payload in messages:
            w.add_message(ids.get(topic, 99), sequence * 10**9, payload, sequence * 10**9,
                          sequence)
        w.finish()  # type: ignore[no-untyped-call]


def state(i: int) -> tuple[str, int, bytes]:
    return ("/state", i, json.dumps({"i": i}).encode())


def test_a_gap_no_dropout_record_explains_is_warned(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    write_raw(path, [state(3), state(4), state(7), state(9)])
    assert read_flight(path).warnings == [
        f"{path}: records 1 to 2 are missing (no dropout record explains them)",
        f"{path}: records 5 to 6 are missing (no dropout record explains them)",
        f"{path}: record 8 is missing (no dropout record explains them)"]


def test_a_gap_a_dropout_record_explains_is_not_warned(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    dropout = {"count": 3, "first_sequence": 2, "last_sequence": 4, "from_s": 2.0,
               "to_s": 4.0}
    write_raw(path, [state(1), (DROPOUT, 5, json.dumps(dropout).encode()), state(6),
                     state(9)])
    got = read_flight(path)
    assert got.warnings == [f"{path}: records 7 to 8 are missing (no dropout record "
                            "explains them)"]
    assert got.first(DROPOUT) is not None
    assert got.first(DROPOUT).data == dropout  # type: ignore[union-attr]


def test_messages_on_unknown_channels_or_not_json_are_skipped_with_a_warning(
        tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    write_raw(path, [state(1), ("/unregistered", 2, b"{}"), ("/state", 3, b"{not json"),
                     ("/state", 4, b"[1, 2]"), state(5)])
    got = read_flight(path)
    assert [r.sequence for r in got.records] == [1, 5]
    assert len(got.warnings) == 3
    assert "1 message on channel 99, which no Channel record before it defines; skipped" in \
        got.warnings[0]
    assert "2 messages whose data is not a JSON object (sequence 3 on /state: unexpected " \
        "character" in got.warnings[1]
    assert got.warnings[1].endswith(", ...); skipped")
    assert got.warnings[2] == (f"{path}: records 2 to 4 are missing (no dropout record "
                               "explains them)")


def test_a_long_flight_reads_in_seconds(tmp_path: Path) -> None:
    path = tmp_path / "long.mcap"
    with open(path, "wb") as f:  # 900 s at 30 records/s, a chunk each 0.25 s as the writer does
        w = Writer(f, compression=CompressionType.ZSTD, enable_data_crcs=True)
        w.start(profile="", library="test")
        schema = w.register_schema("S", "jsonschema", b"{}")
        channel = w.register_channel("/state", "json", schema)
        for i in range(900 * 30):
            payload = json.dumps({"time_s": i / 30, "x_m": i * 0.01, "y_m": -i * 0.02,
                                  "z_m": 12.5, "yaw_rad": 0.1, "mode": "GUIDED"}).encode()
            w.add_message(channel, round(i / 30 * 1e9), payload, round(i / 30 * 1e9), i + 1)
            if i % 8 == 7:
                w.flush()  # type: ignore[no-untyped-call]
        w.finish()  # type: ignore[no-untyped-call]
    started = time.monotonic()
    got = read_flight(path)
    took_s = time.monotonic() - started
    assert len(got.records) == 27000
    assert got.warnings == []
    assert took_s < 10.0  # about 0.5 s on a laptop; generous for a loaded CI machine


# -- not flight files


def test_a_missing_file_is_an_error_that_says_so(tmp_path: Path) -> None:
    with pytest.raises(FlightFileError, match=r"nope\.mcap: no such file \(give the path"):
        read_flight(tmp_path / "nope.mcap")


def test_a_text_file_is_an_error_that_says_what_it_is(tmp_path: Path) -> None:
    path = tmp_path / "mission.yaml"
    path.write_text("name: alligatr\nphases: []\n")
    with pytest.raises(FlightFileError, match=r"mission\.yaml is not a flight file: it is a "
                                              r"text file \(starting 'name: alligatr'\)"):
        read_flight(path)


def test_a_binary_file_an_empty_one_and_a_directory_are_errors(tmp_path: Path) -> None:
    (tmp_path / "x.bin").write_bytes(b"\x00\x01\x02\xff" * 10)
    with pytest.raises(FlightFileError, match="40 bytes of binary data"):
        read_flight(tmp_path / "x.bin")
    (tmp_path / "empty.mcap").write_bytes(b"")
    with pytest.raises(FlightFileError, match=r"empty\.mcap is empty"):
        read_flight(tmp_path / "empty.mcap")
    with pytest.raises(FlightFileError, match="is a directory"):
        read_flight(tmp_path)
