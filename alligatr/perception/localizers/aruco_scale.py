"""The ``aruco_scale`` localizer: a marker's known side, not the altimeter, sets the scale."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

from alligatr.api import Detection, Observation, VehicleAttitude
from alligatr.perception.localizers.pinhole import PIXEL_SIGMA_PROPERTY


class ArucoScaleLocalizer:
    """Places markers on the ground at the range their apparent size implies.

    Seed equations 5 to 7 and 10 and 11, with the full camera model and attitude in place of the
    small-angle scale ``s = L / dl_avg``: the four corners of ``detection.corners_px`` are
    undistorted and their rays rotated to ENU; the mean of the marker's four sides, per metre of
    height, against the known ``marker_size`` gives the height of the marker's plane below the
    camera, and the marker's centre is the mean of its corners on that plane
    (:func:`alligatr.perception.localizers.ground.aruco_points`). A biased altimeter therefore does
    not bias the point; ``pose.altitude_m`` is not read, and neither is ``altitude_sigma_m``.
    The same corners on the ground give the marker's heading there, the direction its top edge
    (corners 0 to 1) faces: the vehicle's front, :attr:`~alligatr.api.Observation.heading_rad`.

    Detections without four finite corners are dropped, as are markers whose rays do not point
    down or meet the ground farther than ten heights away; a pose whose position or attitude
    is not finite places nothing. The covariance propagates ``pixel_sigma`` on each of the
    eight corner coordinates and ``pose.attitude_sigma_rad`` on each of roll, pitch and yaw.
    :meth:`locate_frames` does the same for many frames, each with its own pose, in one pass.

    Args:
        params: ``marker_size`` (metres) and ``pixel_sigma`` (pixels), in SI as the registry
            converts them.
    """

    description: ClassVar[str] = (
        "Ground points scaled by an ArUco marker's known side instead of the altimeter, with "
        "the full camera model and attitude.")
    params_schema: ClassVar[Mapping[str, Any]] = {
        "type": "object",
        "additionalProperties": False,
        "properties": {
            "marker_size": {"x-quantity": "length", "x-exclusive-min": 0.0,
                            "description": "The marker's side, black border included."},
            "pixel_sigma": dict(PIXEL_SIGMA_PROPERTY,
                                description="One-sigma error of each marker corner's pixel "
                                            "coordinates, pixels."),
        },
        "required": ["marker_size"],
    }
    name: ClassVar[str] = "aruco_scale"

    def __init__(self, params: Mapping[str, Any]) -> None:
        self.marker_size_m = float(params["marker_size"])
        self.pixel_sigma_px = float(params.get("pixel_sigma", 1.0))

    def accepts(self, detection: Detection) -> bool:
        """True for a detection with a marker's four corners: the ones this can place.

        A sensor with several localizers gives each detection to the first that accepts it
        (:class:`~alligatr.perception.pipeline.SensorPipeline`).
        """
        corners = detection.corners_px
        return corners is not None and len(corners) == 4

    def locate(self, detections: Sequence[Detection], pose: VehicleAttitude,
               camera: Any) -> list[Observation]:
        """One observation per marker that can be placed, in the detections' order.

        Called once per frame, with the pose at the frame's capture time.

        Args:
            detections: The frame's detections; only those with four corners are used.
            pose: The drone at the frame's time.
            camera: A :class:`~alligatr.perception.camera.CameraModel`, a mission's
                :class:`~alligatr.mission.model.Sensor` or a preset's name.

        Raises:
            TypeError: ``camera`` is none of those.
            KeyError: ``camera`` names no preset.
        """
        if not detections:
            return []
        from alligatr.perception.localizers.ground import locate_aruco

        return locate_aruco(detections, pose, camera, self.marker_size_m,
                            self.pixel_sigma_px, self.name)

    def locate_frames(self, frames: Sequence[tuple[Sequence[Detection], VehicleAttitude]],
                      camera: Any) -> list[list[Observation]]:
        """:meth:`locate` on each ``(detections, pose)`` frame, in one vectorized pass.

        For each frame exactly what :meth:`locate` returns for it, in the frames' order (an
        empty list for a frame with no markers or an unusable pose), with one numpy pass over
        every frame's markers, each with its own frame's pose.

        Raises:
            TypeError: ``camera`` is none of those :meth:`locate` takes (only if some frame
                has detections).
            KeyError: ``camera`` names no preset (likewise).
        """
        if not any(len(detections) for detections, _ in frames):
            return [[] for _ in frames]
        from alligatr.perception.localizers.ground import locate_aruco_frames

        return locate_aruco_frames(frames, camera, self.marker_size_m, self.pixel_sigma_px,
                                   self.name)
