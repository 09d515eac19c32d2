"""The one function that keeps setpoints inside the geofence."""

from __future__ import annotations

import math
from dataclasses import replace

from alligatr.api import Setpoint
from alligatr.geometry import Box, wrap_angle
from alligatr.mission.model import Field

#: How far inside the fence's sides and its altitude band the engine keeps its setpoints (as an
#: autopilot's fence margin does), so that a drone overshooting by a little never leaves the
#: fence and trips the boundary rule. Primitives judge "reached" against the point the engine
#: will really send (:func:`reachable_xy`).
FENCE_MARGIN_M = 1.0
FENCE_VERTICAL_MARGIN_M = 0.3


def reachable_xy(x_m: float, y_m: float, field: Field) -> tuple[float, float]:
    """Where the engine's clamp sends a point of the field: ``FENCE_MARGIN_M`` inside it."""
    sp = clamp(Setpoint(x_m, y_m, field.altitude_min_m), field, margin_m=FENCE_MARGIN_M)
    return sp.x_m, sp.y_m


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
