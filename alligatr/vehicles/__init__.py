"""Vehicle plugins (entry-point group ``alligatr.vehicles``): the drones the engine flies.

- ``mock`` (:class:`~alligatr.vehicles.mock.MockVehicle`): a simulated quadcopter
  (:class:`~alligatr.sim.drone.SimDrone`) in guided mode, reporting an autopilot's estimate
  with an altimeter bias and attitude noise; pure Python, no hardware.
- ``mavlink`` (:mod:`alligatr.vehicles.mavlink`): an ArduCopter autopilot over MAVLink, flown
  in GUIDED; imported only when a run names it (it loads pymavlink).

A vehicle implements :class:`alligatr.api.Vehicle`.
"""

from __future__ import annotations

from alligatr.vehicles.mock import MockVehicle

__all__ = ["MockVehicle"]
