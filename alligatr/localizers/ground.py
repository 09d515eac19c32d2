"""The localizers' mathematics: rays from pixels to the ground plane, and their covariance.

Vectorized with numpy over every detection of a frame, or of many frames at once: the pose
is either one :class:`~alligatr.api.VehicleAttitude` for all the rows or a *pose table*, one
row of :data:`POSE_FIELDS` per pixel or marker (:func:`pose_table`), so that the frames of a
planner tick, each with its own pose, are placed in one pass
(:func:`locate_pinhole_frames`, :func:`locate_aruco_frames`). The arithmetic is elementwise
row by row, so a row comes out the same whatever else is in the batch. The plugin classes in
:mod:`alligatr.localizers.pinhole` and :mod:`alligatr.localizers.aruco_scale` import this
module only when they locate, so that ``validate`` can build them without numpy.

Frames are those of :mod:`alligatr.camera`: pixels -> normalized image coordinates (after
undistortion) -> the camera frame (OpenCV: x along ``u``, y along ``v``, z out of the lens) ->
the body's FRD frame (through the mount) -> ENU (through roll, pitch and yaw). A ray's
direction ``d`` in ENU meets the ground plane ``z = 0`` from the camera at height ``h`` at
``C + h * g`` with ``g = (d_x, d_y) / -d_z``, the *ground offset per metre of height*.
Everything here is built on ``g`` and its Jacobians with respect to the pixel and to the
attitude (central differences, vectorized over detections: the undistortion of every stepped
pixel is one OpenCV call, and the rotations of every stepped attitude one
:meth:`~alligatr.camera.CameraModel.camera_to_enu` call).
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple, cast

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
# The eleven rays of each pixel: the pixel and its four steps (+u, -u, +v, -v) under the
# unstepped attitude, then the unstepped pixel under the six attitude steps (+/- roll, pitch,
# yaw). _RAY_PIXEL and _RAY_ATTITUDE pick each ray's pixel and attitude from the steps below;
# rays 2k + 1 and 2k + 2 are the central difference of the k-th variable (u, v, roll, pitch,
# yaw), whose step is _DIVISORS[k] / 2.
_PIXEL_STEPS = np.array([[0.0, 0.0], [_STEP_PX, 0.0], [-_STEP_PX, 0.0], [0.0, _STEP_PX],
                         [0.0, -_STEP_PX]])
_ATTITUDE_STEPS = np.array([[0.0, 0.0, 0.0], [_STEP_RAD, 0.0, 0.0], [-_STEP_RAD, 0.0, 0.0],
                            [0.0, _STEP_RAD, 0.0], [0.0, -_STEP_RAD, 0.0],
                            [0.0, 0.0, _STEP_RAD], [0.0, 0.0, -_STEP_RAD]])
_RAY_PIXEL = np.array([0, 1, 2, 3, 4, 0, 0, 0, 0, 0, 0])
_RAY_ATTITUDE = np.array([0, 0, 0, 0, 0, 1, 2, 3, 4, 5, 6])
_DIVISORS = np.array([2.0 * _STEP_PX] * 2 + [2.0 * _STEP_RAD] * 3)
# A marker's corners, each one's successor and predecessor around it.
_NEXT = np.array([1, 2, 3, 0])
_PREV = np.array([3, 0, 1, 2])
# Reductions called as ufuncs: ndarray.all and np.sum go through Python wrappers that cost
# more than the reduction itself on a frame's few rows.
_all = np.logical_and.reduce
_sum = np.add.reduce

#: The columns of a pose table (:func:`pose_table`): :class:`~alligatr.api.VehicleAttitude`'s
#: fields, in its order.
POSE_FIELDS = ("x_m", "y_m", "altitude_m", "roll_rad", "pitch_rad", "yaw_rad",
               "altitude_sigma_m", "attitude_sigma_rad")
_X, _Y, _ALTITUDE, _ROLL, _PITCH, _YAW, _ALTITUDE_SIGMA, _ATTITUDE_SIGMA = range(8)


class GroundOffsets(NamedTuple):
    """Rays from pixels to the ground, per metre of camera height.

    ``...`` is the pixels' leading shape (``M`` for ``M x 2`` pixels).

    Attributes:
        offset: ``... x 2`` ground offsets ``g`` (east, north) per metre of height.
        jac_pixel: ``... x 2 x 2``, ``d g / d (u, v)``, per pixel.
        jac_attitude: ``... x 2 x 3``, ``d g / d (roll, pitch, yaw)``, per radian.
        ok: ``...`` booleans: finite, the ray points down, and it meets the ground within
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


_STEPS: dict[int, tuple[FloatArray, FloatArray, FloatArray, tuple[int, ...]]] = {}


def _steps(nd: int) -> tuple[FloatArray, FloatArray, FloatArray, tuple[int, ...]]:
    """The steps and divisors shaped for pixels with ``nd`` leading axes.

    Also the axes that bring the last one (the six columns of :func:`_rays`) first.
    """
    found = _STEPS.get(nd)
    if found is None:
        ones = (1,) * nd
        found = _STEPS[nd] = (_PIXEL_STEPS.reshape(5, *ones, 2),
                              _ATTITUDE_STEPS.reshape(7, *ones, 3),
                              _DIVISORS.reshape(5, *ones, 1), (nd + 1, *range(nd + 1)))
    return found


def _rays(pix: FloatArray, attitude: FloatArray,
          camera: CameraModel) -> tuple[FloatArray, BoolArray]:
    """The ground offsets of pixels and their Jacobians, packed; call under ``np.errstate``.

    Args:
        pix: ``... x 2`` pixels.
        attitude: ``... x 3`` (roll, pitch, yaw), broadcasting against the pixels' ``...``.
        camera: The camera.

    Returns:
        ``... x 2 x 6``: per ground axis, ``g`` then its derivatives in u, v, roll, pitch and
        yaw (zeros where not ok); and the ``...`` ok booleans of :class:`GroundOffsets`.
    """
    lead = pix.shape[:-1]
    nd = len(lead)
    pixel_steps, attitude_steps, divisors, columns_first = _steps(nd)
    stepped = pix + pixel_steps
    normalized = camera.undistort(stepped.reshape(-1, 2)).reshape(stepped.shape)
    # Each row of attitudes is rotated once (a marker's four corners share one), in one flat
    # call: camera_to_enu is elementwise, so a row's rotation does not depend on the others.
    angles = attitude.reshape(*(1,) * (nd + 1 - attitude.ndim), *attitude.shape) + attitude_steps
    flat = angles.reshape(-1, 3)
    rotations = camera.camera_to_enu(flat[:, 0], flat[:, 1], flat[:, 2]).reshape(
        *angles.shape, 3)
    n = normalized[_RAY_PIXEL]        # 11 x ... x 2
    r = rotations[_RAY_ATTITUDE]      # 11 x (broadcasting ...) x 3 x 3
    # d = R @ (x_n, y_n, 1), elementwise rather than einsum so that a row's arithmetic is the
    # same in any batch; summed (x + 1) + y, the order in which numpy's einsum (which this
    # replaced) sums it here, so that the results stay the same to the bit.
    d = (r[..., 0] * n[..., 0:1] + r[..., 2]) + r[..., 1] * n[..., 1:2]
    g = d[..., :2] / -d[..., 2:3]
    out = np.empty((*lead, 2, 6))
    by_column = out.transpose(columns_first)  # a view: 6 x ... x 2
    by_column[0] = g[0]
    # A ray parallel to the ground gives an infinite offset, and differences of infinities
    # are NaN: such rows are not ok (the caller ignores the warnings).
    np.subtract(g[1::2], g[2::2], out=by_column[1:])
    by_column[1:] /= divisors
    ok = _all(d[..., 2] < 0.0, axis=0)
    ok &= _all(np.isfinite(out.reshape(*lead, 12)), axis=-1)
    ok &= np.hypot(out[..., 0, 0], out[..., 1, 0]) <= MAX_RANGE_RATIO
    # Rows that are not ok carry zeros, so that arithmetic on them stays quiet downstream.
    if not _all(ok, axis=None):
        out[~ok] = 0.0
    return out, ok


def ground_offsets(pixels_px: npt.ArrayLike, roll_rad: npt.ArrayLike, pitch_rad: npt.ArrayLike,
                   yaw_rad: npt.ArrayLike, camera: CameraModel) -> GroundOffsets:
    """Exact ray-ground offsets of pixels and their Jacobians, vectorized.

    The full rotation is used (mount, then roll, pitch and yaw; :mod:`alligatr.camera`), and
    the pixel is undistorted with the camera's model first.

    Args:
        pixels_px: ``M x 2`` pixel coordinates (or ``... x 2``: the result has the same leading
            shape; a flat sequence is read as ``M x 2``); rows that are not finite come back
            not ok.
        roll_rad: The body's aerospace roll (positive: right wing down): one float for every
            pixel, or an array broadcasting against the pixels' leading shape (``M``: one per
            pixel).
        pitch_rad: The body's aerospace pitch (positive: nose up); likewise.
        yaw_rad: The body's heading from east, counter-clockwise (ENU); likewise.
        camera: The camera that took them.

    Raises:
        ValueError: Angles that do not broadcast against the pixels' leading shape.
    """
    pix = np.asarray(pixels_px, dtype=np.float64)
    if pix.ndim < 2:
        pix = pix.reshape(-1, 2)
    attitude = np.stack(np.broadcast_arrays(np.asarray(roll_rad, dtype=np.float64),
                                            np.asarray(pitch_rad, dtype=np.float64),
                                            np.asarray(yaw_rad, dtype=np.float64)), axis=-1)
    if np.broadcast_shapes(attitude.shape[:-1], pix.shape[:-1]) != pix.shape[:-1]:
        raise ValueError(f"attitudes of shape {attitude.shape[:-1]} do not broadcast against "
                         f"pixels of shape {pix.shape[:-1]}")
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        out, ok = _rays(pix, attitude, camera)
    return GroundOffsets(out[..., 0], out[..., 1:3], out[..., 3:], ok)


# --- poses -----------------------------------------------------------------------------------


def _number(value: Any) -> float:
    """``value`` as a float, or NaN if it is not a real number."""
    if type(value) is float:  # the usual case, first
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating,
                                                         np.integer)):
        return math.nan
    return float(value)


_pose_fields = operator.attrgetter(*POSE_FIELDS)


def _pose_row(pose: VehicleAttitude) -> tuple[float, ...]:
    """The pose's :data:`POSE_FIELDS` as floats, NaN for those that are not real numbers."""
    row: tuple[Any, ...] = _pose_fields(pose)
    for value in row:
        if type(value) is not float:  # floats, the usual case, are taken as they are
            return tuple(map(_number, row))
    return row


def _row_is_usable(row: tuple[float, ...], needs_altitude: bool) -> bool:
    x, y, altitude, roll, pitch, yaw, altitude_sigma, attitude_sigma = row
    if needs_altitude:
        return (all(map(math.isfinite, row)) and attitude_sigma >= 0.0
                and altitude_sigma >= 0.0 and altitude > 0.0)
    return (all(map(math.isfinite, (x, y, roll, pitch, yaw, attitude_sigma)))
            and attitude_sigma >= 0.0)


def pose_is_usable(pose: VehicleAttitude, *, needs_altitude: bool = True) -> bool:
    """Whether a pose can place anything: finite values, non-negative sigmas, height > 0.

    ``needs_altitude=False`` (the marker-scaled localizer) ignores the altimeter's fields.
    """
    return _row_is_usable(_pose_row(pose), needs_altitude)


def pose_table(poses: Sequence[VehicleAttitude]) -> FloatArray:
    """Poses as a table, one row of :data:`POSE_FIELDS` per pose (``N x 8`` float64).

    Fields that are not real numbers are NaN. :func:`pinhole_points` and :func:`aruco_points`
    take such a table in place of one pose, a row per pixel or marker.
    """
    out: FloatArray = np.array([_pose_row(p) for p in poses], dtype=np.float64).reshape(-1, 8)
    return out


def rows_are_usable(table: npt.ArrayLike, *, needs_altitude: bool = True) -> BoolArray:
    """:func:`pose_is_usable` for each row of a pose table, vectorized."""
    t = np.asarray(table, dtype=np.float64).reshape(-1, 8)
    if needs_altitude:
        usable: BoolArray = (np.isfinite(t).all(axis=1) & (t[:, _ALTITUDE] > 0.0)
                             & (t[:, _ALTITUDE_SIGMA] >= 0.0) & (t[:, _ATTITUDE_SIGMA] >= 0.0))
    else:
        usable = (np.isfinite(t[:, [_X, _Y, _ROLL, _PITCH, _YAW, _ATTITUDE_SIGMA]]).all(axis=1)
                  & (t[:, _ATTITUDE_SIGMA] >= 0.0))
    return usable


def _as_table(pose: VehicleAttitude | npt.ArrayLike, n: int,
              needs_altitude: bool) -> tuple[FloatArray, BoolArray | None] | None:
    """The pose as a table of 1 or ``n`` rows, and which rows are usable (None: all).

    None if it is one pose that cannot place anything.

    Raises:
        ValueError: A table whose rows are neither 1 nor ``n``.
    """
    if isinstance(pose, VehicleAttitude) or hasattr(pose, "roll_rad"):  # or one like it
        row = _pose_row(cast(VehicleAttitude, pose))
        if not _row_is_usable(row, needs_altitude):
            return None
        return np.array([row]), None
    table = np.asarray(pose, dtype=np.float64)
    if table.ndim != 2 or table.shape[1] != 8 or table.shape[0] not in (1, n):
        raise ValueError(f"a pose table must be 1 or {n} rows of {len(POSE_FIELDS)} "
                         f"({', '.join(POSE_FIELDS)}), not {table.shape}")
    return table, rows_are_usable(table, needs_altitude=needs_altitude)


def _sigma_ok(value: float) -> bool:
    return math.isfinite(value) and value >= 0.0


# --- the two localizers ----------------------------------------------------------------------


def _empty(n: int) -> GroundPoints:
    return GroundPoints(np.full((n, 2), np.nan), np.full((n, 2, 2), np.nan),
                        np.zeros(n, dtype=bool), np.full((n, 2), np.nan))


def _unpack(packed: FloatArray, ok: BoolArray) -> GroundPoints:
    """:class:`GroundPoints` from ``N x 2 x 4`` rows of (point, altitude error, covariance)."""
    return GroundPoints(packed[..., 0], packed[..., 2:], ok, packed[..., 1])


def _finish(packed: FloatArray, ok: BoolArray, usable: BoolArray | None) -> BoolArray:
    """Drop rows that are not finite or whose pose is not usable: NaN in ``packed``."""
    ok &= _all(np.isfinite(packed.reshape(-1, 8)), axis=1)
    if usable is not None:
        ok &= usable
    if not _all(ok, axis=None):
        packed[~ok] = np.nan
    return ok


def _pinhole(pix: FloatArray, table: FloatArray, usable: BoolArray | None, camera: CameraModel,
             pixel_sigma_px: float) -> tuple[FloatArray, BoolArray]:
    """:func:`pinhole_points`, packed as :func:`_unpack` reads it; under ``np.errstate``."""
    rays, ok = _rays(pix, table[:, _ROLL:_YAW + 1], camera)  # N x 2 x 6: g, d g / d ...
    h = table[:, _ALTITUDE:_ALTITUDE + 1]
    packed = np.empty((pix.shape[0], 2, 4))
    np.multiply(h, rays[..., 0], out=packed[..., 0])
    packed[..., 0] += table[:, _X:_Y + 1]
    # The point C + h g moves by g per metre of height (scaled by its sigma: the shared
    # altitude error), by h dg/d(u, v) per pixel and by h dg/d(roll, pitch, yaw) per radian.
    # The covariance is the sum of the outer products of those six columns, each with the
    # square of its sigma (the first already scaled): squared before the products, as ever,
    # so that what overflows and is dropped stays the same.
    np.multiply(table[:, _ALTITUDE_SIGMA:_ALTITUDE_SIGMA + 1], rays[..., 0], out=packed[..., 1])
    rays[..., 0] = packed[..., 1]
    weights = np.empty((table.shape[0], 6))
    weights[:, 0] = 1.0
    weights[:, 1:3] = (np.float64(pixel_sigma_px) * h) ** 2
    weights[:, 3:] = (table[:, _ATTITUDE_SIGMA:] * h) ** 2
    _sum(rays[:, :, None, :] * rays[:, None, :, :] * weights[:, None, None, :], axis=-1,
         out=packed[..., 2:])
    return packed, _finish(packed, ok, usable)


def pinhole_points(pixels_px: npt.ArrayLike, pose: VehicleAttitude | npt.ArrayLike,
                   camera: CameraModel, pixel_sigma_px: float = 1.0) -> GroundPoints:
    """Exact ray and ground-plane intersection of pixels (the ``pinhole`` localizer).

    The point is ``C + h * g`` with ``C`` the drone's (x, y) and ``h = pose.altitude_m``. Its
    covariance propagates independent errors through the intersection's Jacobian: each pixel
    coordinate with ``pixel_sigma_px``, the height with ``pose.altitude_sigma_m``, and each of
    roll, pitch and yaw with ``pose.attitude_sigma_rad``.

    Args:
        pixels_px: ``N x 2`` detection centroids, pixels.
        pose: The drone at the frame's time; an unusable one places nothing. Or a pose table
            (:func:`pose_table`) of ``N`` rows, one per pixel (or of one row for all): the
            pixels of many frames at once; a row whose pose is not usable is not placed.
        camera: The camera that took the frame.
        pixel_sigma_px: One-sigma error of each pixel coordinate.

    Raises:
        ValueError: A pose table of the wrong shape.
    """
    pix = np.asarray(pixels_px, dtype=np.float64).reshape(-1, 2)
    n = pix.shape[0]
    poses = _as_table(pose, n, needs_altitude=True)
    if n == 0 or poses is None or not _sigma_ok(pixel_sigma_px):
        return _empty(n)
    # Absurd magnitudes (a height of 1e300 m) overflow to inf; such rows are dropped rather
    # than raising or warning.
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        packed, ok = _pinhole(pix, *poses, camera, pixel_sigma_px)
    return _unpack(packed, ok)


def _aruco(corners: FloatArray, table: FloatArray, usable: BoolArray | None,
           camera: CameraModel, marker_size_m: float,
           pixel_sigma_px: float) -> tuple[FloatArray, BoolArray]:
    """:func:`aruco_points`, packed as :func:`_unpack` reads it; under ``np.errstate``."""
    rays, corner_ok = _rays(corners, table[:, None, _ROLL:_YAW + 1], camera)  # N x 4 x 2 x 6
    g = rays[..., 0]
    jac = rays[..., 1:]  # N x 4 x 2 x 5: per corner, d g / d (u, v, roll, pitch, yaw)
    ok = _all(corner_ok, axis=1)
    edges = g[:, _NEXT] - g  # edge i runs from corner i to corner i + 1
    lengths = np.hypot(edges[..., 0], edges[..., 1])
    positive = lengths > 0.0
    ok &= _all(positive, axis=1)
    side = np.where(ok, _sum(lengths, axis=1) / 4.0, 1.0)
    units = edges / np.where(positive, lengths, 1.0)[..., None]
    centre = _sum(g, axis=1) / 4.0
    ok &= np.hypot(centre[:, 0], centre[:, 1]) <= MAX_RANGE_RATIO
    height = np.float64(marker_size_m) / side
    packed = np.empty((corners.shape[0], 2, 4))
    np.multiply(height[:, None], centre, out=packed[..., 0])
    packed[..., 0] += table[:, _X:_Y + 1]
    packed[..., 1] = 0.0
    # d side / d g_k = (u_(k-1) - u_k) / 4, with u_i the unit vector along edge i; then
    # d xy / d g_k = (L / side) * I / 4 - (L / side^2) * centre (x) d side / d g_k, applied
    # here to d g_k / d (u, v, roll, pitch, yaw).
    dside = (units[:, _PREV] - units) / 4.0
    along = dside[..., 0:1] * jac[..., 0, :] + dside[..., 1:2] * jac[..., 1, :]  # N x 4 x 5
    spread = (height / side)[:, None] * centre
    per_corner = ((height / 4.0)[:, None, None, None] * jac
                  - spread[:, None, :, None] * along[:, :, None, :])
    # The pixel errors are independent corner by corner; the attitude is one error for all
    # four, so its columns add up over the corners.
    pixel = per_corner[..., :2]                  # N x 4 x 2 x 2
    attitude = _sum(per_corner[..., 2:], axis=1)   # N x 2 x 3
    cov = packed[..., 2:]
    _sum(pixel[:, :, :, None, :] * pixel[:, :, None, :, :], axis=(1, 4), out=cov)
    cov *= np.float64(pixel_sigma_px) ** 2
    cov += (table[:, _ATTITUDE_SIGMA:, None] ** 2
            * _sum(attitude[:, :, None, :] * attitude[:, None, :, :], axis=-1))
    return packed, _finish(packed, ok, usable)


def aruco_points(corners_px: npt.ArrayLike, pose: VehicleAttitude | npt.ArrayLike,
                 camera: CameraModel, marker_size_m: float,
                 pixel_sigma_px: float = 1.0) -> GroundPoints:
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
            Or a pose table (:func:`pose_table`) of ``N`` rows, one per marker (or of one row
            for all); a row whose pose is not usable is not placed.
        camera: The camera that took the frame.
        marker_size_m: The marker's side, metres.
        pixel_sigma_px: One-sigma error of each corner coordinate.

    Raises:
        ValueError: A pose table of the wrong shape.
    """
    corners = np.asarray(corners_px, dtype=np.float64).reshape(-1, 4, 2)
    n = corners.shape[0]
    poses = _as_table(pose, n, needs_altitude=False)
    if (n == 0 or poses is None or not (math.isfinite(marker_size_m) and marker_size_m > 0.0)
            or not _sigma_ok(pixel_sigma_px)):
        return _empty(n)
    # As in pinhole_points: overflow (a marker a fraction of a pixel wide) drops the row.
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        packed, ok = _aruco(corners, *poses, camera, marker_size_m, pixel_sigma_px)
    return _unpack(packed, ok)


# --- from detections to observations ---------------------------------------------------------


_NO_CORNERS = ((math.nan, math.nan),) * 4


def _corners(detection: Detection) -> Sequence[Sequence[float]]:
    """The detection's four corners, NaN if it has none (or not four pairs)."""
    corners = detection.corners_px
    if corners is None:
        return _NO_CORNERS
    try:
        pairs = [(_number(c[0]), _number(c[1])) for c in corners if len(c) == 2]
    except TypeError:
        return _NO_CORNERS
    return pairs if len(pairs) == 4 and len(corners) == 4 else _NO_CORNERS


Frames = Sequence[tuple[Sequence[Detection], VehicleAttitude]]


class _Batch:
    """The detections of the frames whose pose is usable, in order, with a pose table.

    Attributes:
        detections: Those frames' detections, one after another.
        owner: The index of each one's frame.
        table: Its pose, one row per detection (one row for all if there is one frame).
        size: The number of frames.
    """

    def __init__(self, frames: Frames, needs_altitude: bool) -> None:
        self.size = len(frames)
        self.detections: list[Detection] = []
        self.owner: list[int] = []
        rows: list[tuple[float, ...]] = []
        counts: list[int] = []
        for k, (detections, pose) in enumerate(frames):
            if not detections:
                continue
            row = _pose_row(pose)
            if not _row_is_usable(row, needs_altitude):
                continue
            self.detections.extend(detections)
            self.owner.extend([k] * len(detections))
            rows.append(row)
            counts.append(len(detections))
        self.table = (np.array(rows) if len(rows) == 1
                      else np.repeat(np.array(rows).reshape(-1, 8), counts, axis=0))

    def empty(self) -> list[list[Observation]]:
        return [[] for _ in range(self.size)]

    def observations(self, packed: FloatArray, ok: BoolArray,
                     source: str) -> list[list[Observation]]:
        """The placed rows as observations, frame by frame, in the detections' order."""
        out = self.empty()
        if _all(ok, axis=None):
            index: Sequence[int] = range(len(ok))
            rows = packed.tolist()  # Python floats in bulk: much faster than item by item
        else:
            placed = ok.nonzero()[0]
            index = placed.tolist()
            rows = packed[placed].tolist()
        detections, owner = self.detections, self.owner
        for i, ((x, sx, cxx, cxy), (y, sy, cyx, cyy)) in zip(index, rows, strict=True):
            det = detections[i]
            out[owner[i]].append(Observation(x, y, ((cxx, cxy), (cyx, cyy)), det.time_s,
                                             det.sensor, det.marker_id, source, (sx, sy)))
        return out


def _has_detections(frames: Frames) -> bool:
    return any(len(detections) for detections, _ in frames)


def locate_pinhole_frames(frames: Frames, camera: Any, pixel_sigma_px: float,
                          source: str = "pinhole") -> list[list[Observation]]:
    """:func:`locate_pinhole` on each ``(detections, pose)`` frame, all in one pass.

    Frame by frame the same observations as :func:`locate_pinhole` (the arithmetic is row by
    row), with one numpy pass over every frame's detections instead of one per frame.
    """
    if not _has_detections(frames):
        return [[] for _ in frames]
    model = as_camera(camera)
    batch = _Batch(frames, needs_altitude=True)
    if not batch.detections or not _sigma_ok(pixel_sigma_px):
        return batch.empty()
    pixels = np.array([(_number(d.u_px), _number(d.v_px)) for d in batch.detections])
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        packed, ok = _pinhole(pixels, batch.table, None, model, pixel_sigma_px)
    return batch.observations(packed, ok, source)


def locate_pinhole(detections: Sequence[Detection], pose: VehicleAttitude, camera: Any,
                   pixel_sigma_px: float, source: str = "pinhole") -> list[Observation]:
    """:func:`pinhole_points` on detections' centroids; the placed ones as observations."""
    if not detections:
        return []
    return locate_pinhole_frames(((detections, pose),), camera, pixel_sigma_px, source)[0]


def locate_aruco_frames(frames: Frames, camera: Any, marker_size_m: float,
                        pixel_sigma_px: float,
                        source: str = "aruco_scale") -> list[list[Observation]]:
    """:func:`locate_aruco` on each ``(detections, pose)`` frame, all in one pass.

    Frame by frame the same observations as :func:`locate_aruco` (the arithmetic is row by
    row), with one numpy pass over every frame's detections instead of one per frame.
    """
    if not _has_detections(frames):
        return [[] for _ in frames]
    model = as_camera(camera)
    batch = _Batch(frames, needs_altitude=False)
    if (not batch.detections or not (math.isfinite(marker_size_m) and marker_size_m > 0.0)
            or not _sigma_ok(pixel_sigma_px)):
        return batch.empty()
    corners = np.array([_corners(d) for d in batch.detections], dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        packed, ok = _aruco(corners, batch.table, None, model, marker_size_m, pixel_sigma_px)
    return batch.observations(packed, ok, source)


def locate_aruco(detections: Sequence[Detection], pose: VehicleAttitude, camera: Any,
                 marker_size_m: float, pixel_sigma_px: float,
                 source: str = "aruco_scale") -> list[Observation]:
    """:func:`aruco_points` on detections' corners; those without four corners are dropped."""
    if not detections:
        return []
    return locate_aruco_frames(((detections, pose),), camera, marker_size_m, pixel_sigma_px,
                               source)[0]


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
