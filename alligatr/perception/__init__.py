"""Perception: a camera's frames to detections in pixels, and detections to points on the ground.

- :mod:`~alligatr.perception.camera`: the camera model, its frames, presets and calibration.
- :mod:`~alligatr.perception.capture`: real cameras read in threads, and their detection worker.
- :mod:`~alligatr.perception.pipeline`: one sensor's detectors and localizers run on a frame.
- :mod:`~alligatr.perception.detectors`: the built-in detectors (``blob``, ``aruco``).
- :mod:`~alligatr.perception.localizers`: the built-in localizers (``pinhole``, ``aruco_scale``).

What comes after (observations into tracks and estimates) is :mod:`alligatr.tracking`; the
budget a plugin's call is timed against is :mod:`alligatr.budgets`. Names are imported on first
use, so importing a plugin class (``validate`` builds them offline) loads neither numpy nor
OpenCV.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from alligatr._lazy import lazy_getattr

if TYPE_CHECKING:
    from alligatr.perception.camera import PRESETS, CameraModel, as_camera, calibrate, preset
    from alligatr.perception.capture import (
        CaptureSource,
        DetectionResult,
        DetectionWorker,
        has_gstreamer,
    )
    from alligatr.perception.pipeline import SensorPipeline, SensorResult, merge_detections

_EXPORTS = {
    "PRESETS": "alligatr.perception.camera",
    "CameraModel": "alligatr.perception.camera",
    "as_camera": "alligatr.perception.camera",
    "calibrate": "alligatr.perception.camera",
    "preset": "alligatr.perception.camera",
    "CaptureSource": "alligatr.perception.capture",
    "DetectionResult": "alligatr.perception.capture",
    "DetectionWorker": "alligatr.perception.capture",
    "has_gstreamer": "alligatr.perception.capture",
    "SensorPipeline": "alligatr.perception.pipeline",
    "SensorResult": "alligatr.perception.pipeline",
    "merge_detections": "alligatr.perception.pipeline",
}

__all__ = [
    "PRESETS",
    "CameraModel",
    "CaptureSource",
    "DetectionResult",
    "DetectionWorker",
    "SensorPipeline",
    "SensorResult",
    "as_camera",
    "calibrate",
    "has_gstreamer",
    "merge_detections",
    "preset",
]


__getattr__ = lazy_getattr(__name__, _EXPORTS, globals())
