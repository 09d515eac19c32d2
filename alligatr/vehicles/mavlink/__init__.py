"""The ``mavlink`` vehicle: an ArduCopter autopilot flown in GUIDED over MAVLink.

:class:`MavlinkVehicle` (the ``mavlink`` plugin of ``alligatr.vehicles``) talks to the autopilot
over any link pymavlink opens (``/dev/ttyTHS1:57600``, ``udpin:0.0.0.0:14550``,
``tcp:127.0.0.1:5760``). This package is, with the simulated autopilot it is tested against
(:mod:`alligatr.sim.autopilot`), the only importer of pymavlink. Its modules, each a layer of
the vehicle over the ones before it:

- ``link``: the connection, the reader thread keeping the latest of each message, the I/O
  lock, sending.
- ``commands``: COMMAND_LONG and its acknowledgement with bounded retries, the streams asked
  for, this computer's heartbeat, parameter reads.
- ``control``: who has the copter (:class:`~alligatr.vehicles.mavlink.control.Control`) and
  what took it, in one place under one lock.
- ``launch``: GUIDED, the wait until ready to arm, arming, the take-off and its watch.
- ``setpoints``: the setpoint stream, the planner's watchdog, the hand-overs of the mode.
- ``groundstation``: ground stations' operator commands, STATUSTEXT and NAMED_VALUE_FLOAT.
- ``vehicle``: :class:`MavlinkVehicle`, the layers put together: connecting, the state,
  failures and their causes.
"""

from __future__ import annotations

from alligatr.vehicles.mavlink.link import serial_device
from alligatr.vehicles.mavlink.setpoints import POSITION_AND_YAW, POSITION_ONLY
from alligatr.vehicles.mavlink.vehicle import MavlinkVehicle

__all__ = ["POSITION_AND_YAW", "POSITION_ONLY", "MavlinkVehicle", "serial_device"]
