"""What ArduPilot's SITL (the real ArduCopter) does, probe by probe (tests/sitl/probes.py).

These hold the behaviours alligatr's simulated autopilot claims to reproduce
(``alligatr.sim.arducopter.BEHAVIOURS``) against the real thing, and a few the simulation does
not model that a companion meets all the same (the last tests). Every timing is SITL's own
``time_boot_ms``; SITL runs at ``--speedup 5``. Skipped without ALLIGATR_SITL (README.md).
"""

from __future__ import annotations

ACCEPTED, DENIED, FAILED = 0, 2, 4
CRITICAL, WARNING, INFO = 2, 4, 6
ON_GROUND, IN_AIR, TAKEOFF, LANDING = 1, 2, 3, 4
STABILIZE, GUIDED, LOITER, RTL = 0, 4, 5, 6
# Messages an autopilot sends of itself, not streams: boot texts, the parameters it saves while
# it calibrates, and (from its EKF origin on) TIMESYNC, HOME_POSITION and GPS_GLOBAL_ORIGIN.
NOT_STREAMS = {"HEARTBEAT", "STATUSTEXT", "PARAM_VALUE", "TIMESYNC", "HOME_POSITION",
               "GPS_GLOBAL_ORIGIN"}


def test_a_only_heartbeat_is_streamed_until_set_message_interval(sitl_probe):
    o = sitl_probe("streams").checked()
    assert "HEARTBEAT" in o["types_before"]
    assert set(o["types_before"]) <= NOT_STREAMS, o["counts_before"]
    assert o["ack"] == ACCEPTED
    assert "ATTITUDE" in o["types_after"]
    assert 9.0 <= o["attitude_hz"] <= 11.0
    assert 0.8 <= o["heartbeat_hz"] <= 1.2


def test_b_arming_too_early_is_failed_then_arm_texts_follow_the_ack(sitl_probe):
    o = sitl_probe("arm_early").checked()  # the first attempt once SITL is initialised
    assert o["ack"] == FAILED
    assert o["arm_texts"], o
    assert o["arm_text_severities"] == [CRITICAL]
    assert o["arm_texts_after_ack"]
    assert not o["texts_before_ack"]
    assert not o["armed"]
    reasons = {text for _, text in o["arm_texts"]}
    settling = {"Arm: Accels inconsistent", "Arm: Gyros inconsistent",
                "Arm: EKF attitude is bad"}
    assert reasons & settling or any(r.startswith("Arm: AHRS: ") for r in reasons), reasons


def test_b_arming_while_sitl_initialises_is_told_before_the_ack(sitl_probe):
    # Not modelled by the simulation: while ArduCopter initialises its texts go out at once,
    # so "System not initialised" arrives before the FAILED acknowledgement.
    first = sitl_probe("arm_early").checked()["attempts"][0]
    assert first["ack"] == FAILED
    assert first["texts_before_ack"] == [[CRITICAL, "Arm: System not initialised"]]
    assert not first["arm_texts_after_ack"]


def test_c_the_prearm_bit_is_clear_until_the_checks_pass_and_set_before_arming(sitl_probe):
    o = sitl_probe("prearm").checked()
    assert o["initially_healthy"] is False
    assert o["refused_while_clear"] == [FAILED]
    assert o["mode_when_armed"] == GUIDED
    assert o["bit_when_armed"] is True
    assert o["attempts"][-1][1] == ACCEPTED
    assert o["healthy_while_armed"] is True
    assert o["disarm_ack"] == ACCEPTED
    # In GUIDED the checks need the position: the bit follows the first LOCAL_POSITION_NED.
    assert not o["armed_before_position"]
    assert 0 <= o["healthy_at_ms"] - o["first_local_position_ms"] <= 1500
    assert o["using_gps_ms"] is not None
    assert abs(o["first_local_position_ms"] - o["using_gps_ms"]) <= 1000
    assert o["origin_set_ms"] < o["using_gps_ms"]


def test_d_takeoff_in_guided_reports_on_ground_takeoff_then_in_air_at_the_altitude(
        sitl_probe):
    o = sitl_probe("flight").checked()
    assert o["takeoff_ack"] == ACCEPTED
    assert o["takeoff_states"] == [ON_GROUND, TAKEOFF, IN_AIR]
    assert abs(o["in_air_alt_m"] - 10.0) <= 0.5
    assert abs(o["hover_alt_m"] - 10.0) <= 0.5
    # The 2 s arming delay, the spool-up and the throttle ramp, counted from the arming.
    assert 2.0 <= o["takeoff_state_after_arming_s"] <= 5.0
    assert 4.0 <= o["climb_s"] <= 10.0  # 10 m at WPNAV_SPEED_UP 2.5 m/s, shaped


def test_i_mode_changes_in_flight_send_no_text(sitl_probe):
    modes = sitl_probe("flight").checked()["modes"]
    for name, number in (("LOITER", LOITER), ("GUIDED", GUIDED)):
        change = modes[name]
        assert change["ack"] == ACCEPTED, name
        assert change["texts"] == [], name
        assert change["heartbeat_mode"] == number, name
        assert change["armed"] is True, name
        assert change["landed_state"] == IN_AIR, name


def test_i_loiter_with_sitl_s_throttle_stick_down_sinks(sitl_probe):
    # Not modelled by the simulation (no RC): SITL's throttle channel sits at 1000 us, so
    # LOITER's pilot climb rate is the fastest descent.
    assert sitl_probe("flight").checked()["modes"]["LOITER"]["alt_change_m"] < -0.2


def test_j_land_descends_reports_landing_and_disarms_after_touchdown(sitl_probe):
    o = sitl_probe("flight").checked()
    assert o["land_ack"] == ACCEPTED
    assert o["land_states"] == [IN_AIR, LANDING, ON_GROUND]
    assert 0.4 <= o["descent_rate_mps"] <= 0.6  # LAND_SPEED below LAND_ALT_LOW
    assert [INFO, "Disarming motors"] in o["land_texts"]
    assert abs(o["ground_alt_m"]) <= 0.2
    # landed (ON_GROUND) ~1.5 s after touching, then disarmed once the motors spool down
    assert 0.2 <= o["disarm_after_on_ground_s"] <= 1.0
    assert 1.0 <= o["disarm_after_touchdown_s"] <= 3.0
    if o["hit_ground_ms"] is not None:  # SITL's physics says when it touched
        assert 1.5 <= (o["disarm_text_ms"] - o["hit_ground_ms"]) / 1e3 <= 2.7


def test_e_the_old_launch_sequence_stays_on_the_pad_and_disarms_after_disarm_delay(
        sitl_probe):
    o = sitl_probe("old_launch").checked()
    assert o["takeoff_ack"] == ACCEPTED
    assert o["landed_states"] == [ON_GROUND]
    assert o["climb_m"] < 0.3
    assert o["disarm_text"]
    assert 9.5 <= o["disarm_after_arming_s"] <= 10.8  # DISARM_DELAY 10 s, checked at 10 Hz


def test_f_unknown_message_ids_request_failed_interval_denied(sitl_probe):
    o = sitl_probe("unknown_ids").checked()
    assert o["request_message"] == FAILED
    assert o["set_message_interval"] == DENIED
    assert [INFO, "No ap_message for mavlink id (9999)"] in o["set_message_interval_texts"]


def test_g_interval_zero_for_attitude_stops_it(sitl_probe):
    o = sitl_probe("interval_zero").checked()
    assert o["ack_10hz"] == ACCEPTED
    assert 9.0 <= o["attitude_hz_at_10hz"] <= 11.0
    assert o["ack_zero"] == ACCEPTED
    # 0 is "the default rate": Copter's stream rates are 0 Hz, so ATTITUDE stops.
    assert o["heartbeats_after_zero"] >= 4
    assert o["attitudes_after_zero"] == 0
    assert o["streams_after_zero"] is False


def test_h_an_unknown_mode_is_failed_with_no_such_mode(sitl_probe):
    o = sitl_probe("unknown_mode").checked()
    assert o["ack"] == FAILED
    assert [WARNING, "No such mode 99"] in o["texts"]
    assert o["mode_before"] == o["mode_after"] == STABILIZE


def test_k_rtl_entered_armed_on_the_ground_stays_there_and_auto_disarms(sitl_probe):
    o = sitl_probe("rtl_on_ground").checked()
    assert o["rtl_ack"] == ACCEPTED
    assert o["mode_after"] == RTL
    assert o["landed_states"] == [ON_GROUND]
    assert o["climb_m"] < 0.3
    assert o["disarm_text"]
    assert 9.5 <= o["disarm_after_arming_s"] <= 10.8


# -- what a companion meets that the simulation does not model --------------------------------


def test_an_interval_asked_for_before_the_first_heartbeat_is_acknowledged_and_forgotten(
        sitl_probe):
    o = sitl_probe("interval_before_heartbeat").checked()
    assert o["ack"] == ACCEPTED
    assert o["heartbeats_before_ack"] == 0
    assert o["attitudes"] == 0


def test_guided_set_while_sitl_boots_goes_back_to_stabilize_without_a_word(sitl_probe):
    # The end of ArduCopter's start-up, then the RC mode switch (channel 5 at 1800 us:
    # FLTMODE6, STABILIZE in copter.parm), set the mode again.
    o = sitl_probe("guided_at_boot").checked()
    assert o["ack"] == ACCEPTED
    assert GUIDED in o["modes"]
    assert o["mode_after"] == STABILIZE
    assert o["texts"] == []
