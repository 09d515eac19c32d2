"""The one function that keeps setpoints inside the geofence."""

from __future__ import annotations

import math
from dataclasses import replace

from alligatr.api import Setpoint
from alligatr.geometry import Box, wrap_angle
from alligatr.mission.model import Field


def clamp(setpoint: Setpoint, field: Field, *, margin_m: float = 0.0,
          vertical_margin_m: float = 0.0) -> Setpoint:
    """Return ``setpoint`` moved to the nearest point inside the geofence.

    ``margin_m`` and ``vertical_margin_m`` keep it that far inside the fence's sides and its
    altitude band (each at most a quarter of the field's smaller side or of the band), as an
    autopilot's fence margin does, so that a drone that overshoots its setpoint by a little
    is still inside; the engine uses them. The transit box has no margin (the pad is on its
    edge).

    This is the only place setpoints are bounded: every primitive's output passes through it,
    so no primitive can fly the drone out of the field or its altitude band (AUT 1.1, 1.2).
    A setpoint marked ``transit`` (the legs between the pad and the field) is bounded by the
    transit box instead, which holds the field and the pad from the ground up. A non-finite
    coordinate becomes the fence's centre on that axis, a non-finite yaw no yaw, and a
    non-positive or non-finite speed no speed limit, so nothing a broken primitive computes can
    reach the autopilot.
    """
    box = field.transit if setpoint.transit else field.fence
    if not setpoint.transit and (margin_m > 0.0 or vertical_margin_m > 0.0):
        h = min(max(margin_m, 0.0), 0.25 * min(box.x_max - box.x_min, box.y_max - box.y_min))
        v = min(max(vertical_margin_m, 0.0), 0.25 * (box.z_max - box.z_min))
        box = Box(box.x_min + h, box.y_min + h, box.z_min + v, box.x_max - h, box.y_max - h,
                  box.z_max - v)
    x, y, z = box.clamp(setpoint.x_m, setpoint.y_m, setpoint.z_m)
    yaw = setpoint.yaw_rad
    if yaw is not None:
        yaw = wrap_angle(yaw) if math.isfinite(yaw) else None
    speed = setpoint.speed_mps
    if speed is not None and (not math.isfinite(speed) or speed <= 0):
        speed = None
    return replace(setpoint, x_m=x, y_m=y, z_m=z, yaw_rad=yaw, speed_mps=speed)
