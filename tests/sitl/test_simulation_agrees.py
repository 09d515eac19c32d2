"""The same probes against SITL and against alligatr's simulated autopilot: the same outcome.

Each probe of tests/sitl/probes.py runs against ``alligatr-fsm autopilot`` (everywhere: no
SITL needed, a few seconds each) and against SITL (skipped without ALLIGATR_SITL). Both runs
must show what :data:`EXPECTED` says: what SITL (ArduCopter at commit 90700977c5, copter.parm,
``--speedup 5``) was seen to do, restricted to what the simulation claims to reproduce
(``alligatr.sim.arducopter.BEHAVIOURS``). Timings are each autopilot's own ``time_boot_ms``;
boot times differ by design (SITL: position at ~41 s; the simulation: at 5 s), so they are
never compared, only what follows from them.

A failure here on the ``sim`` side is a disagreement between the simulation and ArduCopter
(on the ``sitl`` side: SITL moved from what was recorded); the message lists each observable,
what was seen and what was expected.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import pytest

ACCEPTED, DENIED, FAILED = 0, 2, 4
CRITICAL, WARNING, INFO = 2, 4, 6
ON_GROUND, IN_AIR, TAKEOFF, LANDING = 1, 2, 3, 4
GUIDED, LOITER, RTL = 4, 5, 6
NOT_STREAMS = {"HEARTBEAT", "STATUSTEXT", "PARAM_VALUE", "TIMESYNC", "HOME_POSITION",
               "GPS_GLOBAL_ORIGIN"}


@dataclass(frozen=True)
class Within:
    """A number between ``lo`` and ``hi`` (SITL's value, with room for a loaded machine)."""

    lo: float
    hi: float

    def holds(self, value: Any) -> bool:
        return isinstance(value, (int, float)) and self.lo <= value <= self.hi


def _observe(name: str, o: dict[str, Any]) -> dict[str, Any]:
    """What a probe's outcome shows of the behaviours the simulation claims."""
    if name == "streams":
        return {"heartbeat_before": "HEARTBEAT" in o["types_before"],
                "telemetry_before": sorted(set(o["types_before"]) - NOT_STREAMS),
                "ack": o["ack"], "attitude_hz": o["attitude_hz"],
                "heartbeat_hz": o["heartbeat_hz"]}
    if name == "arm_early":
        return {"ack": o["ack"], "arm_texts_said": bool(o["arm_texts"]),
                "arm_texts_after_ack": o["arm_texts_after_ack"],
                "arm_text_severities": o["arm_text_severities"],
                "texts_before_ack": o["texts_before_ack"], "armed": o["armed"]}
    if name == "prearm":
        return {"initially_healthy": o["initially_healthy"],
                "refused_while_clear": o["refused_while_clear"],
                "arm_result": o["attempts"][-1][1], "mode_when_armed": o["mode_when_armed"],
                "bit_when_armed": o["bit_when_armed"],
                "armed_before_position": o["armed_before_position"],
                "bit_after_position_s": (o["healthy_at_ms"] - o["first_local_position_ms"])
                / 1e3,
                "healthy_while_armed": o["healthy_while_armed"], "disarm_ack": o["disarm_ack"]}
    if name == "flight":
        modes = o["modes"]
        return {"takeoff_ack": o["takeoff_ack"], "takeoff_states": o["takeoff_states"],
                "in_air_alt_m": o["in_air_alt_m"],
                "takeoff_state_after_arming_s": o["takeoff_state_after_arming_s"],
                "climb_s": o["climb_s"],
                **{f"{mode.lower()}_{key}": modes[mode][key] for mode in ("LOITER", "GUIDED")
                   for key in ("ack", "texts", "heartbeat_mode", "landed_state")},
                "land_ack": o["land_ack"], "land_states": o["land_states"],
                "descent_rate_mps": o["descent_rate_mps"],
                "disarm_text": [INFO, "Disarming motors"] in o["land_texts"],
                "on_ground_after_touchdown_s": o["on_ground_after_touchdown_s"],
                "disarm_after_on_ground_s": o["disarm_after_on_ground_s"],
                "disarm_after_touchdown_s": o["disarm_after_touchdown_s"]}
    if name in ("old_launch", "rtl_on_ground"):
        first = {"takeoff_ack": o["takeoff_ack"]} if name == "old_launch" else {
            "rtl_ack": o["rtl_ack"], "mode_after": o["mode_after"]}
        return {**first, "landed_states": o["landed_states"], "on_the_pad": o["climb_m"] < 0.3,
                "disarm_text": o["disarm_text"],
                "disarm_after_arming_s": o["disarm_after_arming_s"]}
    if name == "unknown_ids":
        return {"request_message": o["request_message"],
                "set_message_interval": o["set_message_interval"]}
    if name == "interval_zero":
        return {"ack_10hz": o["ack_10hz"], "attitude_hz_at_10hz": o["attitude_hz_at_10hz"],
                "ack_zero": o["ack_zero"], "streams_after_zero": o["streams_after_zero"]}
    if name == "unknown_mode":
        return {"ack": o["ack"], "no_such_mode_text": [WARNING, "No such mode 99"] in o["texts"],
                "mode_unchanged": o["mode_before"] == o["mode_after"]}
    raise KeyError(name)


EXPECTED: dict[str, dict[str, Any]] = {
    # (a) only HEARTBEAT (besides texts and boot-time PARAM_VALUEs) until asked; then 10 Hz
    "streams": {"heartbeat_before": True, "telemetry_before": [], "ack": ACCEPTED,
                "attitude_hz": Within(9.0, 11.0), "heartbeat_hz": Within(0.8, 1.2)},
    # (b) once initialised: FAILED, then CRITICAL "Arm: ..." texts, none before the ACK
    "arm_early": {"ack": FAILED, "arm_texts_said": True, "arm_texts_after_ack": True,
                  "arm_text_severities": [CRITICAL], "texts_before_ack": [], "armed": False},
    # (c) the bit clear at boot, FAILED while clear, set (after the position) before arming
    "prearm": {"initially_healthy": False, "refused_while_clear": [FAILED],
               "arm_result": ACCEPTED, "mode_when_armed": GUIDED, "bit_when_armed": True,
               "armed_before_position": False, "bit_after_position_s": Within(0.0, 1.5),
               "healthy_while_armed": True, "disarm_ack": ACCEPTED},
    # (d) take-off, (i) LOITER and GUIDED in flight without a text, (j) LAND and the disarm.
    # SITL: TAKEOFF 3.4 s after arming, 7.0 s to 10 m, ON_GROUND 1.6-1.7 s after touching
    # (the estimate within 5 cm of the ground), "Disarming motors" 0.4-0.5 s later.
    "flight": {"takeoff_ack": ACCEPTED, "takeoff_states": [ON_GROUND, TAKEOFF, IN_AIR],
               "in_air_alt_m": Within(9.5, 10.5),
               "takeoff_state_after_arming_s": Within(2.4, 4.4), "climb_s": Within(5.0, 8.5),
               "loiter_ack": ACCEPTED, "loiter_texts": [], "loiter_heartbeat_mode": LOITER,
               "loiter_landed_state": IN_AIR,
               "guided_ack": ACCEPTED, "guided_texts": [], "guided_heartbeat_mode": GUIDED,
               "guided_landed_state": IN_AIR,
               "land_ack": ACCEPTED, "land_states": [IN_AIR, LANDING, ON_GROUND],
               "descent_rate_mps": Within(0.4, 0.6), "disarm_text": True,
               # The simulation's last centimetres are slower (its position controller eases
               # onto the ground; ArduCopter's LAND meets it at LAND_SPEED): ~2.1 s, not 1.7.
               "on_ground_after_touchdown_s": Within(1.0, 2.7),
               "disarm_after_on_ground_s": Within(0.2, 1.0),
               "disarm_after_touchdown_s": Within(1.5, 3.1)},
    # (e) targets right after NAV_TAKEOFF's ACK: on the pad, disarmed DISARM_DELAY after arming
    "old_launch": {"takeoff_ack": ACCEPTED, "landed_states": [ON_GROUND], "on_the_pad": True,
                   "disarm_text": True, "disarm_after_arming_s": Within(9.5, 10.8)},
    # (f) an unknown id: REQUEST_MESSAGE FAILED, SET_MESSAGE_INTERVAL DENIED
    "unknown_ids": {"request_message": FAILED, "set_message_interval": DENIED},
    # (g) interval 0 is the default rate, 0 Hz on Copter: ATTITUDE stops
    "interval_zero": {"ack_10hz": ACCEPTED, "attitude_hz_at_10hz": Within(9.0, 11.0),
                      "ack_zero": ACCEPTED, "streams_after_zero": False},
    # (h) mode 99: FAILED, "No such mode 99" (WARNING), the mode unchanged
    "unknown_mode": {"ack": FAILED, "no_such_mode_text": True, "mode_unchanged": True},
    # (k) RTL armed on the pad: accepted, stays there, disarmed DISARM_DELAY after arming
    "rtl_on_ground": {"rtl_ack": ACCEPTED, "mode_after": RTL, "landed_states": [ON_GROUND],
                      "on_the_pad": True, "disarm_text": True,
                      "disarm_after_arming_s": Within(9.5, 10.8)},
}


def _differences(got: dict[str, Any], expected: dict[str, Any]) -> list[str]:
    out = []
    for key, want in expected.items():
        value = got.get(key)
        ok = want.holds(value) if isinstance(want, Within) else value == want
        if not ok:
            shown = f"{want.lo:g}..{want.hi:g}" if isinstance(want, Within) else repr(want)
            out.append(f"{key}: {value!r}, expected {shown}")
    return out


@pytest.mark.parametrize("target", ["sim", "sitl"])
@pytest.mark.parametrize("name", list(EXPECTED))
def test_the_probe_sees_what_sitl_does(request, name, target):
    run = request.getfixturevalue(f"{target}_probe")(name)
    got = _observe(name, run.checked())
    differences = _differences(got, EXPECTED[name])
    assert not differences, (f"{name} on {target} disagrees with SITL:\n  "
                             + "\n  ".join(differences) + f"\n{run.explain()}")
