"""The ``pinhole`` localizer: each detection's ray meets the ground, scaled by the altimeter."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

from alligatr.api import Detection, Observation, VehicleAttitude

PIXEL_SIGMA_PROPERTY: Mapping[str, Any] = {
    "x-quantity": "number", "default": 1.0, "x-min": 0.0,
    "description": "One-sigma error of a detection's pixel coordinates, pixels."}


class PinholeLocalizer:
    """Exact ray and ground-plane intersection with the full attitude.

    For each detection: undistort its centroid, form the ray in the camera frame, rotate it by the
    mount and by the body's roll, pitch and yaw, and intersect it with the ground plane ``z = 0``
    from the drone's (x, y) at ``pose.altitude_m``
    (:func:`alligatr.perception.localizers.ground.pinhole_points`). Rays that do not point down, or
    that meet the ground farther than ten heights away, are dropped, as are detections with pixels
    that are not finite; a pose that is not finite or has no height above the ground places nothing.
    Each observation's covariance propagates ``pixel_sigma`` on the centroid,
    ``pose.altitude_sigma_m`` and ``pose.attitude_sigma_rad`` (on each of roll, pitch and yaw)
    through the intersection's Jacobian.

    :meth:`locate_frames` does the same for many frames, each with its own pose, in one pass.

    Unlike the seed's equations 12 and 13, which add roll and pitch to the pointing angles
    one axis at a time (:func:`~alligatr.perception.localizers.rays.seed_ground_point`), this stays
    exact at an orbit's bank angle and at the image's corners.

    Args:
        params: ``pixel_sigma`` (pixels), in SI as the registry converts them.
    """

    description: ClassVar[str] = (
        "Exact ray and ground-plane intersection from the altimeter's height and the full "
        "attitude, with propagated covariance.")
    params_schema: ClassVar[Mapping[str, Any]] = {
        "type": "object",
        "additionalProperties": False,
        "properties": {"pixel_sigma": dict(PIXEL_SIGMA_PROPERTY)},
    }
    name: ClassVar[str] = "pinhole"

    def __init__(self, params: Mapping[str, Any]) -> None:
        self.pixel_sigma_px = float(params.get("pixel_sigma", 1.0))

    def locate(self, detections: Sequence[Detection], pose: VehicleAttitude,
               camera: Any) -> list[Observation]:
        """One observation per detection that can be placed, in the detections' order.

        Called once per frame, with the pose at the frame's capture time.

        Args:
            detections: The frame's detections.
            pose: The drone at the frame's time.
            camera: A :class:`~alligatr.perception.camera.CameraModel`, a mission's
                :class:`~alligatr.mission.model.Sensor` or a preset's name.

        Raises:
            TypeError: ``camera`` is none of those.
            KeyError: ``camera`` names no preset.
        """
        if not detections:
            return []
        from alligatr.perception.localizers.ground import locate_pinhole

        return locate_pinhole(detections, pose, camera, self.pixel_sigma_px, self.name)

    def locate_frames(self, frames: Sequence[tuple[Sequence[Detection], VehicleAttitude]],
                      camera: Any) -> list[list[Observation]]:
        """:meth:`locate` on each ``(detections, pose)`` frame, in one vectorized pass.

        For each frame exactly what :meth:`locate` returns for it, in the frames' order (an
        empty list for a frame with no detections or an unusable pose), with one numpy pass
        over every frame's detections, each with its own frame's pose: the run loop places a
        planner tick's frames in one call instead of one per frame.

        Raises:
            TypeError: ``camera`` is none of those :meth:`locate` takes (only if some frame
                has detections).
            KeyError: ``camera`` names no preset (likewise).
        """
        if not any(len(detections) for detections, _ in frames):
            return [[] for _ in frames]
        from alligatr.perception.localizers.ground import locate_pinhole_frames

        return locate_pinhole_frames(frames, camera, self.pixel_sigma_px, self.name)
