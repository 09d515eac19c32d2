"""The legs between the pad and the field: ``climb`` (take-off) and ``return_home``.

Their setpoints are ``transit``: the pad is outside the field and below the band.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from alligatr.api import MotionContext, Setpoint
from alligatr.mission.schema import quantity_property as _quantity
from alligatr.motions.common import XY, Motion, optional_quantity, params_object, speed_property


class Climb(Motion):
    """Take-off: straight up from where the drone stands to ``altitude``.

    The (x, y) is the drone's at ``start``, so the climb is vertical even if it drifts. The
    setpoint is ``transit``: the pad is outside the field and below the band.
    """

    description = "Climb straight up from the pad to an altitude."
    params_schema = params_object({
        "altitude": _quantity("length", "Altitude to climb to, above the pad's ground.",
                              above=0.0),
    }, "altitude")
    _entry_point = "climb"

    def __init__(self, params: Mapping[str, Any]) -> None:
        super().__init__(params)
        self._altitude_m = float(params["altitude"])
        self._origin_xy: XY | None = None

    def _reset(self, ctx: MotionContext) -> None:
        self._origin_xy = (ctx.drone.x_m, ctx.drone.y_m)

    def _setpoint(self, ctx: MotionContext, dt_s: float) -> Setpoint:
        assert self._origin_xy is not None  # set by start, which step calls first
        x, y = self._origin_xy
        return Setpoint(x, y, self._altitude_m, transit=True)


class ReturnHome(Motion):
    """Complete: fly back over the launch pad at ``altitude`` and hold for a manual landing.

    The setpoint is ``transit``: the pad is outside the field.
    """

    description = "Fly back over the launch pad and hold for a manual landing."
    params_schema = params_object({
        "altitude": _quantity("length", "Altitude of the leg home.", above=0.0),
        "speed": speed_property(),
    }, "altitude")
    _entry_point = "return_home"

    def __init__(self, params: Mapping[str, Any]) -> None:
        super().__init__(params)
        self._altitude_m = float(params["altitude"])
        self._speed_mps = optional_quantity(params, "speed")

    def _setpoint(self, ctx: MotionContext, dt_s: float) -> Setpoint:
        x, y = ctx.field.home_m
        return Setpoint(x, y, self._altitude_m, speed_mps=self._speed_mps, transit=True)
