"""Vehicles: what one reports, the protocol every vehicle plugin follows, its capabilities."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, ClassVar, Protocol, runtime_checkable

from alligatr.api.motion import DroneState, Setpoint
from alligatr.api.sensing import VehicleAttitude
from alligatr.mission.model import Mission

__all__ = ["GroundLink", "Launchable", "Operated", "SimulatedVehicle", "Vehicle",
           "VehicleState"]


_NO_AGES: Mapping[str, float] = MappingProxyType({})


@dataclass(frozen=True)
class VehicleState:
    """What a vehicle reports of itself: the autopilot's estimate, not the truth.

    Attributes:
        time_s: When it was measured, on the run's clock.
        x_m, y_m, z_m: Position in the field frame; ``z_m`` is the height above the ground.
        vx_mps, vy_mps, vz_mps: Velocity in the field frame.
        roll_rad, pitch_rad, yaw_rad: Attitude (aerospace roll and pitch; ENU yaw, from east,
            counter-clockwise).
        armed: The motors are armed.
        mode: The autopilot's flight mode by its name (``GUIDED``, ``LOITER``, ...).
        guided: The mode is the one that takes the engine's setpoints.
        battery: Remaining charge from 0 to 1, or None when not reported.
        altitude_sigma_m, attitude_sigma_rad: One-sigma errors of the height and of each
            attitude angle, for the localizers' covariance.
        latitude_deg, longitude_deg: Where the autopilot places itself on the Earth, when it
            says (a MAVLink vehicle's GLOBAL_POSITION_INT; None in GPS-denied flight).
        ages_s: How old each source of this state is, in seconds, by name (a MAVLink
            vehicle: ``HEARTBEAT``, ``LOCAL_POSITION_NED``, ``ATTITUDE``, ...); empty for a
            simulated vehicle, whose state is all of one instant.
        position_sigma_m: One-sigma error of the reported ``x_m`` and ``y_m``, per axis, as
            the autopilot knows it (0: exact, or not said).
        tilt_bias_sigma_rad: One-sigma error of the cameras' tilt that lasts the whole flight,
            per axis: the reported roll's and pitch's bias with the cameras' mounting error
            (unlike ``attitude_sigma_rad``, fresh at every report, it does not average away;
            0: none, or not said).
        heading_bias_sigma_rad: The same of the cameras' heading: the reported yaw's bias
            (a compass's) with the mounting error about the vertical.
    """

    time_s: float
    x_m: float
    y_m: float
    z_m: float
    vx_mps: float = 0.0
    vy_mps: float = 0.0
    vz_mps: float = 0.0
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    armed: bool = False
    mode: str = "GUIDED"
    guided: bool = True
    battery: float | None = None
    altitude_sigma_m: float = 0.0
    attitude_sigma_rad: float = 0.0
    latitude_deg: float | None = None
    longitude_deg: float | None = None
    ages_s: Mapping[str, float] = dataclasses.field(default_factory=lambda: _NO_AGES)
    position_sigma_m: float = 0.0
    tilt_bias_sigma_rad: float = 0.0
    heading_bias_sigma_rad: float = 0.0

    def drone(self) -> DroneState:
        """The planner's view of it."""
        return DroneState(self.x_m, self.y_m, self.z_m, self.vx_mps, self.vy_mps, self.vz_mps,
                          self.roll_rad, self.pitch_rad, self.yaw_rad)

    def attitude(self) -> VehicleAttitude:
        """The pose a localizer needs."""
        return VehicleAttitude(self.x_m, self.y_m, self.z_m, self.roll_rad, self.pitch_rad,
                               self.yaw_rad, self.altitude_sigma_m, self.attitude_sigma_rad,
                               self.position_sigma_m, self.tilt_bias_sigma_rad,
                               self.heading_bias_sigma_rad)


@runtime_checkable
class Vehicle(Protocol):
    """A drone the engine flies. Entry-point group ``alligatr.vehicles``.

    The run calls :meth:`start` once (a :class:`Launchable` vehicle's ``connect`` and later
    ``launch`` instead), then reads :meth:`state` at every frame time and every planner
    tick (again after an operator's command, and for the home check once the mission is
    over), and sends at most one :meth:`command` a tick; :meth:`hold` stops the drone where
    it is and :meth:`close` releases the vehicle. A vehicle never raises for what the drone
    does (a refused command, a lost link): it reports it in its state and in :meth:`events`.

    What else a vehicle can do is declared by the small protocols below, looked for once,
    when the run is assembled: :class:`SimulatedVehicle` (the run steps its physics),
    :class:`Launchable` (checked before it flies, launched after, left safe at the end),
    :class:`Operated` (the operator's abort, manual and resume) and :class:`GroundLink`
    (ground stations' commands, STATUSTEXT, named values). A vehicle that is not simulated
    keeps its own clock, :attr:`time_s`, which the run follows.
    """

    description: ClassVar[str]
    params_schema: ClassVar[Mapping[str, Any]]

    def __init__(self, params: Mapping[str, Any]) -> None:
        """Build from parameters alone (SI units), offline."""

    def start(self, mission: Mission) -> None:
        """Connect (or create the simulated drone) and make ready to fly ``mission``."""

    def state(self) -> VehicleState | None:
        """The latest state, or None before the first."""
        ...

    def command(self, setpoint: Setpoint) -> None:
        """Fly to ``setpoint`` (already clamped to the geofence)."""

    def hold(self) -> None:
        """Stop and hold the current position."""

    def events(self) -> list[str]:
        """What happened since the last call (mode changes, refusals), one line each."""
        ...

    def close(self) -> None:
        """Release the vehicle."""

    @property
    def time_s(self) -> float:
        """The vehicle's clock, seconds: the autopilot's, or the simulation's."""
        ...


@runtime_checkable
class SimulatedVehicle(Protocol):
    """A vehicle whose physics move only when the run steps them: a simulated drone.

    The run's clock is then the simulation's (as fast as the CPU allows, or paced), and the
    simulated cameras see the world from :meth:`truth`.
    """

    def advance(self, dt_s: float) -> None:
        """Whenever the run's time moves on to its next frame or tick: step by ``dt_s``."""

    def truth(self) -> tuple[float, float, float, float, float, float]:
        """Where the drone really is: ``(x_m, y_m, z_m, roll_rad, pitch_rad, yaw_rad)``.

        Called at each frame time, for the simulated cameras; the localizers only ever see
        what :meth:`Vehicle.state` reports.
        """
        ...


@runtime_checkable
class Launchable(Protocol):
    """A live vehicle: checked before it flies, launched after, and left safe at the end.

    The run calls :meth:`connect` instead of :meth:`Vehicle.start`; nothing that can fail
    before the flight (the cameras opening, the operator's start) happens with the
    propellers turning, because :meth:`launch` comes after all of it.
    """

    def connect(self, mission: Mission) -> None:
        """Before anything else: connect and check the vehicle for ``mission``.

        Raises:
            VehicleError: Nothing answers, or the vehicle refuses the mission.
        """

    def launch(self) -> None:
        """Once the run is ready to fly (cameras open, the operator's start): take off.

        Raises:
            VehicleError: The launch was refused or failed.
        """

    def finish(self) -> str:
        """After the run's last tick: leave the vehicle safe, since nobody commands it now.

        Returns what was done, or "" for nothing.
        """
        ...

    def emergency(self, why: str) -> bool:
        """The run is ending on an error or a signal (``why``): leave the vehicle safe now."""
        ...

    def failure(self) -> str:
        """Called at every tick: why the flight cannot go on, or "" (the run ends on it)."""
        ...

    def cause(self) -> str:
        """At the end: what took the vehicle from the mission, in a sentence, or ""."""
        ...


@runtime_checkable
class Operated(Protocol):
    """A vehicle the operator's abort, manual and resume commands can act on."""

    def abort(self) -> str:
        """The operator's abort: hand the vehicle to the mission's abort mode.

        Returns "" once done, else why not.
        """
        ...

    def release(self) -> str:
        """The operator's manual: hand the vehicle to the pilot. "" once done, else why not."""
        ...

    def resume(self) -> bool:
        """After a hand-over: take the vehicle back if its mode allows; whether it did."""
        ...


@runtime_checkable
class GroundLink(Protocol):
    """A vehicle that talks to ground stations (a MAVLink vehicle, through its autopilot)."""

    def operator_requests(self) -> list[Any]:
        """Called at every tick: the ground stations' commands since the last call.

        Each is an :class:`alligatr.operator.Request`, its ``reply`` acknowledging it.
        """
        ...

    def status(self, text: str, severity: str = "info") -> None:
        """Tell the ground stations ``text`` (a phase change, a fault, a command's outcome)."""

    def telemetry(self, values: Mapping[str, float]) -> None:
        """The mission's state as named values, about once a second."""


@runtime_checkable
class Parametrized(Protocol):
    """A vehicle that reads its autopilot's parameters (a MAVLink one, in its checks)."""

    def parameters(self) -> Mapping[str, float]:
        """The parameters read so far, by name: the flight file keeps them."""
        ...


@runtime_checkable
class Resumable(Protocol):
    """A simulated vehicle that can be put back where an interrupted flight left it.

    A live vehicle needs nothing of the kind: the copter is still flying, and its launch
    takes a copter that is flying already as it is.
    """

    def rejoin(self, state: VehicleState) -> None:
        """Called instead of the launch when a run resumes a flight, with its last state."""
