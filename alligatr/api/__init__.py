"""Plugin protocols and the data types they exchange.

A plugin is a class found through an entry point (see :mod:`alligatr.registry`). Every plugin
class declares, as class attributes, a one-line ``description`` and a JSON Schema
``params_schema`` for its parameters; quantities in that schema use ``"x-quantity"`` (see
``docs/plugins.md``) and arrive in SI units. The lifecycle follows py_trees: the constructor
works offline from its parameters alone, so ``validate`` and ``graph`` can build a plugin with
no hardware; ``start`` runs when its phase is entered, ``step`` every tick, ``stop`` on exit.

Frames and units everywhere: ENU metres in the field frame (origin at the field's south-west
corner, z up from the pad's ground), seconds, radians; yaw is measured from east,
counter-clockwise (ENU convention).

The surface is this package; its modules hold the parts:

- ``motion``: :class:`MotionPrimitive`, the :class:`Setpoint` it gives and the
  :class:`MotionContext` it reads;
- ``sensing``: :class:`Detector`, :class:`Localizer` and the frames, detections, poses and
  observations they exchange;
- ``vehicle``: :class:`Vehicle`, the :class:`VehicleState` it reports, and its capabilities
  (:class:`SimulatedVehicle`, :class:`Launchable`, :class:`Operated`, :class:`GroundLink`,
  :class:`Parametrized`, :class:`Resumable`);
- ``parts``: the run loop's parts (:class:`RunClock`, :class:`FrameSource`,
  :class:`RunObserver`) and the :class:`Sighting` a frame source gives.
"""

from alligatr.api.motion import (
    DroneState,
    MotionContext,
    MotionPrimitive,
    ParamProblem,
    Setpoint,
    TargetView,
)
from alligatr.api.parts import FrameSource, RunClock, RunObserver, Sighting
from alligatr.api.sensing import (
    Detection,
    Detector,
    Frame,
    Localizer,
    Observation,
    VehicleAttitude,
)
from alligatr.api.vehicle import (
    GroundLink,
    Launchable,
    Operated,
    Parametrized,
    Resumable,
    SimulatedVehicle,
    Vehicle,
    VehicleState,
)

__all__ = [
    "Detection",
    "Detector",
    "DroneState",
    "Frame",
    "FrameSource",
    "GroundLink",
    "Launchable",
    "Localizer",
    "MotionContext",
    "MotionPrimitive",
    "Observation",
    "Operated",
    "ParamProblem",
    "Parametrized",
    "Resumable",
    "RunClock",
    "RunObserver",
    "Setpoint",
    "Sighting",
    "SimulatedVehicle",
    "TargetView",
    "Vehicle",
    "VehicleAttitude",
    "VehicleState",
]
