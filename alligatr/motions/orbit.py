"""``orbit``, a circle around the focus target's estimate: coarse and fine localization."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from alligatr.api import MotionContext, ParamProblem, Setpoint
from alligatr.geometry import wrap_angle
from alligatr.mission.schema import quantity_property as _quantity
from alligatr.motions.common import (
    XY,
    MissionView,
    Motion,
    estimate,
    params_object,
    speed_quantity,
)
from alligatr.units import LENGTH, format_quantity


class Orbit(Motion):
    """Circle the focus target's estimate at ``radius`` and ``speed``, facing it.

    The reference mission flies it for its coarse data (report 2.3.4) and, tighter, for its
    fine data: the informative manoeuvre AUT 8.1 asks for. Facing the target all the way
    round, the drone turns through every heading, so an error fixed to the drone that lasts
    the flight (a camera's mounting error, the autopilot's attitude bias) pushes the
    estimate a different way from each side and cancels out, where a hover keeps all of it
    (docs/errors.md measures both).

    The tracked angle ``theta`` (report 2.3.4) starts at the bearing from the estimate to the
    drone, so the orbit begins where the drone is, and advances by ``speed / radius`` radians
    a second, counter-clockwise for ``ccw``. The centre follows the estimate every tick.
    Without an estimate the drone holds its position and ``theta`` is forgotten, to be taken
    again from the drone's bearing when the estimate returns.

    With ``facing: target`` (the default) the nose points at the target, which puts it on the
    cameras' wide image axis (image x is body x): from 45 ft on a 15 ft circle the target is
    18 degrees off nadir, inside the wide camera's 51 degree half-width with room for the
    copter's pitch as it turns onto each new point of the circle and for an altimeter that
    reads high (one that reads 6 m high puts it 31 degrees off nadir). The bank the circle
    needs tips the image across, along its short axis, where the target is not.

    Attributes:
        theta_rad: The angle on the circle, from east, counter-clockwise, in [-pi, pi); None
            while there is no estimate to circle.
    """

    uses_focus = True

    description = "Circle the focus target at a radius and speed."
    params_schema = params_object({
        "radius": _quantity("length", "Radius of the circle around the target.", above=0.0),
        "speed": speed_quantity("Speed along the circle."),
        "altitude": _quantity("length", "Altitude of the circle.", above=0.0),
        "direction": {"enum": ["ccw", "cw"], "default": "ccw",
                      "description": "ccw: counter-clockwise seen from above; cw: clockwise."},
        "facing": {"enum": ["target", "fixed"], "default": "target",
                   "description": "target: the nose points at the target; fixed: the heading "
                                  "is left as it is."},
    }, "radius", "speed", "altitude")
    _entry_point = "orbit"

    def __init__(self, params: Mapping[str, Any]) -> None:
        super().__init__(params)
        self._radius_m = float(params["radius"])
        self._speed_mps = float(params["speed"])
        self._altitude_m = float(params["altitude"])
        sign = 1.0 if params.get("direction", "ccw") == "ccw" else -1.0
        self._rate_radps = sign * self._speed_mps / self._radius_m
        self._facing = params.get("facing", "target") == "target"
        self._theta_rad: float | None = None

    @property
    def theta_rad(self) -> float | None:
        """The angle on the circle (radians from east, counter-clockwise), or None."""
        return self._theta_rad

    def check(self, mission: MissionView) -> list[ParamProblem]:
        """As for every primitive, and a circle that does not fit in the field."""
        problems = super().check(mission)
        field = mission.field
        room_m = min(field.width_m, field.length_m)
        if 2.0 * self._radius_m >= room_m:
            problems.append(ParamProblem(
                "radius",
                f"radius {format_quantity(self._radius_m, LENGTH)} leaves no room in the "
                f"field: the circle is {format_quantity(2.0 * self._radius_m, LENGTH)} across "
                f"and the field {format_quantity(room_m, LENGTH)}",
                f"use a radius below {format_quantity(room_m / 2.0, LENGTH)}"))
        return problems

    def _bearing(self, ctx: MotionContext, centre: XY) -> float:
        return math.atan2(ctx.drone.y_m - centre[1], ctx.drone.x_m - centre[0])

    def _reset(self, ctx: MotionContext) -> None:
        centre = estimate(ctx.focus_target)
        self._theta_rad = None if centre is None else self._bearing(ctx, centre)

    def _setpoint(self, ctx: MotionContext, dt_s: float) -> Setpoint:
        centre, tracking = self._focus_or_hold(ctx)
        if not tracking:
            self._theta_rad = None
            return Setpoint(*centre, self._altitude_m, speed_mps=self._speed_mps)
        if self._theta_rad is None:
            self._theta_rad = self._bearing(ctx, centre)
        else:
            self._theta_rad = wrap_angle(self._theta_rad + self._rate_radps * dt_s)
        x = centre[0] + self._radius_m * math.cos(self._theta_rad)
        y = centre[1] + self._radius_m * math.sin(self._theta_rad)
        yaw = (math.atan2(centre[1] - ctx.drone.y_m, centre[0] - ctx.drone.x_m)
               if self._facing else None)
        return Setpoint(x, y, self._altitude_m, yaw_rad=yaw, speed_mps=self._speed_mps)
