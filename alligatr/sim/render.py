"""Synthetic aerial frames: a textured field, ground vehicles with ArUco markers, clutter.

The mock camera renders its frames here and the detector tests score detectors on them, so the
image and its ground truth come from one projection. Pure numpy and OpenCV, deterministic for
a given :class:`numpy.random.Generator`.

Conventions.

- World: the field frame, ENU metres (x east, y north, z up); the ground is the plane z = 0.
- Camera: OpenCV's frame (x along image ``u`` to the right, y along ``v`` down, z out of the
  lens). A camera pointing straight down coincides with the body's FRD frame (x forward, y
  right, z down), so ``u`` runs along the nose; :func:`camera_rotation` builds the world to
  camera rotation from the drone's attitude.
- Pixels: :class:`alligatr.api.Detection`'s, counted from the top-left pixel's corner: pixel
  ``(i, j)`` (column, row) spans ``[i, i + 1) x [j, j + 1)`` and the image ``[0, W] x [0, H]``.
  ``K`` is read the same way (``cx = W / 2`` is the image's centre, as
  :meth:`alligatr.camera.CameraModel.from_fov` makes it) and so is the ground truth. OpenCV's
  functions (``cv2.aruco``, ``cv2.moments``, ``cv2.cornerSubPix``) count from the top-left
  pixel's centre instead: add 0.5 to their coordinates before comparing them with the truth.
  Inside this module everything is OpenCV's (``K`` shifted by half a pixel).
- Lens: OpenCV's distortion model (``k1, k2, p1, p2, k3``) maps a pinhole (ideal) point to
  where it appears: ``x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + tangential``. With ``k1 < 0``
  (barrel) an off-centre point appears closer to the principal point than a pinhole camera
  would put it, and ``cv2.undistortPoints`` moves it back out.

Method. The ground is a raster (a few cm per pixel) made once per scene with grass-like noise,
dirt paths and the clutter drawn in. A frame maps the raster into the image by the ground
plane's homography ``K [r1 r2 t]`` (one ``cv2.warpPerspective``, or one ``cv2.remap`` through
a cached undistortion grid when the lens distorts). Each vehicle is a small sprite at 2 mm per
pixel (body colour, white quiet zone, the marker from ``cv2.aruco.generateImageMarker``),
warped into its bounding box by its own homography and alpha-blended, so perspective is exact
and the marker stays sharp at any resolution; both rasters keep a mip pyramid so that distant
ground does not alias. Then optical blur (Gaussian), exposure, sensor noise and clipping.
The noise is read at a random offset from a fixed bank of Gaussian samples (drawing fresh ones
would cost more than the rest of the frame), so a frame depends only on the scene, the camera,
the pose and one integer drawn from the generator.

Vehicles are flat: their bodies and markers lie on the ground plane, as if their height were
zero. A real roof stands about 0.3 m up, which moves its image by ``0.3 / altitude`` of its
offset from the nadir; a localizer that models the roof's height needs a renderer that draws
the roof on the plane ``z = h`` (homography ``K [r1 r2 t + h r3]``).
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from alligatr.sim.scene import Clutter, Scene, VehicleLook

F64 = npt.NDArray[np.float64]
F32 = npt.NDArray[np.float32]
U8 = npt.NDArray[np.uint8]

SKY_BGR = (235, 215, 195)
# Sprites are drawn at about this spacing: fine enough for 4608 x 2592 at 30 ft (2.6 mm/px).
SPRITE_RES_M = 0.002
# Sensor noise comes from a bank of round(32 z), z ~ N(0, 1), read from a random offset per
# frame: drawing 2.8 million normal numbers per 1280 x 720 frame would cost 35 ms.
_NOISE_SCALE = 32.0
_NOISE_SLACK = 1 << 20
_MAX_LEVELS = 8
_CACHE_SIZE = 8
_STEP = 4  # a distorting lens's undistortion grid holds every 4th pixel


# ---------------------------------------------------------------------------------------------
# Poses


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


# ---------------------------------------------------------------------------------------------
# Ground truth


@dataclass(frozen=True)
class VehicleTruth:
    """Where a vehicle is in a rendered frame.

    Pixels as :class:`alligatr.api.Detection` counts them, from the top-left pixel's corner
    (OpenCV's detectors report half a pixel less; see the module's notes).

    Attributes:
        name: The vehicle's name.
        marker_id: Its marker's id.
        body_px: The image of the body's centre.
        marker_px: The image of the marker's centre (the same point while markers are centred).
        marker_corners_px: The marker's four outer corners in OpenCV's order: top-left,
            top-right, bottom-right, bottom-left of the marker, the top edge towards the
            vehicle's front. NaN for a corner behind the camera.
        body_corners_px: The body's corners: front-left, front-right, rear-right, rear-left.
        marker_in_view: All four marker corners are in front of the lens and inside the image.
        body_in_view: The same for the body's corners.
    """

    name: str
    marker_id: int
    body_px: tuple[float, float]
    marker_px: tuple[float, float]
    marker_corners_px: tuple[tuple[float, float], ...]
    body_corners_px: tuple[tuple[float, float], ...]
    marker_in_view: bool
    body_in_view: bool


@dataclass(frozen=True)
class Rendering:
    """A rendered frame and what is in it.

    Attributes:
        image: ``H x W x 3`` uint8, BGR.
        truth: One entry per vehicle of the scene, in the scene's order.
    """

    image: U8
    truth: tuple[VehicleTruth, ...]


# ---------------------------------------------------------------------------------------------
# The camera: checked intrinsics and, for a distorting lens, the undistortion grid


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


class _Camera:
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


def _check_camera(K: npt.ArrayLike, distortion: npt.ArrayLike,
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


def _check_pose(position_enu: npt.ArrayLike, R: npt.ArrayLike) -> tuple[F64, F64, F64]:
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


# ---------------------------------------------------------------------------------------------
# Rasters with mip levels


class _Mip:
    """A raster, its halvings, and the map from level-0 pixels to a plane (3 x 3)."""

    def __init__(self, image: U8, plane_from_px: F64) -> None:
        self.levels = [image]
        self.plane_from_px = plane_from_px
        self._lock = threading.Lock()

    def level(self, scale: float) -> tuple[U8, F64]:
        """The level for ``scale`` image pixels per level-0 pixel, and its pixel map."""
        want = 0 if scale >= 1 else min(math.floor(math.log2(1.0 / scale)), _MAX_LEVELS)
        with self._lock:
            while len(self.levels) <= want:
                last = self.levels[-1]
                h, w = last.shape[0] // 2, last.shape[1] // 2
                if h < 2 or w < 2:
                    break
                # An exact 2 x 2 box average: level-L pixel c covers level-0 pixels
                # [c 2^L, (c + 1) 2^L), so its centre is at (c + 0.5) 2^L - 0.5.
                self.levels.append(_u8(cv2.resize(last[:2 * h, :2 * w], (w, h),
                                                  interpolation=cv2.INTER_AREA)))
            n = min(want, len(self.levels) - 1)
        f = float(2**n)
        to_level0 = np.array([[f, 0, (f - 1) / 2], [0, f, (f - 1) / 2], [0, 0, 1]])
        return self.levels[n], self.plane_from_px @ to_level0


def _u8(a: object) -> U8:
    result: U8 = np.asarray(a, dtype=np.uint8)
    return result


def _homography_scale(H: F64, at: tuple[float, float]) -> float:
    """Image pixels per source pixel of the homography ``H`` at source point ``at``."""
    x, y = at
    w = H[2, 0] * x + H[2, 1] * y + H[2, 2]
    u = (H[0, 0] * x + H[0, 1] * y + H[0, 2]) / w
    v = (H[1, 0] * x + H[1, 1] * y + H[1, 2]) / w
    jac = np.array([[H[0, 0] - u * H[2, 0], H[0, 1] - u * H[2, 1]],
                    [H[1, 0] - v * H[2, 0], H[1, 1] - v * H[2, 1]]]) / w
    return math.sqrt(abs(float(np.linalg.det(jac))))


# ---------------------------------------------------------------------------------------------
# The ground texture


def _value_noise(rng: np.random.Generator, shape: tuple[int, int], cell_px: float) -> F32:
    """Smooth noise of about unit variance with features about ``cell_px`` pixels across."""
    h, w = shape
    gh, gw = max(2, round(h / cell_px) + 1), max(2, round(w / cell_px) + 1)
    small = rng.standard_normal((gh, gw), dtype=np.float32)
    # Cubic interpolation of white noise keeps about 60% of its variance.
    big = cv2.resize(small * np.float32(1.3), (w, h), interpolation=cv2.INTER_CUBIC)
    result: F32 = np.asarray(big, dtype=np.float32)
    return result


def _world_polygon(item: Clutter) -> F64:
    """The outline of a clutter item in world metres."""
    f = np.array([math.cos(item.heading_rad), math.sin(item.heading_rad)])
    side = np.array([-f[1], f[0]])
    if item.shape == "rectangle":
        a = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]], dtype=np.float64)
    else:
        t = np.linspace(0, 2 * math.pi, 96, endpoint=False)
        a = np.stack([np.cos(t), np.sin(t)], axis=1)
    local = a * [item.length_m / 2, item.width_m / 2]
    result: F64 = np.array([item.x_m, item.y_m]) + local[:, :1] * f + local[:, 1:] * side
    return result


def _build_ground(scene: Scene) -> _Mip:
    """The ground raster of ``scene`` (north up) with its clutter drawn in."""
    res = scene.ground_res_m
    margin = scene.margin_m
    w = math.ceil((scene.size_m[0] + 2 * margin) / res)
    h = math.ceil((scene.size_m[1] + 2 * margin) / res)
    x_min, y_max = -margin, -margin + h * res
    # Level-0 pixel (c, r) has its centre at (x_min + (c + 0.5) res, y_max - (r + 0.5) res).
    world_from_px = np.array([[res, 0, x_min + res / 2], [0, -res, y_max - res / 2],
                              [0, 0, 1]])
    rng = np.random.default_rng([scene.texture_seed, 0x6A11])

    # Colour varies slowly (metres): it is computed on a grid 4 times coarser and upsampled.
    coarse = 4
    ch, cw = -(-h // coarse), -(-w // coarse)
    per_m = 1.0 / (res * coarse)  # coarse pixels per metre
    # Grass: lush and pale greens mixed at the scale of metres; brown where it is dry.
    mix = np.clip(0.5 + 0.25 * (0.7 * _value_noise(rng, (ch, cw), 8.0 * per_m)
                                + 0.5 * _value_noise(rng, (ch, cw), 2.0 * per_m)), 0, 1)
    dry = np.clip(0.8 * _value_noise(rng, (ch, cw), 3.0 * per_m) - 1.0, 0, 1)
    # Dirt paths: a few meandering tracks from edge to edge, with ragged edges.
    mask = np.zeros((ch, cw), dtype=np.uint8)
    coarse_from_world = np.linalg.inv(world_from_px @ np.diag([coarse, coarse, 1.0]))
    lo = np.array([-margin, -margin])
    hi = np.array(scene.size_m) + margin
    for _ in range(int(rng.integers(2, 4))):
        start, end = lo + rng.uniform(0, 1, 2) * (hi - lo), lo + rng.uniform(0, 1, 2) * (hi - lo)
        axis = int(rng.integers(2))
        start[axis], end[axis] = lo[axis], hi[axis]
        t = np.linspace(0, 1, 200)[:, None]
        along = end - start
        normal = np.array([-along[1], along[0]]) / float(np.linalg.norm(along))
        meander = rng.uniform(2, 6) * np.sin(2 * math.pi * rng.uniform(0.5, 2) * t
                                             + rng.uniform(0, 2 * math.pi))
        pts = start + t * along + meander * normal
        px = np.c_[pts, np.ones(len(pts))] @ coarse_from_world.T
        cv2.polylines(mask, [np.round(px[:, :2] * 16).astype(np.int32)], False, 255,
                      thickness=max(1, round(rng.uniform(0.8, 1.6) * per_m)),
                      lineType=cv2.LINE_AA, shift=4)
    soft = np.asarray(cv2.GaussianBlur(mask, (0, 0), 0.25 * per_m), dtype=np.float32) / 255
    path = np.clip(2.0 * soft - 0.4 + 0.3 * _value_noise(rng, (ch, cw), 0.4 * per_m), 0, 1)
    lush, pale, brown, dirt = (38, 100, 52), (62, 150, 112), (70, 118, 138), (92, 132, 160)
    planes = []
    for c in range(3):
        base = lush[c] + (pale[c] - lush[c]) * mix
        base += (brown[c] - base) * dry
        base += (dirt[c] - base) * path
        planes.append(base)
    small = np.clip(np.stack(planes, axis=2), 0, 255).astype(np.uint8)
    raster = _u8(cv2.resize(small, (cw * coarse, ch * coarse),
                            interpolation=cv2.INTER_LINEAR)[:h, :w])
    del mix, dry, soft, path, planes, small

    # Detail at full resolution: clumps of tens of centimetres and blades of a pixel or two,
    # as a brightness offset (grey levels) shared by the three channels.
    half = rng.standard_normal((-(-h // 2), -(-w // 2)), dtype=np.float32)
    half = np.asarray(cv2.GaussianBlur(half, (0, 0), 0.05 / (2 * res)), dtype=np.float32)
    half *= np.float32(6.0 / max(float(half[::7, ::7].std()), 1e-6))
    clumps = cv2.resize(half, (half.shape[1] * 2, half.shape[0] * 2),
                        interpolation=cv2.INTER_LINEAR)[:h, :w]
    blades = rng.integers(-6, 7, size=(h, w), dtype=np.int16)
    detail = cv2.add(clumps, blades, dtype=cv2.CV_16S)
    raster = _u8(cv2.add(raster, cv2.merge([detail, detail, detail]), dtype=cv2.CV_8U))
    del clumps, blades, detail

    px_from_world = np.linalg.inv(world_from_px)
    for item in scene.clutter:
        _draw_clutter(raster, item, px_from_world, 1.0 / res)
    return _Mip(raster, world_from_px)


def _draw_clutter(raster: U8, item: Clutter, px_from_world: F64, px_per_m: float) -> None:
    """Blend ``item`` into the ground raster, anti-aliased, feathered by its softness."""
    poly = np.c_[_world_polygon(item), np.ones(96 if item.shape == "ellipse" else 4)]
    px = (poly @ px_from_world.T)[:, :2]
    feather = item.softness_m * px_per_m
    pad = math.ceil(3 * feather) + 2
    x0 = max(math.floor(px[:, 0].min()) - pad, 0)
    y0 = max(math.floor(px[:, 1].min()) - pad, 0)
    x1 = min(math.ceil(px[:, 0].max()) + pad + 1, raster.shape[1])
    y1 = min(math.ceil(px[:, 1].max()) + pad + 1, raster.shape[0])
    if x1 <= x0 or y1 <= y0:
        return
    mask = np.zeros((y1 - y0, x1 - x0), dtype=np.uint8)
    cv2.fillPoly(mask, [np.round((px - [x0, y0]) * 16).astype(np.int32)], 255,
                 lineType=cv2.LINE_AA, shift=4)
    alpha = mask.astype(np.float32) / 255
    if feather > 0:
        alpha = np.asarray(cv2.GaussianBlur(alpha, (0, 0), feather / 2), dtype=np.float32)
    roi = raster[y0:y1, x0:x1].astype(np.float32)
    color = np.array(item.color_bgr, dtype=np.float32)
    roi += (color - roi) * alpha[:, :, None]
    raster[y0:y1, x0:x1] = np.clip(roi + 0.5, 0, 255).astype(np.uint8)


# ---------------------------------------------------------------------------------------------
# Vehicle sprites


@dataclass(frozen=True)
class _Sprite:
    """A vehicle's roof, premultiplied BGRA, in vehicle-local metres (right, forward)."""

    mip: _Mip
    marker_half_m: float
    body_half_m: tuple[float, float]  # (right, forward)


def _marker_dictionary(name: str) -> cv2.aruco.Dictionary:
    code = getattr(cv2.aruco, name, None)
    if not name.startswith("DICT_") or not isinstance(code, int):
        known = sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_"))
        raise ValueError(f"unknown ArUco dictionary {name!r}; OpenCV has {', '.join(known)}")
    return cv2.aruco.getPredefinedDictionary(code)


def _build_sprite(vehicle: VehicleLook) -> _Sprite:
    dictionary = _marker_dictionary(vehicle.marker_dictionary)
    count = int(dictionary.bytesList.shape[0])
    if vehicle.marker_id >= count:
        raise ValueError(f"marker id {vehicle.marker_id} is not in {vehicle.marker_dictionary} "
                         f"(ids 0 to {count - 1})")
    modules = int(dictionary.markerSize) + 2  # the data bits and the black border
    module_m = vehicle.marker_side_m / modules
    module_px = max(1, math.ceil(module_m / SPRITE_RES_M))
    res = module_m / module_px  # so that marker and quiet zone edges fall on pixel edges
    marker_px = modules * module_px
    if vehicle.marker_side_m + 2 * module_m > min(vehicle.length_m, vehicle.width_m) + 1e-9:
        raise ValueError(f"vehicle {vehicle.name or vehicle.marker_id}: a "
                         f"{vehicle.marker_side_m} m marker with its {module_m:.3f} m quiet zone"
                         f" does not fit on a {vehicle.length_m} m x {vehicle.width_m} m roof")
    # Body sizes are rounded to the sprite's spacing (under 1.5 mm), centred on the marker.
    nw = marker_px + 2 * round((vehicle.width_m - vehicle.marker_side_m) / (2 * res))
    nl = marker_px + 2 * round((vehicle.length_m - vehicle.marker_side_m) / (2 * res))
    marker = cv2.aruco.generateImageMarker(dictionary, vehicle.marker_id, marker_px, None, 1)
    # Pad to a multiple of 2^_MAX_LEVELS with transparent pixels, so each halving is exact.
    step = 2**_MAX_LEVELS
    sprite = np.zeros((-(-nl // step) * step, -(-nw // step) * step, 4), dtype=np.uint8)
    sprite[:nl, :nw, :3] = vehicle.color_bgr
    sprite[:nl, :nw, 3] = 255
    m0r, m0c = (nl - marker_px) // 2, (nw - marker_px) // 2
    sprite[m0r - module_px:m0r + marker_px + module_px,
           m0c - module_px:m0c + marker_px + module_px, :3] = 255
    sprite[m0r:m0r + marker_px, m0c:m0c + marker_px, :3] = marker[:, :, None]
    # Sprite pixel (c, r) has its centre at right = (c + 0.5) res - nw res / 2 and
    # forward = nl res / 2 - (r + 0.5) res: columns run to the right, rows to the rear.
    local_from_px = np.array([[res, 0, res / 2 - nw * res / 2],
                              [0, -res, nl * res / 2 - res / 2], [0, 0, 1]])
    return _Sprite(_Mip(sprite, local_from_px), vehicle.marker_side_m / 2,
                   (nw * res / 2, nl * res / 2))


def _world_from_local(vehicle: VehicleLook) -> F64:
    """Vehicle-local (right, forward, 1) to world (x, y, 1)."""
    c, s = math.cos(vehicle.heading_rad), math.sin(vehicle.heading_rad)
    # forward = (c, s); right = forward turned 90 degrees clockwise = (s, -c)
    return np.array([[s, c, vehicle.x_m], [-c, s, vehicle.y_m], [0, 0, 1]])


def _vehicle_points(vehicle: VehicleLook) -> F64:
    """World points (z = 0): the centre, four marker corners, four body corners."""
    half = vehicle.marker_side_m / 2
    bw, bl = vehicle.width_m / 2, vehicle.length_m / 2
    local = np.array([[0, 0],
                      [-half, half], [half, half], [half, -half], [-half, -half],
                      [-bw, bl], [bw, bl], [bw, -bl], [-bw, -bl]], dtype=np.float64)
    world = np.c_[local, np.ones(len(local))] @ _world_from_local(vehicle).T
    world[:, 2] = 0.0
    result: F64 = world
    return result


# ---------------------------------------------------------------------------------------------
# The renderer


class Renderer:
    """Renders frames of one scene's ground, building its rasters once.

    The ground raster, vehicle sprites, undistortion grids and noise banks are cached on the
    renderer and filled lazily; rendering is then a handful of OpenCV calls per frame. A
    renderer may be shared between threads.

    Args:
        scene: The field, clutter and ground texture (and the default vehicles).

    Raises:
        ValueError: A vehicle names an unknown marker dictionary or id, or its marker does not
            fit on its roof.
    """

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self._ground = _build_ground(scene)
        self._lock = threading.Lock()
        self._sprites: dict[tuple[object, ...], _Sprite] = {}
        self._cameras: OrderedDict[tuple[object, ...], _Camera] = OrderedDict()
        self._noise: OrderedDict[int, npt.NDArray[np.int8]] = OrderedDict()
        for vehicle in scene.vehicles:
            self._sprite(vehicle)

    # -- caches

    def _sprite(self, vehicle: VehicleLook) -> _Sprite:
        key = (vehicle.length_m, vehicle.width_m, vehicle.color_bgr, vehicle.marker_id,
               vehicle.marker_dictionary, vehicle.marker_side_m)
        sprite = self._sprites.get(key)
        if sprite is None:
            sprite = _build_sprite(vehicle)
            with self._lock:
                self._sprites[key] = sprite
        return sprite

    def _camera(self, K: F64, dist: F64, size: tuple[int, int]) -> _Camera:
        key = (K.tobytes(), dist.tobytes(), size)
        with self._lock:
            camera = self._cameras.get(key)
            if camera is not None:
                self._cameras.move_to_end(key)
                return camera
        camera = _Camera(K, dist, size)
        with self._lock:
            self._cameras[key] = camera
            while len(self._cameras) > _CACHE_SIZE:
                self._cameras.popitem(last=False)
        return camera

    def _noise_bank(self, n: int) -> npt.NDArray[np.int8]:
        with self._lock:
            bank = self._noise.get(n)
        if bank is None:
            # Seeded by the frame's size alone, so a frame never depends on what came before.
            z = np.random.default_rng([n, 0x5E75]).standard_normal(n + _NOISE_SLACK,
                                                                 dtype=np.float32)
            bank = np.clip(np.rint(z * _NOISE_SCALE), -127, 127).astype(np.int8)
            with self._lock:
                self._noise[n] = bank
                while len(self._noise) > _CACHE_SIZE:
                    self._noise.popitem(last=False)
        return bank

    # -- rendering

    def truth(self, K: npt.ArrayLike, distortion: npt.ArrayLike, size: tuple[int, int],
              position_enu: npt.ArrayLike, R_world_to_cam: npt.ArrayLike,
              vehicles: Sequence[VehicleLook] | None = None) -> tuple[VehicleTruth, ...]:
        """Ground truth for a camera pose, without rendering (arguments as :meth:`render`)."""
        k, d, wh = _check_camera(K, distortion, size)
        _, r, t = _check_pose(position_enu, R_world_to_cam)
        camera = self._camera(k, d, wh)
        return tuple(_truth(camera, r, t, v)
                     for v in (self.scene.vehicles if vehicles is None else vehicles))

    def render(self, K: npt.ArrayLike, distortion: npt.ArrayLike, size: tuple[int, int],
               position_enu: npt.ArrayLike, R_world_to_cam: npt.ArrayLike,
               rng: np.random.Generator, *, vehicles: Sequence[VehicleLook] | None = None,
               noise_sigma: float = 2.0, blur_px: float = 0.7,
               exposure: float = 1.0) -> Rendering:
        """Render one frame.

        Args:
            K: The 3 x 3 camera matrix, in pixels counted from the top-left pixel's corner
                (see the module's notes).
            distortion: OpenCV's ``k1, k2, p1, p2, k3`` (4, 5 or 8 coefficients).
            size: (width, height) in pixels.
            position_enu: The camera's (x, y, z) in the field frame, metres, z above ground.
            R_world_to_cam: World to camera rotation (see :func:`camera_rotation`).
            rng: The frame's randomness (sensor noise); one integer is drawn per frame.
            vehicles: The vehicles to draw, in place of the scene's (a moving target).
            noise_sigma: Standard deviation of the sensor noise, in grey levels (0 to 255).
            blur_px: Standard deviation of the optical blur, in pixels; 0 for none.
            exposure: A gain on the scene's brightness before noise and clipping.

        Returns:
            The image and each vehicle's ground truth.

        Raises:
            ValueError: A malformed camera or pose, the camera at or below the ground, a
                distortion that cannot be inverted over the image, or a vehicle's marker that
                OpenCV does not have.
        """
        k, d, wh = _check_camera(K, distortion, size)
        _, r, t = _check_pose(position_enu, R_world_to_cam)
        for label, value in (("noise_sigma", noise_sigma), ("blur_px", blur_px),
                             ("exposure", exposure)):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{label}={value!r} must be a finite number >= 0")
        camera = self._camera(k, d, wh)
        w, h = wh
        drawn = self.scene.vehicles if vehicles is None else tuple(vehicles)

        img_from_world = k @ np.column_stack([r[:, 0], r[:, 1], t])  # the ground's homography
        image = self._draw_ground(camera, img_from_world)
        for vehicle in drawn:
            self._draw_vehicle(image, camera, r, t, img_from_world, vehicle)
        _fill_sky(image, camera, r)

        if blur_px > 0:
            image = _u8(cv2.GaussianBlur(image, (0, 0), blur_px))
        offset = int(rng.integers(0, _NOISE_SLACK))
        if noise_sigma > 0:
            n = w * h * 3
            noise = self._noise_bank(n)[offset:offset + n].reshape(h, w, 3)
            image = _u8(cv2.addWeighted(image, exposure, noise, noise_sigma / _NOISE_SCALE, 0.0,
                                        dtype=cv2.CV_8U))
        elif exposure != 1.0:
            image = _u8(cv2.convertScaleAbs(image, alpha=exposure))
        return Rendering(image, tuple(_truth(camera, r, t, v) for v in drawn))

    def _draw_ground(self, camera: _Camera, img_from_world: F64) -> U8:
        w, h = camera.size
        # The mip level suits the ground where the optical axis meets it (full detail when the
        # axis misses the ground). The third coordinate of H^-1 p is 1 / depth: > 0 in front.
        axis = np.linalg.solve(img_from_world, [camera.K[0, 2], camera.K[1, 2], 1.0])
        scale = 1.0
        if axis[2] > 0:
            px_from_world = np.linalg.inv(self._ground.plane_from_px)
            at = _apply(px_from_world, (axis[0] / axis[2], axis[1] / axis[2]))
            scale = _homography_scale(img_from_world @ self._ground.plane_from_px, at)
        raster, world_from_px = self._ground.level(scale)
        img_from_px = img_from_world @ world_from_px
        if not camera.distorted:
            return _u8(cv2.warpPerspective(raster, img_from_px, (w, h), flags=cv2.INTER_LINEAR,
                                           borderMode=cv2.BORDER_REFLECT))
        src = camera.sample_map(np.linalg.inv(img_from_px))
        return _u8(cv2.remap(raster, src, None, cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_REFLECT))

    def _draw_vehicle(self, image: U8, camera: _Camera, r: F64, t: F64, img_from_world: F64,
                      vehicle: VehicleLook) -> None:
        sprite = self._sprite(vehicle)
        world_from_local = _world_from_local(vehicle)
        bw, bl = sprite.body_half_m
        corners = np.array([[-bw, bl, 1], [bw, bl, 1], [bw, -bl, 1], [-bw, -bl, 1]])
        world = corners @ world_from_local.T
        world[:, 2] = 0.0
        pixels, ideal, front = camera.project(r, t, world)
        if not front.all():
            return  # a corner behind the lens: the vehicle is at the horizon or behind us
        bx0, by0, bx1, by1 = camera.ideal_box
        if (ideal[:, 0].max() < bx0 or ideal[:, 0].min() > bx1 or ideal[:, 1].max() < by0
                or ideal[:, 1].min() > by1):
            return  # outside the footprint (where a lens polynomial may fold it back in)
        w, h = camera.size
        pad = 2
        x0 = max(math.floor(pixels[:, 0].min()) - pad, 0)
        y0 = max(math.floor(pixels[:, 1].min()) - pad, 0)
        x1 = min(math.ceil(pixels[:, 0].max()) + pad + 1, w)
        y1 = min(math.ceil(pixels[:, 1].max()) + pad + 1, h)
        if x1 <= x0 or y1 <= y0:
            return
        img_from_px0 = img_from_world @ world_from_local @ sprite.mip.plane_from_px
        centre_px0 = _apply(np.linalg.inv(sprite.mip.plane_from_px), (0.0, 0.0))
        patch, local_from_px = sprite.mip.level(_homography_scale(img_from_px0, centre_px0))
        img_from_px = img_from_world @ world_from_local @ local_from_px
        if not camera.distorted:
            shift = np.array([[1.0, 0, -x0], [0, 1, -y0], [0, 0, 1]])
            warped = cv2.warpPerspective(patch, shift @ img_from_px, (x1 - x0, y1 - y0),
                                         flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                                         borderValue=(0, 0, 0, 0))
        else:
            src = cv2.perspectiveTransform(camera.ideal_block(x0, y0, x1, y1),
                                           np.linalg.inv(img_from_px))
            warped = cv2.remap(patch, src, None, cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0, 0))
        rgba = np.asarray(warped, dtype=np.float32)
        roi = image[y0:y1, x0:x1].astype(np.float32)
        # Premultiplied alpha: the sprite's colours are already weighted by its coverage.
        out = rgba[:, :, :3] + roi * (1.0 - rgba[:, :, 3:] / 255.0)
        image[y0:y1, x0:x1] = np.clip(out + 0.5, 0, 255).astype(np.uint8)


def _apply(H: npt.NDArray[np.floating[Any]], xy: tuple[float, float]) -> tuple[float, float]:
    p = H @ [xy[0], xy[1], 1.0]
    return (float(p[0] / p[2]), float(p[1] / p[2]))


def _fill_sky(image: U8, camera: _Camera, r: F64) -> None:
    """Paint the pixels whose rays miss the ground (at extreme attitudes) as a hazy sky."""
    # A ray d (camera frame) points down when (R^T d)_z < 0; with d = K^-1 p that is g . p < 0.
    g = np.linalg.inv(camera.K).T @ r[:, 2]
    x0, y0, x1, y1 = camera.ideal_box
    corners = np.array([[x0, y0, 1], [x1, y0, 1], [x1, y1, 1], [x0, y1, 1]])
    k_inv = np.linalg.inv(camera.K)
    # Rays within half a degree of the horizon are haze: the ground there is kilometres off.
    limit = -math.sin(math.radians(0.5))
    elevation = (corners @ g) / np.linalg.norm(corners @ k_inv.T, axis=1)
    if float(elevation.max()) < limit:
        return
    w, h = camera.size
    if not camera.distorted:
        us, vs = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    else:
        ideal = camera.ideal_block(0, 0, w, h)
        us, vs = ideal[:, :, 0].astype(np.float64), ideal[:, :, 1].astype(np.float64)
    dx = k_inv[0, 0] * us + k_inv[0, 1] * vs + k_inv[0, 2]
    dy = k_inv[1, 1] * vs + k_inv[1, 2]
    s = (g[0] * us + g[1] * vs + g[2]) / np.sqrt(dx * dx + dy * dy + 1.0)
    image[s >= limit] = SKY_BGR


def _truth(camera: _Camera, r: F64, t: F64, vehicle: VehicleLook) -> VehicleTruth:
    pixels, ideal, _ = camera.project(r, t, _vehicle_points(vehicle))
    seen = camera.in_view(pixels, ideal)

    def pt(i: int) -> tuple[float, float]:  # back to the API's corner-origin pixels
        return (float(pixels[i, 0]) + 0.5, float(pixels[i, 1]) + 0.5)

    return VehicleTruth(
        name=vehicle.name, marker_id=vehicle.marker_id, body_px=pt(0), marker_px=pt(0),
        marker_corners_px=tuple(pt(i) for i in range(1, 5)),
        body_corners_px=tuple(pt(i) for i in range(5, 9)),
        marker_in_view=bool(seen[1:5].all()), body_in_view=bool(seen[5:9].all()))


# ---------------------------------------------------------------------------------------------
# The one-call form


_RENDERERS: OrderedDict[tuple[object, ...], Renderer] = OrderedDict()
_RENDERERS_LOCK = threading.Lock()


def renderer_for(scene: Scene) -> Renderer:
    """A renderer for ``scene``'s ground.

    Shared by every scene with the same :attr:`~alligatr.sim.scene.Scene.ground_key`; the last
    four grounds are kept.
    """
    key = scene.ground_key
    with _RENDERERS_LOCK:
        renderer = _RENDERERS.get(key)
        if renderer is not None:
            _RENDERERS.move_to_end(key)
            return renderer
    renderer = Renderer(scene)
    with _RENDERERS_LOCK:
        _RENDERERS[key] = renderer
        while len(_RENDERERS) > 4:
            _RENDERERS.popitem(last=False)
    return renderer


def render(scene: Scene, K: npt.ArrayLike, distortion: npt.ArrayLike, size: tuple[int, int],
           position_enu: npt.ArrayLike, R_world_to_cam: npt.ArrayLike,
           rng: np.random.Generator, *, noise_sigma: float = 2.0, blur_px: float = 0.7,
           exposure: float = 1.0) -> Rendering:
    """Render ``scene`` (its vehicles included) from a camera pose; see :meth:`Renderer.render`.

    The scene's ground raster is built on the first call and reused by later calls with the
    same ground, whatever their vehicles.
    """
    return renderer_for(scene).render(K, distortion, size, position_enu, R_world_to_cam, rng,
                                      vehicles=scene.vehicles, noise_sigma=noise_sigma,
                                      blur_px=blur_px, exposure=exposure)


def ground_truth(scene: Scene, K: npt.ArrayLike, distortion: npt.ArrayLike,
                 size: tuple[int, int], position_enu: npt.ArrayLike,
                 R_world_to_cam: npt.ArrayLike) -> tuple[VehicleTruth, ...]:
    """The ground truth :func:`render` would report, without building or drawing a raster."""
    k, d, wh = _check_camera(K, distortion, size)
    _, r, t = _check_pose(position_enu, R_world_to_cam)
    camera = _Camera(k, d, wh)
    return tuple(_truth(camera, r, t, v) for v in scene.vehicles)
