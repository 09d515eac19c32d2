"""The camera model: intrinsics, lens distortion, the mount, and the frames a pixel goes through.

- :mod:`~alligatr.perception.camera.model`: :class:`CameraModel`, a lens on a mount.
- :mod:`~alligatr.perception.camera.rotations`: the rotations between the frames below.
- :mod:`~alligatr.perception.camera.presets`: the cameras the design uses, and :func:`as_camera`.
- :mod:`~alligatr.perception.camera.calibration`: :func:`calibrate` from checkerboard views.

Frames and conventions (fixed across alligatr; the localizers, the renderer and the mock
camera all use these):

- **Pixels** follow OpenCV: ``u`` to the right along the image's x-axis, ``v`` down. The
  principal point of :meth:`CameraModel.from_fov` is the image's centre ``(w/2, h/2)`` (the
  seed's equations 1 and 2 with ``c_x = w/2``), as :class:`~alligatr.api.Detection` counts
  from the top-left pixel's corner.
- **Camera**: OpenCV's frame, x along ``u``, y along ``v``, z out of the lens. Normalized image
  coordinates are ``(x/z, y/z)`` of a point in this frame, after undistortion.
- **Mount**: both cameras point straight down with the image's x-axis along the body's x-axis,
  so with no mount rotation the camera frame *is* the body's FRD frame (x forward = ``u``,
  y right = ``v``, z down = the optical axis). ``mount_rad`` (from
  :attr:`alligatr.mission.model.Sensor.mount_rad`) is a roll, pitch and yaw of the camera
  relative to that, composed like the body's attitude (yaw, then pitch, then roll): a positive
  mount pitch tilts the optical axis forward, as a nose-up pitch of the whole drone would.
- **Body**: FRD (x forward, y right, z down). Roll and pitch are aerospace: positive roll puts
  the right wing down, positive pitch the nose up. Yaw is ENU: the heading of body x from
  east, counter-clockwise (as :class:`~alligatr.api.VehicleAttitude` has it).
- **World**: the field frame, ENU (x east, y north, z up), ground plane ``z = 0``.

The body-to-ENU rotation goes through NED, where the aerospace sequence is defined:
``R_enu_body = T @ Rz(pi/2 - yaw) @ Ry(pitch) @ Rx(roll)`` with ``T`` swapping north and east
and flipping down to up (an ENU yaw from east, counter-clockwise, is a NED heading from north,
clockwise, of ``pi/2 - yaw``). Check: level with yaw 0 the nose points east and the right wing
south, so a pixel right of the principal point (body x) lands east of the drone and a pixel
below it (body y) lands south.

This package imports numpy and OpenCV; the mission layer never imports it (``validate`` and
``graph`` do not touch pixels). :class:`~alligatr.errors.CalibrationError` is defined with the
other errors and re-exported here.
"""

from __future__ import annotations

from alligatr.errors import CalibrationError
from alligatr.perception.camera.calibration import calibrate
from alligatr.perception.camera.model import CameraModel, read_intrinsics
from alligatr.perception.camera.presets import PRESETS, as_camera, preset
from alligatr.perception.camera.rotations import body_to_enu, body_to_enu_columns, rotation_zyx

__all__ = [
    "PRESETS",
    "CalibrationError",
    "CameraModel",
    "as_camera",
    "body_to_enu",
    "body_to_enu_columns",
    "calibrate",
    "preset",
    "read_intrinsics",
    "rotation_zyx",
]
