"""``alligatr-fsm run --resume FLIGHT``: a mission killed mid-flight picks up where its
recording ends.

A run of seed 1 at 100x real time is killed with SIGKILL once it has gathered some coarse
data (its flight file polled with :func:`read_flight` until a tick with data is in it: in
coarse, or just after), as a companion computer that reboots mid-flight would be. Resumed,
the mission goes on from the recording's last tick with the phase and the data it had,
records a new flight file holding the whole flight (the recording's ticks again, then its
own), and ends as the uninterrupted run of its seed does. A resume under another mission
file is refused unless forced; a recording without a tick has nothing to resume.
"""

from __future__ import annotations

import functools
import hashlib
import struct
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from children import stop

from alligatr.cli import main
from alligatr.flightdata.format import CHANNELS
from alligatr.flightdata.reader import FlightFile, read_flight
from alligatr.flightdata.writer import FlightWriter
from alligatr.run import Run, RunOptions
from alligatr.validation import load

ROOT = Path(__file__).resolve().parents[2]
MISSION = ROOT / "missions" / "alligatr.yaml"
SEED = 1  # completes the mission (exit 0); its first coarse phase starts 106 s in
DATA_S = 5.0  # the coarse data the focus has when the kill comes, at least


@dataclass
class Killed:
    path: Path
    flight: FlightFile


def _coarse_s(flight: FlightFile) -> float:
    """The most coarse data of any target at the last tick recorded, or -1."""
    ticks = flight.topic("/tick")
    if not ticks:
        return -1.0
    return float(max(kinds["coarse"] for kinds in ticks[-1].data["data_s"].values()))


@pytest.fixture(scope="module")
def killed(tmp_path_factory: pytest.TempPathFactory) -> Killed:
    """Seed 1 killed with DATA_S of coarse data recorded."""
    path = tmp_path_factory.mktemp("resume") / "killed.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "alligatr.cli", "run", str(MISSION), "--seed", str(SEED),
         "--record", str(path), "--speed", "100", "--quiet"], cwd=ROOT,
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120.0
        while True:
            if proc.poll() is not None or time.monotonic() > deadline:
                _, err = proc.communicate(timeout=60)
                pytest.fail(f"the run ended (exit {proc.returncode}) or took too long before "
                            f"gathering coarse data: {err}")
            if path.exists() and path.stat().st_size and _coarse_s(
                    read_flight(path)) >= DATA_S:
                break
            time.sleep(0.1)
        proc.kill()
        _, err = proc.communicate(timeout=60)
    finally:
        stop(proc, grace_s=5.0)
    assert proc.returncode == -9, err
    flight = read_flight(path)
    assert not flight.complete
    assert flight.topic("/flight/end") == []
    return Killed(path, flight)


@functools.cache
def _uninterrupted_code() -> int:
    """The exit code of the same seed flown without a kill (unrecorded: the same verdict)."""
    return 0 if Run(load(MISSION), RunOptions(seed=SEED)).run().success else 1


def _tick_fields(flight: FlightFile) -> list[tuple[object, ...]]:
    return [(t.time_s, t.data["phase"], t.data["focus"], t.data["data_s"], t.data["joint_s"],
             t.data["changes"]) for t in flight.topic("/tick")]


def test_a_killed_flight_resumes_where_it_was_cut_and_completes(
        killed: Killed, tmp_path: Path) -> None:
    resumed = tmp_path / "resumed.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "alligatr.cli", "run", str(MISSION), "--resume",
         str(killed.path), "--record", str(resumed), "--quiet"], cwd=ROOT,
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        expected = _uninterrupted_code()  # (meanwhile, on the other core)
        out, err = proc.communicate(timeout=120)
    finally:
        stop(proc, grace_s=5.0)
    done = subprocess.CompletedProcess(proc.args, proc.returncode, out, err)
    assert "Traceback" not in done.stderr
    assert done.returncode == expected == 0, done.stdout + done.stderr
    # the recording's damage is told (it was killed), and nothing else goes wrong
    for line in done.stderr.splitlines():
        assert line.startswith(f"alligatr-fsm run: --resume: {killed.path}: byte "), line
    recorded = killed.flight.topic("/tick")
    last = recorded[-1]
    phase, data = last.data["phase"], last.data["data_s"]
    assert max(kinds["coarse"] for kinds in data.values()) >= DATA_S
    said = next(line for line in done.stdout.splitlines() if "resumed " in line)
    assert said.strip().startswith(f"resumed {killed.path} at {last.time_s:.1f} s, in {phase}: ")
    for name, kinds in data.items():
        assert f"{name} coarse {kinds['coarse']:.1f} s, fine {kinds['fine']:.1f} s" in said
    assert "SUCCESS" in done.stdout

    flight = read_flight(resumed)
    assert flight.complete
    assert flight.warnings == []
    start = flight.topic("/flight/start")[0].data
    assert start["resumed"] == {"path": str(killed.path),
                                "last_sequence": killed.flight.records[-1].sequence,
                                "time_s": last.time_s}
    assert start["options"]["seed"] == SEED
    # the recording's ticks again, as they were: phase, focus, every target's data
    ticks = _tick_fields(flight)
    n = len(recorded)
    assert ticks[:n] == _tick_fields(killed.flight)
    # then on from the last one: the next tick, the same phase (or a change from it), and
    # no datum lost
    after = flight.topic("/tick")[n].data
    assert after["time_s"] == pytest.approx(last.time_s + 0.5)
    assert after["phase"] == phase or after["changes"][0]["source"] == phase
    assert after["focus"] == last.data["focus"] or after["changes"]
    for name, kinds in data.items():
        for kind, seconds in kinds.items():
            assert after["data_s"][name][kind] >= seconds, (name, kind)
    if phase == "coarse" and after["phase"] == "coarse":  # still gathering
        focus = last.data["focus"]
        assert after["data_s"][focus]["coarse"] > data[focus]["coarse"]
    end = flight.topic("/flight/end")
    assert len(end) == 1
    assert end[0].data["success"]
    assert end[0].data["phases"][-1] == "complete"


@pytest.fixture
def edited(killed: Killed, tmp_path: Path) -> Path:
    """The mission with its time limit 30 s after the kill: another file, a short resume."""
    last = killed.flight.topic("/tick")[-1].time_s
    text = MISSION.read_text()
    assert text.count("mission_time: 8 min") == 1
    path = tmp_path / "edited.yaml"
    path.write_text(text.replace("mission_time: 8 min", f"mission_time: {int(last) + 30} s"))
    return path


def test_a_resume_under_a_changed_mission_is_refused(
        killed: Killed, edited: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    resumed = tmp_path / "refused.mcap"
    code = main(["run", str(edited), "--resume", str(killed.path), "--record", str(resumed),
                 "--quiet"])
    out, err = capsys.readouterr()
    assert code == 2
    assert out == ""
    now = hashlib.sha256(edited.read_bytes()).hexdigest()[:12]
    was = hashlib.sha256(MISSION.read_bytes()).hexdigest()[:12]
    assert (f"alligatr-fsm run: --resume {killed.path}: {edited} has changed since the flight "
            f"flew it (sha256 {now}, the flight's {was}): nothing flown\n") in err
    assert "--force to resume under the changed one" in err
    assert "Traceback" not in err
    assert not resumed.exists()


def test_a_forced_resume_flies_the_changed_mission(
        killed: Killed, edited: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    resumed = tmp_path / "forced.mcap"
    code = main(["run", str(edited), "--resume", str(killed.path), "--force", "--record",
                 str(resumed), "--quiet"])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    assert code == 1, out + err  # the shorter limit ends the mission before it is done
    assert "the time limit ended the mission before it was done" in out
    flight = read_flight(resumed)
    assert flight.complete
    start = flight.topic("/flight/start")[0].data
    assert start["resumed"]["path"] == str(killed.path)
    assert start["mission"]["sha256"] == hashlib.sha256(edited.read_bytes()).hexdigest()
    n = len(killed.flight.topic("/tick"))
    ticks = flight.topic("/tick")
    assert len(ticks) > n
    assert _tick_fields(flight)[:n] == _tick_fields(killed.flight)
    limit = [r.data for r in flight.topic("/transition") if r.data["reason"] == "time_limit"]
    assert limit
    assert limit[0]["safety"]


def _refused(capsys: pytest.CaptureFixture[str], flight: Path, tmp_path: Path) -> str:
    resumed = tmp_path / "resumed.mcap"
    code = main(["run", str(MISSION), "--resume", str(flight), "--record", str(resumed),
                 "--quiet"])
    out, err = capsys.readouterr()
    assert code == 2, out + err
    assert out == ""
    assert "Traceback" not in err
    assert not resumed.exists()
    return err.splitlines()[-1]


def test_a_recording_without_a_tick_has_nothing_to_resume(
        killed: Killed, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "no-ticks.mcap"
    with FlightWriter(path, CHANNELS) as w:
        w.put("/flight/start", 0.0, killed.flight.topic("/flight/start")[0].data, urgent=True)
    assert _refused(capsys, path, tmp_path) == (
        f"alligatr-fsm run: --resume: {path}: no planner tick was recorded: nothing to "
        "resume; start the mission again")


def _first_chunk(data: bytes) -> int:
    """Where the first Chunk record (opcode 0x06) of an MCAP file starts."""
    pos = 8  # the magic
    while True:
        opcode, length = struct.unpack_from("<BQ", data, pos)
        if opcode == 0x06:
            return pos
        pos += 9 + length


def test_a_flight_killed_at_once_has_nothing_to_resume(
        killed: Killed, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # killed as it opened its file: the schemas, and not one record (the file up to its
    # first chunk)
    data = killed.path.read_bytes()
    path = tmp_path / "at-once.mcap"
    path.write_bytes(data[:_first_chunk(data)])
    assert read_flight(path).records == []
    assert _refused(capsys, path, tmp_path) == (
        f"alligatr-fsm run: --resume: {path}: no /flight/start record: not a flight file "
        "alligatr wrote (or its beginning is lost)")


def test_an_empty_flight_file_has_nothing_to_resume(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "empty.mcap"
    path.write_bytes(b"")
    line = _refused(capsys, path, tmp_path)
    assert line.startswith(f"alligatr-fsm run: --resume: {path} is empty, not a flight file")
