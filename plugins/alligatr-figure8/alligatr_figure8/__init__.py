"""A figure-eight motion primitive for alligatr, registered through an entry point."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any, ClassVar

from alligatr.api import MotionContext, ParamProblem, Setpoint
from alligatr.mission.model import Mission
from alligatr.units import LENGTH, format_quantity

__all__ = ["FigureEight"]


class FigureEight:
    """Fly a lemniscate of Gerono centred on the focus target's estimate.

    The path is ``(a sin t, a sin t cos t)`` with ``a`` half the size, rotated by ``heading``:
    it passes over the target twice per lap. The parameter ``t`` advances so that the mean
    speed along the path is ``speed``.
    """

    description: ClassVar[str] = "Fly a figure eight over the focus target."
    params_schema: ClassVar[Mapping[str, Any]] = {
        "type": "object",
        "properties": {
            "size": {"x-quantity": "length", "x-exclusive-min": 0,
                     "description": "Length of the eight along its long axis."},
            "speed": {"x-quantity": "speed", "x-exclusive-min": 0, "default": "2 m/s",
                      "description": "Mean speed along the path."},
            "altitude": {"x-quantity": "length", "description": "Altitude of the pattern."},
            "heading": {"x-quantity": "angle", "default": "0 deg",
                        "description": "Direction of the long axis, from east, counter-clockwise."},
        },
        "required": ["size", "altitude"],
        "additionalProperties": False,
    }
    # The lemniscate's length for a = 1, so that t advances at speed / (a * this / 2 pi).
    _UNIT_LENGTH = 6.0972

    def __init__(self, params: Mapping[str, Any]) -> None:
        self.half_m = float(params["size"]) / 2.0
        self.speed_mps = float(params["speed"])
        self.altitude_m = float(params["altitude"])
        self.heading_rad = float(params["heading"])
        self.t = 0.0
        self._last: float | None = None

    def check(self, mission: Mission) -> Iterable[ParamProblem]:
        """An altitude outside the band, or an eight larger than the field."""
        f = mission.field
        if not f.altitude_min_m <= self.altitude_m <= f.altitude_max_m:
            yield ParamProblem("altitude", f"altitude {format_quantity(self.altitude_m, LENGTH)}"
                               " is outside the band", "use an altitude inside field.altitude")
        if 2 * self.half_m >= min(f.width_m, f.length_m):
            yield ParamProblem("size", "the eight is as large as the field",
                               "use a size well under the field's width")

    def start(self, ctx: MotionContext) -> None:
        """Called on entry to the phase: start at the crossing point, over the target."""
        self.t = 0.0
        self._last = ctx.time_s

    def step(self, ctx: MotionContext) -> Setpoint:
        """The next point of the eight, around the focus target's latest estimate."""
        if self._last is None:
            self.start(ctx)
        last = ctx.time_s if self._last is None else self._last
        dt = max(0.0, ctx.time_s - last)
        self._last = ctx.time_s
        self.t += self.speed_mps * dt * 2 * math.pi / (self.half_m * self._UNIT_LENGTH)
        target = ctx.focus_target
        if target is None or target.x_m is None or target.y_m is None:
            cx, cy = ctx.drone.x_m, ctx.drone.y_m
        else:
            cx, cy = target.x_m, target.y_m
        u = self.half_m * math.sin(self.t)
        v = self.half_m * math.sin(self.t) * math.cos(self.t)
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        return Setpoint(cx + c * u - s * v, cy + s * u + c * v, self.altitude_m,
                        speed_mps=self.speed_mps)

    def stop(self) -> None:
        """Called on exit from the phase."""
        self._last = None
