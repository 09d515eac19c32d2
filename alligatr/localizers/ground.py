"""The localizers' mathematics: rays from pixels to the ground plane, and their covariance.

Vectorized with numpy over every detection of a frame; the plugin classes in
:mod:`alligatr.localizers.pinhole` and :mod:`alligatr.localizers.aruco_scale` import this
module only when they locate, so that ``validate`` can build them without numpy.

Frames are those of :mod:`alligatr.camera`: pixels -> normalized image coordinates (after
undistortion) -> the camera frame (OpenCV: x along ``u``, y along ``v``, z out of the lens) ->
the body's FRD frame (through the mount) -> ENU (through roll, pitch and yaw). A ray's
direction ``d`` in ENU meets the ground plane ``z = 0`` from the camera at height ``h`` at
``C + h * g`` with ``g = (d_x, d_y) / -d_z``, the *ground offset per metre of height*.
Everything here is built on ``g`` and its Jacobians with respect to the pixel and to the
attitude (central differences, vectorized over detections: the undistortion of every stepped
pixel is one OpenCV call).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from alligatr.api import Detection, Observation, VehicleAttitude
from alligatr.camera import CameraModel, as_camera

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: Rays that meet the ground farther out than this many times the camera's height (about 5.7
#: degrees above the horizon) are dropped: there the flat-ground model and the attitude's error
#: dominate, and a wrong point is worse than none.
MAX_RANGE_RATIO = 10.0
# Central-difference steps. The ground offset is smooth in both; these are small enough that
# the truncation error (relative, ~step^2) is negligible and large enough that the converged
# undistortion (1e-10 px) and float64 rounding do not show.
_STEP_PX = 0.05
_STEP_RAD = 1e-5


class GroundOffsets(NamedTuple):
    """Rays from pixels to the ground, per metre of camera height.

    Attributes:
        offset: ``M x 2`` ground offsets ``g`` (east, north) per metre of height.
        jac_pixel: ``M x 2 x 2``, ``d g / d (u, v)``, per pixel.
        jac_attitude: ``M x 2 x 3``, ``d g / d (roll, pitch, yaw)``, per radian.
        ok: ``M`` booleans: finite, the ray points down, and it meets the ground within
            :data:`MAX_RANGE_RATIO` heights.
    """

    offset: FloatArray
    jac_pixel: FloatArray
    jac_attitude: FloatArray
    ok: BoolArray


@dataclass(frozen=True)
class GroundPoints:
    """Points a localizer placed, with their covariance.

    Attributes:
        xy_m: ``N x 2`` (east, north) in the field frame, metres; NaN where not ``ok``.
        covariance_m2: ``N x 2 x 2`` covariances, symmetric positive semi-definite.
        ok: ``N`` booleans: the detection could be placed.
        altitude_error_m: ``N x 2``, the displacement for a one-sigma altimeter error (its
            outer product is part of ``covariance_m2``); zeros when the altimeter is not used.
    """

    xy_m: FloatArray
    covariance_m2: FloatArray
    ok: BoolArray
    altitude_error_m: FloatArray


def _offsets(normalized: FloatArray, rotation: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``g`` and ``d_z`` for normalized image points under camera-to-ENU rotations, broadcast."""
    rays = np.concatenate([normalized, np.ones((*normalized.shape[:-1], 1))], axis=-1)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # checked by the caller
        d = np.einsum("...ij,...j->...i", rotation, rays)
        g = d[..., :2] / -d[..., 2:3]
    return g, d[..., 2]


def ground_offsets(pixels_px: npt.ArrayLike, roll_rad: float, pitch_rad: float,
                   yaw_rad: float, camera: CameraModel) -> GroundOffsets:
    """Exact ray-ground offsets of pixels and their Jacobians, vectorized.

    The full rotation is used (mount, then roll, pitch and yaw; :mod:`alligatr.camera`), and
    the pixel is undistorted with the camera's model first.

    Args:
        pixels_px: ``M x 2`` pixel coordinates; rows that are not finite come back not ok.
        roll_rad: The body's aerospace roll (positive: right wing down).
        pitch_rad: The body's aerospace pitch (positive: nose up).
        yaw_rad: The body's heading from east, counter-clockwise (ENU).
        camera: The camera that took them.
    """
    pix = np.asarray(pixels_px, dtype=np.float64).reshape(-1, 2)
    m = pix.shape[0]
    steps = np.array([[0.0, 0.0], [_STEP_PX, 0.0], [-_STEP_PX, 0.0], [0.0, _STEP_PX],
                      [0.0, -_STEP_PX]])
    stepped = (pix[None, :, :] + steps[:, None, :]).reshape(-1, 2)
    normalized = camera.undistort(stepped).reshape(5, m, 2)
    # One rotation for the pixel steps, six for the attitude steps (+/- each angle).
    e = _STEP_RAD
    delta = np.array([[0, 0, 0], [e, 0, 0], [-e, 0, 0], [0, e, 0], [0, -e, 0], [0, 0, e],
                      [0, 0, -e]])
    angles = np.array([roll_rad, pitch_rad, yaw_rad]) + delta
    rotations = camera.camera_to_enu(angles[:, 0], angles[:, 1], angles[:, 2])
    g_pix, dz_pix = _offsets(normalized, rotations[0])
    g_att, dz_att = _offsets(normalized[0][None], rotations[1:, None])
    # A ray parallel to the ground gives an infinite offset, and differences of infinities
    # are NaN: such rows are not ok, and must not warn on the way.
    with np.errstate(invalid="ignore", over="ignore"):
        g = g_pix[0]
        jac_pixel = np.stack([(g_pix[1] - g_pix[2]), (g_pix[3] - g_pix[4])], axis=-1) / (
            2.0 * _STEP_PX)
        jac_attitude = np.stack([g_att[0] - g_att[1], g_att[2] - g_att[3],
                                 g_att[4] - g_att[5]], axis=-1) / (2.0 * e)
        ok = ((dz_pix < 0.0).all(axis=0) & (dz_att < 0.0).all(axis=0)
              & np.isfinite(jac_pixel).all(axis=(1, 2))
              & np.isfinite(jac_attitude).all(axis=(1, 2)) & np.isfinite(g).all(axis=1))
        ok &= np.where(ok, np.hypot(g[:, 0], g[:, 1]), np.inf) <= MAX_RANGE_RATIO
    # Rows that are not ok carry zeros, so that arithmetic on them stays quiet downstream.
    return GroundOffsets(np.where(ok[:, None], g, 0.0),
                         np.where(ok[:, None, None], jac_pixel, 0.0),
                         np.where(ok[:, None, None], jac_attitude, 0.0), ok)


def _outer(a: FloatArray) -> FloatArray:
    """``a @ a^T`` over the leading axes."""
    out: FloatArray = np.einsum("...ik,...jk->...ij", a, a)
    return out


def _symmetric(c: FloatArray) -> FloatArray:
    out: FloatArray = 0.5 * (c + np.swapaxes(c, -1, -2))
    return out


def pose_is_usable(pose: VehicleAttitude, *, needs_altitude: bool = True) -> bool:
    """Whether a pose can place anything: finite values, non-negative sigmas, height > 0.

    ``needs_altitude=False`` (the marker-scaled localizer) ignores the altimeter's fields.
    """
    values = [_number(v) for v in (pose.x_m, pose.y_m, pose.roll_rad, pose.pitch_rad,
                                   pose.yaw_rad)]
    sigmas = [_number(pose.attitude_sigma_rad)]
    if needs_altitude:
        values.append(_number(pose.altitude_m))
        sigmas.append(_number(pose.altitude_sigma_m))
    return (all(math.isfinite(v) for v in values + sigmas) and all(s >= 0.0 for s in sigmas)
            and (not needs_altitude or values[-1] > 0.0))


def _empty(n: int) -> GroundPoints:
    return GroundPoints(np.full((n, 2), np.nan), np.full((n, 2, 2), np.nan),
                        np.zeros(n, dtype=bool), np.full((n, 2), np.nan))


def pinhole_points(pixels_px: npt.ArrayLike, pose: VehicleAttitude, camera: CameraModel,
                   pixel_sigma_px: float = 1.0) -> GroundPoints:
    """Exact ray and ground-plane intersection of pixels (the ``pinhole`` localizer).

    The point is ``C + h * g`` with ``C`` the drone's (x, y) and ``h = pose.altitude_m``. Its
    covariance propagates independent errors through the intersection's Jacobian: each pixel
    coordinate with ``pixel_sigma_px``, the height with ``pose.altitude_sigma_m``, and each of
    roll, pitch and yaw with ``pose.attitude_sigma_rad``.

    Args:
        pixels_px: ``N x 2`` detection centroids, pixels.
        pose: The drone at the frame's time; an unusable one places nothing.
        camera: The camera that took the frame.
        pixel_sigma_px: One-sigma error of each pixel coordinate.
    """
    pix = np.asarray(pixels_px, dtype=np.float64).reshape(-1, 2)
    n = pix.shape[0]
    if n == 0 or not pose_is_usable(pose) or not (math.isfinite(pixel_sigma_px)
                                                  and pixel_sigma_px >= 0.0):
        return _empty(n)
    rays = ground_offsets(pix, pose.roll_rad, pose.pitch_rad, pose.yaw_rad, camera)
    h = np.float64(pose.altitude_m)
    g = rays.offset
    # Absurd magnitudes (a height of 1e300 m) overflow to inf here; such rows are dropped below
    # rather than raising or warning. numpy scalars, not floats, so that ** cannot raise.
    with np.errstate(over="ignore", invalid="ignore"):
        xy = np.array([pose.x_m, pose.y_m]) + h * g
        shared = np.float64(pose.altitude_sigma_m) * g  # d(point)/d(height) = g
        cov = (np.float64(pixel_sigma_px) * h) ** 2 * _outer(rays.jac_pixel)
        cov += np.einsum("ni,nj->nij", shared, shared)
        cov += (np.float64(pose.attitude_sigma_rad) * h) ** 2 * _outer(rays.jac_attitude)
        cov = _symmetric(cov)
    ok = (rays.ok & np.isfinite(xy).all(axis=1) & np.isfinite(cov).all(axis=(1, 2))
          & np.isfinite(shared).all(axis=1))
    return GroundPoints(np.where(ok[:, None], xy, np.nan),
                        np.where(ok[:, None, None], cov, np.nan), ok,
                        np.where(ok[:, None], shared, np.nan))


def aruco_points(corners_px: npt.ArrayLike, pose: VehicleAttitude, camera: CameraModel,
                 marker_size_m: float, pixel_sigma_px: float = 1.0) -> GroundPoints:
    """Markers placed with the metric scale of their own size (the ``aruco_scale`` localizer).

    Seed equations 5 to 7 (the mean of the four sides sets the scale) and 10 and 11, done with
    the full camera model and attitude instead of the small-angle ``s = L / dl_avg``: each
    corner's ray gives its ground offset per metre of height ``g_i``; a flat square marker of
    side ``L`` seen from height ``h`` has sides ``h * |g_(i+1) - g_i|``, so the height of the
    marker's plane below the camera is ``h = L / mean_i |g_(i+1) - g_i|`` (exact for a square
    in a horizontal plane, whatever its rotation) and the marker's centre is
    ``C + h * mean_i g_i`` (the mean of the corners on the ground: the true centre, which the
    mean of the corners in the image is not under perspective). The altimeter is not read.

    The covariance propagates ``pixel_sigma_px`` on each of the eight corner coordinates and
    ``pose.attitude_sigma_rad`` on each of roll, pitch and yaw (analytic derivatives of the
    centre in the ``g_i``, chained with their numeric Jacobians).

    Args:
        corners_px: ``N x 4 x 2`` marker corners in order around the marker (OpenCV's);
            markers with a corner that is not finite come back not ok.
        pose: The drone at the frame's time (``altitude_m`` and ``altitude_sigma_m`` unused).
        camera: The camera that took the frame.
        marker_size_m: The marker's side, metres.
        pixel_sigma_px: One-sigma error of each corner coordinate.
    """
    corners = np.asarray(corners_px, dtype=np.float64).reshape(-1, 4, 2)
    n = corners.shape[0]
    if (n == 0 or not pose_is_usable(pose, needs_altitude=False)
            or not (math.isfinite(marker_size_m) and marker_size_m > 0.0)
            or not (math.isfinite(pixel_sigma_px) and pixel_sigma_px >= 0.0)):
        return _empty(n)
    rays = ground_offsets(corners.reshape(-1, 2), pose.roll_rad, pose.pitch_rad,
                          pose.yaw_rad, camera)
    g = rays.offset.reshape(n, 4, 2)
    jac_pixel = rays.jac_pixel.reshape(n, 4, 2, 2)
    jac_attitude = rays.jac_attitude.reshape(n, 4, 2, 3)
    ok = rays.ok.reshape(n, 4).all(axis=1)
    edges = np.roll(g, -1, axis=1) - g  # edge i runs from corner i to corner i + 1
    lengths = np.hypot(edges[..., 0], edges[..., 1])
    ok &= (lengths > 0.0).all(axis=1)
    side = np.where(ok, lengths.mean(axis=1), 1.0)
    units = edges / np.where(lengths > 0.0, lengths, 1.0)[..., None]
    centre = g.mean(axis=1)
    ok &= np.hypot(centre[:, 0], centre[:, 1]) <= MAX_RANGE_RATIO
    # As in pinhole_points: overflow (a marker a fraction of a pixel wide) drops the row.
    with np.errstate(over="ignore", invalid="ignore"):
        height = np.float64(marker_size_m) / side
        xy = np.array([pose.x_m, pose.y_m]) + height[:, None] * centre
        # d side / d g_k = (u_(k-1) - u_k) / 4, with u_i the unit vector along edge i; then
        # d xy / d g_k = (L / side) * I / 4 - (L / side^2) * centre (x) d side / d g_k.
        dside = (np.roll(units, 1, axis=1) - units) / 4.0
        a = (np.eye(2)[None, None] * (height / 4.0)[:, None, None, None]
             - (height / side)[:, None, None, None] * np.einsum("ni,nkj->nkij", centre, dside))
        jac_corners = np.einsum("nkij,nkjl->nkil", a, jac_pixel)  # per corner, per (u, v)
        jac_att = np.einsum("nkij,nkjl->nil", a, jac_attitude)
        cov = np.float64(pixel_sigma_px) ** 2 * _outer(jac_corners).sum(axis=1)
        cov += np.float64(pose.attitude_sigma_rad) ** 2 * _outer(jac_att)
        cov = _symmetric(cov)
    ok &= np.isfinite(xy).all(axis=1) & np.isfinite(cov).all(axis=(1, 2))
    return GroundPoints(np.where(ok[:, None], xy, np.nan),
                        np.where(ok[:, None, None], cov, np.nan), ok,
                        np.where(ok[:, None], np.zeros_like(xy), np.nan))


# --- from detections to observations ---------------------------------------------------------


def _number(value: Any) -> float:
    """``value`` as a float, or NaN if it is not a real number."""
    if type(value) is float:  # the usual case, first
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating,
                                                         np.integer)):
        return math.nan
    return float(value)


def _corners(detection: Detection) -> list[list[float]]:
    """The detection's four corners, NaN if it has none (or not four pairs)."""
    corners = detection.corners_px
    if corners is None:
        return [[math.nan, math.nan]] * 4
    try:
        pairs = [[_number(c[0]), _number(c[1])] for c in corners if len(c) == 2]
    except TypeError:
        return [[math.nan, math.nan]] * 4
    return pairs if len(pairs) == 4 and len(corners) == 4 else [[math.nan, math.nan]] * 4


def _observations(detections: Sequence[Detection], points: GroundPoints,
                  source: str) -> list[Observation]:
    index = np.flatnonzero(points.ok)
    xy = points.xy_m[index].tolist()  # Python floats in bulk: much faster than item by item
    cov = points.covariance_m2[index].tolist()
    shared = points.altitude_error_m[index].tolist()
    out: list[Observation] = []
    for i, (x, y), ((cxx, cxy), (cyx, cyy)), (sx, sy) in zip(index.tolist(), xy, cov, shared,
                                                             strict=True):
        det = detections[i]
        out.append(Observation(x, y, ((cxx, cxy), (cyx, cyy)), det.time_s, det.sensor,
                               det.marker_id, source, (sx, sy)))
    return out


def locate_pinhole(detections: Sequence[Detection], pose: VehicleAttitude, camera: Any,
                   pixel_sigma_px: float, source: str = "pinhole") -> list[Observation]:
    """:func:`pinhole_points` on detections' centroids; the placed ones as observations."""
    if not detections:
        return []
    model = as_camera(camera)
    pixels = np.array([[_number(d.u_px), _number(d.v_px)] for d in detections])
    return _observations(detections, pinhole_points(pixels, pose, model, pixel_sigma_px),
                         source)


def locate_aruco(detections: Sequence[Detection], pose: VehicleAttitude, camera: Any,
                 marker_size_m: float, pixel_sigma_px: float,
                 source: str = "aruco_scale") -> list[Observation]:
    """:func:`aruco_points` on detections' corners; those without four corners are dropped."""
    if not detections:
        return []
    model = as_camera(camera)
    corners = np.array([_corners(d) for d in detections], dtype=np.float64)
    return _observations(
        detections, aruco_points(corners, pose, model, marker_size_m, pixel_sigma_px), source)


# --- the seed's formula, kept as a test oracle -----------------------------------------------


def seed_ground_point(pixels_px: npt.ArrayLike, pose: VehicleAttitude,
                      camera: CameraModel) -> FloatArray:
    """The seed's small-angle localization (equations 1 to 4, 8, 9 and 12 to 15).

    Pointing angles ``alpha = atan(x_n)``, ``beta = atan(y_n)`` from the normalized image
    coordinates (equations 1 to 4 and 8 to 9 reduce to this; the pixel is undistorted first,
    the seed's camera having none), the attitude added axis by axis, then the yaw rotation.
    Kept to show what the exact :func:`pinhole_points` improves on, and as its oracle at
    small angles. The camera's mount is ignored (the seed's cameras point straight down).

    Adapted to alligatr's conventions: the seed's ``(x_r, y_r)`` are (right, forward) and its
    ``psi`` is a heading from north (equation 14's matrix is exactly that rotation), and it
    adds roll to the angle across the drone and pitch to the one along it. Here image ``u``
    runs along body x (forward) and ``v`` along body y (right), so pitch goes with ``alpha``
    and roll with ``beta``; a positive aerospace roll (right wing down) swings the optical
    axis to the left, hence ``beta - roll``; and with an ENU yaw from east, equation 14 becomes
    ``forward * (cos yaw, sin yaw) + right * (sin yaw, -cos yaw)``::

        forward = H tan(alpha + pitch)        # eq. 13, along u
        right   = H tan(beta - roll)          # eq. 12, along v
        E = x + forward cos(yaw) + right sin(yaw)
        N = y + forward sin(yaw) - right cos(yaw)     # eqs. 14 and 15

    Returns:
        ``N x 2`` (east, north), metres; not finite where the pose or the pixel is not.
    """
    n = camera.undistort(pixels_px)
    h = pose.altitude_m
    with np.errstate(invalid="ignore", over="ignore"):  # NaN or inf out, as documented
        alpha, beta = np.arctan(n[:, 0]), np.arctan(n[:, 1])
        forward = h * np.tan(alpha + pose.pitch_rad)
        right = h * np.tan(beta - pose.roll_rad)
        cos_y, sin_y = np.cos(pose.yaw_rad), np.sin(pose.yaw_rad)
        out: FloatArray = np.stack([pose.x_m + forward * cos_y + right * sin_y,
                                    pose.y_m + forward * sin_y - right * cos_y], axis=1)
    return out
