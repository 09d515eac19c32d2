"""The renderer: a frame of a scene from a camera pose, and the one-call form.

:class:`Renderer` keeps a scene's rasters and the cameras' grids and noise banks; a frame is
the ground warped by its homography, each vehicle's sprite warped and blended, the sky where
rays miss the ground, then blur, exposure and sensor noise.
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

from alligatr.sim.render.camera import Camera, check_camera, check_pose
from alligatr.sim.render.ground import build_ground
from alligatr.sim.render.rasters import F64, U8, homography_scale, to_u8
from alligatr.sim.render.sprites import Sprite, build_sprite, vehicle_to_world
from alligatr.sim.render.truth import VehicleTruth, vehicle_truth
from alligatr.sim.scene import Scene, VehicleLook

SKY_BGR = (235, 215, 195)
# Sensor noise comes from a bank of round(32 z), z ~ N(0, 1), read from a random offset per
# frame: drawing 2.8 million normal numbers per 1280 x 720 frame would cost 35 ms.
_NOISE_SCALE = 32.0
_NOISE_SLACK = 1 << 20
_CACHE_SIZE = 8


@dataclass(frozen=True)
class Rendering:
    """A rendered frame and what is in it.

    Attributes:
        image: ``H x W x 3`` uint8, BGR.
        truth: One entry per vehicle of the scene, in the scene's order.
    """

    image: U8
    truth: tuple[VehicleTruth, ...]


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
        self._ground = build_ground(scene)
        self._lock = threading.Lock()
        self._sprites: dict[tuple[object, ...], Sprite] = {}
        self._cameras: OrderedDict[tuple[object, ...], Camera] = OrderedDict()
        self._noise: OrderedDict[int, npt.NDArray[np.int8]] = OrderedDict()
        for vehicle in scene.vehicles:
            self._sprite(vehicle)

    # -- caches

    def _sprite(self, vehicle: VehicleLook) -> Sprite:
        key = (vehicle.length_m, vehicle.width_m, vehicle.color_bgr, vehicle.marker_id,
               vehicle.marker_dictionary, vehicle.marker_side_m)
        sprite = self._sprites.get(key)
        if sprite is None:
            sprite = build_sprite(vehicle)
            with self._lock:
                self._sprites[key] = sprite
        return sprite

    def _camera(self, K: F64, dist: F64, size: tuple[int, int]) -> Camera:
        key = (K.tobytes(), dist.tobytes(), size)
        with self._lock:
            camera = self._cameras.get(key)
            if camera is not None:
                self._cameras.move_to_end(key)
                return camera
        camera = Camera(K, dist, size)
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
        k, d, wh = check_camera(K, distortion, size)
        _, r, t = check_pose(position_enu, R_world_to_cam)
        camera = self._camera(k, d, wh)
        return tuple(vehicle_truth(camera, r, t, v)
                     for v in (self.scene.vehicles if vehicles is None else vehicles))

    def render(self, K: npt.ArrayLike, distortion: npt.ArrayLike, size: tuple[int, int],
               position_enu: npt.ArrayLike, R_world_to_cam: npt.ArrayLike,
               rng: np.random.Generator, *, vehicles: Sequence[VehicleLook] | None = None,
               noise_sigma: float = 2.0, blur_px: float = 0.7,
               exposure: float = 1.0) -> Rendering:
        """Render one frame.

        Args:
            K: The 3 x 3 camera matrix, in pixels counted from the top-left pixel's corner
                (see :mod:`alligatr.sim.render`'s notes).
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
        k, d, wh = check_camera(K, distortion, size)
        _, r, t = check_pose(position_enu, R_world_to_cam)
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
            image = to_u8(cv2.GaussianBlur(image, (0, 0), blur_px))
        offset = int(rng.integers(0, _NOISE_SLACK))
        if noise_sigma > 0:
            n = w * h * 3
            noise = self._noise_bank(n)[offset:offset + n].reshape(h, w, 3)
            image = to_u8(cv2.addWeighted(image, exposure, noise, noise_sigma / _NOISE_SCALE, 0.0,
                                         dtype=cv2.CV_8U))
        elif exposure != 1.0:
            image = to_u8(cv2.convertScaleAbs(image, alpha=exposure))
        return Rendering(image, tuple(vehicle_truth(camera, r, t, v) for v in drawn))

    def _draw_ground(self, camera: Camera, img_from_world: F64) -> U8:
        w, h = camera.size
        # The mip level suits the ground where the optical axis meets it (full detail when the
        # axis misses the ground). The third coordinate of H^-1 p is 1 / depth: > 0 in front.
        axis = np.linalg.solve(img_from_world, [camera.K[0, 2], camera.K[1, 2], 1.0])
        scale = 1.0
        if axis[2] > 0:
            px_from_world = np.linalg.inv(self._ground.plane_from_px)
            at = _apply(px_from_world, (axis[0] / axis[2], axis[1] / axis[2]))
            scale = homography_scale(img_from_world @ self._ground.plane_from_px, at)
        raster, world_from_px = self._ground.level(scale)
        img_from_px = img_from_world @ world_from_px
        if not camera.distorted:
            return to_u8(cv2.warpPerspective(raster, img_from_px, (w, h), flags=cv2.INTER_LINEAR,
                                            borderMode=cv2.BORDER_REFLECT))
        src = camera.sample_map(np.linalg.inv(img_from_px))
        return to_u8(cv2.remap(raster, src, None, cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_REFLECT))

    def _draw_vehicle(self, image: U8, camera: Camera, r: F64, t: F64, img_from_world: F64,
                      vehicle: VehicleLook) -> None:
        sprite = self._sprite(vehicle)
        world_from_local = vehicle_to_world(vehicle)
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
        patch, local_from_px = sprite.mip.level(homography_scale(img_from_px0, centre_px0))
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


def _fill_sky(image: U8, camera: Camera, r: F64) -> None:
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
    k, d, wh = check_camera(K, distortion, size)
    _, r, t = check_pose(position_enu, R_world_to_cam)
    camera = Camera(k, d, wh)
    return tuple(vehicle_truth(camera, r, t, v) for v in scene.vehicles)
