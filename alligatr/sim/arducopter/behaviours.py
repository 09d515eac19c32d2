"""The catalogue of ArduCopter's behaviours that the simulation reproduces.

Each names the file and function of ArduCopter's source it comes from and the test that
holds the simulation to it; ``docs/arducopter.md`` is generated from it
(``python -m alligatr.docgen``).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Behaviour:
    """One of ArduCopter's behaviours that the simulation reproduces (``docs/arducopter.md``).

    Attributes:
        what: The behaviour, in a sentence.
        source: Where ArduCopter's source has it: file and function.
        test: The test that holds the simulation to it, ``file::function`` under ``tests/``.
    """

    what: str
    source: str
    test: str


_SIM = "integration/test_sim_autopilot.py::"
BEHAVIOURS: tuple[Behaviour, ...] = (
    Behaviour("Only HEARTBEAT (1 Hz) is sent until a stream is asked for with "
              "MAV_CMD_SET_MESSAGE_INTERVAL (interval in us, 0 the default rate, -1 stops); an "
              "unknown message or a response target is DENIED; HEARTBEAT's own rate can be set.",
              "libraries/GCS_MAVLink/GCS_Common.cpp: GCS_MAVLINK::set_message_interval",
              _SIM + "test_nothing_but_heartbeat_and_statustext_is_streamed_until_asked_for"),
    Behaviour("Until its start-up ends (ap.initialised) the heartbeat's status is BOOT and "
              "arming is refused ('Arm: System not initialised'); then 'ArduPilot Ready', the "
              "mode set to INITIAL_MODE (STABILIZE) again, and, as SITL does, the stream "
              "intervals asked for meanwhile forgotten.",
              "ArduCopter/GCS_MAVLink_Copter.cpp: vehicle_system_status; ArduCopter/system.cpp: "
              "init_ardupilot; ArduCopter/AP_Arming_Copter.cpp: run_pre_arm_checks",
              _SIM + "test_until_its_start_up_ends_it_says_boot_refuses_to_arm_and_then_forgets"
              "_streams"),
    Behaviour("MAV_CMD_REQUEST_MESSAGE sends the message once, after its ACCEPTED; an unknown "
              "one is FAILED.",
              "libraries/GCS_MAVLink/GCS_Common.cpp: handle_command_request_message",
              _SIM + "test_request_message_sends_one_and_unknown_streams_are_refused"),
    Behaviour("No LOCAL_POSITION_NED before the EKF uses GPS; the origin and home are set "
              "before that (EKF3 IMU0 origin set).",
              "libraries/GCS_MAVLink/GCS_Common.cpp: send_local_position; AP_NavEKF3",
              _SIM + "test_local_position_ned_appears_only_once_the_ekf_uses_gps"),
    Behaviour("Pre-arm checks run at 1 Hz: SYS_STATUS's PREARM_CHECK health bit is their "
              "result (set while armed); failures are told as 'PreArm: ...' only every 30 s "
              "from 30 s after boot, or 4 s after a pass turns into a failure.",
              "libraries/AP_Arming/AP_Arming.cpp: AP_Arming::update; "
              "libraries/GCS_MAVLink/GCS.cpp: update_sensor_status_flags",
              _SIM + "test_the_prearm_bit_clears_once_the_sensors_settle_and_prearm_texts"
              "_wait_30_s"),
    Behaviour("Arming refused in the first seconds after boot: FAILED, then 'Arm: Accels "
              "inconsistent', later 'Arm: Gyros inconsistent', 'Arm: AHRS: waiting for home', "
              "'Arm: Need Position Estimate' in GUIDED; the texts come after the acknowledgement.",
              "libraries/AP_Arming/AP_Arming.cpp: AP_Arming::arm, ins_checks, check_failed; "
              "ArduCopter/AP_Arming_Copter.cpp: mandatory_gps_checks",
              _SIM + "test_arming_too_early_is_failed_with_its_reasons_after_the_ack"),
    Behaviour("MAV_CMD_RUN_PREARM_CHECKS: ACCEPTED while disarmed, then every failure as "
              "'PreArm: ...'; TEMPORARILY_REJECTED while armed.",
              "libraries/GCS_MAVLink/GCS_Common.cpp: handle_command_run_prearm_checks",
              _SIM + "test_run_prearm_checks_tells_every_failure_now"),
    Behaviour("Arming in RTL, LAND, BRAKE or AUTO: 'Arm: <MODE> mode not armable'. Arming sends "
              "'Arming motors' after its ACCEPTED and resets home to where the copter stands.",
              "ArduCopter/AP_Arming_Copter.cpp: arm_checks, arm",
              _SIM + "test_arming_in_a_mode_that_cannot_arm_is_refused_and_home_moves_to_the"
              "_copter"),
    Behaviour("Any mode is accepted disarmed; armed, GUIDED, LOITER and RTL need a position "
              "('Mode change to GUIDED failed: requires position'); a refusal is FAILED with its "
              "text after the acknowledgement; a success sends no text but an extra heartbeat. "
              "An unknown mode: 'No such mode N', FAILED. SET_MODE (the message) gets no "
              "acknowledgement.",
              "ArduCopter/mode.cpp: Copter::set_mode, mode_change_failed; "
              "libraries/GCS_MAVLink/GCS_Common.cpp: _set_mode_common",
              _SIM + "test_guided_is_accepted_while_disarmed_and_an_unknown_mode_is_not"),
    Behaviour("NAV_TAKEOFF: accepted armed and landed in GUIDED, LOITER and POSHOLD (ALT_HOLD "
              "only when param3 lets the pilot navigate), to param7 metres above home, above the "
              "current height; FAILED otherwise, without a text.",
              "ArduCopter/GCS_MAVLink_Copter.cpp: handle_MAV_CMD_NAV_TAKEOFF; "
              "ArduCopter/takeoff.cpp: Mode::do_user_takeoff",
              _SIM + "test_takeoff_is_refused_when_disarmed_and_when_not_in_guided"),
    Behaviour("GUIDED's take-off waits out the 2 s arming delay and the spool-up, lifts off, "
              "climbs at WPNAV_SPEED_UP and completes at its altitude: EXTENDED_SYS_STATE "
              "reports ON_GROUND, TAKEOFF, then IN_AIR.",
              "ArduCopter/mode_guided.cpp: ModeGuided::takeoff_run, is_taking_off; "
              "ArduCopter/takeoff.cpp: _AutoTakeoff::run; "
              "ArduCopter/GCS_MAVLink_Copter.cpp: landed_state",
              _SIM + "test_takeoff_in_guided_climbs_reporting_on_ground_takeoff_then_in_air"),
    Behaviour("A position target sent after NAV_TAKEOFF but before lift-off switches GUIDED to "
              "position control, which only idles the motors while landed: the copter stays on "
              "the pad and the auto-disarm disarms it DISARM_DELAY after arming.",
              "ArduCopter/mode_guided.cpp: ModeGuided::set_destination, pos_control_run; "
              "ArduCopter/mode.cpp: is_disarmed_or_landed, make_safe_ground_handling",
              _SIM + "test_the_old_launch_sequence_stays_on_the_pad_and_disarms_as_sitl_does"),
    Behaviour("Position targets (SET_POSITION_TARGET_LOCAL_NED, LOCAL_NED and LOCAL_OFFSET_NED, "
              "position with or without yaw) are flown in GUIDED at WPNAV_SPEED once airborne; "
              "outside GUIDED they are ignored; outside the fence they are dropped, silently.",
              "ArduCopter/GCS_MAVLink_Copter.cpp: handle_message_set_position_target_local_ned; "
              "ArduCopter/mode_guided.cpp: set_destination",
              _SIM + "test_a_target_10_m_north_is_flown_to_in_the_ned_frame"),
    Behaviour("Entering GUIDED in flight stops the copter where it is (velocity control at zero).",
              "ArduCopter/mode_guided.cpp: ModeGuided::init",
              _SIM + "test_guided_entered_in_flight_stops_and_holds"),
    Behaviour("The land detector: landed after 1 s on the ground; disarmed is always landed.",
              "ArduCopter/land_detector.cpp: Copter::update_land_detector",
              _SIM + "test_land_descends_where_it_is_and_disarms"),
    Behaviour("Auto-disarm: armed, landed, at ground idle and the throttle stick down for "
              "DISARM_DELAY (10 s), counted from the arming: 'Disarming motors'.",
              "ArduCopter/motors.cpp: Copter::auto_disarm_check",
              _SIM + "test_an_armed_copter_that_never_takes_off_disarms_after_disarm_delay"),
    Behaviour("Disarming by MAVLink in flight is FAILED without a text unless forced (21196).",
              "ArduCopter/AP_Arming_Copter.cpp: AP_Arming_Copter::disarm",
              _SIM + "test_disarm_in_the_air_is_refused_unless_forced"),
    Behaviour("RTL: climbs to RTL_ALT (at least RTL_CLIMB_MIN more, at most the cone's "
              "RTL_CONE_SLOPE times the distance home and the fence's ceiling less its margin, "
              "never lower), returns at RTL_SPEED, loiters RTL_LOIT_TIME, then lands and "
              "disarms; entered on the ground it stays there.",
              "ArduCopter/mode_rtl.cpp: ModeRTL::compute_return_target, run, land_run",
              _SIM + "test_rtl_climbs_to_rtl_alt_first_then_returns_home_lands_and_disarms"),
    Behaviour("LAND: down at WPNAV_SPEED_DN (or LAND_SPEED_HIGH) above LAND_ALT_LOW and "
              "LAND_SPEED below it, disarmed once landed at ground idle; a failsafe's LAND "
              "hovers 4 s first.",
              "ArduCopter/mode_land.cpp: ModeLand::run; ArduCopter/mode.cpp: "
              "land_run_vertical_control",
              _SIM + "test_land_descends_where_it_is_and_disarms"),
    Behaviour("The ground-station failsafe counts only heartbeats from MAV_GCS_SYSID (a "
              "companion's do not), starts once one was heard, and after FS_GCS_TIMEOUT: RTL "
              "or LAND in GUIDED ('GCS Failsafe'), nothing in pilot modes with FS_OPTIONS bit "
              "4 ('GCS Failsafe - Continuing Pilot Control'), a disarm on the ground ('GCS "
              "Failsafe - Disarming'); 'GCS Failsafe Cleared' when they return.",
              "ArduCopter/events.cpp: failsafe_gcs_check, failsafe_gcs_on_event",
              _SIM + "test_the_gcs_failsafe_returns_home_when_the_gcs_heartbeats_stop"),
    Behaviour("The fence (ceiling and circle about home): a new breach while armed is told "
              "('Circle breached') and switches to RTL (FENCE_ACTION 1), LAND (2) or BRAKE (4), "
              "a disarm when landed; a mode change ignores new breaches for 10 s; arming outside "
              "it is refused ('Arm: Vehicle breaching Circle').",
              "ArduCopter/fence.cpp: Copter::fence_check; "
              "libraries/AC_Fence/AC_Fence.cpp: check, pre_arm_check",
              _SIM + "test_a_fence_breach_returns_home_and_arming_outside_it_is_refused"),
    Behaviour("EXTENDED_SYS_STATE is sent only when asked for; landed_state is ON_GROUND when "
              "landed, LANDING in LAND, TAKEOFF while GUIDED's take-off climbs, else IN_AIR.",
              "ArduCopter/GCS_MAVLink_Copter.cpp: GCS_MAVLINK_Copter::landed_state",
              _SIM + "test_takeoff_in_guided_climbs_reporting_on_ground_takeoff_then_in_air"),
    Behaviour("HEARTBEAT's system_status: CRITICAL in a failsafe, STANDBY when landed, else "
              "ACTIVE; base_mode with CUSTOM_MODE_ENABLED, SAFETY_ARMED when armed.",
              "ArduCopter/GCS_MAVLink_Copter.cpp: base_mode, vehicle_system_status",
              _SIM + "test_heartbeat_is_sent_at_1_hz_with_the_mode_and_the_armed_flag"),
)
"""What the simulation reproduces of ArduCopter, where, and the test (``docs/arducopter.md``)."""
