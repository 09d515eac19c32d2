"""The mock camera's ``detections`` mode: what the detectors would report, without pixels.

Rendering a frame and running the detectors on it costs tens of milliseconds; a whole mission
has tens of thousands of frames. :class:`DetectionsCamera` skips the pixels: it projects the
ground vehicles of a :class:`~alligatr.sim.world.World` through the camera model and reports
the :class:`~alligatr.api.Detection` objects the ``aruco`` and ``blob`` detectors would, with
their noise, misses and false positives, so that the real localizers, tracker and engine all
run on them.

The projection is :mod:`alligatr.perception.camera`'s, in pure Python floats: the camera-to-ENU
rotation ``body_to_enu(roll, pitch, yaw) @ mount``
(:meth:`~alligatr.perception.camera.CameraModel.camera_to_enu`) built once per frame with
:mod:`math`, then OpenCV's lens model (``k1, k2, p1, p2, k3`` and the rational and thin-prism terms,
as :meth:`~alligatr.perception.camera.CameraModel.project` applies them through
``cv2.projectPoints``). Pixels count from the top-left pixel's corner, as in
:class:`~alligatr.api.Detection`. A frame costs about 1.5 us with no vehicle in view, and about 2 us
more per blob and 4.5 us more per marker it reports (a third of which is building the
:class:`~alligatr.api.Detection`).

A vehicle is a flat body on the ground plane ``z = 0`` with its marker centred on its roof,
the marker's top edge (OpenCV's corners 0 to 1) towards the vehicle's front, as
:mod:`alligatr.sim.render` draws it; the roof's height is ignored there too.

Randomness comes only from the :class:`random.Random` given to the constructor, so that a run
is reproducible bit for bit from its seed.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Mapping, Sequence
from math import atan2, cos, log, sin, sqrt

from alligatr.api import Detection
from alligatr.mission.model import Mission
from alligatr.perception.camera import CameraModel
from alligatr.sim.world import GroundVehicle

#: The confidence of a blob detection (markers have 1).
BLOB_CONFIDENCE = 0.9
#: The body a false positive's area imitates (a :class:`GroundVehicle`'s default size).
FALSE_POSITIVE_BODY_M = (0.6, 0.45)

_Pixel = tuple[float, float]
_TWO_PI = 2.0 * math.pi
_FALSE_POSITIVE_AREA_M2 = FALSE_POSITIVE_BODY_M[0] * FALSE_POSITIVE_BODY_M[1]


def _probability(name: str, value: float) -> float:
    value = float(value)
    if not 0.0 <= value <= 1.0:  # NaN fails too
        raise ValueError(f"{name}={value!r} must be a probability in [0, 1]")
    return value


def _non_negative(name: str, value: float, *, positive: bool = False) -> float:
    value = float(value)
    if not (math.isfinite(value) and (value > 0.0 if positive else value >= 0.0)):
        raise ValueError(f"{name}={value!r} must be a finite number "
                         f"{'> 0' if positive else '>= 0'}")
    return value


def _projector(camera: CameraModel, r2_max: float) -> Callable[[float, float, float],
                                                                  _Pixel | None]:
    """The pixel of a camera-frame point, or None if the image does not show it.

    A closure over the camera's constants (a third of the cost of reading them from an
    object), specialized for an ideal pinhole, OpenCV's five-coefficient lens and its full
    rational and thin-prism one. ``r2_max`` bounds the squared normalized radius of a
    distorting lens's points (beyond it the polynomial folds back into the image).
    """
    (fx, skew, cx), (_, fy, cy), _ = camera.matrix
    width, height = float(camera.width_px), float(camera.height_px)
    k = (*camera.distortion, *(0.0,) * (14 - len(camera.distortion)))
    k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4 = k[:12]

    if not camera.is_distorted:
        def pinhole(x: float, y: float, z: float) -> _Pixel | None:
            if not z > 0.0:
                return None
            u = (fx * x + skew * y) / z + cx
            v = fy * y / z + cy
            if 0.0 <= u <= width and 0.0 <= v <= height:
                return (u, v)
            return None

        return pinhole

    # cv2.projectPoints, CameraModel.project's distorted path, ignores the skew.
    if k4 == k5 == k6 == s1 == s2 == s3 == s4 == 0.0:
        def five(x: float, y: float, z: float) -> _Pixel | None:
            if not z > 0.0:
                return None
            x /= z
            y /= z
            r2 = x * x + y * y
            if r2 > r2_max:
                return None
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            xy2 = 2.0 * x * y
            u = fx * (x * radial + p1 * xy2 + p2 * (r2 + 2.0 * x * x)) + cx
            v = fy * (y * radial + p1 * (r2 + 2.0 * y * y) + p2 * xy2) + cy
            if 0.0 <= u <= width and 0.0 <= v <= height:
                return (u, v)
            return None

        return five

    def full(x: float, y: float, z: float) -> _Pixel | None:
        if not z > 0.0:
            return None
        x /= z
        y /= z
        r2 = x * x + y * y
        if r2 > r2_max:
            return None
        r4 = r2 * r2
        radial = ((1.0 + r2 * (k1 + r2 * (k2 + r2 * k3)))
                  / (1.0 + r2 * (k4 + r2 * (k5 + r2 * k6))))
        xy2 = 2.0 * x * y
        u = fx * (x * radial + p1 * xy2 + p2 * (r2 + 2.0 * x * x) + s1 * r2 + s2 * r4) + cx
        v = fy * (y * radial + p1 * (r2 + 2.0 * y * y) + p2 * xy2 + s3 * r2 + s4 * r4) + cy
        if 0.0 <= u <= width and 0.0 <= v <= height:
            return (u, v)
        return None

    return full


class DetectionsCamera:
    """A simulated camera that reports detections instead of images.

    For each vehicle of a frame whose centre projects into the image (in front of the lens,
    inside ``[0, width] x [0, height]`` and, for a distorting lens, within the radius the
    image's corners reach, beyond which OpenCV's polynomial folds back):

    - with probability ``detection_failure`` it is missed;
    - otherwise, when ``markers`` is on, the vehicle has a marker id, the marker's apparent
      side ``f * marker_side_m / depth`` (``f`` the mean of ``fx`` and ``fy``, as OpenCV's
      perimeter limit counts it; ``depth`` the marker centre's distance along the optical
      axis) is at least ``min_marker_px`` and its four corners are all in the image: a marker
      detection, as the ``aruco`` detector reports it: the id, the four corners in OpenCV's
      order (the marker's top-left first, clockwise in the image) each with
      ``N(0, corner_sigma_px)`` noise on each coordinate, the centroid where the noisy
      quadrilateral's diagonals cross, the heading of the top edge (corners 0 to 1, averaged
      with 3 to 2, from the image's x-axis towards its y-axis), the quadrilateral's area and
      confidence 1;
    - otherwise, when ``blobs`` is on: a blob detection, as the ``blob`` detector reports it:
      the body centre's image with ``N(0, pixel_sigma_px)`` noise on each coordinate, the
      body's apparent area ``fx * fy * length * width / depth^2`` and confidence 0.9.

    Then, with probability ``false_positive`` per frame, one false positive: a blob at a
    uniformly random pixel, with the area of a vehicle's body on the ground there (its depth
    from the pixel's pinhole ray; at the camera's height if that ray misses the ground). A
    camera not above the ground sees no false positives.

    Random draws happen only where a probability or a sigma is not zero, in a fixed order
    (per vehicle: miss, then noise; then the false positive), so that a seed fixes the run.

    Args:
        sensor: The sensor's name, carried by every detection.
        camera: The camera model (intrinsics, distortion, mount).
        rng: The only source of randomness.
        detection_failure: The chance of missing a vehicle in view, per frame.
        false_positive: The chance of one false positive, per frame.
        pixel_sigma_px: One-sigma noise of a blob's centroid, per coordinate, pixels.
        corner_sigma_px: One-sigma noise of a marker corner, per coordinate, pixels.
        marker_side_m: The side of the marker's black square.
        min_marker_px: The smallest apparent marker side whose id can be read, pixels.
        markers: Report markers (the sensor runs the ``aruco`` detector).
        blobs: Report blobs (the sensor runs the ``blob`` detector).

    Raises:
        ValueError: A probability outside ``[0, 1]``, a negative sigma, a side or
            ``min_marker_px`` that is not positive (the message names the argument), or a
            camera whose lens has a tilted sensor (OpenCV's ``tau_x, tau_y``), which is not
            modelled here.
    """

    def __init__(self, sensor: str, camera: CameraModel, rng: random.Random, *,
                 detection_failure: float = 0.0, false_positive: float = 0.0,
                 pixel_sigma_px: float = 1.0, corner_sigma_px: float = 0.5,
                 marker_side_m: float = 0.3, min_marker_px: float = 12.0,
                 markers: bool = True, blobs: bool = True) -> None:
        self.sensor = sensor
        self.camera = camera
        self.detection_failure = _probability("detection_failure", detection_failure)
        self.false_positive = _probability("false_positive", false_positive)
        self.pixel_sigma_px = _non_negative("pixel_sigma_px", pixel_sigma_px)
        self.corner_sigma_px = _non_negative("corner_sigma_px", corner_sigma_px)
        self.marker_side_m = _non_negative("marker_side_m", marker_side_m, positive=True)
        self.min_marker_px = _non_negative("min_marker_px", min_marker_px, positive=True)
        self.markers = bool(markers)
        self.blobs = bool(blobs)
        self._rng = rng
        (fx, _, cx), (_, fy, cy), _ = camera.matrix
        self._fx, self._fy, self._cx, self._cy = fx, fy, cx, cy
        self._width, self._height = float(camera.width_px), float(camera.height_px)
        self._half_side_m = 0.5 * self.marker_side_m
        # A marker's id is readable while its centre's depth is at most this.
        self._readable_depth_m = 0.5 * (fx + fy) * self.marker_side_m / self.min_marker_px
        self._fxfy = fx * fy
        k = (*camera.distortion, *(0.0,) * (14 - len(camera.distortion)))
        if k[12] != 0.0 or k[13] != 0.0:
            raise ValueError(f"camera: the tilted-sensor terms tau_x={k[12]}, tau_y={k[13]} of "
                             f"{camera.name or 'the camera'}'s distortion are not supported")
        self._r2_max = math.inf
        if camera.is_distorted:
            w, h = self._width, self._height
            edge = camera.undistort([[0.0, 0.0], [w, 0.0], [0.0, h], [w, h], [w / 2, 0.0],
                                     [w / 2, h], [0.0, h / 2], [w, h / 2]])
            self._r2_max = max((float(a) ** 2 + float(b) ** 2 for a, b in edge.tolist()
                                if math.isfinite(a) and math.isfinite(b)), default=math.inf)
        self._pixel = _projector(camera, self._r2_max)
        mount = camera.mount_rotation.tolist()
        self._mount: tuple[tuple[float, ...], ...] | None = (
            None if camera.mount_rad == (0.0, 0.0, 0.0)
            else tuple(tuple(float(x) for x in row) for row in mount))

    # -- geometry ----------------------------------------------------------------------------

    def rotation(self, roll_rad: float, pitch_rad: float, yaw_rad: float
                 ) -> tuple[tuple[float, float, float], ...]:
        """The camera-to-ENU rotation ``camera.camera_to_enu(roll, pitch, yaw)``, row by row.

        ``body_to_enu`` (NED's aerospace sequence with the ENU yaw, see
        :mod:`alligatr.perception.camera`) times the mount's rotation, in Python floats.
        """
        cr, sr = math.cos(roll_rad), math.sin(roll_rad)
        cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
        # The NED heading is pi/2 - yaw: its cosine is sin(yaw) and its sine cos(yaw).
        cy, sy = math.sin(yaw_rad), math.cos(yaw_rad)
        spsr, spcr = sp * sr, sp * cr
        r0 = (sy * cp, sy * spsr + cy * cr, sy * spcr - cy * sr)  # east
        r1 = (cy * cp, cy * spsr - sy * cr, cy * spcr + sy * sr)  # north
        r2 = (sp, -cp * sr, -cp * cr)                             # up
        m = self._mount
        if m is None:
            return (r0, r1, r2)
        (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = m
        return tuple((a * m00 + b * m10 + c * m20, a * m01 + b * m11 + c * m21,
                      a * m02 + b * m12 + c * m22) for a, b, c in (r0, r1, r2))

    def project_ground(self, pose: Sequence[float], x_m: float, y_m: float) -> _Pixel | None:
        """The pixel of the ground point ``(x_m, y_m, 0)`` from ``pose``, None if not in view.

        Args:
            pose: The drone's true ``(x_m, y_m, z_m, roll_rad, pitch_rad, yaw_rad)``; ``z_m``
                is the camera's height above the ground.
            x_m: East of the point, field frame.
            y_m: North of the point.
        """
        x0, y0, h, roll, pitch, yaw = pose
        (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = self.rotation(roll, pitch, yaw)
        dx, dy = x_m - x0, y_m - y0
        return self._pixel(a00 * dx + a10 * dy - a20 * h, a01 * dx + a11 * dy - a21 * h,
                           a02 * dx + a12 * dy - a22 * h)

    def in_view(self, pose: Sequence[float], x_m: float, y_m: float) -> bool:
        """Whether the ground point ``(x_m, y_m, 0)`` is in the image from ``pose``.

        The test a vehicle's centre passes before it can be detected (see the class).
        """
        return self.project_ground(pose, x_m, y_m) is not None

    # -- frames ------------------------------------------------------------------------------

    def frame(self, time_s: float, pose: Sequence[float],
              vehicles: Sequence[GroundVehicle]) -> list[Detection]:
        """The detections of one frame.

        Args:
            time_s: The frame's capture time, carried by every detection.
            pose: The drone's true ``(x_m, y_m, z_m, roll_rad, pitch_rad, yaw_rad)``, ENU
                (``z_m`` the camera's height above the ground, yaw from east,
                counter-clockwise, aerospace roll and pitch).
            vehicles: The ground vehicles.

        Returns:
            Vehicles' detections in the order of ``vehicles``, then the false positive if any.
        """
        x0, y0, h, roll, pitch, yaw = pose
        (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = self.rotation(roll, pitch, yaw)
        # Camera frame of a ground point: R^T (p - c) with p - c = (dx, dy, -h).
        kx, ky, kz = -a20 * h, -a21 * h, -a22 * h
        rng = self._rng
        rand = rng.random
        sensor = self.sensor
        pixel = self._pixel
        miss = self.detection_failure
        markers, readable = self.markers, self._readable_depth_m
        blobs, fxfy = self.blobs, self._fxfy
        out: list[Detection] = []
        for vehicle in vehicles:
            dx, dy = vehicle.x_m - x0, vehicle.y_m - y0
            xc = a00 * dx + a10 * dy + kx
            yc = a01 * dx + a11 * dy + ky
            zc = a02 * dx + a12 * dy + kz
            centre = pixel(xc, yc, zc)
            if centre is None:
                continue
            if miss > 0.0 and rand() < miss:
                continue
            if markers and zc <= readable and vehicle.marker_id is not None:
                # Half the marker's side towards the vehicle's front (c, s) and towards its
                # right (s, -c), in the camera frame.
                half = self._half_side_m
                heading = vehicle.heading_rad
                hc, hs = half * cos(heading), half * sin(heading)
                fx_, fy_, fz_ = a00 * hc + a10 * hs, a01 * hc + a11 * hs, a02 * hc + a12 * hs
                rx_, ry_, rz_ = a00 * hs - a10 * hc, a01 * hs - a11 * hc, a02 * hs - a12 * hc
                # OpenCV's order: the marker's top-left (the vehicle's front-left), top-right,
                # bottom-right, bottom-left.
                c0 = pixel(xc + fx_ - rx_, yc + fy_ - ry_, zc + fz_ - rz_)
                c1 = pixel(xc + fx_ + rx_, yc + fy_ + ry_, zc + fz_ + rz_)
                c2 = pixel(xc - fx_ + rx_, yc - fy_ + ry_, zc - fz_ + rz_)
                c3 = pixel(xc - fx_ - rx_, yc - fy_ - ry_, zc - fz_ - rz_)
                if c0 is not None and c1 is not None and c2 is not None and c3 is not None:
                    out.append(self._marker(vehicle.marker_id, c0, c1, c2, c3, time_s))
                    continue
                # A marker cut by the image's edge cannot be read; its vehicle is a blob.
            if blobs:
                u, v = centre
                sigma = self.pixel_sigma_px
                if sigma > 0.0:
                    q = sigma * sqrt(-2.0 * log(1.0 - rand()))
                    t = _TWO_PI * rand()
                    u += q * cos(t)
                    v += q * sin(t)
                out.append(Detection(u, v, BLOB_CONFIDENCE, time_s, sensor, None, None, None,
                                     fxfy * vehicle.length_m * vehicle.width_m / (zc * zc)))
        if self.false_positive > 0.0 and rand() < self.false_positive:
            u = rand() * self._width
            v = rand() * self._height
            if h > 0.0:
                nx, ny = (u - self._cx) / self._fx, (v - self._cy) / self._fy
                down = -(a20 * nx + a21 * ny + a22)
                depth = h / down if down > 0.0 else h
                out.append(Detection(u, v, BLOB_CONFIDENCE, time_s, sensor, None, None, None,
                                     fxfy * _FALSE_POSITIVE_AREA_M2 / (depth * depth)))
        return out

    def _marker(self, marker_id: int, c0: _Pixel, c1: _Pixel, c2: _Pixel, c3: _Pixel,
                time_s: float) -> Detection:
        """The marker detection of exact corners ``c0`` to ``c3``: noise, centroid, heading."""
        (u0, v0), (u1, v1), (u2, v2), (u3, v3) = c0, c1, c2, c3
        sigma = self.corner_sigma_px
        if sigma > 0.0:
            rand = self._rng.random
            # Box-Muller: one pair of independent normals per corner.
            q = sigma * sqrt(-2.0 * log(1.0 - rand()))
            t = _TWO_PI * rand()
            u0 += q * cos(t)
            v0 += q * sin(t)
            q = sigma * sqrt(-2.0 * log(1.0 - rand()))
            t = _TWO_PI * rand()
            u1 += q * cos(t)
            v1 += q * sin(t)
            q = sigma * sqrt(-2.0 * log(1.0 - rand()))
            t = _TWO_PI * rand()
            u2 += q * cos(t)
            v2 += q * sin(t)
            q = sigma * sqrt(-2.0 * log(1.0 - rand()))
            t = _TWO_PI * rand()
            u3 += q * cos(t)
            v3 += q * sin(t)
        # Where the diagonals 0-2 and 1-3 cross (the aruco detector's centroid).
        ru, rv, su, sv = u2 - u0, v2 - v0, u3 - u1, v3 - v1
        den = ru * sv - rv * su
        if abs(den) > 1e-9:
            k = ((u1 - u0) * sv - (v1 - v0) * su) / den
            u, v = u0 + k * ru, v0 + k * rv
        else:
            u, v = 0.25 * (u0 + u1 + u2 + u3), 0.25 * (v0 + v1 + v2 + v3)
        heading = atan2((v1 - v0) + (v2 - v3), (u1 - u0) + (u2 - u3))
        area = 0.5 * abs(ru * sv - rv * su)
        return Detection(u, v, 1.0, time_s, self.sensor, marker_id,
                         ((u0, v0), (u1, v1), (u2, v2), (u3, v3)), heading, area)


__all__ = ["BLOB_CONFIDENCE", "FALSE_POSITIVE_BODY_M", "DetectionsCamera"]


def cameras_for(mission: Mission, cameras: Mapping[str, CameraModel],
                rng: Callable[[str], random.Random], *, detection_failure: float = 0.0,
                false_positive: float = 0.0) -> dict[str, DetectionsCamera]:
    """Each sensor's :class:`DetectionsCamera`, drawing from ``rng("camera:<sensor>")``.

    A camera reports what the mission's built-in detectors would: markers where it runs
    ``aruco``, blobs where it runs ``blob`` (both for a sensor with neither), at the marker
    size its ``aruco_scale`` localizer declares.
    """
    side = _marker_side(mission)
    out: dict[str, DetectionsCamera] = {}
    for name, sensor in mission.sensors.items():
        kinds = {r.name for r in sensor.detectors}
        out[name] = DetectionsCamera(
            name, cameras[name], rng(f"camera:{name}"),
            detection_failure=detection_failure, false_positive=false_positive,
            marker_side_m=side, markers="aruco" in kinds or not kinds - {"blob"},
            blobs="blob" in kinds or not kinds - {"aruco"})
    return out


def _marker_side(mission: Mission) -> float:
    """The marker side the mission's aruco_scale localizer names, else 0.3 m."""
    for sensor in mission.sensors:
        for ref in mission.localizers_for(sensor):
            if ref.name == "aruco_scale" and "marker_size" in ref.params:
                return float(ref.params["marker_size"])
    return 0.3
