"""The reference mission, flown by ``alligatr-fsm run`` against SITL (the real ArduCopter).

SITL at ``--speedup 5`` with copter.parm has no ground-station, battery or fence failsafe,
so the pre-flight check only warns (``--preflight warn``). About 75 s of wall time (SITL's
boot to a position, ~41 s of its time, then the ~320 s mission), and about 90 s for the
mission killed mid-flight and resumed. Skipped without ALLIGATR_SITL.
"""

from __future__ import annotations

MISSION = "missions/alligatr.yaml"


def test_the_reference_mission_succeeds_against_sitl(run_in_sitl, alligatr_fsm):
    argv = [*alligatr_fsm, "run", MISSION, "--vehicle", "mavlink",
            "--connect", "tcp:127.0.0.1:5760", "--camera", "sim", "--preflight", "warn"]
    rc, out, err, sitl_output = run_in_sitl(argv, 5, 240)
    summary = [line for line in out.splitlines() if line.startswith("mission ")]
    shown = (f"exit {rc}\n--- stdout\n{out[-6000:]}\n--- stderr\n{err[-3000:]}\n"
             f"--- SITL (last lines)\n" + "\n".join(sitl_output.splitlines()[-20:]))
    assert rc == 0, shown
    assert summary, shown
    assert "SUCCESS" in summary[-1], shown


# The companion computer "reboots" mid-mission: the first run is SIGKILLed once its flight
# file holds a transition into coarse (ArduCopter flies on in GUIDED, holding its last
# target), then `run --resume` reconnects and must finish the mission from there.
_KILL_THEN_RESUME = """
import signal, subprocess, sys, time
from alligatr.flightdata.reader import FlightFileError, read_flight

fsm, first, then = sys.argv[1], sys.argv[2], sys.argv[3]
link = ["--vehicle", "mavlink", "--connect", "tcp:127.0.0.1:5760", "--camera", "sim",
        "--preflight", "warn"]
flying = subprocess.Popen([*fsm.split("\\x1f"), "run", "missions/alligatr.yaml", *link,
                           "--record", first], stdout=subprocess.DEVNULL)
deadline = time.monotonic() + 150
while time.monotonic() < deadline and flying.poll() is None:
    time.sleep(0.5)
    try:
        flight = read_flight(first)
    except FlightFileError:
        continue
    if any(r.data["dest"] == "coarse" for r in flight.topic("/transition")):
        break
flying.send_signal(signal.SIGKILL)
flying.wait()
print("killed at", max((r.time_s for r in read_flight(first).records), default=0.0), flush=True)
time.sleep(2.0)  # the reboot: ArduCopter flies on alone
sys.exit(subprocess.call([*fsm.split("\\x1f"), "run", "missions/alligatr.yaml", *link,
                          "--resume", first, "--record", then]))
"""


def test_a_mission_killed_mid_flight_resumes_against_sitl(run_in_sitl, alligatr_fsm, tmp_path):
    import sys

    from alligatr.flightdata.reader import read_flight

    first, then = tmp_path / "killed.mcap", tmp_path / "resumed.mcap"
    argv = [sys.executable, "-c", _KILL_THEN_RESUME, "\x1f".join(alligatr_fsm), str(first),
            str(then)]
    rc, out, err, sitl_output = run_in_sitl(argv, 5, 300)
    shown = (f"exit {rc}\n--- stdout\n{out[-6000:]}\n--- stderr\n{err[-3000:]}\n"
             f"--- SITL (last lines)\n" + "\n".join(sitl_output.splitlines()[-20:]))
    assert rc == 0, shown
    assert "  resumed " in out, shown  # where it went on from: the phase and the data
    summary = [line for line in out.splitlines() if line.startswith("mission ")]
    assert summary, shown
    assert "SUCCESS" in summary[-1], shown
    resumed = read_flight(then)
    assert resumed.complete
    start = resumed.first("/flight/start")
    assert start is not None
    assert start.data["resumed"]["path"] == str(first)
    # the recording's ticks come first in the new file, as the killed flight had them
    killed = [r.data for r in read_flight(first).topic("/tick")]
    again = [r.data for r in resumed.topic("/tick")][:len(killed)]
    assert [(t["time_s"], t["phase"], t["data_s"]) for t in again] == [
        (t["time_s"], t["phase"], t["data_s"]) for t in killed]
