"""A simulated ArduCopter autopilot that speaks MAVLink 2 over a real socket.

:class:`SimAutopilot` is the MAVLink face of :class:`~alligatr.sim.arducopter.ArduCopter`
(ArduCopter's flight logic, as its source has it) flying a :class:`~alligatr.sim.drone.SimDrone`:
it listens (or connects) on a socket as pymavlink's URLs say (``tcpin:127.0.0.1:5760``,
``udpin:127.0.0.1:14550``, ...), decodes what a companion computer or a ground station sends,
answers as ArduCopter's GCS code does, and streams the telemetry asked for. What a command
*does* is decided in :mod:`alligatr.sim.arducopter`; this package holds the protocol: streams,
acknowledgements, texts, parameters, routing between links.

Frames. The drone flies in the ENU frame of :mod:`alligatr.api` with its origin at the boot
position (the pad): x east, y north, z up, yaw from east counter-clockwise. MAVLink's
LOCAL_NED frame has the same origin (the EKF origin): north = y, east = x, down = -z, and its
yaw is measured from north clockwise, ``yaw_ned = pi/2 - yaw_enu``. The pad's latitude,
longitude and altitude (constructor arguments) place the frame on the Earth for
GLOBAL_POSITION_INT and HOME_POSITION (a flat-Earth offset, as ArduPilot's own).

Time. The autopilot has its own clock, counted in whole microseconds from boot; every message
with a ``time_boot_ms`` carries it. :meth:`SimAutopilot.step` advances it by a given amount
and is deterministic for a given seed and the same messages received (no wall clock is read);
:meth:`SimAutopilot.start` runs it in a background thread at 50 Hz of simulated time, paced at
a multiple of real time or as fast as possible.

The protocol, as ArduCopter's (``libraries/GCS_MAVLink/GCS_Common.cpp``):

* HEARTBEAT at 1 Hz, and once more at every mode change (QUADROTOR, ARDUPILOTMEGA;
  ``base_mode`` with CUSTOM_MODE_ENABLED, and SAFETY_ARMED when armed; ``custom_mode`` the
  mode's number; ``system_status`` CRITICAL in a failsafe, STANDBY when landed, else ACTIVE).
  Nothing else is streamed until MAV_CMD_SET_MESSAGE_INTERVAL asks (interval in
  microseconds, kept in whole milliseconds; -1 stops it; 0 is the default rate, which for all
  but HEARTBEAT is ArduCopter's stream rate, 0 Hz: stopped; another message is DENIED, with
  SITL's "No ap_message for mavlink id (N)"); MAV_CMD_REQUEST_MESSAGE sends one, after its
  acknowledgement (nothing when there is nothing to send, as a position before the EKF has
  one). Streamable: :data:`STREAMABLE`; AUTOPILOT_VERSION on request.
* Every COMMAND_LONG and COMMAND_INT is acknowledged at once; the STATUSTEXTs it causes
  ("Arm: Accels inconsistent", "Arming motors", "Mode change to RTL failed: ...") are
  queued and go out after the acknowledgement, as ArduCopter's text queue sends them.
  SET_MODE (the message) and SET_POSITION_TARGET_LOCAL_NED get no acknowledgement.
* Commands: MAV_CMD_DO_SET_MODE, MAV_CMD_COMPONENT_ARM_DISARM (force 2989 and 21196),
  MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_CMD_NAV_LAND,
  MAV_CMD_NAV_LOITER_UNLIM, MAV_CMD_RUN_PREARM_CHECKS, MAV_CMD_SET_MESSAGE_INTERVAL,
  MAV_CMD_REQUEST_MESSAGE, MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES; any other is
  UNSUPPORTED.
* SET_POSITION_TARGET_LOCAL_NED: a position with or without a yaw in MAV_FRAME_LOCAL_NED
  (from the EKF origin), LOCAL_OFFSET_NED (from the copter), BODY_NED and BODY_OFFSET_NED
  (from the copter, turned by its yaw); any other frame stops the copter, as ArduCopter's
  ``init(true)`` does. Velocity and acceleration targets are not simulated (ignored).
* The parameter protocol: PARAM_REQUEST_READ (by name or index), PARAM_REQUEST_LIST and
  PARAM_SET (echoed) answer PARAM_VALUE, every value a MAV_PARAM_TYPE_REAL32, sorted by name.
  The table holds ArduCopter's defaults (:data:`ARDUCOPTER_DEFAULTS`) with a field-ready set
  over them (:data:`FIELD_READY`: the ground-station, battery and fence failsafes on), so the
  pre-arm check of :mod:`alligatr.vehicles.preflight` passes for the ALLIGATR mission;
  ``params`` overrides it. A set value takes effect at once.
* Replies go to the peer heard from (pymavlink's ``tcpin`` and ``udpin`` do that); a second
  link (``gcs``) is routed as ArduPilot routes.

Not reproduced: message signing, MAVLink 1, parameter types other than REAL32, the mission
protocol; the estimate is the truth plus white noise (``position_sigma_m``,
``velocity_sigma_mps``) and the EKF's variances are made up. Stream rates above the step rate
are capped at one message per step.

Example::

    from pymavlink import mavutil
    from alligatr.sim.autopilot import SimAutopilot

    with SimAutopilot("tcpin:127.0.0.1:5760") as autopilot:
        autopilot.start(speed=1.0)
        link = mavutil.mavlink_connection("tcp:127.0.0.1:5760", source_system=255)
        heartbeat = link.wait_heartbeat(timeout=5)
        link.close()

A port of 0 picks a free one; :attr:`SimAutopilot.port` says which.

The package, the message layer around :mod:`alligatr.sim.arducopter` (each a part of
:class:`SimAutopilot`; only this package imports pymavlink in the simulation):

- ``sim_autopilot``: :class:`SimAutopilot`: its construction, its clock and step, the
  background thread, the state it reports.
- ``routing``: the sockets: reading the companion's link and the ground station's, and routing
  messages between them as ArduPilot does; the console banner.
- ``commands``: what is sent to the autopilot: the handlers of commands, modes and position
  targets; acknowledgements and the texts that follow them.
- ``streams``: the telemetry: the estimate, the message intervals (SET_MESSAGE_INTERVAL,
  REQUEST_MESSAGE) and every message it can send.
- ``parameters``: the parameter table it boots with and the parameter protocol.
"""

from __future__ import annotations

from alligatr.sim.arducopter import MODES
from alligatr.sim.autopilot.parameters import ARDUCOPTER_DEFAULTS, FIELD_READY
from alligatr.sim.autopilot.sim_autopilot import SimAutopilot
from alligatr.sim.autopilot.streams import STREAMABLE

__all__ = ["ARDUCOPTER_DEFAULTS", "FIELD_READY", "MODES", "STREAMABLE", "SimAutopilot"]
