"""ArduCopter's flight logic, as its source has it: modes, arming, take-off, landing, failsafes.

:class:`ArduCopter` is the autopilot inside :class:`~alligatr.sim.autopilot.SimAutopilot`
without the sockets: the decisions ArduCopter's code makes about what a command does and what
the copter does next, flying a :class:`~alligatr.sim.drone.SimDrone` (its position controller).
No MAVLink bytes and no wall clock here: every input is a method call, time moves only by
:meth:`ArduCopter.step`, and the texts ArduCopter would send wait in :attr:`ArduCopter.texts`
until the message layer sends them (after the command's acknowledgement, as ArduCopter's
queue does).

It follows ArduPilot's master at commit 90700977c5 (ArduCopter 4.7.0-dev, the SITL that
``tests/sitl`` flies against); ``docs/arducopter.md`` lists each behaviour with the
source file and function it comes from and the test that holds it
(:data:`BEHAVIOURS`, generated). In brief:

- **Boot.** The EKF starts, sets its origin (home) at half of ``ekf_ready_s`` and uses GPS at
  ``ekf_ready_s``; the two IMUs become consistent, the accelerometers at half of
  ``imu_settle_s`` and the gyros at ``imu_settle_s`` (SITL: about 20 s, 41 s and 20 s).
- **Pre-arm checks** run once a second while disarmed: their result is SYS_STATUS's
  ``MAV_SYS_STATUS_PREARM_CHECK`` health bit; their failures are told as ``PreArm: ...``
  texts only every 30 s (the first after 30 s of boot), or 4 s after a pass turns into a
  failure. An arming refused is acknowledged FAILED, then told as ``Arm: ...`` texts.
- **The land detector**: ``land_complete`` once the copter has been on the ground for 1 s;
  cleared only by a take-off. Disarmed is always landed.
- **GUIDED**: NAV_TAKEOFF (armed and landed only) waits out the 2 s arming delay and the
  motors' spool-up, lifts off, climbs at ``WPNAV_SPEED_UP`` and completes at the altitude
  (EXTENDED_SYS_STATE: ON_GROUND, TAKEOFF, then IN_AIR). A position target, in any state,
  replaces the take-off (``ModeGuided::set_destination``); while the copter is landed it
  only idles the motors: **a target sent before lift-off cancels the take-off and the copter
  stays on the pad**, to be disarmed by the auto-disarm.
- **Auto-disarm**: armed, landed and the motors at ground idle for ``DISARM_DELAY`` (the
  pilot's throttle stick is down: this simulation has no radio), counted from the arming.
  LAND and RTL's landing disarm as soon as landed at ground idle.
- RTL, LAND, LOITER, the ground-station failsafe (``MAV_GCS_SYSID``) and the fence as
  ArduCopter does them, with their texts.

Not reproduced: RC input and the radio failsafe, missions and AUTO flight, SmartRTL,
polygon fences and the floor, terrain, velocity and acceleration targets, the EKF and battery
failsafes, parameters other than those of :data:`DEFAULTS`' kinds.

The package, one concern a module (each part of :class:`ArduCopter` reads and writes the
state of :mod:`~alligatr.sim.arducopter.state`):

- ``copter``: :class:`ArduCopter`, its parts put together, and its step (ArduCopter's loop).
- ``state``: what ArduCopter keeps between steps: parameters, queued texts, the battery,
  the motors' spool states.
- ``startup``: the start-up: ``ap.initialised``, the EKF's origin and its use of GPS.
- ``arming``: the pre-arm checks, arming and disarming.
- ``motors``: the motors' spool, held off for the arming delay, then as the mode asks.
- ``modes``: the modes ArduCopter has, mode changes and each mode's ``run()``.
- ``guided``: GUIDED: the take-off and position targets.
- ``rtl_land``: RTL and LAND.
- ``land_detector``: the land detector and the auto-disarm.
- ``failsafes``: the ground-station failsafe.
- ``fence``: the fence (ceiling and circle), its breaches and their actions.
- ``parameters``: ArduCopter's defaults for the parameters the simulation keeps.
- ``mavlink_numbers``: MAVLink's results, severities and landed states the logic answers in.
- ``behaviours``: the catalogue of behaviours (``docs/arducopter.md`` is generated from it).
"""

from __future__ import annotations

from alligatr.sim.arducopter.behaviours import BEHAVIOURS, Behaviour
from alligatr.sim.arducopter.copter import ArduCopter
from alligatr.sim.arducopter.mavlink_numbers import (
    ACCEPTED,
    CRITICAL,
    DENIED,
    FAILED,
    FORCE_ARM,
    FORCE_ARM_DISARM,
    IN_AIR,
    INFO,
    LANDING,
    NOTICE,
    ON_GROUND,
    TAKEOFF,
    TEMPORARILY_REJECTED,
    UNSUPPORTED,
    WARNING,
)
from alligatr.sim.arducopter.modes import MODE_NAMES, MODES
from alligatr.sim.arducopter.parameters import DEFAULTS

__all__ = [
    "ACCEPTED",
    "BEHAVIOURS",
    "CRITICAL",
    "DEFAULTS",
    "DENIED",
    "FAILED",
    "FORCE_ARM",
    "FORCE_ARM_DISARM",
    "INFO",
    "IN_AIR",
    "LANDING",
    "MODES",
    "MODE_NAMES",
    "NOTICE",
    "ON_GROUND",
    "TAKEOFF",
    "TEMPORARILY_REJECTED",
    "UNSUPPORTED",
    "WARNING",
    "ArduCopter",
    "Behaviour",
]
