"""Ground truth: where each vehicle's body and marker are in a frame (the API's pixels)."""

from __future__ import annotations

from dataclasses import dataclass

from alligatr.sim.render.camera import Camera
from alligatr.sim.render.rasters import F64
from alligatr.sim.render.sprites import vehicle_points
from alligatr.sim.scene import VehicleLook


@dataclass(frozen=True)
class VehicleTruth:
    """Where a vehicle is in a rendered frame.

    Pixels as :class:`alligatr.api.Detection` counts them, from the top-left pixel's corner
    (OpenCV's detectors report half a pixel less; see :mod:`alligatr.sim.render`'s notes).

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


def vehicle_truth(camera: Camera, r: F64, t: F64, vehicle: VehicleLook) -> VehicleTruth:
    """Where ``vehicle`` is in the frame of ``camera`` at the pose ``r``, ``t``."""
    pixels, ideal, _ = camera.project(r, t, vehicle_points(vehicle))
    seen = camera.in_view(pixels, ideal)

    def pt(i: int) -> tuple[float, float]:  # back to the API's corner-origin pixels
        return (float(pixels[i, 0]) + 0.5, float(pixels[i, 1]) + 0.5)

    return VehicleTruth(
        name=vehicle.name, marker_id=vehicle.marker_id, body_px=pt(0), marker_px=pt(0),
        marker_corners_px=tuple(pt(i) for i in range(1, 5)),
        body_corners_px=tuple(pt(i) for i in range(5, 9)),
        marker_in_view=bool(seen[1:5].all()), body_in_view=bool(seen[5:9].all()))
