"""The launch: GUIDED, ready to arm, armed, and the take-off climbing before anything is sent.

- **Launch.** :meth:`~alligatr.vehicles.mavlink.MavlinkVehicle.launch` switches to GUIDED
  (and waits for a heartbeat that shows it), waits until the autopilot is ready to arm
  (SYS_STATUS's ``MAV_SYS_STATUS_PREARM_CHECK`` healthy in GUIDED, the EKF with a position:
  ArduCopter's own pre-arm checks, whose reasons MAV_CMD_RUN_PREARM_CHECKS asks for), arms,
  and takes off (MAV_CMD_NAV_TAKEOFF) to the bottom of the mission's altitude band. An arming
  refused for a passing reason ("Arm: Gyros inconsistent" in the first seconds after boot)
  is tried again until ``arm_timeout``. A refused take-off disarms the copter again. A
  vehicle already flying in GUIDED is taken as it is.
- **The take-off climbs before anything else is sent.** ArduCopter's GUIDED take-off is
  cancelled by the first position target, and while the copter is still on the ground that
  target only idles the motors (``ModeGuided::set_destination``, ``pos_control_run``): the
  copter would stay on the pad and auto-disarm. So the launch returns once the take-off is
  accepted, the run's take-off phase and its guards watch the climb, and no setpoint goes
  out until the copter is in the air at the take-off's height (EXTENDED_SYS_STATE's
  ``landed_state`` IN_AIR, the take-off's own completion, and the height within
  ``takeoff_tolerance``). One that has not climbed within ``takeoff_timeout`` is a failure
  (:meth:`~alligatr.vehicles.mavlink.MavlinkVehicle.failure`): the copter is disarmed if it
  is still on the pad, else left in ``operator.on_crash``. The pilot can take over during the
  climb as at any time.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from pymavlink import mavutil

from alligatr.clock import SYSTEM, Clock
from alligatr.errors import VehicleError
from alligatr.vehicles.mavlink.commands import Commands, Refused
from alligatr.vehicles.mavlink.control import GUIDED, Control, Takeoff, taker

__all__ = ["Launch"]

_MAV = mavutil.mavlink

_PREARM_ASK_S = 5.0  # how often MAV_CMD_RUN_PREARM_CHECKS asks for the reasons while waiting
_ARM_RETRY_S = 1.0  # a passing refusal is tried again after this
#: The EKF_STATUS_REPORT flags a copter needs before it arms to fly on positions.
_EKF_NEEDED = (_MAV.EKF_ATTITUDE | _MAV.EKF_VELOCITY_HORIZ | _MAV.EKF_POS_HORIZ_ABS
               | _MAV.EKF_POS_VERT_ABS)
#: Words of ArduCopter's arming refusals that pass by themselves (sensors settling, the EKF
#: converging, the GPS fix): such a refusal is tried again. Any other (a mode that cannot arm,
#: the safety switch, a failsafe, a fence breach, a parameter) is final.
_PASSING = ("inconsistent", "not healthy", "ekf", "ahrs", "waiting", "position estimate", "gps",
            "initialis", "still", "variance", "glitch", "hdop")


def _passes(reason: str) -> bool:
    """Whether an arming refusal's reason passes by itself (see ``_PASSING``)."""
    words = reason.lower()
    return any(word in words for word in _PASSING)


class Launch(Commands):
    """The launch's steps and the take-off's watch, over :class:`Commands` (see the module)."""

    def __init__(self, params: Mapping[str, Any], *, clock: Clock = SYSTEM) -> None:
        super().__init__(params, clock=clock)
        self.arm_timeout_s = float(params.get("arm_timeout", 60.0))
        self.takeoff_timeout_s = float(params.get("takeoff_timeout", 30.0))
        self.takeoff_tolerance_m = float(params.get("takeoff_tolerance", 0.5))
        self.takeoff = bool(params.get("takeoff", True))

    @property
    def taking_off(self) -> bool:
        """The take-off is climbing: no setpoint goes out until it is in the air."""
        with self._lock:
            return self._control.control is Control.TAKING_OFF

    def _in_the_air(self) -> bool:
        """Whether the autopilot says the copter flies (call under the lock).

        IN_AIR, taking off or landing; with no EXTENDED_SYS_STATE, above 0.5 m.
        """
        state = self._latest.get("EXTENDED_SYS_STATE")
        if state is not None:
            return state[0].landed_state in (_MAV.MAV_LANDED_STATE_IN_AIR,
                                             _MAV.MAV_LANDED_STATE_TAKEOFF,
                                             _MAV.MAV_LANDED_STATE_LANDING)
        return self._height_m() > 0.5

    def _still_ours(self) -> bool:
        """Whether the launch may go on: no mode change since its GUIDED (under the lock)."""
        return not self._control.taken and self._mode == GUIDED

    def _launch(self, altitude_m: float) -> None:
        self._set_mode(GUIDED)
        # From the launch's GUIDED on, a mode change is the pilot's (or a failsafe's).
        self._control.begin_launch()
        if not self._armed:
            self._arm()
        with self._lock:
            if not self._still_ours():  # armed, then taken: the pilot's, on the pad
                self._events.append(f"not taking off: the copter is in {self._mode}")
                return
            base = self._height_m()
        try:
            self._command(_MAV.MAV_CMD_NAV_TAKEOFF, f"take-off to {altitude_m:.1f} m",
                          0, 0, 0, 0, 0, 0, altitude_m)
        except VehicleError as refused:
            # A retry whose first try was accepted (its acknowledgement lost) is refused:
            # the copter is already climbing. Only a copter still on the ground failed.
            with self._lock:
                self._clock.wait_for(self._lock, lambda: self._climbing(base), 0.2)
                climbing = self._climbing(base)
            if not climbing:
                # It was armed for this take-off: spinning propellers on the pad help nobody.
                raise VehicleError(f"{refused}; {self._disarm_on_pad()}") from refused
        now = self._clock.now()
        with self._lock:
            if not self._still_ours():  # taken during the command: the take-off is theirs
                self._events.append(f"take-off accepted, but the copter is in {self._mode}")
                return
            self._control.start_takeoff(
                Takeoff(altitude_m, base, now, now + self.takeoff_timeout_s))
            self._events.append(f"taking off to {altitude_m:.1f} m: no setpoint until it is "
                                "in the air there")

    def _disarm_on_pad(self) -> str:
        """Disarm a copter that did not leave the pad; what came of it, for a message."""
        with self._lock:
            if self._in_the_air():  # never a disarm in the air, whatever the height says
                return "not disarmed: the autopilot says it is in the air"
            self._control.note_own_disarm()
        try:
            self._command(_MAV.MAV_CMD_COMPONENT_ARM_DISARM, "disarming", 0.0)
        except VehicleError as exc:
            return f"and {exc}"
        return "disarmed again"

    def _arm(self) -> None:
        """Wait until the autopilot is ready, then arm; a passing refusal is tried again."""
        deadline = self._clock.now() + self.arm_timeout_s
        self._wait_ready(deadline)
        while True:
            self._not_taken("arming")
            try:
                self._command(_MAV.MAV_CMD_COMPONENT_ARM_DISARM, "arming", 1.0)
                break
            except Refused as refused:
                passing = refused.reasons and all(_passes(r) for r in refused.reasons)
                if not passing or self._clock.now() + _ARM_RETRY_S > deadline:
                    raise
                with self._lock:
                    self._events.append(f"arming refused ({'; '.join(refused.reasons)}): "
                                        "trying again")
                    self._clock.wait_for(self._lock, lambda: self._control.closed, _ARM_RETRY_S)
        self._wait(lambda: self._armed, self.command_timeout_s * (self.retries + 1),
                   "the autopilot acknowledged arming but reports itself disarmed")
        self._control.note_armed()

    def _not_taken(self, what: str) -> None:
        """Raise if the copter left the launch's GUIDED: the pilot (or a failsafe) has it."""
        with self._lock:
            if self._still_ours():
                return
            mode = self._mode
            left = self._control.left_guided
            at = left[0] if left is not None else self._clock.now()
            who = taker(self._all_texts, at)
        raise VehicleError(f"not {what}: {who} took the copter to {mode} during the launch")

    def _wait_ready(self, deadline: float) -> None:
        """Wait for the autopilot's own readiness to arm, saying what it waits for.

        ArduCopter runs its pre-arm checks once a second and reports their result in
        SYS_STATUS (``MAV_SYS_STATUS_PREARM_CHECK``: enabled unless ARMING_CHECK is 0,
        healthy when they pass, in the mode it is in now: GUIDED needs a position); its
        reasons come as ``PreArm:`` texts, every 30 s by itself, at once when asked with
        MAV_CMD_RUN_PREARM_CHECKS. The EKF's flags (EKF_STATUS_REPORT, where streamed) must
        show a position.

        Raises:
            VehicleError: Not ready by ``deadline``, with the last reasons heard.
        """
        guided_at = self._clock.now()
        asked = -math.inf
        told = ""
        while True:
            self._not_taken("arming")
            with self._lock:
                why = self._not_ready(guided_at)
                if why and why != told and not why.startswith("no "):
                    told = why
                    self._events.append(f"waiting for the autopilot to be ready to arm: {why}")
            if not why:
                return
            now = self._clock.now()
            if now >= deadline:
                raise VehicleError(f"the autopilot was not ready to arm within "
                                   f"{self.arm_timeout_s:g} s: {why}")
            if now - asked >= _PREARM_ASK_S:  # the reasons now, not in 30 s
                asked = now
                self._send("command_long_send", *self._target,
                           _MAV.MAV_CMD_RUN_PREARM_CHECKS, 0, 0, 0, 0, 0, 0, 0, 0)
            with self._lock:
                self._clock.wait(self._lock, min(0.1, max(deadline - now, 0.0)))

    def _not_ready(self, since: float) -> str:
        """What the autopilot is not ready in, or "" (call under the lock)."""
        status = self._latest.get("SYS_STATUS")
        # The checks run once a second: a SYS_STATUS from the first second in GUIDED may
        # still show those of the mode before (GUIDED needs a position, STABILIZE does not).
        if status is None or status[1] < since + 1.0:
            return "no SYS_STATUS from GUIDED yet"
        msg = status[0]
        bit = _MAV.MAV_SYS_STATUS_PREARM_CHECK
        enabled, healthy = msg.onboard_control_sensors_enabled, msg.onboard_control_sensors_health
        if enabled & bit and not healthy & bit:
            reasons = self._prearm_reasons()
            return "its pre-arm checks fail" + (f" ({'; '.join(reasons)})" if reasons else "")
        ekf = self._latest.get("EKF_STATUS_REPORT")
        if "EKF_STATUS_REPORT" in self._optional_streams and ekf is None:
            return "no EKF_STATUS_REPORT yet"
        if ekf is not None and (ekf[0].flags & _EKF_NEEDED != _EKF_NEEDED
                                or ekf[0].flags & _MAV.EKF_CONST_POS_MODE):
            return f"its EKF has no position yet (EKF_STATUS_REPORT flags 0x{ekf[0].flags:x})"
        return ""

    def _prearm_reasons(self) -> list[str]:
        """The latest burst of ``PreArm:`` texts, each once (call under the lock)."""
        bursts = [(at, text) for at, _, text in self._all_texts if text.startswith("PreArm:")]
        if not bursts:
            return []
        last = bursts[-1][0]
        return list(dict.fromkeys(text for at, text in bursts if last - at <= 0.5))

    def _took(self, kind: str) -> None:
        """Watch the take-off with each position and landed state (under the lock)."""
        if (kind in ("LOCAL_POSITION_NED", "EXTENDED_SYS_STATE")
                and self._control.takeoff is not None):
            self._watch_takeoff()

    def _watch_takeoff(self) -> None:
        """The take-off is done once in the air at its height (call under the lock)."""
        t = self._control.takeoff
        position = self._latest.get("LOCAL_POSITION_NED")
        if t is None or position is None:
            return
        climbed = -float(position[0].z) - t.base_m
        state = self._latest.get("EXTENDED_SYS_STATE")
        if "EXTENDED_SYS_STATE" in self._optional_streams:
            # ArduCopter's own word: IN_AIR once its take-off is complete (TAKEOFF before).
            in_air = (state is not None and state[1] > t.since
                      and state[0].landed_state == _MAV.MAV_LANDED_STATE_IN_AIR)
        else:
            in_air = True  # an autopilot without it: the height alone
        if in_air and climbed >= t.altitude_m - self.takeoff_tolerance_m:
            self._control.finish_takeoff()
            self._events.append(f"take-off done: in the air at {climbed:.1f} m")
            self._lock.notify_all()

    def _takeoff_state(self) -> str:
        """How the take-off stands, for a message (call under the lock)."""
        t = self._control.takeoff
        climbed = self._height_m() - (t.base_m if t is not None else 0.0)
        state = self._latest.get("EXTENDED_SYS_STATE")
        names = {_MAV.MAV_LANDED_STATE_ON_GROUND: "on the ground",
                 _MAV.MAV_LANDED_STATE_TAKEOFF: "taking off",
                 _MAV.MAV_LANDED_STATE_IN_AIR: "in the air",
                 _MAV.MAV_LANDED_STATE_LANDING: "landing"}
        said = f", the autopilot says {names.get(state[0].landed_state, 'nothing')}" if (
            state is not None) else ""
        of = f" of {t.altitude_m:.1f} m" if t is not None else ""
        return f"{round(climbed, 1) + 0.0:.1f} m{of}{said}"  # + 0.0: never "-0.0 m"

    def _climbing(self, base_m: float) -> bool:
        """Whether the copter climbs from ``base_m`` (LOCAL_NED's height at the command)."""
        with self._lock:
            got = self._latest.get("LOCAL_POSITION_NED")
            return got is not None and (-float(got[0].z) - base_m > 0.2
                                        or float(got[0].vz) < -0.1)

    def _height_m(self) -> float:
        got = self._latest.get("LOCAL_POSITION_NED")
        return -float(got[0].z) if got is not None else 0.0
