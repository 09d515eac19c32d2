"""The kill test: a run killed with SIGKILL at any moment leaves a flight file that reads.

``alligatr-fsm run`` records its flight in a subprocess, paced at 80x real time, and is
killed with SIGKILL at a seeded random moment after its flight file appears (and twice at
once: as soon as the file exists, and as soon as it holds its first bytes), two at a time.
Each file is then read with :func:`read_flight`: it must read without an exception, as a
flight cut short, with its records whole and in order up to the damage, the damage (a torn
last record, or none at a record boundary) said in a warning, and nothing missing that no
dropout record explains. A killed flight packages (``alligatr-fsm package``: exit 0, or a
precise message), and its replay reproduces every tick it recorded.

No rate is asserted (how far a flight got in the time before the kill depends on the
machine's load), only structure. The child is always still flying when it is killed, however
loaded the machine: the pacing never runs the simulated clock ahead of 80x the wall clock from
the moment the file is opened, the kills come at most 2.5 s after it appears (200 s
simulated at most), and no flight of the reference mission ends sooner than 208 s (its data
alone take 200 s: 60 + 30 s for each target and 20 s joint, after an 8 s take-off; a mock
flight without operator commands ends by completing the mission or by its time limit).
"""

from __future__ import annotations

import itertools
import json
import random
import struct
import subprocess
import sys
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest
from children import stop

from alligatr.cli import main
from alligatr.flightdata.format import CHANNELS, FORMAT, FORMAT_VERSION
from alligatr.flightdata.reader import FlightFile, FlightFileError, read_flight
from alligatr.flightdata.replay import FlightFormatError, Recording, replay
from alligatr.flightdata.writer import DROPOUT

ROOT = Path(__file__).resolve().parents[2]
MISSION = "missions/alligatr.yaml"
SPEED = 80
MAGIC = b"\x89MCAP0\r\n"
_HEAD = struct.Struct("<BQ")

SEEDS = (0, 1, 2, 3, 4, 5, 6, 8, 9)
_rng = random.Random(20240611)
# One delay in each of nine slices of 0.3 to 2.5 s: short kills and long ones, always.
DELAYS = tuple(round(_rng.uniform(0.3 + k * (2.2 / 9), 0.3 + (k + 1) * (2.2 / 9)), 3)
               for k in range(len(SEEDS)))
# (seed, delay after the file appears or, with no delay, the moment of the kill: as soon as
# the file exists, or as soon as it holds its first bytes)
KILLS = ((7, 0.0, "created"), (7, 0.0, "written"),
         *((s, d, "flying") for s, d in zip(SEEDS, DELAYS, strict=True)))
IDS = [f"seed{s}-{d:.2f}s" if d else f"seed{s}-{when}" for s, d, when in KILLS]


@dataclass
class Killed:
    seed: int
    delay_s: float
    path: Path
    alive: bool  # still flying when the kill came
    returncode: int | None
    stderr: str
    data: bytes
    flight: FlightFile | None  # None: read_flight raised
    error: str  # what it raised


def _kill(seed: int, delay_s: float, when: str, folder: Path) -> Killed:
    path = folder / f"seed{seed}-{delay_s:.3f}-{when}.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "alligatr.cli", "run", MISSION, "--seed", str(seed), "--record",
         str(path), "--speed", str(SPEED), "--quiet"], cwd=ROOT, stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120.0
        while not path.exists():
            if proc.poll() is not None or time.monotonic() > deadline:
                _, err = proc.communicate(timeout=60)
                pytest.fail(f"seed {seed}: no flight file appeared (exit {proc.returncode}): "
                            f"{err}")
            if delay_s:  # (else a busy wait: the kill comes as soon as the file exists)
                time.sleep(0.01)
        while when == "written" and not path.stat().st_size and proc.poll() is None:
            pass
        if delay_s:
            time.sleep(delay_s)
        alive = proc.poll() is None
        proc.kill()
        _, err = proc.communicate(timeout=60)
    finally:
        stop(proc, grace_s=5.0)
    data = path.read_bytes()
    try:
        flight, error = read_flight(path), ""
    except FlightFileError as exc:
        flight, error = None, str(exc)
    return Killed(seed, delay_s, path, alive, proc.returncode, err, data, flight, error)


@pytest.fixture(scope="module")
def killed(tmp_path_factory: pytest.TempPathFactory) -> list[Killed]:
    """Every kill's flight, killed two at a time."""
    folder = tmp_path_factory.mktemp("killed")
    with ThreadPoolExecutor(max_workers=2) as pool:
        return list(pool.map(lambda k: _kill(k[0], k[1], k[2], folder), KILLS))


def _torn_at(data: bytes) -> int | None:
    """Where the top-level record that runs past the end of ``data`` starts, or None when
    the file ends on a record boundary (after the magic)."""
    pos = len(MAGIC)
    while pos < len(data):
        if pos + _HEAD.size > len(data):
            return pos
        _, length = _HEAD.unpack_from(data, pos)
        end = pos + _HEAD.size + length
        if end > len(data):
            return pos
        pos = end
    return None


def _gaps(numbers: list[int]) -> Iterator[tuple[int, int]]:
    if numbers and numbers[0] > 1:
        yield 1, numbers[0] - 1
    for a, b in itertools.pairwise(numbers):
        if b > a + 1:
            yield a + 1, b - 1


@pytest.mark.parametrize("i", range(len(KILLS)), ids=IDS)
def test_a_killed_flight_reads_whole_up_to_the_kill(killed: list[Killed], i: int) -> None:
    k = killed[i]
    assert k.alive, f"seed {k.seed} ended before its kill at {k.delay_s} s: {k.stderr}"
    assert k.returncode == -9
    assert "Traceback" not in k.stderr
    data, name = k.data, str(k.path)
    if not data:  # killed between the file's creation and its first write
        assert k.delay_s == 0
        assert k.error.startswith(f"{name} is empty, not a flight file")
        return
    assert k.flight is not None, k.error
    flight = k.flight
    assert not flight.complete
    # -- the damage, and only the damage, is told
    if len(data) < len(MAGIC):
        assert flight.warnings == [f"{name}: byte 0: the file ends within MCAP's magic "
                                   f"({len(data)} of 8 bytes): it holds no records"]
        return
    assert data.startswith(MAGIC)
    torn = _torn_at(data)
    if torn is None:  # on a record boundary: only the missing footer
        assert flight.warnings == [
            f"{name}: byte {len(data)}: the file ends without a footer (the recorder did not "
            "close it: it was killed, lost power or filled the disk); records after this are "
            "not in it"], flight.warnings
    else:
        assert len(flight.warnings) == 1, flight.warnings
        warning = flight.warnings[0]
        assert warning.startswith(f"{name}: byte {torn}: "), (torn, warning)
        assert ("runs past the end of the file" in warning
                or "a record cut short after" in warning), warning
    # -- the records: JSON objects, the first the start, numbered in order, in time order
    records = flight.records
    if not records:
        assert k.delay_s < 1.0, "killed after a second of flight and nothing saved"
        return
    for r in records:
        assert isinstance(r.data, dict)
        assert json.loads(json.dumps(r.data)) == r.data
        if r.topic != DROPOUT:
            schema = CHANNELS[r.topic][1]
            missing = set(schema["required"]) - set(r.data)
            assert not missing, (r.topic, r.sequence, missing)
    start = records[0]
    assert start.topic == "/flight/start"
    assert start.sequence == 1
    assert (start.data["format"], start.data["version"]) == (FORMAT, FORMAT_VERSION)
    assert start.data["options"]["seed"] == k.seed
    assert flight.topic("/flight/end") == []
    numbers = [r.sequence for r in records]
    assert all(a < b for a, b in itertools.pairwise(numbers)), "out of order"
    spans = [(r.data["first_sequence"], r.data["last_sequence"])
             for r in flight.topic(DROPOUT)]
    for lo, hi in _gaps(numbers):
        assert any(a <= lo and hi <= b for a, b in spans), f"records {lo} to {hi} missing"
    last: dict[str, float] = {}
    for r in records:
        assert r.time_s >= last.get(r.topic, 0.0), (r.topic, r.sequence, r.time_s)
        last[r.topic] = r.time_s
    ticks = flight.topic("/tick")
    assert [t.time_s for t in ticks] == [t.data["time_s"] for t in ticks]
    if k.delay_s >= 2.0:
        assert ticks, f"killed after {k.delay_s} s of flight, and no tick saved"


@pytest.mark.parametrize("i", range(len(KILLS)), ids=IDS)
def test_a_killed_flight_packages_or_says_why_not(
        killed: list[Killed], i: int, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    k = killed[i]
    code = main(["package", str(k.path), "-o", str(tmp_path / "package")])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    assert "internal error" not in err
    if k.flight is None:  # an empty file: nothing to package, and it says so in one line
        assert code == 1
        assert err == f"alligatr-fsm package: {k.error}\n"
        return
    assert code == 0, err
    headline = out.splitlines()[0]
    assert headline.startswith(f"flight {k.path}: ")
    assert "cut short" in headline, headline
    assert out.splitlines()[-1] == f"data package: {tmp_path / 'package'}"
    for line in err.splitlines():  # the reader's warnings, each naming the file
        assert line.startswith(f"{k.path}: "), line


@pytest.mark.parametrize("i", range(len(KILLS)), ids=IDS)
def test_a_killed_flight_replays_every_tick_it_recorded(killed: list[Killed], i: int) -> None:
    k = killed[i]
    if k.flight is None or not k.flight.topic("/tick"):
        # nothing to replay: a flight without its start is refused, one without ticks is empty
        if k.flight is not None and k.flight.first("/flight/start") is None:
            with pytest.raises(FlightFormatError, match="no /flight/start record"):
                Recording.of(k.flight)
        return
    recording = Recording.of(k.flight)
    found = replay(recording)
    assert found.divergence is None, found.divergence
    # The replay flies each recorded tick, then (a flight cut short) one more, where the
    # recording's end fails it: that one has nothing to be compared with.
    assert found.recorded_ticks == len(recording.ticks)
    assert found.recorded_ticks <= found.ticks <= found.recorded_ticks + 1
    assert found.matched == found.recorded_ticks
    assert found.same_data
    assert "the recording ends at" in found.result.reason
    last = recording.last_tick_s
    assert last is not None
    flown = [(c.source, c.dest, c.time_s) for c in found.result.changes if c.time_s <= last]
    recorded = [(r.data["source"], r.data["dest"], r.data["time_s"])
                for r in k.flight.topic("/transition") if r.data["time_s"] <= last]
    assert flown == recorded
