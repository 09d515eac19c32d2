"""The localizers' mathematics: detections placed on the ground plane, with their covariance.

Vectorized with numpy over every detection of a frame, or of many frames at once: the pose is
either one :class:`~alligatr.api.VehicleAttitude` for all the rows or a *pose table*, one row
of :data:`POSE_FIELDS` per pixel or marker (:func:`pose_table`), so that the frames of a
planner tick, each with its own pose, are placed in one pass (:func:`locate_pinhole_frames`,
:func:`locate_aruco_frames`). The arithmetic is elementwise row by row, so a row comes out the
same whatever else is in the batch. The plugin classes in
:mod:`alligatr.perception.localizers.pinhole` and
:mod:`alligatr.perception.localizers.aruco_scale` import this module only when they locate, so
that ``validate`` can build them without numpy.

Both localizers are built on the rays of :mod:`alligatr.perception.localizers.rays`: each
pixel's ground offset per metre of height ``g`` and its analytic Jacobians (:func:`_rays`),
whose frames and component-first layout of arrays they share. The two stay in one module of
some 500 lines because they share every other step: the pose table, the packed ``8 x N``
result and its checks, and the batch that turns frames of detections into observations.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import chain
from typing import Any, cast

import numpy as np
import numpy.typing as npt

from alligatr.api import Detection, Observation, VehicleAttitude
from alligatr.perception.camera import CameraModel, as_camera
from alligatr.perception.localizers.rays import MAX_RANGE_RATIO, _rays

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

# A marker's corners, each one's successor and predecessor around it.
_NEXT = np.array([1, 2, 3, 0])
_PREV = np.array([3, 0, 1, 2])
# The pinhole covariance's weight of each of the six columns of _rays' result, from the rows
# (1, (pixel sigma h)^2, (attitude sigma h)^2).
_WEIGHT_ROWS = np.array([0, 1, 1, 2, 2, 2])
# Reductions called as ufuncs: ndarray.all and np.sum go through Python wrappers that cost
# more than the reduction itself on a frame's few rows. Every sum here runs over one axis,
# either of fewer than eight entries or the first of an array with other axes of two, and
# numpy adds those in order whatever the rest of the array: so a row's result does not
# depend on the rest of the batch.
_all = np.logical_and.reduce
_sum = np.add.reduce

#: The columns of a pose table (:func:`pose_table`): :class:`~alligatr.api.VehicleAttitude`'s
#: fields, in its order.
POSE_FIELDS = ("x_m", "y_m", "altitude_m", "roll_rad", "pitch_rad", "yaw_rad",
               "altitude_sigma_m", "attitude_sigma_rad")
_X, _Y, _ALTITUDE, _ROLL, _PITCH, _YAW, _ALTITUDE_SIGMA, _ATTITUDE_SIGMA = range(8)


@dataclass(frozen=True)
class GroundPoints:
    """Points a localizer placed, with their covariance.

    Attributes:
        xy_m: ``N x 2`` (east, north) in the field frame, metres; NaN where not ``ok``.
        covariance_m2: ``N x 2 x 2`` covariances, symmetric positive semi-definite.
        ok: ``N`` booleans: the detection could be placed.
        altitude_error_m: ``N x 2``, the displacement for a one-sigma altimeter error (its
            outer product is part of ``covariance_m2``); zeros when the altimeter is not used.
        heading_rad: ``N`` headings of the markers on the ground (ENU, from east,
            counter-clockwise: :attr:`~alligatr.api.Observation.heading_rad`), NaN where not
            ``ok``; None for points that have none (pinhole).
    """

    xy_m: FloatArray
    covariance_m2: FloatArray
    ok: BoolArray
    altitude_error_m: FloatArray
    heading_rad: FloatArray | None = None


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


def _all_finite(values: Sequence[float]) -> bool:
    # A sum that is finite has no NaN or infinity in it (one that is not may have overflowed).
    return math.isfinite(sum(values)) or all(map(math.isfinite, values))


def _row_is_usable(row: tuple[float, ...], needs_altitude: bool) -> bool:
    x, y, altitude, roll, pitch, yaw, altitude_sigma, attitude_sigma = row
    if needs_altitude:
        return (_all_finite(row) and attitude_sigma >= 0.0 and altitude_sigma >= 0.0
                and altitude > 0.0)
    return ((math.isfinite(sum(row)) or _all_finite((x, y, roll, pitch, yaw, attitude_sigma)))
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


# A packed result is 8 x N: the point (x, y), the altitude error (x, y), then the covariance
# row by row (xx, xy, yx, yy); its transpose's rows are what an Observation is built from.


def _unpack(packed: FloatArray, ok: BoolArray,
            heading: FloatArray | None = None) -> GroundPoints:
    """:class:`GroundPoints` from a packed ``8 x N`` result (and the markers' headings)."""
    if heading is not None and not _all(ok, axis=None):
        heading[~ok] = np.nan
    return GroundPoints(packed[0:2].T, packed[4:].T.reshape(-1, 2, 2), ok, packed[2:4].T,
                        heading)


def _finish(packed: FloatArray, ok: BoolArray, usable: BoolArray | None) -> BoolArray:
    """Drop rows that are not finite or whose pose is not usable: NaN in ``packed``.

    Derivatives that are not finite show here: they make the covariance NaN or infinite.
    """
    ok &= _all(np.isfinite(packed), axis=0)
    if usable is not None:
        ok &= usable
    if not _all(ok, axis=None):
        packed[:, ~ok] = np.nan
    return ok


def _pinhole(pix: FloatArray, table: FloatArray, usable: BoolArray | None, camera: CameraModel,
             pixel_sigma_px: float) -> tuple[FloatArray, BoolArray]:
    """:func:`pinhole_points`, packed (``8 x N``, :func:`_unpack`); under ``np.errstate``."""
    n = pix.shape[0]
    rays, ok = _rays(pix.T, table[:, _ROLL:_YAW + 1].T, camera)  # 6 x 2 x N: g, d g / d ...
    h = table[:, _ALTITUDE]
    g = rays[0]
    packed = np.empty((8, n))
    np.multiply(h, g, out=packed[0:2])
    packed[0:2] += table[:, _X:_Y + 1].T
    # The point C + h g moves by g per metre of height (scaled by its sigma: the shared
    # altitude error), by h dg/d(u, v) per pixel and by h dg/d(roll, pitch, yaw) per radian.
    # The covariance is the sum of the outer products of those six columns, each with the
    # square of its sigma (the first already scaled): squared before the products, as ever,
    # so that what overflows and is dropped stays the same.
    np.multiply(table[:, _ALTITUDE_SIGMA], g, out=packed[2:4])
    g[...] = packed[2:4]
    sigmas = np.empty((3, table.shape[0]))  # 1, then the pixel's and the attitude's sigma h
    sigmas[0] = 1.0
    np.multiply(np.float64(pixel_sigma_px), h, out=sigmas[1])
    np.multiply(table[:, _ATTITUDE_SIGMA], h, out=sigmas[2])
    np.square(sigmas, out=sigmas)
    products = rays[:, :, None] * rays[:, None]  # 6 x 2 x 2 x N
    products *= sigmas.take(_WEIGHT_ROWS, axis=0)[:, None, None]
    _sum(products, axis=0, out=packed[4:].reshape(2, 2, n))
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
           pixel_sigma_px: float) -> tuple[FloatArray, BoolArray, FloatArray]:
    """:func:`aruco_points`, packed (``8 x N``, :func:`_unpack`), and the markers' headings.

    Call under ``np.errstate``.
    """
    n = corners.shape[0]
    # Corners before markers: 6 x 2 x 4 x N, the markers' poses broadcasting along the last.
    rays, corner_ok = _rays(corners.transpose(2, 1, 0), table[:, _ROLL:_YAW + 1].T, camera)
    g = rays[0]     # 2 x 4 x N
    jac = rays[1:]  # 5 x 2 x 4 x N: per corner, d g / d (u, v, roll, pitch, yaw)
    ok = _all(corner_ok, axis=0)
    edges = g.take(_NEXT, axis=1)  # edge i runs from corner i to corner i + 1
    edges -= g
    lengths = np.hypot(edges[0], edges[1])
    # An edge of no length gives NaN here, and a NaN covariance: the marker is dropped.
    units = edges / lengths
    # The side is the perimeter / 4 and the centre the sum of the corners / 4; dividing by
    # 4 is exact, so it is folded into the factors below (the same numbers to the bit).
    perimeter = _sum(lengths, axis=0)
    corners_sum = _sum(g, axis=1)
    ok &= np.hypot(corners_sum[0], corners_sum[1]) <= 4.0 * MAX_RANGE_RATIO
    height = np.float64(4.0 * marker_size_m) / perimeter  # L / side
    quarter = height / 4.0
    packed = np.empty((8, n))
    np.multiply(quarter, corners_sum, out=packed[0:2])
    packed[0:2] += table[:, _X:_Y + 1].T
    packed[2:4] = 0.0
    # d side / d g_k = (u_(k-1) - u_k) / 4, with u_i the unit vector along edge i; then
    # d xy / d g_k = (L / side) * I / 4 - (L / side^2) * centre (x) d side / d g_k, applied
    # here to d g_k / d (u, v, roll, pitch, yaw). With h = L / side, side = perimeter / 4
    # and centre = sum / 4 that is (h / 4) I - (h / 4 / perimeter) sum (x) (u_(k-1) - u_k).
    dside = units.take(_PREV, axis=1)
    dside -= units
    along = _sum(jac * dside, axis=1)  # 5 x 4 x N
    per_corner = jac * quarter
    per_corner -= ((quarter / perimeter) * corners_sum)[:, None] * along[:, None]
    # The pixel errors are independent corner by corner; the attitude is one error for all
    # four, so its columns add up over the corners. The covariance sums the outer products
    # of the eleven columns, each times its sigma: the eight of the corners' coordinates and
    # the three of the attitude.
    columns = np.empty((11, 2, n))
    np.multiply(per_corner[:2].transpose(0, 2, 1, 3), np.float64(pixel_sigma_px),
                out=columns[:8].reshape(2, 4, 2, n))
    _sum(per_corner[2:], axis=2, out=columns[8:])
    columns[8:] *= table[:, _ATTITUDE_SIGMA]
    _sum(columns[:, :, None] * columns[:, None], axis=0, out=packed[4:].reshape(2, 2, n))
    return packed, _finish(packed, ok, usable), _headings(edges)


def _headings(edges: FloatArray) -> FloatArray:
    """The headings on the ground of markers whose edges there are ``edges`` (``2 x 4 x N``).

    The offsets ``g`` are the corners on the ground up to one scale, the marker's height, so
    directions between them need no height. Corners 0 and 1 are the marker's top (the
    vehicle's front-left and front-right), 2 and 3 its bottom: the sides from bottom to top
    (edges 3 and -1) point to the front, the top and bottom edges from left to right (edges 0
    and -2) to the right, which a quarter turn counter-clockwise takes to the front. Both
    pairs, summed, are the front: ``atan2(front_y + right_x, front_x - right_y)``, ENU.
    """
    front = edges[:, 3] - edges[:, 1]
    right = edges[:, 0] - edges[:, 2]
    heading: FloatArray = np.arctan2(front[1] + right[0], front[0] - right[1])
    return heading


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
    centre in the ``g_i``, chained with theirs, :func:`_rays`).

    Each marker's heading on the ground (:attr:`GroundPoints.heading_rad`) is the direction
    its top edge (corners 0 to 1) faces, from the same corners on the ground
    (:func:`_headings`).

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
        packed, ok, heading = _aruco(corners, *poses, camera, marker_size_m, pixel_sigma_px)
    return _unpack(packed, ok, heading)


# --- from detections to observations ---------------------------------------------------------


_NO_CORNERS = ((math.nan, math.nan),) * 4
_FLOATS = {float}
_uv = operator.attrgetter("u_px", "v_px")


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


def _corner_array(detections: Sequence[Detection]) -> FloatArray:
    """``N x 4 x 2``: each detection's :func:`_corners`.

    In bulk when every detection has four pairs of floats, as the detectors make them.
    """
    found: list[Any] = [d.corners_px for d in detections]
    try:
        pairs = list(chain.from_iterable(found))
        flat = list(chain.from_iterable(pairs))
        in_bulk = (set(map(len, found)) == {4} and set(map(len, pairs)) == {2}
                   and set(map(type, flat)) == _FLOATS)
    except TypeError:  # a detection without corners, or with something else
        in_bulk = False
    if in_bulk:
        return np.array(flat).reshape(-1, 4, 2)
    return np.array([_corners(d) for d in detections], dtype=np.float64)


def _pixels(detections: Sequence[Detection]) -> FloatArray:
    """``N x 2``: each detection's centroid, NaN where a coordinate is not a real number."""
    flat = list(chain.from_iterable(map(_uv, detections)))
    if set(map(type, flat)) == _FLOATS:  # the usual case, in bulk
        return np.array(flat).reshape(-1, 2)
    return np.array([_number(value) for value in flat]).reshape(-1, 2)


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
            count = len(detections)
            self.owner.extend([k] * count)
            rows.append(row)
            counts.append(count)
        table = np.fromiter(chain.from_iterable(rows), np.float64, 8 * len(rows)).reshape(-1, 8)
        # One row per detection: repeated for frames of several, not when there is one frame.
        self.table = (table if len(rows) in (1, len(self.detections))
                      else np.repeat(table, counts, axis=0))

    def empty(self) -> list[list[Observation]]:
        return [[] for _ in range(self.size)]

    def observations(self, packed: FloatArray, ok: BoolArray, source: str,
                     heading: FloatArray | None = None) -> list[list[Observation]]:
        """The placed rows as observations, frame by frame, in the detections' order.

        ``heading`` gives each row's heading on the ground; without it, they have none.
        """
        out = self.empty()
        headings = [None] * len(self.detections) if heading is None else heading.tolist()
        # Python floats in bulk: much faster than item by item.
        for det, k, placed, (x, y, sx, sy, cxx, cxy, cyx, cyy), towards in zip(
                self.detections, self.owner, ok.tolist(), packed.T.tolist(), headings,
                strict=True):
            if placed:
                out[k].append(Observation(x, y, ((cxx, cxy), (cyx, cyy)), det.time_s,
                                          det.sensor, det.marker_id, source, (sx, sy),
                                          towards))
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
    pixels = _pixels(batch.detections)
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
    corners = _corner_array(batch.detections)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        packed, ok, heading = _aruco(corners, batch.table, None, model, marker_size_m,
                                     pixel_sigma_px)
    return batch.observations(packed, ok, source, heading)


def locate_aruco(detections: Sequence[Detection], pose: VehicleAttitude, camera: Any,
                 marker_size_m: float, pixel_sigma_px: float,
                 source: str = "aruco_scale") -> list[Observation]:
    """:func:`aruco_points` on detections' corners; those without four corners are dropped."""
    if not detections:
        return []
    return locate_aruco_frames(((detections, pose),), camera, marker_size_m, pixel_sigma_px,
                               source)[0]
