"""The camera model."""

from __future__ import annotations

from alligatr.perception.camera.model import (
    PRESETS,
    CalibrationError,
    CameraModel,
    as_camera,
    body_to_enu,
    body_to_enu_columns,
    calibrate,
    preset,
    rotation_zyx,
)

__all__ = [
    "PRESETS",
    "CalibrationError",
    "CameraModel",
    "as_camera",
    "body_to_enu",
    "body_to_enu_columns",
    "calibrate",
    "preset",
    "rotation_zyx",
]
