"""``alligatr-fsm run`` as a user runs it: a whole mission, and every way to get it wrong."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from children import default_signals, stop

ROOT = Path(__file__).resolve().parents[2]
MISSION = "missions/alligatr.yaml"


def _run(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "alligatr.cli", "run", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout, check=False)


def test_the_reference_mission_flies_to_completion_and_says_so() -> None:
    done = _run(MISSION, "--seed", "0")
    assert done.returncode == 0, done.stdout + done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].startswith("flying 'alligatr' on the mock vehicle, seed 0")
    changes = [line for line in lines if line.startswith("[")]
    assert changes[0].split("]")[1].strip().startswith("takeoff -> search: drone.in_band")
    assert any("-> complete" in line and "joint_done" in line for line in changes)
    summary = next(line for line in lines if line.startswith("mission 'alligatr':"))
    assert "SUCCESS" in summary
    for target in ("rgv_a", "rgv_b"):
        row = next(line for line in lines if line.startswith(target))
        assert len(row.split()) >= 4  # data per kind and the errors
    assert "faults: none" in lines
    assert done.stderr == ""


@pytest.mark.parametrize(("args", "message"), [
    (["--speed", "0"], "--speed '0': expected a number from 0.001 to 1000000, or max"),
    (["--speed", "1e-300"], "--speed '1e-300': expected a number from 0.001 to 1000000"),
    (["--timeout", "-1"], "--timeout is for --vehicle mavlink"),
    (["--timeout", "nan"], "--timeout is for --vehicle mavlink"),
    (["--vehicle", "mavlink", "--connect", "tcp:127.0.0.1:1", "--timeout", "1e12"],
     "--timeout 1000000000000.0: expected a number of seconds above 0 and at most 86400"),
    (["--speed", "fast"], "--speed 'fast'"),
    (["--detection-failure", "1.5"], "--detection-failure 1.5: expected a probability"),
    (["--false-positive", "nan"], "--false-positive nan"),
    (["--vehicle", "mavlink"], "--vehicle mavlink needs --connect URL"),
    (["--vehicle", "px4"], "--vehicle 'px4': no vehicle plugin of that name is installed"),
    (["--connect", "tcp:127.0.0.1:5760"], "--connect is for --vehicle mavlink"),
    (["--vehicle", "mavlink", "--connect", "tcp:127.0.0.1:5760", "--camera", "render"],
     "--camera render flies on the mock vehicle only"),
    (["--vehicle", "mavlink", "--connect", "tcp:127.0.0.1:5760", "--timeout", "0"],
     "--timeout 0.0: expected a number of seconds above 0"),
    (["--vehicle-param", "max_speed"], "--vehicle-param 'max_speed': expected NAME=VALUE"),
    (["--vehicle-param", "bogus=1"],
     "--vehicle-param: mock: unknown key 'bogus' in the parameters"),
    (["--vehicle", "mavlink", "--connect", "tcp:127.0.0.1:5760", "--vehicle-param",
      "setpoint_rate=50 Hz"], "--vehicle-param: mavlink: setpoint_rate: 50 Hz must be at most"),
    (["--camera", "capture", "--source", "primary=0"],
     "--camera capture needs a live vehicle (--vehicle mavlink)"),
    (["--source", "primary=0"], "--source is for --camera capture"),
    (["--vehicle", "mavlink", "--connect", "tcp:127.0.0.1:5760", "--camera", "capture"],
     "--camera capture needs --source SENSOR=SPEC"),
    (["--vehicle", "mavlink", "--connect", "tcp:127.0.0.1:5760", "--camera", "capture",
      "--source", "front"], "--source 'front': expected SENSOR=SPEC"),
    (["--vehicle", "mavlink", "--connect", "tcp:127.0.0.1:5760", "--camera", "capture",
      "--source", "front=0"], "the mission has no sensor 'front'; its sensors are primary, "),
])
def test_bad_options_are_usage_errors_with_a_reason(args: list[str], message: str) -> None:
    done = _run(MISSION, *args)
    assert done.returncode == 2
    assert message in done.stderr
    assert "Traceback" not in done.stderr
    assert done.stdout == ""


def test_an_invalid_mission_is_not_flown() -> None:
    done = _run("docs/examples/broken.yaml")
    assert done.returncode == 1
    assert "nothing flown" in done.stderr
    assert "docs/examples/broken.yaml:" in done.stderr  # located diagnostics
    assert done.stdout == ""


def test_a_missing_file_is_reported_not_raised() -> None:
    done = _run("missions/nope.yaml")
    assert done.returncode == 1
    assert "Traceback" not in done.stderr


def test_ctrl_c_stops_the_run_with_its_summary() -> None:
    import signal
    import time

    proc = subprocess.Popen([sys.executable, "-m", "alligatr.cli", "run", MISSION, "--speed",
                             "5"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=default_signals)
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline()  # the run has started
        assert first.startswith("flying 'alligatr'")
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        stop(proc)
    assert proc.returncode == 130
    assert "FAILED: interrupted in" in out
    assert "faults:" in out
    assert "Traceback" not in err


@pytest.mark.parametrize("name", ["SIGTERM", "SIGHUP"])
def test_a_termination_signal_ends_the_run_as_ctrl_c_does(name: str) -> None:
    import signal
    import time

    proc = subprocess.Popen([sys.executable, "-m", "alligatr.cli", "run", MISSION, "--speed",
                             "5"], cwd=ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=default_signals)
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().startswith("flying 'alligatr'")
        time.sleep(0.5)
        proc.send_signal(getattr(signal, name))
        out, err = proc.communicate(timeout=60)
    finally:
        stop(proc)
    assert proc.returncode == 130, out + err
    assert "FAILED: interrupted in" in out
    assert "Traceback" not in err


def test_under_nohup_a_hangup_is_ignored_and_a_second_signal_does_not_cut_the_ending() -> None:
    import signal
    import time

    def nohup() -> None:
        default_signals()
        signal.signal(signal.SIGHUP, signal.SIG_IGN)

    proc = subprocess.Popen([sys.executable, "-m", "alligatr.cli", "run", MISSION, "--speed",
                             "5"], cwd=ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=nohup)
    assert proc.stdout is not None
    assert proc.stdout.readline().startswith("flying 'alligatr'")
    try:
        proc.send_signal(signal.SIGHUP)  # the terminal closed: nohup says fly on
        time.sleep(0.5)
        assert proc.poll() is None
        proc.send_signal(signal.SIGTERM)
        proc.send_signal(signal.SIGTERM)  # a second one at once, as timeout(1) sends
        out, err = proc.communicate(timeout=60)
    finally:
        stop(proc, signal.SIGTERM)
    assert proc.returncode == 130, out + err
    assert "FAILED: interrupted in" in out  # the summary, whole
    assert "faults:" in out
    assert "Traceback" not in err


def test_a_run_with_its_standard_input_closed_flies() -> None:
    import os

    done = subprocess.run([sys.executable, "-m", "alligatr.cli", "run", MISSION, "--speed",
                           "200", "--quiet"], cwd=ROOT, capture_output=True, text=True,
                          timeout=120, preexec_fn=lambda: os.close(0))
    assert done.returncode == 0, done.stdout + done.stderr
    assert "SUCCESS" in done.stdout
    assert done.stderr == ""


def test_operator_commands_typed_at_the_terminal_are_carried_out_and_summarized() -> None:
    import time

    proc = subprocess.Popen([sys.executable, "-m", "alligatr.cli", "run", MISSION, "--speed",
                             "10", "--wait-start"], cwd=ROOT, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdin is not None
    assert proc.stdout is not None
    assert proc.stdout.readline().startswith("flying 'alligatr'")
    assert "waiting for the operator: type start" in proc.stdout.readline()
    time.sleep(0.3)
    assert proc.poll() is None  # it waits
    for line in ("land", "st", "h", "resume", "abort"):
        proc.stdin.write(line + "\n")
        proc.stdin.flush()
        time.sleep(0.6)  # six simulated seconds: each is carried out on its own tick
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, out + err  # aborted: not a success
    assert "unknown command 'land': the commands are start, hover, resume, abort, manual" in out
    summary = [line for line in out.splitlines() if line.startswith("operator: ")]
    parsed = [re.match(r"operator: ([\d.]+) s (\w+) \(terminal\) in \w+: done: ", s)
              for s in summary]
    assert all(parsed), summary
    assert [m.group(2) for m in parsed if m] == ["start", "hover", "resume", "abort"]
    times = [float(m.group(1)) for m in parsed if m]
    assert times[0] == 0.0
    assert times == sorted(times)
    assert times[-1] > 5.0
    assert "FAILED: aborted by the operator in " in out
    assert "done: holding at (" in summary[1]
    assert "done: the mission goes on" in summary[2]
    assert "done: the autopilot has it in RTL: back to the pad and land" in summary[3]
    assert err == ""


def test_a_seed_flies_the_same_mission_in_any_process(tmp_path: Path) -> None:
    # Bit for bit: every phase change, estimate and error line, and every record of the
    # flight file, whatever the interpreter's hash seed (only the wall-clock figures of the
    # summary's first line, the files' names and the wall-clock start may differ).
    import os

    from alligatr.flightdata.reader import read_flight

    outputs, flights = [], []
    for hash_seed in ("1", "2"):
        flight = tmp_path / f"seed4-{hash_seed}.mcap"
        done = subprocess.run(
            [sys.executable, "-m", "alligatr.cli", "run", MISSION, "--seed", "4",
             "--detection-failure", "0.3", "--false-positive", "0.05", "--record",
             str(flight)], cwd=ROOT,
            capture_output=True, text=True, timeout=120, check=False,
            env={**os.environ, "PYTHONHASHSEED": hash_seed})
        lines = done.stdout.replace(str(flight)[:-len(".mcap")], "FLIGHT").splitlines()
        outputs.append([line for line in lines if "simulated in" not in line])
        records = read_flight(flight).records
        records[0].data.pop("started_utc")
        flights.append([(r.sequence, r.topic, r.time_s, r.data) for r in records])
    assert outputs[0] == outputs[1]
    assert len(outputs[0]) > 10
    assert flights[0] == flights[1]
    assert len(flights[0]) > 1000


# -- a closed or full stdout (issue 13, item 2) ------------------------------------------------


@pytest.mark.parametrize(("args", "code"), [(["--detection-failure", "1.0"], 1), ([], 0)],
                         ids=["a failing mission", "a mission that succeeds"])
def test_a_closed_stdout_drops_the_output_and_the_exit_status_is_the_run_s(
        args: list[str], code: int) -> None:
    # `run ... | head -1`: the reader goes away after the first line.
    with subprocess.Popen([sys.executable, "-m", "alligatr.cli", "run", MISSION, *args],
                          cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          stdin=subprocess.DEVNULL, text=True) as proc:
        assert proc.stdout is not None
        assert proc.stderr is not None
        first = proc.stdout.readline()
        proc.stdout.close()
        err = proc.stderr.read()
        proc.wait(timeout=120)
    assert first.startswith("flying 'alligatr' on the mock vehicle")
    assert proc.returncode == code, err
    lines = err.strip().splitlines()
    assert lines[0] == ("alligatr-fsm run: stdout failed (BrokenPipeError: [Errno 32] Broken "
                        "pipe): the run goes on, its output dropped"), err
    assert re.fullmatch(r"alligatr-fsm run: \d+ lines of output dropped after stdout failed",
                        lines[-1]), err
    assert len(lines) == 2, err  # said once; nothing at exit either
    assert "Traceback" not in err
    assert "Exception ignored" not in err


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="no /dev/full here")
def test_a_full_stdout_drops_the_output_and_the_run_still_succeeds() -> None:
    with open("/dev/full", "w") as full:
        done = subprocess.run([sys.executable, "-m", "alligatr.cli", "run", MISSION], cwd=ROOT,
                              stdout=full, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                              text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stderr.startswith("alligatr-fsm run: stdout failed (OSError: [Errno 28] No "
                                  "space left on device): the run goes on"), done.stderr
    assert "internal error" not in done.stderr
    assert "Traceback" not in done.stderr
