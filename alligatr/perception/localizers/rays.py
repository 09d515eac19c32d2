"""Rays from pixels to the ground plane, per metre of the camera's height, and their Jacobians.

Frames are those of :mod:`alligatr.perception.camera`: pixels -> normalized image coordinates
(after undistortion) -> the camera frame (OpenCV: x along ``u``, y along ``v``, z out of the
lens) -> the body's FRD frame (through the mount) -> ENU (through roll, pitch and yaw). A ray's
direction ``d`` in ENU meets the ground plane ``z = 0`` from the camera at height ``h`` at
``C + h * g`` with ``g = (d_x, d_y) / -d_z``, the *ground offset per metre of height*. Both
localizers (:mod:`alligatr.perception.localizers.ground`) are built on ``g`` and its Jacobians
with respect to the pixel and to the attitude, which are analytic (:func:`_rays`).

Arrays inside are laid out component first (``2 x ...`` for ``g``, ``3 x 3 x ...`` for a
rotation), so that each component is one contiguous run over the rows and a few numpy calls do
a whole batch; a numpy call costs far more than its arithmetic on a planner tick's rows. The
seed's small-angle formula is kept beside the exact one as its oracle
(:func:`seed_ground_point`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from alligatr.api import VehicleAttitude
from alligatr.perception.camera import CameraModel, body_to_enu_columns

__all__ = ["MAX_RANGE_RATIO", "GroundOffsets", "ground_offsets", "seed_ground_point"]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: Rays that meet the ground farther out than this many times the camera's height (about 5.7
#: degrees above the horizon) are dropped: there the flat-ground model and the attitude's error
#: dominate, and a wrong point is worse than none.
MAX_RANGE_RATIO = 10.0
# A reduction called as a ufunc: ndarray.all goes through a Python wrapper that costs more than
# the reduction itself on a frame's few rows (as in :mod:`alligatr.perception.localizers.ground`).
_all = np.logical_and.reduce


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



def _rays(pix: FloatArray, angles: FloatArray,
          camera: CameraModel) -> tuple[FloatArray, BoolArray]:
    """The ground offsets of pixels and their Jacobians, packed; call under ``np.errstate``.

    With ``R`` the camera-to-ENU rotation and ``c = (x_n, y_n, 1)`` the pixel's normalized
    ray, ``d = R c`` and ``g = d_xy / n`` with ``n = -d_z``. For any change ``dd`` of the ray,
    ``dg = (dd_xy + g dd_z) / n``; the five ``dd`` are

    - for ``u`` and ``v``, ``R[:, :2] J`` with ``J = d (x_n, y_n) / d (u, v)`` (``K^-1`` for
      an ideal pinhole, :meth:`~alligatr.perception.camera.CameraModel.undistortion_jacobian` for a
      lens);
    - for an attitude angle, which turns the ray about an axis ``w`` fixed in ENU, ``w x d``: roll
      turns it about the body's x (the first column of
      :func:`~alligatr.perception.camera.body_to_enu`), pitch about ``(cos h, -sin h, 0)`` with ``h
      = pi/2 - yaw`` the NED heading (the body's y before it rolls), yaw about up.

    These are exact, to rounding. The central differences they replaced (0.05 px, 1e-5 rad)
    were off by up to about 1e-8, relative, towards :data:`MAX_RANGE_RATIO` (truncation).

    Every array here is ``k x ...`` (a few contiguous runs), the poses' broadcasting along
    the pixels', so that few numpy calls do each step: on a planner tick's rows a call costs
    far more than its arithmetic.

    Args:
        pix: ``2 x ...``: the pixels' ``u`` and ``v``.
        angles: ``3 x ...'``: roll, pitch and yaw, whose ``...'`` broadcasts against the
            pixels' ``...`` (aligned on the right, as numpy's broadcasting does).
        camera: The camera.

    Returns:
        ``6 x 2 x ...``: ``g`` (east, north), then its derivatives in u, v, roll, pitch and
        yaw; and the ``...`` booleans: the ray points down and meets the ground within
        :data:`MAX_RANGE_RATIO` heights (not whether the derivatives are finite).
    """
    lead = pix.shape[1:]
    # Each pose is rotated once (a marker's four corners share one), shaped to broadcast
    # against the pixels.
    pose_shape = (1,) * (len(lead) + 1 - angles.ndim) + angles.shape[1:]
    body, trig = body_to_enu_columns(angles)
    body = body.reshape(3, 3, *pose_shape)  # body[j, i] = R[i, j]
    trig = trig.reshape(4, 3, *pose_shape)
    if camera.is_distorted:
        flat = camera.undistort(pix.reshape(2, -1).T)  # M x 2
        normalized = flat.T.reshape(pix.shape)
    else:
        normalized = camera.normalize(pix, axis=0)
    x, y = normalized[0], normalized[1]
    rot = body
    mounted = camera.mount_rad != (0.0, 0.0, 0.0)
    if mounted:  # R @ mount, multiplied as camera_to_enu does; b = mount @ c, in the body
        nd = len(lead)
        rows = np.ascontiguousarray(body.transpose(*range(2, nd + 2), 1, 0))
        rot = np.ascontiguousarray((rows @ camera.mount_rotation).transpose(
            nd + 1, nd, *range(nd)))
        mount = camera.mount_rotation.reshape(3, 3, *(1,) * nd)
        b = mount[:, 0] * x + mount[:, 1] * y + mount[:, 2]
    # d = R @ (x_n, y_n, 1), elementwise rather than einsum or matmul so that a row's
    # arithmetic is the same in any batch; summed (x + 1) + y, the order in which numpy's
    # einsum (which this replaced) summed it, so that g stays the same to the bit.
    terms = rot[:2] * normalized[:, None]
    d = terms[0] + rot[2]
    d += terms[1]
    # dd: d d / d (u, v, roll, pitch); yaw's comes out of g below.
    dd = np.empty((4, 3, *lead))
    if camera.is_distorted:
        jac = camera.undistortion_jacobian(flat).transpose(1, 2, 0).reshape(2, 2, *lead)
        np.multiply(rot[0], jac[0, :, None], out=dd[:2])
        dd[:2] += rot[1] * jac[1, :, None]
    else:
        (fx, skew, _), (_, fy, _), _ = camera.matrix
        focal = camera.camera_matrix.diagonal()[:2].reshape(2, *(1,) * (len(lead) + 1))
        np.divide(rot[:2], focal, out=dd[:2])
        if skew != 0.0:
            dd[1] -= rot[0] * (skew / (fx * fy))
    # Roll: w = R_body e_x, so w x d = R_body (e_x x b) = R_body (0, -b_z, b_y), b = (x_n,
    # y_n, 1) without a mount.
    if mounted:
        np.multiply(body[2], b[1], out=dd[2])
        dd[2] -= body[1] * b[2]
    else:
        np.multiply(body[2], y, out=dd[2])
        dd[2] -= body[1]
    # Pitch: w = (cos h, -sin h, 0), w x d = (-sin h d_z, -cos h d_z, sin h d_x + cos h d_y).
    np.multiply(trig[2:4, 2], d[2], out=dd[3, :2])
    sines = trig[0:2, 2] * d[:2]
    np.add(sines[0], sines[1], out=dd[3, 2])
    down = np.negative(d[2])
    out = np.empty((6, 2, *lead))
    g = out[0]
    np.divide(d[:2], down, out=g)
    # A ray parallel to the ground gives an infinite offset and NaN derivatives: such rows
    # are not ok (the caller ignores the warnings).
    ok = down > 0.0
    ok &= np.hypot(g[0], g[1]) <= MAX_RANGE_RATIO
    jacobian = out[1:5]
    np.multiply(dd[:, 2:3], g, out=jacobian)
    jacobian += dd[:, :2]
    jacobian /= down
    # Yaw: w = (0, 0, 1), w x d = (-d_y, d_x, 0), so dg = (-g_y, g_x).
    np.negative(g[1], out=out[5, 0])
    out[5, 1] = g[0]
    return out, ok


def ground_offsets(pixels_px: npt.ArrayLike, roll_rad: npt.ArrayLike, pitch_rad: npt.ArrayLike,
                   yaw_rad: npt.ArrayLike, camera: CameraModel) -> GroundOffsets:
    """Exact ray-ground offsets of pixels and their Jacobians, vectorized.

    The full rotation is used (mount, then roll, pitch and yaw; :mod:`alligatr.perception.camera`),
    and the pixel is undistorted with the camera's model first. The Jacobians are analytic
    (:func:`_rays`).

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
                                            np.asarray(yaw_rad, dtype=np.float64)))
    if np.broadcast_shapes(attitude.shape[1:], pix.shape[:-1]) != pix.shape[:-1]:
        raise ValueError(f"attitudes of shape {attitude.shape[1:]} do not broadcast against "
                         f"pixels of shape {pix.shape[:-1]}")
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        packed, ok = _rays(np.moveaxis(pix, -1, 0), attitude, camera)
        ok &= _all(np.isfinite(packed.reshape(12, *ok.shape)), axis=0)
    out = np.moveaxis(packed, (0, 1), (-1, -2))  # ... x 2 x 6
    # Rows that are not ok carry zeros, so that arithmetic on them stays quiet downstream.
    if not _all(ok, axis=None):
        out[~ok] = 0.0
    return GroundOffsets(out[..., 0], out[..., 1:3], out[..., 3:], ok)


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
