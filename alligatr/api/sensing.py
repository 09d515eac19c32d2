"""Sensing: frames, detections in pixels, the pose of a frame, observations on the ground."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, runtime_checkable

if TYPE_CHECKING:  # numpy stays out of `validate` and `graph`, which never touch pixels
    import numpy as np
    import numpy.typing as npt

__all__ = ["Detection", "Detector", "Frame", "Localizer", "Observation", "VehicleAttitude"]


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
        position_sigma_m: One-sigma error of ``x_m`` and ``y_m``, per axis: the autopilot's own
            position error (a GPS's wander, a GPS-denied frame's drift), common to everything
            placed from the poses of a minute or more, so never averaged away (0: exact).
        tilt_bias_sigma_rad, heading_bias_sigma_rad: One-sigma errors of the camera's tilt
            (per axis) and heading that last the whole flight (an autopilot's attitude bias
            and the camera's mounting error): common to every frame, so never averaged away
            (0: none; :attr:`VehicleState.tilt_bias_sigma_rad`).
    """

    x_m: float
    y_m: float
    altitude_m: float
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    altitude_sigma_m: float = 0.0
    attitude_sigma_rad: float = 0.0
    position_sigma_m: float = 0.0
    tilt_bias_sigma_rad: float = 0.0
    heading_bias_sigma_rad: float = 0.0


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
        heading_rad: The target's heading on the ground, as its marker shows it: the
            direction of the vehicle's front in the field frame, from east, counter-clockwise
            (ENU, as :attr:`VehicleAttitude.yaw_rad`), in ``[-pi, pi]``. The marker's top
            edge (OpenCV's corners 0 to 1) is towards the vehicle's front, as the simulated
            vehicles carry it (:mod:`alligatr.sim.detections`). None when the detection shows
            no orientation (a blob) or the localizer does not place one.
        position_error_m: The one-sigma error, per axis, of the drone's own position when
            it placed this point (its pose's ``position_sigma_m``, stamped by the sensor's
            pipeline whatever the localizer). Not in ``covariance_m2``: it moves every
            observation of a stretch of flight alike, so an estimate counts it once, fully.
        attitude_bias_m: How far (east, north) one sigma of each of the flight's lasting
            attitude errors moves this point: the camera tilted forward, tilted right, and
            turned (its pose's ``tilt_bias_sigma_rad`` and ``heading_bias_sigma_rad``, stamped
            by the sensor's pipeline, which adds their outer products to ``covariance_m2``).
            Like the altimeter's, each error is the same for every observation of the flight,
            but moves each its own way, by where the drone was and which way it faced: the
            estimator models them as shared errors, so a hover keeps their whole effect and a
            circle facing the target cancels it. Empty when there is none.
    """

    x_m: float
    y_m: float
    covariance_m2: tuple[tuple[float, float], tuple[float, float]]
    time_s: float
    sensor: str
    marker_id: int | None = None
    source: str = ""
    altitude_error_m: tuple[float, float] = (0.0, 0.0)
    heading_rad: float | None = None
    position_error_m: float = 0.0
    attitude_bias_m: tuple[tuple[float, float], ...] = ()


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
