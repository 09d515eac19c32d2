"""What the built-in primitives share: the lifecycle base class, parameter schemas, estimates.

:class:`Motion` gives every primitive its lazy start, dt bookkeeping, holding position and the
parameter checks ``validate`` runs; the schema builders keep the primitives' parameters
alike (closed objects, speeds within what ArduCopter flies).
"""

from __future__ import annotations

import difflib
import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, ClassVar, Protocol

from alligatr.api import MotionContext, ParamProblem, Setpoint, TargetView
from alligatr.errors import PluginError
from alligatr.mission.model import Field, Sensor
from alligatr.mission.schema import quantity_property as _quantity
from alligatr.units import LENGTH, format_quantity

XY = tuple[float, float]

# Slack for comparing lengths that went through unit conversion (30 ft is 9.144 m both as a
# parameter and as the band's bottom, but the two may differ in the last bit).
_EPS_M = 1e-9


class MissionView(Protocol):
    """The part of a mission that ``check`` reads.

    A :class:`~alligatr.mission.model.Mission` has it, and so does any stand-in with the same
    two attributes.
    """

    @property
    def field(self) -> Field:
        """The mission's field."""

    @property
    def sensors(self) -> Mapping[str, Sensor]:
        """The mission's sensors, by name."""


# --- parameter schemas ---------------------------------------------------------------------


def params_object(properties: dict[str, dict[str, Any]], *required: str) -> Mapping[str, Any]:
    """A closed parameters object: unknown keys are errors, ``required`` must be given."""
    schema: dict[str, Any] = {"type": "object", "additionalProperties": False,
                              "properties": properties}
    if required:
        schema["required"] = list(required)
    return schema


def sensor_property(purpose: str) -> dict[str, Any]:
    """The schema of a ``sensor`` parameter, the sensor that serves ``purpose``."""
    return {"type": "string", "minLength": 1,
            "description": f"The sensor (a name under sensors:) {purpose}."}


# ArduCopter flies GUIDED position targets at WPNAV_SPEED: 10 m/s by default, 20 m/s at most
# (AC_WPNav.cpp's @Range: 20 2000, in cm/s).
_SPEED_MAX_MPS = 20.0
_SPEED_USUAL_MPS = 10.0
_SPEED_WHY = ("ArduCopter flies GUIDED targets at WPNAV_SPEED, 10 m/s by default and 20 m/s at "
              "most")


def speed_quantity(description: str) -> dict[str, Any]:
    """The schema of a speed, positive and at most what ArduCopter flies GUIDED targets at."""
    return _quantity("speed", description, above=0.0, maximum=_SPEED_MAX_MPS,
                     usual=(None, _SPEED_USUAL_MPS), why=_SPEED_WHY)


def speed_property() -> dict[str, Any]:
    """The schema of an optional ``speed`` limit on the way."""
    return speed_quantity("Speed limit on the way; absent: the vehicle's default.")


def optional_quantity(params: Mapping[str, Any], name: str) -> float | None:
    """An optional quantity parameter with no default, in SI, or None when absent."""
    value = params.get(name)
    return None if value is None else float(value)


# --- geometry helpers ----------------------------------------------------------------------


def estimate(view: TargetView | None, lead_s: float = 0.0) -> XY | None:
    """A target's estimate (x, y), predicted ``lead_s`` seconds ahead, or None if it has none."""
    if view is None or view.x_m is None or view.y_m is None:
        return None
    return (view.x_m + view.vx_mps * lead_s, view.y_m + view.vy_mps * lead_s)


def horizontal_distance(ctx: MotionContext, xy: XY) -> float:
    """The drone's distance from ``xy`` over the ground, metres."""
    return math.hypot(ctx.drone.x_m - xy[0], ctx.drone.y_m - xy[1])


# --- the shared lifecycle ------------------------------------------------------------------


class Motion(ABC):
    """Shared behaviour: lazy start, dt bookkeeping, holding position, the parameter checks.

    Subclasses set ``description``, ``params_schema`` and ``_entry_point``, read their
    parameters in ``__init__``, and implement ``_setpoint`` (and ``_reset`` if they track
    anything). ``check`` already covers a parameter named ``altitude`` (inside the band) and
    one named ``sensor`` (names a sensor of the mission).
    """

    description: ClassVar[str]
    params_schema: ClassVar[Mapping[str, Any]]
    _entry_point: ClassVar[str]
    # Flies relative to the focus target: validate warns (W203) where a phase flying it can be
    # entered before a focus is set.
    uses_focus: ClassVar[bool] = False

    def __init__(self, params: Mapping[str, Any]) -> None:
        self._params = dict(params)
        self._started = False
        self._last_time_s: float | None = None
        self._held_xy: XY | None = None

    def check(self, mission: MissionView) -> list[ParamProblem]:
        """Problems with the parameters for ``mission``; empty when all is well.

        Called by ``validate``, offline. Reads only ``mission.field`` and ``mission.sensors``.
        """
        problems: list[ParamProblem] = []
        altitude = self._params.get("altitude")
        if altitude is not None:
            problems += _altitude_problems(mission.field, "altitude", float(altitude))
        sensor = self._params.get("sensor")
        if sensor is not None and sensor not in mission.sensors:
            problems.append(_unknown_sensor(str(sensor), list(mission.sensors)))
        return problems

    def start(self, ctx: MotionContext) -> None:
        """Called when the phase is entered: forget the last run and reset from ``ctx``.

        Raises:
            PluginError: The primitive needs a sensor that ``ctx.sensors`` lacks.
            ValueError: The sensor's footprint is too small to plan with (lawnmower).
        """
        self._started = True
        self._last_time_s = None
        self._held_xy = None
        self._reset(ctx)

    def step(self, ctx: MotionContext) -> Setpoint:
        """Called every tick while the phase is current: the setpoint to fly to.

        Starts the primitive first if ``start`` was not called. The time since the previous
        step comes from ``ctx.time_s`` only; it is 0 on the first step and never negative.

        Raises:
            PluginError: The primitive needs a sensor that ``ctx.sensors`` lacks.
            ValueError: The sensor's footprint is too small to plan with (lawnmower).
        """
        if not self._started:
            self.start(ctx)
        dt_s = 0.0
        now = ctx.time_s
        if math.isfinite(now):
            if self._last_time_s is not None:
                dt_s = max(0.0, now - self._last_time_s)
            # Keep the latest time seen, so a clock that steps back cannot count time twice.
            self._last_time_s = now if self._last_time_s is None else max(now, self._last_time_s)
        return self._setpoint(ctx, dt_s)

    def stop(self) -> None:
        """Called when the phase is left; the next ``step`` starts afresh."""
        self._started = False

    # An optional hook, not an abstract one: most primitives track nothing.
    def _reset(self, ctx: MotionContext) -> None:  # noqa: B027
        """Reset the tracked variables from ``ctx`` (on ``start``); none by default."""

    @abstractmethod
    def _setpoint(self, ctx: MotionContext, dt_s: float) -> Setpoint:
        """The setpoint for this tick, ``dt_s`` seconds after the previous one."""

    def _focus_or_hold(self, ctx: MotionContext, lead_s: float = 0.0) -> tuple[XY, bool]:
        """Where to be over the focus target, and whether it has an estimate.

        Returns:
            The focus's estimate predicted ``lead_s`` seconds ahead and True; without an
            estimate, the drone's (x, y) when it went missing and False (holding there rather
            than chasing the drone's own drift).
        """
        xy = estimate(ctx.focus_target, lead_s)
        if xy is not None:
            self._held_xy = None
            return xy, True
        if self._held_xy is None:
            self._held_xy = (ctx.drone.x_m, ctx.drone.y_m)
        return self._held_xy, False

    def _sensor(self, ctx: MotionContext) -> Sensor:
        """The sensor named by the ``sensor`` parameter.

        Raises:
            PluginError: The mission has no such sensor (``check`` reports it beforehand).
        """
        name = str(self._params["sensor"])
        sensor = ctx.sensors.get(name)
        if sensor is None:
            raise PluginError(f"{self._entry_point}: no sensor named {name!r} in the mission",
                              kind="motions", name=self._entry_point)
        return sensor


def _altitude_problems(field: Field, param: str, altitude_m: float) -> list[ParamProblem]:
    low, high = field.altitude_min_m, field.altitude_max_m
    hint = (f"choose an altitude from {format_quantity(low, LENGTH)} to "
            f"{format_quantity(high, LENGTH)}, the field's altitude band")
    value = format_quantity(altitude_m, LENGTH)
    if altitude_m > high + _EPS_M:
        return [ParamProblem(param, f"{param} {value} is above the band's top, "
                             f"{format_quantity(high, LENGTH)}", hint)]
    if altitude_m < low - _EPS_M:
        return [ParamProblem(param, f"{param} {value} is below the band's bottom, "
                             f"{format_quantity(low, LENGTH)}", hint)]
    return []


def _unknown_sensor(name: str, known: list[str]) -> ParamProblem:
    if not known:
        return ParamProblem("sensor", f"no sensor named {name!r}: the mission has none",
                            "declare the camera under sensors:", code="E204")
    close = difflib.get_close_matches(name, known, n=1)
    listing = f"sensors: {', '.join(known)}"
    hint = f"did you mean {close[0]!r}? {listing}" if close else listing
    return ParamProblem("sensor", f"no sensor named {name!r}", hint, code="E204")
