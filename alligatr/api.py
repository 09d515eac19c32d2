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
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, runtime_checkable

from alligatr.mission.model import Field, Mission, Sensor

if TYPE_CHECKING:  # numpy stays out of `validate` and `graph`, which never touch pixels
    import numpy as np
    import numpy.typing as npt

    # The run loop's events, named here for the observers' signatures only: the engine and
    # the run are layers above this one and are never imported at run time.
    from alligatr.engine.core import Change, Decision
    from alligatr.operator import Record
    from alligatr.run.result import RunResult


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


# ---------------------------------------------------------------------------------------------
# Sensing: frames, detections and observations


@dataclass(frozen=True)
class Frame:
    """One camera image.

    Attributes:
        image: The pixels, ``H x W x 3`` uint8 in OpenCV's BGR order (or ``H x W`` grey).
        time_s: When it was captured, on the run's clock.
        sensor: The name of the sensor (camera) under ``sensors:`` that took it.
    """

    image: npt.NDArray[np.uint8]
    time_s: float
    sensor: str


@dataclass(frozen=True)
class Detection:
    """Something a detector found in a frame, in pixels.

    Pixel coordinates follow OpenCV: ``u`` to the right along the image's x-axis, ``v`` down,
    origin at the top-left pixel's corner. Camera frame (as OpenCV): x along ``u``, y along
    ``v``, z out of the lens.

    Attributes:
        u_px, v_px: The centroid.
        confidence: From 0 to 1.
        time_s: The frame's capture time.
        sensor: The sensor that took the frame.
        marker_id: The ArUco id, when the detector reads one.
        corners_px: The marker's four corners in OpenCV's order (clockwise from top-left of
            the marker), when known.
        heading_rad: The marker's heading in the image (from the image's x-axis towards its
            y-axis), when known.
        area_px: The blob's area, when known.
    """

    u_px: float
    v_px: float
    confidence: float
    time_s: float
    sensor: str
    marker_id: int | None = None
    corners_px: tuple[tuple[float, float], ...] | None = None
    heading_rad: float | None = None
    area_px: float | None = None


@dataclass(frozen=True)
class VehicleAttitude:
    """The drone's pose at a frame's capture time, as a localizer needs it.

    Attributes:
        x_m, y_m: Position in the field frame (ENU).
        altitude_m: Height of the camera above the ground plane.
        roll_rad, pitch_rad: Attitude, aerospace convention (body x forward, y right, z down;
            positive roll right wing down, positive pitch nose up).
        yaw_rad: Heading of the body's x-axis, from east, counter-clockwise (ENU).
        altitude_sigma_m, attitude_sigma_rad: One-sigma errors of the above, for covariance.
    """

    x_m: float
    y_m: float
    altitude_m: float
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    altitude_sigma_m: float = 0.0
    attitude_sigma_rad: float = 0.0


@dataclass(frozen=True)
class Observation:
    """A detection placed on the ground: a point in the field frame with its uncertainty.

    Attributes:
        x_m, y_m: East and north, metres.
        covariance_m2: The 2 x 2 covariance of (x, y), row by row: ((xx, xy), (yx, yy)).
        time_s: The frame's capture time.
        sensor: The sensor that saw it.
        marker_id: The marker id, when the detection had one.
        source: The localizer that made it.
        altitude_error_m: How far (east, north) a one-sigma error of the altimeter moves this
            point, metres. ``covariance_m2`` includes its outer product; unlike the rest of
            the error it is common to every observation made with the same altimeter (a
            barometer's or rangefinder's bias persists), so the estimator models it as one
            shared error instead of averaging it away. (0, 0) for a localizer that does not
            use the altimeter.
    """

    x_m: float
    y_m: float
    covariance_m2: tuple[tuple[float, float], tuple[float, float]]
    time_s: float
    sensor: str
    marker_id: int | None = None
    source: str = ""
    altitude_error_m: tuple[float, float] = (0.0, 0.0)


@runtime_checkable
class Detector(Protocol):
    """Finds targets in a frame. Entry-point group ``alligatr.detectors``.

    Holds no global state and may be called from a worker thread. A frame it cannot use (empty,
    the wrong dtype or shape) gives an empty list, never an exception.
    """

    description: ClassVar[str]
    params_schema: ClassVar[Mapping[str, Any]]

    def __init__(self, params: Mapping[str, Any]) -> None:
        """Build from parameters alone (SI units), offline."""

    def detect(self, frame: Frame) -> list[Detection]:
        """The detections in ``frame``."""
        ...


@runtime_checkable
class Localizer(Protocol):
    """Places a frame's detections on the ground. Entry-point group ``alligatr.localizers``.

    Batched: one call per frame, vectorized over its detections.

    A localizer may also define ``accepts(detection) -> bool``, saying which detections it can
    place (``aruco_scale``: those with four marker corners). A sensor with a list of localizers
    gives each detection to the first that accepts it; one without ``accepts`` takes all.

    It may also define ``locate_frames(frames, camera) -> list[list[Observation]]``, with
    ``frames`` a sequence of ``(detections, pose)`` pairs: for each frame, in order, exactly
    what ``locate(detections, pose, camera)`` returns for it (an empty list for a frame that
    places nothing), computed in one call over all the frames' detections, each with its own
    frame's pose. The run loop places all of a planner tick's frames with one such call
    instead of one ``locate`` per frame; a localizer without it is called frame by frame,
    with the same result. Both built-in localizers have it.
    """

    description: ClassVar[str]
    params_schema: ClassVar[Mapping[str, Any]]

    def __init__(self, params: Mapping[str, Any]) -> None:
        """Build from parameters alone (SI units), offline."""

    def locate(self, detections: Sequence[Detection], pose: VehicleAttitude,
               camera: Any) -> list[Observation]:
        """One observation per detection that can be placed.

        Detections whose ray misses the ground, or whose pose is not finite, are left out.
        """
        ...


# ---------------------------------------------------------------------------------------------
# Vehicles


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

    def drone(self) -> DroneState:
        """The planner's view of it."""
        return DroneState(self.x_m, self.y_m, self.z_m, self.vx_mps, self.vy_mps, self.vz_mps,
                          self.roll_rad, self.pitch_rad, self.yaw_rad)

    def attitude(self) -> VehicleAttitude:
        """The pose a localizer needs."""
        return VehicleAttitude(self.x_m, self.y_m, self.z_m, self.roll_rad, self.pitch_rad,
                               self.yaw_rad, self.altitude_sigma_m, self.attitude_sigma_rad)


@runtime_checkable
class Vehicle(Protocol):
    """A drone the engine flies. Entry-point group ``alligatr.vehicles``.

    The run calls :meth:`start` once (a :class:`Launchable` vehicle's ``connect`` and later
    ``launch`` instead), then on every planner tick reads :meth:`state` and sends at most one
    :meth:`command`; :meth:`hold` stops the drone where it is and :meth:`close` releases the
    vehicle. A vehicle never raises for what the drone does (a refused command, a lost link):
    it reports it in its state and in :meth:`events`.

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
        """Called before every event of the run (frame or tick): step the physics by ``dt_s``."""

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


# ---------------------------------------------------------------------------------------------
# The run loop's parts: its clock, its frame sources and its observers


@dataclass(frozen=True)
class Sighting:
    """What one camera saw at one moment, with the pose the vehicle reported for it.

    A frame source yields either the detections (a simulated camera's, or a detector
    worker's) or the frame itself, which the run then gives the sensor's detectors.

    Attributes:
        sensor: The sensor under ``sensors:`` that saw it.
        time_s: The moment, on the run's clock.
        pose: The pose the localizers place the detections with.
        detections: What was found in it.
        frame: The image still to be searched, or None when ``detections`` say it all.
    """

    sensor: str
    time_s: float
    pose: VehicleAttitude
    detections: Sequence[Detection] = ()
    frame: Frame | None = None


class RunClock:
    """The run's time, integer microseconds, and how it moves on.

    A simulated run steps its simulation from one event to the next as fast as the CPU
    allows (or paced to a multiple of real time); a live run follows the autopilot's clock,
    waiting for it. The loop is the same either way: it asks its clock, never the wall
    (Sismic's injected clock).

    Attributes:
        pace: How the run keeps time, for a person ("as fast as possible").
    """

    pace = ""

    def start_us(self) -> int:
        """Called once, after the launch: the time of the run's first tick."""
        raise NotImplementedError

    def advance_to(self, time_us: int) -> None:
        """Called before each event (a frame time or a tick): return once it is ``time_us``."""
        raise NotImplementedError


class FrameSource:
    """Where a run's camera frames come from: simulated, rendered, captured, recorded.

    One source serves every sensor of the mission. Each hook does nothing by default.
    """

    def open(self) -> None:
        """After the vehicle's checks and before the launch: open the cameras.

        Raises:
            CaptureError: A camera will not open (the copter has not armed yet).
        """

    def capture(self, time_s: float, state: VehicleState,
                sensors: Sequence[str]) -> list[Sighting]:
        """At each frame time: what the ``sensors`` due then see, the vehicle in ``state``.

        Called once per frame time for all the sensors due together: the cameras are
        triggered together and share one pose.
        """
        return []

    def drain(self) -> list[Sighting]:
        """At each planner tick, before localizing: the sightings that came on their own."""
        return []

    def close(self) -> None:
        """When the run ends, whatever the reason."""


class RunObserver:
    """Told of everything a run does; the terminal's printer is one, a recorder another.

    Each hook does nothing by default: override the ones you need. Hooks are called on the
    run's thread, in the order things happen, and should return quickly.
    """

    def on_start(self, run: Any) -> None:
        """Once, before the vehicle is connected: ``run`` is the run about to fly."""

    def on_frame(self, sighting: Sighting) -> None:
        """At each frame time, for every camera's sighting (a frame before its detection)."""

    def on_observations(self, observations: Sequence[Observation], run: Any) -> None:
        """At each tick: the observations placed from the tick's frames, in time order."""

    def on_tick(self, decision: Decision, run: Any) -> None:
        """After every planner tick, with the engine's decision."""

    def on_change(self, change: Change, run: Any) -> None:
        """At each phase change, as it happens (during its tick)."""

    def on_setpoint(self, setpoint: Setpoint) -> None:
        """Each setpoint sent to the vehicle (already clamped to the geofence)."""

    def on_vehicle_event(self, line: str) -> None:
        """Each line the vehicle reports: mode changes, refusals, the link."""

    def on_operator(self, record: Record) -> None:
        """Each operator command, once it is carried out or refused."""

    def on_fault(self, line: str) -> None:
        """Each plugin fault as it is told, one line (repeats are counted, not told)."""

    def on_end(self, result: RunResult, run: Any) -> None:
        """Once, with the run's result, before the vehicle is released."""
