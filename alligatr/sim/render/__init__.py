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
  :meth:`alligatr.perception.camera.CameraModel.from_fov` makes it) and so is the ground
  truth. OpenCV's functions (``cv2.aruco``, ``cv2.moments``, ``cv2.cornerSubPix``) count from
  the top-left pixel's centre instead: add 0.5 to their coordinates before comparing them with
  the truth. Inside this package everything is OpenCV's (``K`` shifted by half a pixel).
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

The package, one stage of a frame a module:

- ``renderer``: :class:`Renderer` (its caches, a frame's drawing, the blur, exposure and
  sensor noise) and the one-call :func:`render`, :func:`renderer_for` and :func:`ground_truth`.
- ``camera``: the camera's geometry: :func:`camera_rotation` from an attitude, the checked
  intrinsics and pose, the lens's distortion and its inverse, projection.
- ``ground``: the ground raster: grass, dirt paths and the clutter drawn in.
- ``sprites``: a vehicle's roof sprite: its body colour, quiet zone and ArUco marker.
- ``truth``: :class:`VehicleTruth`: where each vehicle is in a frame.
- ``rasters``: rasters with mip levels, the array types, homography scales.
"""

from __future__ import annotations

from alligatr.sim.render.camera import camera_rotation
from alligatr.sim.render.renderer import Renderer, Rendering, ground_truth, render, renderer_for
from alligatr.sim.render.truth import VehicleTruth

__all__ = [
    "Renderer",
    "Rendering",
    "VehicleTruth",
    "camera_rotation",
    "ground_truth",
    "render",
    "renderer_for",
]
