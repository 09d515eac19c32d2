"""alligatr.flightdata.writer: the flight file is written without holding the run up, and a
crash, a slow disk or a full one loses only what the writer says it lost."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path
from typing import Any, BinaryIO, cast

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from support import wait_for

from alligatr.errors import OutputError
from alligatr.flightdata.reader import FlightFile, read_flight
from alligatr.flightdata.writer import DROPOUT, DROPOUT_SCHEMA, FlightWriter, WriterStats

ROOT = Path(__file__).resolve().parents[2]
CHANNELS: dict[str, tuple[str, dict[str, Any]]] = {
    "/state": ("test.State", {"type": "object", "properties": {"i": {"type": "integer"}}}),
    "/event": ("test.Event", {"type": "object"}),
}


class GatedStream:
    """A file whose writes wait while ``gate`` is clear: a disk that stalls."""

    def __init__(self, file: BinaryIO) -> None:
        self.file = file
        self.gate = threading.Event()
        self.gate.set()
        self.blocked = threading.Event()  # a write is waiting at the gate

    def write(self, data: bytes) -> int:
        if not self.gate.is_set():
            self.blocked.set()
            self.gate.wait()
        return self.file.write(data)

    def flush(self) -> None:
        self.file.flush()

    def fileno(self) -> int:
        return self.file.fileno()


class FullDisk:
    """A file that takes ``limit`` bytes, then fails as a full disk does (part of the last)."""

    def __init__(self, file: BinaryIO) -> None:
        self.file = file
        self.limit: int | None = None
        self.written = 0

    def write(self, data: bytes) -> int:
        if self.limit is not None and self.written + len(data) > self.limit:
            room = self.limit - self.written
            self.file.write(data[:room])
            self.written += room
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.written += len(data)
        return self.file.write(data)

    def flush(self) -> None:
        self.file.flush()

    def fileno(self) -> int:
        return self.file.fileno()


def writer_threads(path: Path) -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name == f"flight-writer {path.name}"]


def all_accounted(flight: FlightFile, stats: WriterStats) -> None:
    """Every number 1..N is a record in the file or inside a dropout record's span."""
    dropouts = flight.topic(DROPOUT)
    assert stats.dropped == stats.produced - stats.written
    assert sum(d.data["count"] for d in dropouts) == stats.dropped
    assert stats.dropouts == len(dropouts)
    kept = {r.sequence for r in flight.records if r.topic != DROPOUT}
    assert len(kept) == stats.written
    numbers = {r.sequence for r in flight.records}
    spans = [(d.data["first_sequence"], d.data["last_sequence"]) for d in dropouts]
    last = max(numbers)
    # a dropout of drops at put has a number of its own; one in place of a record, the record's
    assert stats.produced <= last <= stats.produced + stats.dropouts
    for n in range(1, last + 1):
        assert n in numbers or any(a <= n <= b for a, b in spans), n


# -- what is written


def test_records_round_trip_on_several_channels(tmp_path: Path) -> None:
    path = tmp_path / "flights" / "f.mcap"
    with FlightWriter(path, CHANNELS, sync_s=0.05) as w:
        assert w.put("/state", 0.5, {"i": 0, "x": 1.25, "v": [1, 2]})
        assert w.put("/event", 0.75, {"what": "takeoff", "nested": {"a": [float("inf")]}})
        assert w.put("/state", 1.0, {"i": 1, "x": float("nan"), "y": float("-inf")})
        assert w.put("/state", 2.0, {"i": 2, "f32": np.float32(0.5), "n": np.int64(7),
                                     "a": np.arange(3), "bad": np.float32("nan")})
    stats = w.close()
    flight = read_flight(path)
    assert flight.warnings == []
    assert flight.complete
    assert [(r.sequence, r.topic, r.time_s) for r in flight.records] == [
        (1, "/state", 0.5), (2, "/event", 0.75), (3, "/state", 1.0), (4, "/state", 2.0)]
    assert flight.records[1].data == {"what": "takeoff", "nested": {"a": [None]}}
    assert flight.records[2].data == {"i": 1, "x": None, "y": None}
    assert flight.records[3].data == {"i": 2, "f32": 0.5, "n": 7, "a": [0, 1, 2], "bad": None}
    assert flight.schemas["/state"] == CHANNELS["/state"][1]
    assert flight.schemas[DROPOUT] == DROPOUT_SCHEMA
    assert flight.first("/event") == flight.records[1]
    assert flight.topic("/state") == [flight.records[0], *flight.records[2:]]
    assert stats == WriterStats(produced=4, written=4, dropped=0, dropouts=0,
                                syncs=stats.syncs, bytes=path.stat().st_size)
    assert stats.syncs >= 1


def test_a_closed_file_is_an_ordinary_mcap(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    with FlightWriter(path, CHANNELS, library="alligatr-test") as w:
        for i in range(50):
            w.put("/state" if i % 2 else "/event", 0.1 * i, {"i": i})
    with open(path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        messages = [(c.topic, m.sequence, m.log_time, m.publish_time, json.loads(m.data))
                    for _, c, m in reader.iter_messages()]
    assert (header.profile, header.library) == ("", "alligatr-test")
    assert summary is not None
    assert summary.statistics is not None
    assert summary.statistics.message_count == 50
    assert {c.topic: c.message_encoding for c in summary.channels.values()} == {
        "/state": "json", "/event": "json", DROPOUT: "json"}
    assert {s.encoding for s in summary.schemas.values()} == {"jsonschema"}
    assert [m[1] for m in messages] == list(range(1, 51))
    assert all(m[2] == m[3] == round(0.1 * m[4]["i"] * 1e9) for m in messages)
    with open(path, "rb") as f:  # the data section's and the chunks' CRCs hold
        assert sum(1 for _ in StreamReader(f, validate_crcs=True).records) > 50


def test_the_dropout_channel_is_there_even_when_the_caller_leaves_it_out(
        tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    with FlightWriter(path, {"/a": ("A", {})}):
        pass
    flight = read_flight(path)
    assert set(flight.schemas) == {"/a", DROPOUT}
    assert flight.records == []
    assert flight.complete


def test_a_record_json_cannot_say_becomes_a_dropout_record_with_its_number(
        tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    loop: dict[str, Any] = {}
    loop["self"] = loop
    with FlightWriter(path, CHANNELS) as w:
        w.put("/state", 1.0, {"i": 1})
        assert w.put("/state", 2.0, {"o": object()})  # (put cannot know: it does not encode)
        w.put("/state", float("nan"), {"i": 3})
        w.put("/state", 4.0, [1, 2])  # type: ignore[arg-type]
        w.put("/state", 5.0, loop)
        w.put("/state", "soon", {"i": 6})  # type: ignore[arg-type]
        w.put("/state", 7.0, {"i": 7})
        assert not w.put("/nope", object(), {"i": 8})  # type: ignore[arg-type]
        w.put("/state", 9.0, {"i": 9})
    stats = w.close()
    flight = read_flight(path)
    assert flight.warnings == []
    assert [(r.sequence, r.topic) for r in flight.records] == [
        (1, "/state"), (2, DROPOUT), (3, DROPOUT), (4, DROPOUT), (5, DROPOUT), (6, DROPOUT),
        (7, "/state"), (9, DROPOUT), (10, "/state")]
    reasons = [r.data["reason"] for r in flight.topic(DROPOUT) if "reason" in r.data]
    assert "not JSON serializable: object" in reasons[0]
    assert "time_s=nan" in reasons[1]
    assert "not a list" in reasons[2]
    assert "refers to itself" in reasons[3]
    assert "not seconds" in reasons[4]
    assert flight.records[1].data == {"count": 1, "first_sequence": 2, "last_sequence": 2,
                                      "from_s": 2.0, "to_s": 2.0, "reason": reasons[0]}
    assert flight.records[2].time_s == 2.0  # (a time MCAP cannot hold: the last one's)
    assert flight.records[5].data["from_s"] is None  # ("soon")
    assert flight.records[7].data == {"count": 1, "first_sequence": 8, "last_sequence": 8,
                                      "from_s": None, "to_s": None}
    assert (stats.written, stats.dropped, stats.dropouts) == (3, 6, 6)
    all_accounted(flight, stats)


def test_a_record_on_an_unknown_topic_is_dropped_and_told(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    with FlightWriter(path, CHANNELS) as w:
        assert not w.put("/nope", 1.0, {"i": 1})
        assert w.put("/state", 2.0, {"i": 2})
    stats = w.close()
    flight = read_flight(path)
    assert [(r.sequence, r.topic) for r in flight.records] == [(2, DROPOUT), (3, "/state")]
    assert flight.records[0].data == {"count": 1, "first_sequence": 1, "last_sequence": 1,
                                      "from_s": 1.0, "to_s": 1.0}
    all_accounted(flight, stats)


# -- a slow disk


def test_an_overloaded_writer_drops_counts_and_says_what_it_dropped(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    with open(path, "wb") as f:
        disk = GatedStream(f)
        w = FlightWriter(path, CHANNELS, queue_size=8, sync_s=60, stream=cast(BinaryIO, disk))
        w.open()
        try:
            disk.gate.clear()
            w.put("/state", 0.0, {"i": 0}, urgent=True)
            assert disk.blocked.wait(5)  # the writer is stuck in the sync after it
            started = time.monotonic()
            kept = [w.put("/state", 0.01 * i, {"i": i}) for i in range(1, 400)]
            took_s = time.monotonic() - started
        finally:
            disk.gate.set()
        assert kept == [True] * 8 + [False] * 391  # the queue's room, then drops
        assert took_s < 2.0  # never blocked (2 ms each at the very worst)
        wait_for(lambda: w.pending == 0)
        assert w.put("/event", 5.0, {"what": "after"})  # room again: the dropout goes first
        stats = w.close()
        assert not f.closed  # (a handed-in stream is its owner's to close)
    flight = read_flight(path)
    assert flight.warnings == []
    assert flight.complete
    dropout = flight.records[9]
    assert dropout.topic == DROPOUT
    assert dropout.data == {"count": 391, "first_sequence": 10, "last_sequence": 400,
                            "from_s": 0.09, "to_s": 3.99}
    assert dropout.time_s == 3.99
    assert (dropout.sequence, flight.records[10].sequence) == (401, 402)
    assert flight.records[10].data == {"what": "after"}
    assert (stats.produced, stats.written, stats.dropped, stats.dropouts) == (401, 10, 391, 1)
    all_accounted(flight, stats)


def test_drops_not_yet_told_at_close_are_written_as_a_dropout_record(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    with open(path, "wb") as f:
        disk = GatedStream(f)
        w = FlightWriter(path, CHANNELS, queue_size=4, sync_s=60, stream=cast(BinaryIO, disk))
        w.open()
        try:
            disk.gate.clear()
            w.put("/state", 0.0, {"i": 0}, urgent=True)
            assert disk.blocked.wait(5)
            for i in range(1, 100):
                w.put("/state" if i % 3 else "/event", 0.01 * i, {"i": i})
        finally:
            disk.gate.set()
        stats = w.close()
    flight = read_flight(path)
    assert flight.warnings == []
    assert flight.records[-1].topic == DROPOUT
    assert flight.records[-1].data["count"] == 95
    all_accounted(flight, stats)


def test_close_gives_up_on_a_disk_that_does_not_take_the_last_records(
        tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    with open(path, "wb") as f:
        disk = GatedStream(f)
        w = FlightWriter(path, CHANNELS, queue_size=16, sync_s=60, stream=cast(BinaryIO, disk))
        w.open()
        try:
            w.put("/state", 0.0, {"i": 0}, urgent=True)
            wait_for(lambda: w.stats.written == 1)
            disk.gate.clear()
            w.put("/state", 1.0, {"i": 1}, urgent=True)
            assert disk.blocked.wait(5)
            for i in range(2, 10):
                w.put("/state", float(i), {"i": i})
            started = time.monotonic()
            stats = w.close(timeout_s=0.2)
            took_s = time.monotonic() - started
            assert w.close() is stats  # idempotent
            assert not w.put("/state", 11.0, {"i": 11})
        finally:
            disk.gate.set()
        wait_for(lambda: not writer_threads(path))
    assert took_s < 3.0
    assert stats.error is not None
    assert "within 0.2 s; 9 records are not saved" in stats.error
    assert (stats.produced, stats.written, stats.dropped) == (10, 1, 9)
    flight = read_flight(path)
    assert not flight.complete
    assert [r.data["i"] for r in flight.records][:1] == [0]


# -- a full disk


def test_a_full_disk_stops_the_writing_but_never_the_run(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    with open(path, "wb") as f:
        disk = FullDisk(f)
        w = FlightWriter(path, CHANNELS, sync_s=60, stream=cast(BinaryIO, disk))
        w.open()
        for i in range(10):
            w.put("/state", 0.1 * i, {"i": i}, urgent=i == 9)
        wait_for(lambda: w.stats.written == 10)
        disk.limit = disk.written + 40  # then the disk fills, within the next chunk
        for i in range(10, 50):
            w.put("/state", 0.1 * i, {"i": i}, urgent=i == 49)
        wait_for(lambda: w.error is not None)
        assert not w.put("/state", 9.0, {"i": 90})
        stats = w.close()
    assert w.error == stats.error
    assert stats.error == (f"{path}: [Errno 28] No space left on device; records from 1.000 s "
                           "on are not saved")
    assert (stats.produced, stats.written, stats.dropped, stats.dropouts) == (51, 10, 41, 0)
    flight = read_flight(path)
    assert [r.data["i"] for r in flight.records] == list(range(10))
    assert not flight.complete
    assert len(flight.warnings) == 1
    assert "runs past the end of the file" in flight.warnings[0]


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="no /dev/full here")
def test_a_disk_full_from_the_start_fails_the_open(tmp_path: Path) -> None:
    with open("/dev/full", "wb", buffering=0) as full:
        w = FlightWriter(tmp_path / "f.mcap", CHANNELS, stream=full)
        with pytest.raises(OutputError, match="No space left on device"):
            w.open()
        assert w.close().produced == 0


# -- syncing


def test_synced_records_are_in_the_file_for_another_reader(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    w = FlightWriter(path, CHANNELS, sync_s=0.02)
    w.open()
    try:
        for i in range(5):
            w.put("/state", 0.1 * i, {"i": i})
        wait_for(lambda: w.stats.written == 5)
        flight = read_flight(path)  # while the writer is still open
        assert [r.data["i"] for r in flight.records] == [0, 1, 2, 3, 4]
        assert not flight.complete
        assert w.stats.syncs >= 1
    finally:
        w.close()


def test_an_urgent_record_is_synced_at_once(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    w = FlightWriter(path, CHANNELS, sync_s=60)
    w.open()
    try:
        w.put("/state", 0.0, {"i": 0})
        wait_for(lambda: w.pending == 0)
        assert w.stats.syncs == 0  # a minute's period: nothing synced yet
        w.put("/event", 0.1, {"what": "failsafe"}, urgent=True)
        wait_for(lambda: w.stats.syncs >= 1)  # long before the minute
        assert w.stats.written == 2
        assert [r.sequence for r in read_flight(path).records] == [1, 2]
    finally:
        w.close()


def test_a_killed_recorder_leaves_every_synced_record(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    script = textwrap.dedent("""
        import sys, time
        from alligatr.flightdata.writer import FlightWriter
        w = FlightWriter(sys.argv[1], {"/state": ("S", {"type": "object"})}, sync_s=0.02)
        w.open()
        for i in range(300):
            w.put("/state", i * 0.01, {"i": i})
        while w.stats.written < 300:
            time.sleep(0.005)
        print("synced", flush=True)
        time.sleep(120)
    """)
    with subprocess.Popen([sys.executable, "-c", script, str(path)], cwd=ROOT,
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) as proc:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        os.kill(proc.pid, signal.SIGKILL)
        _, err = proc.communicate()
    assert line == "synced\n", err
    flight = read_flight(path)
    assert [r.data["i"] for r in flight.records] == list(range(300))
    assert not flight.complete


# -- opening and closing


def test_an_existing_file_is_never_overwritten(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    path.write_bytes(b"an earlier flight")
    w = FlightWriter(path, CHANNELS)
    with pytest.raises(OutputError, match=r"f\.mcap exists: a flight file is never overwritten"):
        w.open()
    assert path.read_bytes() == b"an earlier flight"
    assert not w.put("/state", 0.0, {"i": 0})
    w.close()


def test_a_path_that_cannot_be_created_fails_the_open(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("not a directory")
    with pytest.raises(OutputError, match="cannot create"):
        FlightWriter(tmp_path / "file" / "f.mcap", CHANNELS).open()


def test_records_put_before_open_are_told_as_dropped(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    w = FlightWriter(path, CHANNELS)
    assert not w.put("/state", 0.0, {"i": 0})
    w.open()
    w.put("/state", 1.0, {"i": 1})
    stats = w.close()
    flight = read_flight(path)
    assert [r.topic for r in flight.records] == [DROPOUT, "/state"]
    all_accounted(flight, stats)


def test_a_writer_that_was_never_opened_closes(tmp_path: Path) -> None:
    w = FlightWriter(tmp_path / "f.mcap", CHANNELS)
    assert w.close() == WriterStats(0, 0, 0, 0, 0, 0)
    assert not (tmp_path / "f.mcap").exists()
    with pytest.raises(OutputError, match="closed"):
        w.open()


def test_a_queue_without_room_for_a_dropout_and_its_record_is_refused() -> None:
    with pytest.raises(ValueError, match="room for 2"):
        FlightWriter("f.mcap", CHANNELS, queue_size=1)
    with pytest.raises(ValueError, match="positive"):
        FlightWriter("f.mcap", CHANNELS, sync_s=0)
