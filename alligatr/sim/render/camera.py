"""The renderer's camera: its rotation, intrinsics and pose checked, the lens, projection.

:func:`camera_rotation` turns the drone's attitude into the world to camera rotation;
:class:`Camera` holds the checked intrinsics and, for a distorting lens, its inverse (the
undistortion grid), and projects world points into the image.
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from alligatr.sim.render.rasters import F32, F64

_STEP = 4  # a distorting lens's undistortion grid holds every 4th pixel


def camera_rotation(roll_rad: float, pitch_rad: float, yaw_rad: float) -> F64:
    """The world (ENU) to camera rotation of a camera pointing straight down.

    The camera frame is OpenCV's and coincides with the body's FRD frame (image ``u`` along
    the nose, ``v`` along the right wing, the lens looking down the body's z-axis). Level with
    the nose east, a ground point east of the drone appears right of the image centre and a
    point south of it below the centre.

    Args:
        roll_rad: Aerospace roll: positive right wing down.
        pitch_rad: Aerospace pitch: positive nose up.
        yaw_rad: Heading of the body's x-axis from east, counter-clockwise (ENU yaw).

    Returns:
        ``R`` (3 x 3) with ``p_cam = R @ (p_world - camera_position)``.
    """
    psi = math.pi / 2.0 - yaw_rad  # the NED yaw: from north, clockwise
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    cy, sy = math.cos(psi), math.sin(psi)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ned_from_body = rz @ ry @ rx  # aerospace Z-Y-X
    ned_from_enu = np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, -1]])
    result: F64 = ned_from_body.T @ ned_from_enu
    return result


def _distortion_and_jacobian(dist: F64, x: F64, y: F64) -> tuple[F64, F64, F64, F64, F64, F64]:
    """OpenCV's lens model on normalized pinhole points, and its Jacobian.

    Returns the distorted ``(x, y)`` and ``d(xd, yd) / d(x, y)`` as four arrays.
    """
    k = np.zeros(8)
    k[:len(dist)] = dist
    k1, k2, p1, p2, k3, k4, k5, k6 = k
    r2 = x * x + y * y
    num = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    den = 1 + r2 * (k4 + r2 * (k5 + r2 * k6))
    radial = num / den
    d_num = k1 + r2 * (2 * k2 + r2 * 3 * k3)
    d_den = k4 + r2 * (2 * k5 + r2 * 3 * k6)
    d_radial = (d_num * den - num * d_den) / (den * den)  # d radial / d r2
    xy = x * y
    fx = x * radial + 2 * p1 * xy + p2 * (r2 + 2 * x * x)
    fy = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * xy
    j00 = radial + 2 * x * x * d_radial + 2 * p1 * y + 6 * p2 * x
    j01 = 2 * xy * d_radial + 2 * p1 * x + 2 * p2 * y
    j11 = radial + 2 * y * y * d_radial + 6 * p1 * y + 2 * p2 * x
    return fx, fy, j00, j01, j01, j11


class Camera:
    """Intrinsics, distortion and size, checked; the pinhole pixel of every distorted pixel."""

    def __init__(self, K: F64, dist: F64, size: tuple[int, int]) -> None:
        self.K = K
        self.dist = dist
        self.size = size
        self.distorted = bool(np.any(dist != 0))
        self._grid: F32 | None = None  # see _coarse
        w, h = size
        if not self.distorted:
            self.ideal_box = (-0.5, -0.5, w - 0.5, h - 0.5)
            return
        # The undistortion is iterative: check that it converges on the image's border, where
        # the distortion is strongest, and take the pinhole footprint from there.
        us = np.arange(w, dtype=np.float64)
        vs = np.arange(h, dtype=np.float64)
        border = np.concatenate([np.c_[us, np.zeros(w)], np.c_[us, np.full(w, h - 1.0)],
                                 np.c_[np.zeros(h), vs], np.c_[np.full(h, w - 1.0), vs]])
        ideal = self._undistort(border)
        error = float(np.max(np.abs(self.distort_ideal(ideal) - border)))
        if not error < 0.01:
            raise ValueError(f"distortion {dist.tolist()} cannot be inverted over a "
                             f"{w} x {h} image (residual {error:.3g} px at its border)")
        lo, hi = ideal.min(axis=0), ideal.max(axis=0)
        self.ideal_box = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))

    def _undistort(self, pixels: F64) -> F64:
        """The pinhole pixels that the lens shows at ``pixels`` (N x 2), by Newton's method.

        OpenCV's own inverse (a fixed-point iteration) stalls at the corners of a wide lens.
        """
        k_inv = np.linalg.inv(self.K)
        xd = pixels[:, 0] * k_inv[0, 0] + pixels[:, 1] * k_inv[0, 1] + k_inv[0, 2]
        yd = pixels[:, 1] * k_inv[1, 1] + k_inv[1, 2]
        x, y = xd.copy(), yd.copy()
        for _ in range(30):
            fx, fy, j00, j01, j10, j11 = _distortion_and_jacobian(self.dist, x, y)
            ex, ey = fx - xd, fy - yd
            det = j00 * j11 - j01 * j10
            det = np.where(np.abs(det) < 1e-12, 1e-12, det)
            dx = (j11 * ex - j01 * ey) / det
            dy = (j00 * ey - j10 * ex) / det
            x -= dx
            y -= dy
            if float(np.max(np.abs(dx) + np.abs(dy))) < 1e-12:
                break
        ideal = np.stack([x, y, np.ones_like(x)], axis=1) @ self.K.T
        result: F64 = ideal[:, :2]
        return result

    def _coarse(self) -> F32:
        """The pinhole pixel of every ``_STEP``-th pixel, one cell beyond the image all round.

        Sample (i, j) is pixel ``(STEP i + (STEP - 1) / 2 - STEP, ...)``: where
        ``cv2.resize`` by ``STEP`` puts source pixel i, so that resizing the grid and cropping
        ``STEP`` pixels interpolates it (bilinearly) at every pixel of the image. Computed on
        first use and kept.
        """
        if self._grid is None:
            w, h = self.size
            n = _STEP
            us = n * np.arange(w // n + 3) + (n - 1) / 2 - n
            vs = n * np.arange(h // n + 3) + (n - 1) / 2 - n
            gu, gv = np.meshgrid(us.astype(np.float64), vs.astype(np.float64))
            ideal = self._undistort(np.stack([gu.ravel(), gv.ravel()], axis=1))
            self._grid = ideal.reshape(len(vs), len(us), 2).astype(np.float32)
        return self._grid

    def sample_map(self, src_from_ideal: npt.NDArray[np.floating[Any]]) -> F32:
        """``H x W x 2``: for each pixel, the point ``src_from_ideal`` maps its pinhole pixel to.

        The homography is applied on the coarse grid and the result interpolated, which is
        exact to a few thousandths of a pixel for a smooth lens and costs a fifth of mapping
        every pixel.
        """
        w, h = self.size
        coarse = cv2.perspectiveTransform(self._coarse(), src_from_ideal)
        big = cv2.resize(coarse, (coarse.shape[1] * _STEP, coarse.shape[0] * _STEP),
                         interpolation=cv2.INTER_LINEAR)
        result: F32 = np.asarray(big, dtype=np.float32)[_STEP:_STEP + h, _STEP:_STEP + w]
        return result

    def ideal_block(self, x0: int, y0: int, x1: int, y1: int) -> F32:
        """The pinhole pixels of the pixels ``[x0, x1) x [y0, y1)``, interpolated as above."""
        grid = self._coarse()
        n = _STEP
        gx = (np.arange(x0, x1, dtype=np.float32) + n - (n - 1) / 2) / n
        gy = (np.arange(y0, y1, dtype=np.float32) + n - (n - 1) / 2) / n
        mx, my = np.meshgrid(gx, gy)
        result: F32 = np.asarray(cv2.remap(grid, mx, my, cv2.INTER_LINEAR), dtype=np.float32)
        return result

    def distort_ideal(self, ideal_px: F64) -> F64:
        """Where pinhole pixels appear through the lens."""
        k_inv = np.linalg.inv(self.K)
        homog = np.concatenate([ideal_px, np.ones((len(ideal_px), 1))], axis=1) @ k_inv.T
        obj = homog / homog[:, 2:3]
        out, _ = cv2.projectPoints(obj.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), self.K,
                                   self.dist)
        result: F64 = np.asarray(out, dtype=np.float64).reshape(-1, 2)
        return result

    def project(self, R: F64, t: F64, world: F64) -> tuple[F64, F64, npt.NDArray[np.bool_]]:
        """Distorted pixels, pinhole pixels and a mask of points in front of the lens."""
        cam = world @ R.T + t
        front = cam[:, 2] > 1e-6
        z = np.where(front, cam[:, 2], 1.0)
        ideal_h = (cam / z[:, None]) @ self.K.T
        ideal = ideal_h[:, :2]
        if self.distorted:
            out, _ = cv2.projectPoints(np.where(front[:, None], cam, [0.0, 0.0, 1.0]).reshape(
                -1, 1, 3), np.zeros(3), np.zeros(3), self.K, self.dist)
            pixels = np.asarray(out, dtype=np.float64).reshape(-1, 2)
        else:
            pixels = ideal.copy()
        pixels[~front] = np.nan
        ideal = np.where(front[:, None], ideal, np.nan)
        return pixels, ideal, front

    def in_view(self, pixels: F64, ideal: F64) -> npt.NDArray[np.bool_]:
        """Which points are inside the image.

        A point's pinhole pixel must also lie inside the image's pinhole footprint: far outside
        it the distortion polynomial folds back into the image.
        """
        w, h = self.size
        x0, y0, x1, y1 = self.ideal_box
        with np.errstate(invalid="ignore"):
            inside = ((pixels[:, 0] >= -0.5) & (pixels[:, 0] <= w - 0.5)
                      & (pixels[:, 1] >= -0.5) & (pixels[:, 1] <= h - 0.5))
            folded = ((ideal[:, 0] < x0 - 1) | (ideal[:, 0] > x1 + 1)
                      | (ideal[:, 1] < y0 - 1) | (ideal[:, 1] > y1 + 1))
        result: npt.NDArray[np.bool_] = inside & ~folded
        return result


def check_camera(K: npt.ArrayLike, distortion: npt.ArrayLike,
                 size: tuple[int, int]) -> tuple[F64, F64, tuple[int, int]]:
    """The camera checked, with ``K`` moved to OpenCV's pixel convention."""
    k = np.asarray(K, dtype=np.float64)
    if k.shape != (3, 3) or not np.all(np.isfinite(k)) or k[0, 0] <= 0 or k[1, 1] <= 0 \
            or not np.allclose(k[2], [0, 0, 1]):
        raise ValueError(f"K must be a finite 3 x 3 camera matrix with fx, fy > 0 and last "
                         f"row (0, 0, 1); got {k.tolist()}")
    d = np.asarray(distortion, dtype=np.float64).ravel()
    if d.size not in (4, 5, 8) or not np.all(np.isfinite(d)):
        raise ValueError(f"distortion must be 4, 5 or 8 finite OpenCV coefficients "
                         f"(k1, k2, p1, p2[, k3[, k4, k5, k6]]); got {d.tolist()}")
    if len(size) != 2 or not all(isinstance(s, (int, np.integer)) and s > 0 for s in size):
        raise ValueError(f"size must be (width, height) in whole pixels; got {size!r}")
    # From the corner-origin convention of the API to OpenCV's centre-origin one.
    k_cv = np.array([[1.0, 0, -0.5], [0, 1, -0.5], [0, 0, 1]]) @ k
    return k_cv, d, (int(size[0]), int(size[1]))


def check_pose(position_enu: npt.ArrayLike, R: npt.ArrayLike) -> tuple[F64, F64, F64]:
    """The pose checked: the camera's position, the rotation and ``t = -R c``."""
    c = np.asarray(position_enu, dtype=np.float64).ravel()
    r = np.asarray(R, dtype=np.float64)
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise ValueError(f"position_enu must be three finite numbers; got {c.tolist()}")
    if c[2] <= 0:
        raise ValueError(f"the camera must be above the ground (z > 0); got z = {c[2]} m")
    if r.shape != (3, 3) or not np.all(np.isfinite(r)) \
            or not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
        raise ValueError("R_world_to_cam must be a 3 x 3 rotation matrix (orthonormal, det 1)")
    return c, r, -r @ c
