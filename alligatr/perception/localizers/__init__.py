"""The built-in localizers: detections in pixels to observations on the ground (ENU).

Entry-point group ``alligatr.localizers``; the names are those a mission uses:

- ``pinhole`` (:class:`~alligatr.perception.localizers.pinhole.PinholeLocalizer`): the exact ray and
  ground-plane intersection, scaled by the altimeter.
- ``aruco_scale`` (:class:`~alligatr.perception.localizers.aruco_scale.ArucoScaleLocalizer`): the
  scale from a marker's known side instead of the altimeter.

Both are batched: one ``locate`` call per frame, vectorized with numpy over its detections.
The classes import numpy only when they locate, so ``validate`` and ``graph`` build them
without it. Their mathematics:

- :mod:`~alligatr.perception.localizers.ground`: detections placed on the ground, covariances.
- :mod:`~alligatr.perception.localizers.rays`: pixels' rays to the ground and their Jacobians.

Frames and angles are those of :mod:`alligatr.perception.camera`: pixels (OpenCV), camera
(OpenCV: x along ``u``, y along ``v``, z out of the lens), which with no mount rotation is the
body's FRD frame pointing straight down; body FRD with aerospace roll and pitch and an ENU yaw
(from east, counter-clockwise); the field's ENU frame with the ground at ``z = 0``.
"""

from __future__ import annotations

from alligatr.perception.localizers.aruco_scale import ArucoScaleLocalizer
from alligatr.perception.localizers.pinhole import PinholeLocalizer

__all__ = ["ArucoScaleLocalizer", "PinholeLocalizer"]
