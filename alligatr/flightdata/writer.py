"""The flight file's writer: one MCAP file per flight, safe against a crash, never in the way.

The run's thread hands each record to :meth:`FlightWriter.put`, which numbers it, encodes it
(JSON, on channels whose schemas are JSON Schemas) and puts it on a bounded queue; one daemon
thread writes them with the ``mcap`` package. The design follows
from two promises:

- **The run is never held up.** ``put`` never blocks and never raises. When the disk falls
  behind and the queue is full, records are dropped, counted, and the span they covered is
  written as a record of its own on :data:`DROPOUT` as soon as there is room again (or at
  close). Every record is numbered at ``put`` (MCAP's ``Message.sequence``, one counter for
  all channels, from 1), so a reader sees no gap in the numbers that a dropout record does
  not explain.
- **A crash loses at most the last** ``sync_s`` **seconds.** The thread finishes the chunk
  in progress, flushes and fsyncs at least every ``sync_s`` seconds while anything is
  unsynced, and at once after an ``urgent`` record (a phase change to safety, a fault, an
  operator's command). A flight killed with ``kill -9``, cut by a power failure or by a
  full disk is a file without its summary and footer, and perhaps a torn last chunk, which
  :func:`alligatr.flightdata.reader.read_flight` reads up to the damage. The schemas and
  channels are written outside any chunk when the file is opened, so a damaged first chunk
  does not make the rest undecodable.

A record is encoded at ``put`` (orjson: tens of microseconds for a tick's sightings), so its
dicts are freed at once rather than kept alive in the queue for the garbage collector to
walk; a record that JSON cannot say (an object, a time that is not a number) is written as a
dropout record in its place, with its number and the reason.

A closed file is an ordinary indexed MCAP (chunked, with CRCs), which Foxglove and the
``mcap`` readers open. Chunks are lz4: it takes half zstd's time on a flight's records (the
writer's thread shares the interpreter with the run's), for a file 10 to 30 % bigger.

When the disk fails (ENOSPC, EIO...), the thread keeps the first error in
:attr:`FlightWriter.error` and stops writing; everything after it is dropped and counted,
and the run goes on. :meth:`FlightWriter.close` returns the counts as :class:`WriterStats`.

``Writer.flush`` (finish the chunk in progress) needs ``mcap`` 1.6 or newer.
"""

from __future__ import annotations

import collections
import contextlib
import itertools
import json
import math
import numbers
import os
import queue
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, Any, BinaryIO

import orjson
from mcap.records import Channel, Schema
from mcap.writer import CompressionType, Writer

from alligatr.errors import OutputError, describe_exception

__all__ = ["DROPOUT", "DROPOUT_SCHEMA", "DROPOUT_SCHEMA_NAME", "FlightWriter", "WriterStats",
           "encode_record"]

#: The channel of the records that say which records were dropped, and why.
DROPOUT = "/recorder/dropout"
#: The name of the dropout channel's schema.
DROPOUT_SCHEMA_NAME = "alligatr.recorder.Dropout"
#: The dropout channel's JSON Schema.
DROPOUT_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "Dropout",
    "description": ("Records the recorder could not save: numbered first_sequence to "
                    "last_sequence (some of them on other channels), put from from_s to to_s "
                    "on the run's clock."),
    "type": "object",
    "properties": {
        "count": {"type": "integer", "minimum": 1,
                  "description": "How many records were dropped."},
        "first_sequence": {"type": "integer", "description": "The first one's sequence."},
        "last_sequence": {"type": "integer", "description": "The last one's sequence."},
        "from_s": {"type": ["number", "null"], "description": "The first one's time, s."},
        "to_s": {"type": ["number", "null"], "description": "The last one's time, s."},
        "reason": {"type": "string",
                   "description": "Why, when it is not a full queue (a record not JSON)."},
    },
    "required": ["count", "first_sequence", "last_sequence", "from_s", "to_s"],
}

#: MCAP's schema encoding for JSON Schemas, and its message encoding for JSON.
SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"
NS = 1_000_000_000
_U64 = 2**64

#: What the run's thread hands the writer's: (sequence, channel id, time_s, data, urgent).
_Item = tuple[int, int, Any, Any, bool]
_WAKE: _Item = (0, 0, 0.0, None, False)  # close's nudge to a thread waiting on an empty queue
#: How often the writer's thread looks for records, seconds, at most (an urgent one wakes it).
_POLL_S = 0.05


class _Mailbox:
    """The records waiting for the writer's thread: a bounded queue that wakes it seldom.

    ``queue.Queue`` wakes the waiting thread at every put, and every wake-up takes the GIL
    from the run's thread: a quarter of a simulated flight's time went on handing the GIL to
    and fro. Here a put only appends (a deque's append is atomic), and the thread looks at
    most every ``poll_s``, draining all there is; an urgent record (and close's nudge) wakes
    it at once. Only the run's thread puts and only the writer's thread takes.
    """

    def __init__(self, size: int, poll_s: float) -> None:
        self._items: collections.deque[_Item] = collections.deque()
        self._size = size
        self.poll_s = poll_s
        self._wake = threading.Event()

    def qsize(self) -> int:
        return len(self._items)

    def empty(self) -> bool:
        return not self._items

    def put_nowait(self, item: _Item) -> None:
        """Append ``item``; wake the thread when it is urgent. Raises queue.Full."""
        if len(self._items) >= self._size:
            raise queue.Full
        self._items.append(item)
        if item[4] or item is _WAKE:
            self._wake.set()

    def get(self, timeout: float | None = None) -> _Item:
        """The oldest item, waiting up to ``timeout`` (None: until one comes).

        Raises:
            queue.Empty: None came in time.
        """
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            try:
                return self._items.popleft()
            except IndexError:
                pass
            left = self.poll_s if deadline is None else min(
                self.poll_s, deadline - time.monotonic())
            if left <= 0.0:
                raise queue.Empty
            self._wake.wait(left)
            self._wake.clear()


@dataclass(frozen=True)
class WriterStats:
    """What a writer did.

    Attributes:
        produced: Records handed to :meth:`FlightWriter.put`.
        written: Records in the file (synced to it), dropout records excluded.
        dropped: Records not in the file: ``produced - written`` once closed (before, the
            records on their way are in neither).
        dropouts: Dropout records in the file.
        syncs: Times the file was flushed and fsynced.
        bytes: The file's size (at close; so far, before).
        error: The first failure, which stopped the writing, or None.
    """

    produced: int
    written: int
    dropped: int
    dropouts: int
    syncs: int
    bytes: int
    error: str | None = None


def _plain(value: Any) -> Any:
    """JSON's ``default``: numpy scalars and arrays as Python numbers and lists."""
    for name in ("tolist", "item"):
        convert = getattr(value, name, None)
        if callable(convert):
            return convert()
    raise TypeError(f"a {type(value).__name__} is not JSON-able")


#: orjson's options: numpy's numbers and arrays as JSON's (it writes dataclasses, and every
#: float that is not finite as null, by itself).
_OPTIONS = orjson.OPT_SERIALIZE_NUMPY


def encode_record(data: Any) -> bytes:
    """A record's ``data`` as the flight file's compact JSON, non-finite floats as null.

    Raises:
        TypeError: ``data`` is not a dict, or holds something JSON cannot say.
        ValueError: ``data`` refers to itself.
    """
    if not isinstance(data, dict):
        raise TypeError(f"a record is a dict, not a {type(data).__name__}")
    try:
        return orjson.dumps(data, default=_plain, option=_OPTIONS)
    except orjson.JSONEncodeError as exc:
        if "Recursion" in str(exc):
            raise ValueError("the record refers to itself") from None
        raise TypeError(str(exc)) from None


def _early(data: Any) -> bytes | Exception:
    """``data`` encoded on the caller's thread, or why it cannot be (a dropout in its place).

    Encoding at once frees the record's dicts at once: held in the queue until the writer's
    thread took them, they kept the garbage collector busy, and the encoding on that thread
    held the interpreter the run needs (together about a quarter of the recorder's cost).
    """
    try:
        return encode_record(data)
    except (TypeError, ValueError) as exc:
        return exc


def _nanoseconds(time_s: Any) -> int:
    """``time_s`` as MCAP's log time, integer nanoseconds.

    Raises:
        TypeError, ValueError, OverflowError: Not a time MCAP can hold.
    """
    if not isinstance(time_s, numbers.Real):  # ("soon" * NS would be a 4 GB string)
        raise TypeError(f"time_s={time_s!r} is a {type(time_s).__name__}, not seconds")
    seconds = float(time_s)
    if not (math.isfinite(seconds) and 0 <= seconds * NS < _U64):
        raise ValueError(f"time_s={time_s!r} is outside MCAP's clock (0 to 584 years)")
    return round(seconds * NS)


class _Sink:
    """The stream the MCAP writer writes to, counting its position (a test's stream may not)."""

    def __init__(self, stream: IO[bytes]) -> None:
        self.stream = stream
        try:
            self.position = stream.tell()
        except (AttributeError, OSError, ValueError):
            self.position = 0

    def write(self, data: bytes) -> int:
        self.stream.write(data)
        self.position += len(data)
        return len(data)

    def tell(self) -> int:
        return self.position

    def flush(self) -> None:
        self.stream.flush()


def _fileno(stream: IO[bytes]) -> int | None:
    try:
        return stream.fileno()
    except (AttributeError, OSError, ValueError):  # io.UnsupportedOperation is both
        return None


def _sync_directory(path: Path) -> None:
    """Make a new file's name durable too (POSIX); where directories do not open, skip it."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


class FlightWriter:
    """A flight's MCAP file, written by a thread of its own.

    Call :meth:`open`, then :meth:`put` from the run's thread, then :meth:`close` from that
    same thread once it has stopped putting (or use the writer as a context manager).

    Args:
        path: The file to create (its directories too). With ``stream``, only its name, for
            messages.
        channels: Each topic's schema: ``topic -> (schema name, JSON Schema)``. The
            :data:`DROPOUT` channel is added with :data:`DROPOUT_SCHEMA` unless it is there.
        queue_size: How many records may wait for the disk before ``put`` drops them
            (at least 2).
        sync_s: The longest a written record waits to be synced, seconds: what a crash
            loses at most.
        library: The MCAP header's library string.
        stream: A binary stream to write instead of creating ``path`` (a test's slow or
            failing one). It is flushed and fsynced (if it has a file number) like the file,
            but left open: its owner closes it.

    Raises:
        ValueError: ``queue_size`` below 2 or ``sync_s`` not positive.
        TypeError: A schema that JSON cannot say.
    """

    def __init__(self, path: str | os.PathLike[str],
                 channels: Mapping[str, tuple[str, Mapping[str, Any]]], *,
                 queue_size: int = 8192, sync_s: float = 0.25, library: str = "alligatr",
                 stream: BinaryIO | None = None) -> None:
        if queue_size < 2:
            raise ValueError(f"queue_size={queue_size}: a writer needs room for 2 records")
        if not sync_s > 0:
            raise ValueError(f"sync_s={sync_s}: the sync period must be positive, seconds")
        self._path = os.fspath(path)
        named = dict(channels)
        named.setdefault(DROPOUT, (DROPOUT_SCHEMA_NAME, DROPOUT_SCHEMA))
        # (encoded now: a schema JSON cannot say fails here, not with a file half made)
        self._schemas = {topic: (name, json.dumps(schema, separators=(",", ":")).encode())
                         for topic, (name, schema) in named.items()}
        self._queue_size = queue_size
        self._sync_s = sync_s
        self._library = library
        self._given = stream
        self._queue = _Mailbox(queue_size, min(_POLL_S, sync_s / 5.0))
        self._ids: dict[str, int] = {}
        self._dropout_id = 0
        self._mcap: Writer | None = None
        self._file: IO[bytes] | None = None
        self._sink: _Sink | None = None
        self._fileno: int | None = None
        self._thread: threading.Thread | None = None
        self._running = False  # open, not yet closing: put enqueues
        self._closed = False
        self._final: WriterStats | None = None
        self._error: str | None = None
        # the run's thread's own: the numbering, the count, the span of drops not yet told
        self._sequence = itertools.count(1)
        self._produced = 0
        self._dropped_put = 0
        self._drop_count = 0
        self._drop_first = self._drop_last = 0
        self._drop_from_s: Any = None
        self._drop_to_s: Any = None
        # the writer thread's, under the lock (close reads them, and may abandon the thread)
        self._lock = threading.Lock()
        self._closing = threading.Event()
        self._abandoned = False
        self._final_dropout: _Item | None = None
        self._written = 0
        self._dropouts = 0
        self._dropped_thread = 0
        self._syncs = 0
        self._unsynced = 0  # records written since the last sync, not yet counted as written
        self._unsynced_dropouts = 0
        self._unsynced_from_s: Any = None
        self._last_ns = 0

    # -- the run's side

    @property
    def path(self) -> str:
        """The file's path, as given."""
        return self._path

    @property
    def error(self) -> str | None:
        """The failure that stopped the writing (``PATH: [Errno 28] ...``), or None."""
        return self._error

    @property
    def pending(self) -> int:
        """Records waiting for the writer thread."""
        return self._queue.qsize()

    @property
    def stats(self) -> WriterStats:
        """The counts so far (the final ones once closed)."""
        if self._final is not None:
            return self._final
        with self._lock:
            return WriterStats(
                produced=self._produced, written=self._written,
                dropped=self._dropped_put + self._dropped_thread, dropouts=self._dropouts,
                syncs=self._syncs, bytes=self._sink.position if self._sink else 0,
                error=self._error)

    def open(self) -> None:
        """Create the file, write the header, schemas and channels, sync, start the thread.

        Raises:
            OutputError: The file exists (a flight file is never overwritten), or cannot be
                created or written; or ``mcap`` is older than 1.6.
        """
        if self._closed:
            raise OutputError(f"{self._path}: this writer is closed; open a new one")
        if self._thread is not None:
            return
        if not hasattr(Writer, "flush"):
            raise OutputError("the flight recorder needs mcap 1.6 or newer "
                              "(pip install 'mcap>=1.6')")
        if self._given is not None:
            stream: IO[bytes] = self._given
        else:
            stream = self._create()
        try:
            self._start(stream)
        except BaseException as exc:
            if self._file is not None:
                with contextlib.suppress(OSError):
                    self._file.close()
                with contextlib.suppress(OSError):
                    os.unlink(self._path)  # ours, and holds nothing worth keeping
                self._file = None
            if isinstance(exc, OSError):
                raise OutputError(f"cannot write {self._path}: "
                                  f"{exc.strerror or exc}") from exc
            raise
        self._running = True
        self._thread = threading.Thread(target=self._run, daemon=True,
                                        name=f"flight-writer {Path(self._path).name}")
        self._thread.start()

    def _create(self) -> IO[bytes]:
        path = Path(self._path)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"cannot create {self._path}: {path.parent} is not a directory "
                              f"and cannot be made one ({exc.strerror or exc})") from exc
        try:
            # "x": the check that nothing is there and the creation are one step
            stream: IO[bytes] = open(path, "xb")  # noqa: SIM115 (closed by close or the thread)
        except FileExistsError:
            raise OutputError(f"{self._path} exists: a flight file is never overwritten "
                              "(name another file, or move this one away)") from None
        except OSError as exc:
            raise OutputError(f"cannot create {self._path}: {exc.strerror or exc}") from exc
        self._file = stream
        return stream

    def _start(self, stream: IO[bytes]) -> None:
        sink = _Sink(stream)
        writer = Writer(sink, use_chunking=True,  # type: ignore[arg-type]
                        compression=CompressionType.LZ4, enable_crcs=True,
                        enable_data_crcs=True)
        writer.start(profile="", library=self._library)
        outside: list[Schema | Channel] = []
        for topic, (name, data) in self._schemas.items():
            schema_id = writer.register_schema(name, SCHEMA_ENCODING, data)
            channel_id = writer.register_channel(topic, MESSAGE_ENCODING, schema_id)
            self._ids[topic] = channel_id
            outside.append(Schema(id=schema_id, name=name, encoding=SCHEMA_ENCODING,
                                  data=data))
            outside.append(Channel(id=channel_id, topic=topic,
                                   message_encoding=MESSAGE_ENCODING, schema_id=schema_id,
                                   metadata={}))
        self._dropout_id = self._ids[DROPOUT]
        # mcap keeps a chunked file's schemas and channels in its first chunk, written at the
        # first sync; written here too, outside it (and into the data section's CRC), they
        # are in the file from the start and survive that chunk's damage. MCAP allows the
        # repeat: the records are identical. (Its private record builder; skipped if gone.)
        builder = getattr(writer, "_Writer__record_builder", None)
        flush = getattr(writer, "_Writer__flush", None)
        if builder is not None and callable(flush):
            for record in outside:
                record.write(builder)
            flush()
        sink.flush()
        self._fileno = _fileno(stream)
        if self._fileno is not None:
            os.fsync(self._fileno)
            if self._file is not None:
                _sync_directory(Path(self._path).parent)
        self._mcap, self._sink = writer, sink

    def put(self, topic: str, time_s: float, data: dict[str, Any], *,
            urgent: bool = False) -> bool:
        """Hand a record to the writer; never blocks, never raises.

        The record is numbered now, kept or not, and encoded now when it is kept.

        Args:
            topic: One of the writer's channels; a record on another is dropped.
            time_s: When it happened on the run's clock, seconds (its log and publish time).
            data: The record, JSON-able (non-finite floats are written as null).
            urgent: Sync the file as soon as it is written (safety events, faults,
                operator commands, vehicle events).

        Returns:
            False when the record is dropped: the queue is full, the writer failed, is not
            open, or the topic is unknown. After :meth:`close`, nothing is counted.
        """
        if self._closed:
            return False
        self._produced += 1
        sequence = 0
        try:
            channel = self._ids.get(topic)
            if channel is not None and self._running and self._error is None:
                if not self._drop_count:
                    sequence = next(self._sequence)
                    self._queue.put_nowait((sequence, channel, time_s, _early(data), urgent))
                    return True
                # the drops first, numbered before this record, so the file stays in order;
                # only the run's thread puts, so room for two now is room for two
                if self._queue.qsize() <= self._queue_size - 2:
                    self._queue.put_nowait(self._dropout_item())
                    sequence = next(self._sequence)
                    self._queue.put_nowait((sequence, channel, time_s, _early(data), urgent))
                    return True
            if not sequence:
                sequence = next(self._sequence)
        except queue.Full:
            pass
        except Exception:  # never into the run: the record is counted as dropped
            if not sequence:
                sequence = next(self._sequence)
        self._note_drop(sequence, time_s)
        return False

    def _note_drop(self, sequence: int, time_s: Any) -> None:
        if not isinstance(time_s, numbers.Real):  # (the dropout record must encode)
            time_s = None
        if not self._drop_count:
            self._drop_first, self._drop_from_s = sequence, time_s
        self._drop_count += 1
        self._drop_last, self._drop_to_s = sequence, time_s
        self._dropped_put += 1

    def _dropout_item(self) -> _Item:
        """The dropout record of the drops since the last one (numbered now); resets them."""
        data = {"count": self._drop_count, "first_sequence": self._drop_first,
                "last_sequence": self._drop_last, "from_s": self._drop_from_s,
                "to_s": self._drop_to_s}
        self._drop_count = 0
        return (next(self._sequence), self._dropout_id, self._drop_to_s, data, False)

    def close(self, timeout_s: float = 10.0) -> WriterStats:
        """Write what is queued, the last dropout record, the summary and footer; sync.

        Idempotent; never raises (a failure goes into :attr:`error`). A handed-in stream is
        flushed but left open.

        Args:
            timeout_s: How long to wait for the disk, seconds. Past it, the writer gives up:
                what is not written is counted as dropped, the file is left without its
                footer (readable as a crashed flight) and ``error`` says so.

        Returns:
            The final counts.
        """
        if self._final is not None:
            return self._final
        self._closed = True
        self._running = False
        thread = self._thread
        if thread is not None:
            if self._drop_count:
                self._final_dropout = self._dropout_item()
            self._closing.set()
            with contextlib.suppress(queue.Full):
                self._queue.put_nowait(_WAKE)
            thread.join(timeout_s)
            if thread.is_alive():
                with self._lock:
                    self._abandoned = True
                    lost = self._produced - self._written - self._dropped_put
                    self._dropped_thread = lost
                    if self._error is None:
                        self._error = (f"{self._path}: the disk did not take the flight's last "
                                       f"records within {timeout_s:g} s; {lost} records are "
                                       "not saved and the file has no footer")
                with contextlib.suppress(queue.Full):  # it may wait on an empty queue
                    self._queue.put_nowait(_WAKE)
        final = self.stats
        size = final.bytes
        if self._file is not None:
            with contextlib.suppress(OSError):
                size = os.path.getsize(self._path)
        self._final = WriterStats(final.produced, final.written, final.dropped,
                                  final.dropouts, final.syncs, size, final.error)
        return self._final

    def __enter__(self) -> FlightWriter:
        self.open()
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # -- the writer thread's side

    def _run(self) -> None:
        # a record waits up to a poll for the thread: the sync comes that much sooner
        get, sync_s = self._queue.get, self._sync_s - self._queue.poll_s
        dirty_since: float | None = None  # when the oldest unsynced record was written
        while True:
            timeout = None if dirty_since is None else max(
                0.0, dirty_since + sync_s - time.monotonic())
            try:
                item: _Item | None = get(timeout=timeout)
            except queue.Empty:
                item = None
            if self._given_up():
                break
            if item is None or item is _WAKE:
                pass
            elif self._error is not None:  # failed: what comes now is dropped
                if item[1] != self._dropout_id:  # (a dropout's drops are counted already)
                    with self._lock:
                        self._dropped_thread += 1
            else:
                try:
                    self._write(item)
                    if dirty_since is None:
                        dirty_since = time.monotonic()
                    if item[4]:
                        self._sync()
                        dirty_since = None
                except Exception as exc:  # a full disk, or anything else: stop writing
                    self._fail(exc, item[2])
                    dirty_since = None
            if dirty_since is not None and time.monotonic() - dirty_since >= sync_s:
                try:
                    self._sync()
                except Exception as exc:
                    self._fail(exc, None)
                dirty_since = None
            if self._closing.is_set() and self._queue.empty():
                self._finish()
                return
        self._close_file()

    def _given_up(self) -> bool:
        """Whether close gave up waiting: stop, and close the file without a footer."""
        return self._abandoned

    def _write(self, item: _Item) -> None:
        """Add one record to the chunk in progress; a record JSON cannot say becomes a dropout.

        Raises:
            OSError: The stream failed (the writer may finish a full chunk).
        """
        assert self._mcap is not None
        sequence, channel, time_s, data, _ = item
        dropout = channel == self._dropout_id
        try:
            if isinstance(data, BaseException):  # what put could not encode
                raise data
            payload = data if isinstance(data, bytes) else encode_record(data)
            time_ns = _nanoseconds(time_s)
        except (TypeError, ValueError, OverflowError) as exc:
            if dropout:  # a dropout at a time MCAP cannot hold (nan): at the last one's
                payload, time_ns = encode_record(data), self._last_ns
            else:  # in its place, with its number: the file stays in order, without a gap
                when = time_s if isinstance(time_s, numbers.Real) else None
                payload = encode_record({"count": 1, "first_sequence": sequence,
                                  "last_sequence": sequence, "from_s": when, "to_s": when,
                                  "reason": describe_exception(exc)})
                try:
                    time_ns = _nanoseconds(time_s)
                except (TypeError, ValueError, OverflowError):
                    time_ns = self._last_ns
                channel, dropout = self._dropout_id, True
                with self._lock:
                    self._dropped_thread += 1
        with self._lock:
            if self._abandoned:
                return
            if dropout:
                self._unsynced_dropouts += 1
            else:
                if not self._unsynced:
                    self._unsynced_from_s = time_s
                self._unsynced += 1
        self._mcap.add_message(channel, time_ns, payload, time_ns, sequence)
        self._last_ns = time_ns

    def _sync(self) -> None:
        """Finish the chunk in progress, flush, fsync; count what that made safe."""
        assert self._mcap is not None
        self._mcap.flush()  # type: ignore[no-untyped-call]
        if self._fileno is not None:
            os.fsync(self._fileno)
        self._count_synced()

    def _count_synced(self) -> None:
        with self._lock:
            if self._abandoned:
                return
            self._written += self._unsynced
            self._dropouts += self._unsynced_dropouts
            self._unsynced = self._unsynced_dropouts = 0
            self._syncs += 1

    def _fail(self, exc: BaseException, time_s: Any) -> None:
        """Keep the first failure; what was not synced is dropped; stop writing."""
        with self._lock:
            if self._error is None:
                what = str(exc) if isinstance(exc, OSError) else describe_exception(exc)
                since = self._unsynced_from_s if self._unsynced else time_s
                lost = ("" if since is None
                        else f"; records from {_seconds(since)} on are not saved")
                self._error = f"{self._path}: {what}{lost}"
            self._dropped_thread += self._unsynced
            self._unsynced = self._unsynced_dropouts = 0

    def _finish(self) -> None:
        """At close, the queue drained: the last dropout, the summary and footer, a sync."""
        assert self._mcap is not None
        assert self._sink is not None
        if self._error is None:
            try:
                if self._final_dropout is not None:
                    self._write(self._final_dropout)
                self._mcap.finish()  # type: ignore[no-untyped-call]
                self._sink.flush()
                if self._fileno is not None:
                    os.fsync(self._fileno)
                self._count_synced()
            except Exception as exc:
                self._fail(exc, None)
        self._close_file()

    def _close_file(self) -> None:
        if self._file is None:
            return
        try:
            self._file.close()
        except OSError as exc:  # (a BufferedWriter closes its file even so)
            with self._lock:
                if self._error is None:
                    self._error = f"{self._path}: {exc} (closing the file)"


def _seconds(time_s: Any) -> str:
    try:
        return f"{float(time_s):.3f} s"
    except (TypeError, ValueError):
        return repr(time_s)
