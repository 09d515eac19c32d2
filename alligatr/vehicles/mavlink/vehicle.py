"""The ``mavlink`` vehicle: an ArduCopter autopilot flown in GUIDED from a companion computer.

:class:`MavlinkVehicle` (the ``mavlink`` plugin of ``alligatr.vehicles``) is this package's
layers put together: the link (:mod:`~alligatr.vehicles.mavlink.link`), the acknowledged
commands (:mod:`~alligatr.vehicles.mavlink.commands`), the launch
(:mod:`~alligatr.vehicles.mavlink.launch`), the setpoints and hand-overs
(:mod:`~alligatr.vehicles.mavlink.setpoints`) and the ground stations' side
(:mod:`~alligatr.vehicles.mavlink.groundstation`); who has the copter is
:mod:`~alligatr.vehicles.mavlink.control`'s. Here: connecting, the state the run reads, and
why a flight cannot go on.

- **Handshake.** It sends its own HEARTBEAT at 1 Hz as an onboard controller
  (``MAV_TYPE_ONBOARD_CONTROLLER``, component 191 by default), waits for the autopilot's
  (``heartbeat_timeout``; nothing heard is a :class:`~alligatr.errors.VehicleError` that says
  so, never a hang), and asks for the messages it reads with MAV_CMD_SET_MESSAGE_INTERVAL
  (ArduCopter streams almost nothing until asked): LOCAL_POSITION_NED and ATTITUDE at
  ``rate``, GLOBAL_POSITION_INT and SYS_STATUS at 2 Hz, and HEARTBEAT (the mode) at 5 Hz
  where the autopilot allows it.
- **Frames.** The autopilot's LOCAL_NED frame (north, east, down from its EKF origin) and the
  mission's field frame (x, y along the field's sides, z up from the pad's ground) differ by
  the EKF origin's place in the field (``origin``, or surveyed at start: the copter stands on
  the pad) and the mission's ``field.heading``: converted in
  :class:`~alligatr.geometry.FieldFrame`, and nowhere else.
- **Pre-flight.** :meth:`MavlinkVehicle.connect` waits for the position estimate (no
  LOCAL_POSITION_NED before the EKF origin is set), then reads back the failsafe and fence
  parameters and refuses to arm when they contradict the mission
  (:mod:`alligatr.vehicles.preflight`; ``preflight: warn`` only warns).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar

from pymavlink import mavutil

from alligatr.api import Setpoint, VehicleState
from alligatr.clock import SYSTEM, Clock
from alligatr.errors import VehicleError
from alligatr.geometry import FieldFrame
from alligatr.mission.schema import quantity_property
from alligatr.vehicles.mavlink.control import GUIDED, failsafe_texts, quoted, taker, texts_near
from alligatr.vehicles.mavlink.groundstation import GroundStation
from alligatr.vehicles.mavlink.link import MODE_NAMES
from alligatr.vehicles.mavlink.setpoints import Setpoints

if TYPE_CHECKING:
    from alligatr.mission.model import Mission

__all__ = ["MavlinkVehicle"]

_FT = 0.3048
_MAV = mavutil.mavlink
_ON_PAD_M = 0.3  # below this the copter has not left the pad


def _seconds(default: str, description: str) -> dict[str, Any]:
    return quantity_property("time", description, default=default, above=0.0)


class MavlinkVehicle(GroundStation, Setpoints):
    """An ArduCopter autopilot over MAVLink, flown in GUIDED (see the module, and its layers).

    Args:
        params: SI units, as the schema below resolves them.
        clock: What every timeout is measured on (the machine's monotonic clock by default).
    """

    description: ClassVar[str] = (
        "An ArduCopter autopilot over MAVLink (serial, UDP or TCP), flown in GUIDED; the "
        "pilot's mode switch always wins.")
    params_schema: ClassVar[Mapping[str, Any]] = {
        "type": "object",
        "additionalProperties": False,
        "required": ["connect"],
        "properties": {
            "connect": {"type": "string", "minLength": 1,
                        "description": "The link, as pymavlink takes it: /dev/ttyTHS1:57600, "
                                       "udpin:0.0.0.0:14550, tcp:127.0.0.1:5760."},
            "baud": {"type": "integer", "minimum": 1, "default": 57600,
                     "description": "A serial link's baud rate (when connect names none)."},
            "system_id": {"type": "integer", "minimum": 1, "maximum": 255, "default": 1,
                          "description": "This computer's MAVLink system id: the vehicle's."},
            "component_id": {"type": "integer", "minimum": 1, "maximum": 255, "default": 191,
                             "description": "This computer's component id (191: onboard "
                                            "computer)."},
            "heartbeat_timeout": _seconds("10 s", "How long to wait for the autopilot's first "
                                          "heartbeat."),
            "ready_timeout": _seconds("60 s", "How long to wait for its position estimate."),
            "arm_timeout": _seconds("60 s", "How long to wait for the autopilot to be ready to "
                                    "arm (its pre-arm checks pass in GUIDED), retrying an "
                                    "arming refused for a passing reason."),
            "takeoff_timeout": _seconds("30 s", "How long the take-off may take to climb to the "
                                        "bottom of the band; then it has failed (the copter "
                                        "is disarmed if it is still on the pad)."),
            "takeoff_tolerance": {"x-quantity": "length", "default": "0.5 m", "x-min": 0.0,
                                  "description": "How far below the take-off's height the "
                                                 "climb counts as done (with the autopilot's "
                                                 "IN_AIR)."},
            "link_timeout": _seconds("3 s", "No heartbeat for this long: the link is lost."),
            "link_lost_timeout": _seconds("60 s", "A link lost this long ends the run: the "
                                          "copter is its pilot's and its failsafes' by then."),
            "command_timeout": _seconds("1.5 s", "How long to wait for each acknowledgement."),
            "retries": {"type": "integer", "minimum": 0, "default": 2,
                        "description": "Tries after the first for a command not acknowledged."},
            "rate": quantity_property("frequency", "The telemetry rate asked of the autopilot.",
                                      default="10 Hz", above=0.0),
            "setpoint_rate": quantity_property(
                "frequency", "How often the latest setpoint is sent to the autopilot, between "
                "the planner's ticks too: a steady stream inside ArduCopter's 2 to 20 Hz.",
                default="10 Hz", minimum=2.0, maximum=20.0),
            "planner_timeout": _seconds("2 s", "No new setpoint from the planner for this long "
                                        "while it has the copter: the planner has stopped, and "
                                        "the copter is left in the mission's operator.on_crash "
                                        "mode."),
            "telemetry_timeout": _seconds("1 s", "A position estimate older than this: no "
                                          "setpoint goes out."),
            "preflight": {"enum": ["refuse", "warn"], "default": "refuse",
                          "description": "Before arming, the autopilot's failsafe and fence "
                                         "parameters are read and checked against the "
                                         "mission: refuse to arm when they contradict it, or "
                                         "only warn (for a bench test)."},
            "takeoff": {"type": "boolean", "default": True,
                        "description": "On start, switch to GUIDED, arm and take off to the "
                                       "bottom of the band (false: the vehicle must already "
                                       "fly in GUIDED)."},
            "origin": {"type": "array", "items": {"x-quantity": "length"}, "minItems": 2,
                       "maxItems": 2,
                       "description": "Where the autopilot's EKF origin is in the field frame. "
                                      "Default: surveyed at start, the copter standing on "
                                      "the pad (the mission's home); a copter already flying "
                                      "takes the EKF origin as the pad."},
            "altitude_sigma": {"x-quantity": "length", "default": "8.2 ft", "x-min": 0.0,
                               "description": "One-sigma error of the reported height, for "
                                              "the localizers."},
            "attitude_sigma": {"x-quantity": "angle", "default": "2 deg", "x-min": 0.0,
                               "description": "One-sigma error of each attitude angle."},
        },
    }

    def __init__(self, params: Mapping[str, Any], *, clock: Clock = SYSTEM) -> None:
        super().__init__(params, clock=clock)
        self.heartbeat_timeout_s = float(params.get("heartbeat_timeout", 10.0))
        self.ready_timeout_s = float(params.get("ready_timeout", 60.0))
        self.preflight = str(params.get("preflight", "refuse"))
        origin = params.get("origin")
        self._origin: tuple[float, float] | None = (
            None if origin is None else (float(origin[0]), float(origin[1])))
        self.altitude_sigma_m = float(params.get("altitude_sigma", 8.2 * _FT))
        self.attitude_sigma_rad = float(params.get("attitude_sigma", math.radians(2.0)))
        self._mission: Mission | None = None

    # -- connecting and launching -----------------------------------------------------------

    def start(self, mission: Mission) -> None:
        """Connect, check, then launch: :meth:`connect` and :meth:`launch` (see the module).

        Raises:
            VehicleError: See :meth:`connect` and :meth:`launch`.
        """
        self.connect(mission)
        self.launch()

    def connect(self, mission: Mission) -> None:
        """Open the link, wait for the autopilot and its estimate, and check its parameters.

        Raises:
            VehicleError: The link cannot be opened, nothing answers within
                ``heartbeat_timeout``, the estimate is not ready within ``ready_timeout``, or
                the failsafe and fence parameters contradict the mission (``preflight``).
        """
        self._mission = mission
        self.on_crash = mission.operator.on_crash
        self.abort_mode = mission.operator.abort_mode
        self.manual_mode = mission.operator.manual_mode
        self._open()
        self._spawn(self._heartbeat_loop, "mavlink-heartbeat")
        self._wait(lambda: self._heartbeat_wall > -math.inf, self.heartbeat_timeout_s,
                   f"no heartbeat from an autopilot on {self.url} within "
                   f"{self.heartbeat_timeout_s:g} s: is it powered, and is this the right "
                   "port and baud rate?")
        self._ask_streams()
        self._wait(lambda: "LOCAL_POSITION_NED" in self._latest and "ATTITUDE" in self._latest,
                   self.ready_timeout_s,
                   f"the autopilot on {self.url} sent no position estimate within "
                   f"{self.ready_timeout_s:g} s: its EKF has no origin yet (no GPS fix?)")
        self._survey(mission)
        self._preflight(mission)

    def _survey(self, mission: Mission) -> None:
        """Place the field on LOCAL_NED: ``origin`` as given, or the pad where the copter is."""
        home, heading = mission.field.home_m, mission.field.heading_rad
        with self._lock:
            if self._origin is not None:
                self.frame = FieldFrame(self._origin, heading)
                return
            p = self._latest["LOCAL_POSITION_NED"][0]
            if -float(p.z) > 0.5:  # flying already: the EKF origin is taken as the pad
                self.frame = FieldFrame(home, heading)
                self._events.append("flying at connect: the EKF origin is taken as the pad")
                return
            dx, dy = FieldFrame((0.0, 0.0), heading).vector_to_field(p.x, p.y)
            self.frame = FieldFrame((home[0] - dx, home[1] - dy), heading)
            self._events.append(f"the pad is {math.hypot(p.x, p.y):.1f} m from the EKF origin "
                                f"(north {p.x:.1f} m, east {p.y:.1f} m)")

    def _preflight(self, mission: Mission) -> None:
        """Read the failsafe and fence parameters and check them against ``mission``."""
        from alligatr.vehicles import preflight

        values = self._read_parameters(preflight.PARAMETERS)
        rate = mission.planner.rate_hz
        if self.planner_timeout_s < 3.0 / rate:  # the watchdog must outlast three ticks
            self.planner_timeout_s = 3.0 / rate
        # The fence is centred on home, which ArduCopter sets where it arms: on the pad.
        findings = preflight.check(values, mission, origin=mission.field.home_m)
        refusals = [f for f in findings if f.severity == "refuse"]
        with self._lock:
            for f in findings:
                if f.severity == "warn" or self.preflight == "warn":
                    self._events.append(f"preflight: {f.message}")
        if refusals and self.preflight == "refuse":
            raise VehicleError(
                "not arming: the autopilot's parameters contradict the mission:\n"
                + preflight.describe(refusals)
                + "\n(fix them in the ground station; --preflight warn only warns)")

    def launch(self) -> None:
        """GUIDED, ready, armed, and the take-off under way (unless flying already).

        Returns once the take-off is accepted: the climb is watched from then on (no
        setpoint goes out until it is done; :meth:`failure` says when it fails).

        Raises:
            VehicleError: The autopilot refuses the mode, is not ready to arm within
                ``arm_timeout``, or refuses the arming or the take-off (its reason quoted).
        """
        assert self._mission is not None, "connect() first"
        if self.takeoff:
            with self._lock:
                flying = self._armed and self._in_the_air()
            if flying:  # taken as it is: into GUIDED, no arming and no take-off
                if self._mode != GUIDED:
                    self._set_mode(GUIDED)
            else:
                self._launch(self._mission.field.altitude_min_m)
        with self._lock:
            self._control.end_launch(self._mode)
        self._spawn(self._setpoint_loop, "mavlink-setpoints")

    def _take_heartbeat(self, msg: Any, now: float) -> None:
        """The autopilot's heartbeat: the link, the mode and the arming (under the lock)."""
        lost_s = self._control.restore_link(now)
        if lost_s is not None:
            self._events.append(f"link back after {lost_s:.1f} s")
        self._heartbeat_wall = now
        mode = MODE_NAMES.get(msg.custom_mode, f"mode {msg.custom_mode}")
        if mode != self._mode:
            if self._mode:
                self._events.append(f"mode {self._mode} -> {mode}")
            self._mode = mode
            # After the launch, out of GUIDED: this computer's hand-over (the copter is the
            # new mode's; back in GUIDED, it waits for resume()), or a takeover.
            at = self._autopilot_s(now)
            if self._control.note_mode(mode, now, at):
                who = taker(self._all_texts, at)
                self._events.append(f"{who} has the vehicle ({mode}): no setpoints until it "
                                    "is back in GUIDED and resumed")
        armed = bool(msg.base_mode & _MAV.MAV_MODE_FLAG_SAFETY_ARMED)
        if self._armed and not armed:
            self._control.note_disarm(self._autopilot_s(now), mode, self._height_m())
        self._armed = armed

    # -- the Vehicle protocol ---------------------------------------------------------------

    def state(self) -> VehicleState | None:
        """The autopilot's estimate, or None before it has sent a position and an attitude.

        ``time_s`` is the position message's ``time_boot_ms``: stale when the link is lost.
        ``guided`` is false from a takeover until :meth:`resume`.
        """
        with self._lock:
            self._check_link()
            position = self._latest.get("LOCAL_POSITION_NED")
            attitude = self._latest.get("ATTITUDE")
            frame = self.frame
            if position is None or attitude is None or frame is None:
                return None
            p, a = position[0], attitude[0]
            x, y, z = frame.to_field(p.x, p.y, p.z)
            vx, vy = frame.vector_to_field(p.vx, p.vy)
            battery = None
            status = self._latest.get("SYS_STATUS")
            if status is not None and status[0].battery_remaining >= 0:
                battery = status[0].battery_remaining / 100.0
            lat = lon = None
            fix = self._latest.get("GLOBAL_POSITION_INT")
            if fix is not None and (fix[0].lat or fix[0].lon):  # 0, 0: no global position
                lat, lon = fix[0].lat / 1e7, fix[0].lon / 1e7
            now = self._clock.now()
            ages = {name: now - got[1] for name, got in self._latest.items()}
            ages["HEARTBEAT"] = now - self._heartbeat_wall
            return VehicleState(
                time_s=p.time_boot_ms / 1000.0, x_m=x, y_m=y, z_m=z,
                vx_mps=vx, vy_mps=vy, vz_mps=-float(p.vz),
                roll_rad=float(a.roll), pitch_rad=float(a.pitch),
                yaw_rad=frame.yaw_to_field(float(a.yaw)),
                armed=self._armed, mode=self._mode,
                guided=self._mode == GUIDED and not self._control.taken, battery=battery,
                altitude_sigma_m=self.altitude_sigma_m, attitude_sigma_rad=self.attitude_sigma_rad,
                latitude_deg=lat, longitude_deg=lon, ages_s=ages)

    @property
    def _taken_over(self) -> bool:
        """Whether the mission has lost the copter (suspended or handed over) until resumed."""
        return self._control.taken

    def hold(self) -> None:
        """Hold where the drone is: a position target at its current estimate (if allowed)."""
        state = self.state()
        if state is not None:
            self.command(Setpoint(state.x_m, state.y_m, state.z_m))

    def failure(self) -> str:
        """Why the flight cannot go on, or "": the run ends when this says something.

        A take-off that has not climbed within ``takeoff_timeout`` (the copter is then
        disarmed if it is still on the pad, else left in ``operator.on_crash``), a copter
        the autopilot disarmed during its take-off, or a link lost for ``link_lost_timeout``.
        Called by the run at every tick.
        """
        c = self._control
        with self._lock:
            if c.failure:
                return c.failure
            self._check_link()
            lost = c.link_lost_since
            if lost is not None and self._clock.now() - lost >= self.link_lost_timeout_s:
                c.fail(f"the link was lost for {self.link_lost_timeout_s:g} s (no heartbeat): "
                       "the copter is its pilot's and its failsafes'")
                return c.failure
            disarmed, t = c.disarmed, c.takeoff
            if disarmed is not None and disarmed[2] and not c.own_disarm:
                said = texts_near(self._all_texts, disarmed[0])
                c.fail("the autopilot disarmed the copter during the take-off" + quoted(said))
                return c.failure
            if t is None or self._clock.now() < t.deadline:
                return ""
            what = (f"the take-off did not climb to {t.altitude_m:.1f} m within "
                    f"{self.takeoff_timeout_s:g} s ({self._takeoff_state()})")
            on_pad = self._height_m() - t.base_m < _ON_PAD_M and not self._in_the_air()
            c.fail(what)  # nothing goes out while it is dealt with
        if on_pad:
            outcome = self._disarm_on_pad()
        else:
            why = self._hand_over(self.on_crash, "the take-off failed", retries=0)
            outcome = f"left in {self.on_crash}" if not why else (
                f"not left in {self.on_crash}: {why}")
        with self._lock:
            c.fail(f"{what}; {outcome}")
            return c.failure

    def cause(self) -> str:
        """What took the copter from the mission, in a sentence with the autopilot's words.

        "" when nothing did. For the summary of a run that ended early: the watchdog that
        handed it to ``operator.on_crash`` when the planner's setpoints stopped, a failsafe or
        the pilot that took it out of GUIDED (and has it still), the autopilot disarming it, a
        failed take-off, the link lost.
        """
        c = self._control
        with self._lock:
            if c.failure:
                return c.failure
            parts = [c.watchdog] if c.watchdog else []
            if c.left_guided is not None:
                at, mode = c.left_guided
                words = failsafe_texts(self._all_texts, at)
                parts.append(f"the autopilot's failsafe took the copter to {mode}{quoted(words)}"
                             if words else f"the pilot took the copter to {mode}")
            if c.disarmed is not None and not c.own_disarm:
                at, mode, during, height = c.disarmed
                where = ("during the take-off" if during
                         else f"on landing in {mode}" if mode in ("LAND", "RTL")
                         else "on the ground" if height < 0.5 else f"in the air at {height:.1f} m")
                said = quoted(texts_near(self._all_texts, at))
                parts.append(f"the autopilot disarmed it {where}{said}")
            if c.link_lost_since is not None:
                parts.append(f"the link is lost (no heartbeat for "
                             f"{self._clock.now() - c.link_lost_since:.0f} s)")
            return "; then ".join(parts)

    def parameters(self) -> dict[str, float]:
        """The autopilot's parameters read so far (the checks' failsafes and fence)."""
        return dict(self._params)

    def events(self) -> list[str]:
        """Mode changes, takeovers, link losses and returns, refusals, since the last call."""
        with self._lock:
            self._check_link()
            out, self._events = self._events, []
            return out

    def close(self) -> None:
        """Stop the threads and close the link (the autopilot keeps flying its last target)."""
        self._control.close()
        self._stop.set()
        for request in self.operator_requests():  # never taken: the run has ended
            if request.reply is not None:
                request.reply(False, "the run has ended")
        for thread in self._threads:
            thread.join(timeout=2.0)
        self._close_link()
