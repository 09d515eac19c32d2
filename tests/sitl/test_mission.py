"""The reference mission, flown by ``alligatr-fsm run`` against SITL (the real ArduCopter).

SITL at ``--speedup 5`` with copter.parm has no ground-station, battery or fence failsafe,
so the pre-flight check only warns (``--preflight warn``). About 75 s of wall time (SITL's
boot to a position, ~41 s of its time, then the ~320 s mission). Skipped without ALLIGATR_SITL.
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
