"""Motion primitives: the setpoint they give, what they read, and their protocol."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, runtime_checkable

from alligatr.mission.model import Field, Mission, Sensor

__all__ = ["DroneState", "MotionContext", "MotionPrimitive", "ParamProblem", "Setpoint",
           "TargetView"]


@dataclass(frozen=True)
class Setpoint:
    """Where a motion primitive wants the drone.

    Attributes:
        x_m: East position in the field frame.
        y_m: North position.
        z_m: Altitude above the pad's ground.
        yaw_rad: Heading from east, counter-clockwise; None leaves the heading as it is.
        speed_mps: A speed limit for getting there; None uses the vehicle's default.
        transit: True on the legs between the pad and the field, which may leave the
            geofence's rectangle and altitude band (but not the transit box).
    """

    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float | None = None
    speed_mps: float | None = None
    transit: bool = False


@dataclass(frozen=True)
class DroneState:
    """The vehicle as the planner knows it at one tick.

    Attributes:
        x_m, y_m, z_m: Position in the field frame.
        vx_mps, vy_mps, vz_mps: Velocity in the field frame.
        roll_rad, pitch_rad, yaw_rad: Attitude; yaw from east, counter-clockwise.
    """

    x_m: float
    y_m: float
    z_m: float
    vx_mps: float = 0.0
    vy_mps: float = 0.0
    vz_mps: float = 0.0
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0


@dataclass(frozen=True)
class TargetView:
    """What the planner knows of one target at one tick.

    Attributes:
        name: The target's name in the mission.
        x_m, y_m: The latest estimate, or None before the target is seen.
        vx_mps, vy_mps: Estimated velocity (0 when unknown).
        in_view: Detected within the estimate window.
        localized: Coarse and fine data are complete.
    """

    name: str
    x_m: float | None = None
    y_m: float | None = None
    vx_mps: float = 0.0
    vy_mps: float = 0.0
    in_view: bool = False
    localized: bool = False

    @property
    def has_estimate(self) -> bool:
        """True once the target has an estimate."""
        return self.x_m is not None and self.y_m is not None


@dataclass(frozen=True)
class MotionContext:
    """Everything a motion primitive may read at one tick.

    Attributes:
        time_s: The clock's time, seconds.
        drone: The drone's state.
        field: The mission's field.
        targets: Every target by name, in pursuit order.
        focus: The name of the target the phase works on, or None.
        sensors: The mission's cameras by name.
    """

    time_s: float
    drone: DroneState
    field: Field
    targets: Mapping[str, TargetView]
    focus: str | None = None
    sensors: Mapping[str, Sensor] = dataclasses.field(default_factory=dict)

    @property
    def focus_target(self) -> TargetView | None:
        """The focus target's view, if there is a focus."""
        return self.targets.get(self.focus) if self.focus else None


@dataclass(frozen=True)
class ParamProblem:
    """A parameter that is well-formed but wrong for this mission (found by ``check``).

    Attributes:
        param: The parameter's name, or "" for the plugin as a whole.
        message: What is wrong.
        hint: How to fix it.
        code: The diagnostic code: E404 (a parameter that does not fit the mission) unless a
            more specific one applies, such as E204 for a sensor the mission does not declare.
    """

    param: str
    message: str
    hint: str
    code: str = "E404"


@runtime_checkable
class MotionPrimitive(Protocol):
    """Turns the drone's state and the targets into a setpoint, once per planner tick.

    It may keep tracked variables of its own (an orbit's angle). Entry-point group
    ``alligatr.motions``.

    The engine clamps every setpoint to the geofence (:func:`alligatr.safety.clamp`), so a
    primitive never clamps its own.
    """

    description: ClassVar[str]
    params_schema: ClassVar[Mapping[str, Any]]

    def __init__(self, params: Mapping[str, Any]) -> None:
        """Build from parameters alone (SI units), offline: no hardware, no mission state."""

    def check(self, mission: Mission) -> Iterable[ParamProblem]:
        """Problems with the parameters for ``mission`` (a length outside the band, say).

        Called by ``validate``; returns nothing when all is well.
        """
        ...

    def start(self, ctx: MotionContext) -> None:
        """Called when the phase is entered: reset the tracked variables from ``ctx``."""

    def step(self, ctx: MotionContext) -> Setpoint:
        """Called every tick while the phase is current: the setpoint to fly to."""
        ...

    def stop(self) -> None:
        """Called when the phase is left."""
