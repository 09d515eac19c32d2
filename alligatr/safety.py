"""The one function that keeps setpoints inside the geofence."""

from __future__ import annotations

import math
from dataclasses import replace

from alligatr.api import Setpoint
from alligatr.geometry import wrap_angle
from alligatr.mission.model import Field


def clamp(setpoint: Setpoint, field: Field) -> Setpoint:
    """Return ``setpoint`` moved to the nearest point inside the geofence.

    This is the only place setpoints are bounded: every primitive's output passes through it,
    so no primitive can fly the drone out of the field or its altitude band (AUT 1.1, 1.2).
    A setpoint marked ``transit`` (the legs between the pad and the field) is bounded by the
    transit box instead, which holds the field and the pad from the ground up. A non-finite
    coordinate becomes the fence's centre on that axis, a non-finite yaw no yaw, and a
    non-positive or non-finite speed no speed limit, so nothing a broken primitive computes can
    reach the autopilot.
    """
    box = field.transit if setpoint.transit else field.fence
    x, y, z = box.clamp(setpoint.x_m, setpoint.y_m, setpoint.z_m)
    yaw = setpoint.yaw_rad
    if yaw is not None:
        yaw = wrap_angle(yaw) if math.isfinite(yaw) else None
    speed = setpoint.speed_mps
    if speed is not None and (not math.isfinite(speed) or speed <= 0):
        speed = None
    return replace(setpoint, x_m=x, y_m=y, z_m=z, yaw_rad=yaw, speed_mps=speed)
