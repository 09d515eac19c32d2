"""``alligatr-fsm run``'s flight recorder: every run leaves a flight file, none is overwritten,
the options that make no sense are refused, and a full disk never grounds a flight.

Most runs here are in-process (``alligatr.cli.main``) and fly a tiny mission (take off,
done: a few simulated seconds), so the recorder's behaviour costs little to check; the full
disk flies the reference mission, which must fly on to its completion unrecorded.
"""

from __future__ import annotations

import datetime as dt
import errno
import hashlib
import os
import shutil
import subprocess
import sys
import types
from collections.abc import Iterator
from pathlib import Path
from typing import Any, NamedTuple

import pytest

import alligatr.flightdata.recorder as recorder_module
from alligatr.cli import main
from alligatr.cli.run import _free_space
from alligatr.flightdata.reader import read_flight
from alligatr.flightdata.recorder import FLIGHTS_ENV, Recorder, free_bytes_needed
from alligatr.flightdata.writer import FlightWriter
from alligatr.run import Callbacks, Run, RunOptions
from alligatr.run.vehicle import FlownVehicle
from alligatr.validation import load

ROOT = Path(__file__).resolve().parents[2]
MISSION = ROOT / "missions" / "alligatr.yaml"
FULL_DISK_SEED = 5  # completes the reference mission in 270 s, the shortest of the first seeds

TINY = """\
mission: tiny
format: 1
field: {size: [150 ft, 150 ft], altitude: [30 ft, 60 ft], home: [-30 ft, -30 ft]}
targets: {rgv_a: {marker: 1}}
sensors: {primary: {resolution: [2304, 1296], fov: [102 deg, 67 deg], rate: 2 Hz}}
initial: takeoff
final: [done]
phases:
  takeoff:
    motion: {use: climb, altitude: 30 ft}
    transitions:
      - to: done
        when: drone.in_band
  done: {motion: {use: return_home, altitude: 30 ft}}
"""


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY)
    return path


@pytest.fixture
def flights(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """$ALLIGATR_FLIGHTS, for this test alone (the runs in-process and their children)."""
    folder = tmp_path / "flights"
    monkeypatch.setenv(FLIGHTS_ENV, str(folder))
    return folder


def _flight_line(out: str) -> str:
    return next(line for line in out.splitlines() if line.startswith("flight file: "))


# -- every run leaves a flight file


def test_a_run_without_record_leaves_its_flight_in_the_flights_directory(
        tiny: Path, flights: Path) -> None:
    done = subprocess.run([sys.executable, "-m", "alligatr.cli", "run", str(tiny), "--quiet"],
                          cwd=ROOT, env=os.environ.copy(), stdin=subprocess.DEVNULL,
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 1, done.stderr  # (it lands without data: a failed mission)
    assert "Traceback" not in done.stderr
    made = sorted(flights.glob("*.mcap"))
    assert len(made) == 1
    name = made[0].name
    assert name.startswith("tiny-"), name
    assert len(name) == len("tiny-20240611-120000.mcap"), name
    assert _flight_line(done.stdout).startswith(f"flight file: {made[0]} (")
    flight = read_flight(made[0])
    assert flight.complete
    assert flight.warnings == []
    assert flight.topic("/flight/end")[0].data["phases"] == ["takeoff", "done"]
    assert f"data package: {made[0].with_suffix('')}" in done.stdout


def test_two_runs_in_the_same_second_get_distinct_names(
        tiny: Path, flights: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    class Frozen(dt.datetime):
        @classmethod
        def now(cls, tz: Any = None) -> Frozen:
            return cls(2024, 6, 11, 12, 0, 0, tzinfo=tz)

    monkeypatch.setattr(recorder_module, "_dt",
                        types.SimpleNamespace(datetime=Frozen, timezone=dt.timezone))
    paths = []
    for _ in range(2):
        assert main(["run", str(tiny), "--quiet"]) == 1
        out, err = capsys.readouterr()
        assert "Traceback" not in err
        paths.append(_flight_line(out).split()[2])
    assert paths == [str(flights / "tiny-20240611-120000.mcap"),
                     str(flights / "tiny-20240611-120000-2.mcap")]
    for path in paths:
        assert read_flight(path).complete
    assert sorted(p.name for p in flights.iterdir()) == [
        "tiny-20240611-120000", "tiny-20240611-120000-2", "tiny-20240611-120000-2.mcap",
        "tiny-20240611-120000.mcap"]  # each flight's data package beside it


def test_a_flight_file_is_never_overwritten(tiny: Path, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "taken.mcap"
    path.write_bytes(b"an earlier flight")
    before = (hashlib.sha256(path.read_bytes()).hexdigest(), path.stat().st_mtime_ns)
    code = main(["run", str(tiny), "--record", str(path)])
    out, err = capsys.readouterr()
    assert code == 2
    assert err == (f"alligatr-fsm run: --record: {path} exists: a flight file is never "
                   "overwritten (name another file, or move this one away)\n")
    assert out == ""  # nothing flown (not even the line that says what will fly)
    assert (hashlib.sha256(path.read_bytes()).hexdigest(), path.stat().st_mtime_ns) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken.mcap", "tiny.yaml"]


# -- options that make no sense


@pytest.mark.parametrize(("args", "message"), [
    (["--no-record", "--record", "x.mcap"],
     "--no-record records nothing: leave out --record and --record-frames"),
    (["--no-record", "--record-frames", "2Hz", "--camera", "render"],
     "--no-record records nothing: leave out --record and --record-frames"),
    (["--record-frames", "2Hz"],
     "--record-frames: --camera detections has no pixels to record; record frames with "
     "--camera render"),
    (["--record-frames", "2Hz", "--camera", "sim"],
     "--record-frames: --camera sim has no pixels to record; record frames with --camera "
     "render"),
    (["--record-frames", "abc", "--camera", "render"], "--record-frames 'abc': "),
    (["--record-frames", "abc"], "--record-frames 'abc': "),
    (["--record-frames", "0Hz", "--camera", "render"],
     "--record-frames '0Hz': expected a rate above 0, such as 2Hz"),
    (["--record-frames", "2 s", "--camera", "render"], "--record-frames '2 s': "),
], ids=["no-record-and-record", "no-record-and-frames", "frames-of-detections",
        "frames-of-sim", "frames-abc", "frames-abc-of-detections", "frames-0Hz",
        "frames-in-seconds"])
def test_recording_options_that_make_no_sense_are_usage_errors(
        tiny: Path, tmp_path: Path, flights: Path, args: list[str], message: str,
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    code = main(["run", str(tiny), *args])
    out, err = capsys.readouterr()
    assert code == 2
    assert out == ""
    assert err.startswith(f"alligatr-fsm run: {message}"), err
    assert err.count("\n") == 1, err  # one line
    assert not (tmp_path / "x.mcap").exists()
    assert not flights.exists()  # nothing recorded anywhere


def test_a_usage_error_from_the_console_script_is_one_line_and_exit_2(tiny: Path) -> None:
    done = subprocess.run([sys.executable, "-m", "alligatr.cli", "run", str(tiny),
                           "--record-frames", "abc"], cwd=ROOT, capture_output=True,
                          text=True, timeout=120, check=False)
    assert done.returncode == 2
    assert done.stdout == ""
    assert done.stderr.startswith("alligatr-fsm run: --record-frames 'abc': ")
    assert done.stderr.count("\n") == 1


# -- a full disk


class FullDisk:
    """A file with room for ``room`` bytes: past them every write fails with ENOSPC."""

    def __init__(self, path: Path, room: int) -> None:
        self.file = open(path, "xb")  # noqa: SIM115 (closed by the test)
        self.room, self.written = room, 0

    def write(self, data: bytes) -> int:
        left = self.room - self.written
        if len(data) > left:
            if left > 0:
                self.file.write(data[:left])
                self.written = self.room
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.file.write(data)
        self.written += len(data)
        return len(data)

    def flush(self) -> None:
        self.file.flush()

    def fileno(self) -> int:
        return self.file.fileno()

    def tell(self) -> int:
        return self.written


@pytest.fixture
def full_disk(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[FullDisk]]:
    """Every recorder's writer writes to a disk that fills after 64 kB (the file's
    schemas and its first seconds)."""
    disks: list[FullDisk] = []

    def writer(path: Any, channels: Any, **kw: Any) -> FlightWriter:
        disk = FullDisk(Path(path), 64_000)
        disks.append(disk)
        return FlightWriter(path, channels, stream=disk, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(recorder_module, "FlightWriter", writer)
    yield disks
    for disk in disks:
        disk.file.close()


def test_a_full_disk_is_a_fault_and_the_flight_flies_on(
        tmp_path: Path, full_disk: list[FullDisk], monkeypatch: pytest.MonkeyPatch) -> None:
    statuses: list[tuple[str, str]] = []
    told = FlownVehicle.status

    def status(self: FlownVehicle, text: str, severity: str = "info") -> None:
        statuses.append((text, severity))  # what the ground stations hear (STATUSTEXT)
        told(self, text, severity)

    monkeypatch.setattr(FlownVehicle, "status", status)
    faults: list[str] = []
    path = tmp_path / "full.mcap"
    recorder = Recorder(path)
    result = Run(load(MISSION), RunOptions(seed=FULL_DISK_SEED),
                 observers=[Callbacks(on_fault=faults.append), recorder]).run()
    assert result.success, result.reason  # flown to its completion
    assert result.final_phase == "complete"
    recorded = [f for f in faults if f.startswith("recorder.write: ")]
    assert len(recorded) == 1, faults
    assert result.faults == {"recorder": 1}  # the summary counts it with the plugins' faults
    line = recorded[0]
    assert line.startswith(f"recorder.write: {path}: [Errno 28] No space left on device; "
                           "records from ")
    assert line.endswith(" s on are not saved; the flight flies on, no longer recorded")
    assert (f"fault {line}", "warning") in statuses
    assert "No space left on device" in recorder.error
    stats = recorder.close()
    assert stats.error == recorder.error
    assert stats.dropped > 0
    assert stats.written > 0
    assert stats.produced == stats.written + stats.dropped
    # what was saved before the disk filled reads, as a flight cut short
    full_disk[0].file.close()
    flight = read_flight(path)
    assert not flight.complete
    assert flight.records[0].topic == "/flight/start"
    assert flight.topic("/tick")
    assert len(flight.records) == stats.written


def test_a_full_disk_fails_the_run_s_exit_code(
        tmp_path: Path, full_disk: list[FullDisk], capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "full.mcap"
    code = main(["run", str(MISSION), "--seed", str(FULL_DISK_SEED), "--record", str(path),
                 "--quiet"])
    out, err = capsys.readouterr()
    assert code == 1
    assert "SUCCESS" in out  # the mission itself completed
    assert _flight_line(out).startswith(f"flight file: {path} (")
    assert " dropped)" in _flight_line(out)
    assert "data package:" not in out
    assert err.startswith(f"alligatr-fsm run: the flight file is incomplete: {path}: [Errno 28] "
                          "No space left on device; records from ")
    assert err.count("\n") == 1
    assert "Traceback" not in err


@pytest.fixture
def tiny_disk(tmp_path: Path) -> Iterator[Path]:
    """A 64 kB tmpfs, where mounting one is allowed (root); else the test is skipped."""
    folder = tmp_path / "tiny-disk"
    folder.mkdir()
    mount = shutil.which("mount")
    if mount is None or os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root and mount(8): the full disk is simulated by "
                    "test_a_full_disk_fails_the_run_s_exit_code instead")
    done = subprocess.run([mount, "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(folder)],
                          capture_output=True, text=True, timeout=60, check=False)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({done.stderr.strip()}): the full disk is "
                    "simulated by test_a_full_disk_fails_the_run_s_exit_code instead")
    try:
        yield folder
    finally:
        if subprocess.run(["umount", str(folder)], capture_output=True, timeout=60,
                          check=False).returncode != 0:
            subprocess.run(["umount", "-l", str(folder)], capture_output=True, timeout=60,
                           check=False)


def test_a_real_full_disk_fails_the_run_s_exit_code_not_the_flight(tiny_disk: Path) -> None:
    path = tiny_disk / "f.mcap"
    done = subprocess.run(
        [sys.executable, "-m", "alligatr.cli", "run", str(MISSION), "--seed",
         str(FULL_DISK_SEED), "--record", str(path), "--quiet"], cwd=ROOT,
        stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 1, done.stdout + done.stderr
    assert "SUCCESS" in done.stdout
    assert done.stderr.startswith(f"alligatr-fsm run: the flight file is incomplete: {path}: "
                                  "[Errno 28] No space left on device")
    assert "Traceback" not in done.stderr
    flight = read_flight(path)
    assert not flight.complete
    assert flight.records
    assert flight.records[0].topic == "/flight/start"


# -- the free space a live flight needs


class DiskUsage(NamedTuple):
    total: int
    used: int
    free: int


class Usage:
    """``shutil.disk_usage`` of a disk with ``free`` bytes free; notes what it is asked."""

    def __init__(self, free: int) -> None:
        self.free = free
        self.asked: list[Path] = []

    def __call__(self, path: Any) -> DiskUsage:
        self.asked.append(Path(path))
        return DiskUsage(10**12, 10**12 - self.free, self.free)


def test_the_free_space_a_flight_needs_is_checked_where_it_will_be_written(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    need = free_bytes_needed(480.0, None)
    assert need == 60_000_000  # (8 min and 2 min of grace at 100 kB/s)
    assert free_bytes_needed(480.0, 2.0) == 600 * (100_000 + 2 * 400_000)
    path = tmp_path / "not" / "yet" / "f.mcap"
    usage = Usage(need)
    monkeypatch.setattr(shutil, "disk_usage", usage)
    assert _free_space(path, 480.0, None) == ""
    assert usage.asked == [tmp_path]  # the nearest folder that exists
    usage.free = 5_000_000
    assert _free_space(path, 480.0, None) == (
        f"--record {path}: 5 MB free on its disk, and the flight may write 60 MB: nothing "
        "flown; free some space, record elsewhere (--record PATH), or fly unrecorded "
        "(--no-record)")
    assert "may write 540 MB" in _free_space(path, 480.0, 2.0)


def test_a_live_flight_without_the_space_to_record_is_refused_before_connecting(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    connected: list[Any] = []

    def connection(*args: Any, **kw: Any) -> Any:
        connected.append(args)
        raise AssertionError("connected before the free space was checked")

    monkeypatch.setattr("pymavlink.mavutil.mavlink_connection", connection)
    monkeypatch.setattr(shutil, "disk_usage", Usage(5_000_000))
    path = tmp_path / "live.mcap"
    code = main(["run", str(MISSION), "--vehicle", "mavlink", "--connect", "tcp:127.0.0.1:1",
                 "--record", str(path), "--quiet"])
    out, err = capsys.readouterr()
    assert code == 3
    assert err == (f"alligatr-fsm run: --record {path}: 5 MB free on its disk, and the flight "
                   "may write 60 MB: nothing flown; free some space, record elsewhere (--record "
                   "PATH), or fly unrecorded (--no-record)\n")
    assert out == ""
    assert connected == []
    assert not path.exists()
