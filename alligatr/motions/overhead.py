"""Flying directly over the focus target: ``trail`` (following it) and ``hold`` (hovering).

Both are one primitive, over the focus's estimate at an altitude: ``trail`` aims ahead of it
along its velocity, ``hold`` at it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from alligatr.api import MotionContext, Setpoint
from alligatr.mission.schema import quantity_property as _quantity
from alligatr.motions.common import Motion, params_object


class _OverFocus(Motion):
    """Directly over the focus's estimate, ``_lead_s`` seconds ahead, at ``altitude``.

    Without an estimate, hold where the drone was when it went missing.
    """

    uses_focus = True

    _lead_s = 0.0

    def __init__(self, params: Mapping[str, Any]) -> None:
        super().__init__(params)
        self._altitude_m = float(params["altitude"])

    def _setpoint(self, ctx: MotionContext, dt_s: float) -> Setpoint:
        (x, y), _ = self._focus_or_hold(ctx, self._lead_s)
        return Setpoint(x, y, self._altitude_m)


class Trail(_OverFocus):
    """Trail: follow the focus target, aiming ``lead`` seconds ahead along its velocity."""

    description = "Follow the focus target from above, optionally leading it."
    params_schema = params_object({
        "altitude": _quantity("length", "Altitude to follow at.", default="30 ft", above=0.0),
        "lead": _quantity("time", "Aim at the estimate predicted this far ahead from the "
                          "target's velocity.", default="0 s", minimum=0.0),
    })
    _entry_point = "trail"

    def __init__(self, params: Mapping[str, Any]) -> None:
        super().__init__(params)
        self._lead_s = float(params["lead"])


class Hold(_OverFocus):
    """Fine localization: hover directly over the focus target's estimate."""

    description = "Hover directly over the focus target."
    params_schema = params_object({
        "altitude": _quantity("length", "Altitude to hover at.", default="30 ft", above=0.0),
    })
    _entry_point = "hold"
