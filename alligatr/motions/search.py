"""Searching the field: ``goto_center`` (boundary control) and ``lawnmower`` (the search).

Both fly the field as a whole, from its geometry and a sensor's footprint, without reading
the targets.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, NamedTuple

from alligatr.api import MotionContext, ParamProblem, Setpoint
from alligatr.geometry import nearest, rect_corners, wrap_angle
from alligatr.mission.model import Field, Sensor
from alligatr.mission.schema import quantity_property as _quantity
from alligatr.motions.common import (
    XY,
    MissionView,
    Motion,
    horizontal_distance,
    optional_quantity,
    params_object,
    sensor_property,
    speed_property,
)
from alligatr.safety import reachable_xy
from alligatr.units import LENGTH, format_quantity

# A lawnmower with more legs than this comes from a broken sensor (a near-zero field of view),
# not from a real field; refusing it keeps a bad camera from building millions of waypoints.
_MAX_LEGS = 10_000


def _boustrophedon(field: Field, start: XY, spacing_m: float) -> tuple[list[XY], float]:
    """The lawnmower's waypoints and the legs' direction (radians, 0 or pi/2).

    The field's corners are relabelled so that the one nearest ``start`` is (x1, y1) (report
    2.3.4): the pattern's local axes point from that corner into the field. Legs run edge to
    edge parallel to the field's longer side (fewer turns), alternate in direction, and sit
    at most ``spacing_m`` apart, the first and last half a spacing in from the edges; a field
    narrower than one spacing gets one leg down its middle.
    """
    corner = nearest(rect_corners(field.width_m, field.length_m), *start)
    sign_x = 1.0 if corner[0] == 0.0 else -1.0
    sign_y = 1.0 if corner[1] == 0.0 else -1.0
    legs_along_x = field.width_m >= field.length_m
    leg_m, span_m = ((field.width_m, field.length_m) if legs_along_x
                     else (field.length_m, field.width_m))
    count = _leg_count(field, spacing_m)
    if count > _MAX_LEGS:
        raise ValueError(f"{_legs(count)} legs of {spacing_m:.3g} m; the footprint is too small")
    if count == 1:
        offsets = [span_m / 2.0]
    else:
        count = int(count)
        # Spreading ceil(span / spacing) legs evenly makes the gaps at most one spacing.
        gap_m = (span_m - spacing_m) / (count - 1)
        offsets = [spacing_m / 2.0 + i * gap_m for i in range(count)]
    waypoints: list[XY] = []
    for i, v in enumerate(offsets):
        for u in ((0.0, leg_m) if i % 2 == 0 else (leg_m, 0.0)):
            du, dv = (u, v) if legs_along_x else (v, u)
            waypoints.append((corner[0] + sign_x * du, corner[1] + sign_y * dv))
    return waypoints, (0.0 if legs_along_x else math.pi / 2.0)


def _leg_count(field: Field, spacing_m: float) -> float:
    """How many legs :func:`_boustrophedon` lays ``spacing_m`` apart over ``field``.

    The legs run along the longer side, so they are spread across the shorter one; a field
    narrower than one spacing takes one. Infinite for a spacing of zero.
    """
    span_m = min(field.width_m, field.length_m)
    if spacing_m >= span_m:
        return 1
    if spacing_m <= 0.0:
        return math.inf
    return math.ceil(span_m / spacing_m)


def _legs(count: float) -> str:
    return "infinitely many" if math.isinf(count) else str(int(count))


class GotoCenter(Motion):
    """Boundary control: fly to the field's centre, at ``altitude`` or mid-band."""

    description = "Fly to the centre of the field."
    params_schema = params_object({
        "altitude": _quantity("length", "Altitude to fly at; absent: the middle of the band.",
                              above=0.0),
        "speed": speed_property(),
    })
    _entry_point = "goto_center"

    def __init__(self, params: Mapping[str, Any]) -> None:
        super().__init__(params)
        self._altitude_m = optional_quantity(params, "altitude")
        self._speed_mps = optional_quantity(params, "speed")

    def _setpoint(self, ctx: MotionContext, dt_s: float) -> Setpoint:
        field = ctx.field
        altitude_m = self._altitude_m
        if altitude_m is None:
            altitude_m = (field.altitude_min_m + field.altitude_max_m) / 2.0
        x, y = field.center_m
        return Setpoint(x, y, altitude_m, speed_mps=self._speed_mps)


class _Pattern(NamedTuple):
    """A lawnmower's geometry: what ``start`` flies and ``check`` checks."""

    altitude_m: float
    swath_m: float  # the footprint's width across the legs
    spacing_m: float  # between neighbouring legs: the swath less the overlap
    wide_is_x: bool  # the image's x-axis lies across the legs


class Lawnmower(Motion):
    """Search: a boustrophedon over the whole field, from the corner nearest the drone.

    On ``start`` the waypoints are built (see ``waypoints``); each step flies to the current
    one and moves on once the drone is within ``tolerance`` of it horizontally. After the
    last waypoint the pattern restarts from the first.

    Attributes:
        waypoints: The pattern's (x, y) waypoints in flying order, metres in the field frame
            (empty before the first ``start``).
        waypoint_index: The index of the waypoint being flown to.
    """

    description = "Sweep the field leg by leg, from the corner nearest the drone."
    params_schema = params_object({
        "sensor": sensor_property("whose footprint sets the spacing of the legs"),
        "altitude": _quantity("length", "Altitude of the search; absent: the top of the band, "
                              "less the altimeter's error (navigation.altitude_sigma).",
                              above=0.0),
        "overlap": _quantity("number", "Fraction of the footprint's width that neighbouring "
                             "legs share, from 0 to 0.9.", default=0.2, minimum=0.0,
                             maximum=0.9),
        "tolerance": _quantity("length", "Horizontal distance at which a waypoint counts as "
                               "reached.", default="1 m", above=0.0),
        "speed": speed_property(),
    }, "sensor")
    _entry_point = "lawnmower"

    def __init__(self, params: Mapping[str, Any]) -> None:
        super().__init__(params)
        self._altitude_param_m = optional_quantity(params, "altitude")
        self._overlap = float(params["overlap"])
        self._tolerance_m = float(params["tolerance"])
        self._speed_mps = optional_quantity(params, "speed")
        self._waypoints: list[XY] = []
        self._index = 0
        self._altitude_m = 0.0
        self._yaw_rad = 0.0

    @property
    def waypoints(self) -> list[XY]:
        """The pattern's (x, y) waypoints in flying order (a copy)."""
        return list(self._waypoints)

    @property
    def waypoint_index(self) -> int:
        """The index in ``waypoints`` of the waypoint being flown to."""
        return self._index

    def check(self, mission: MissionView) -> list[ParamProblem]:
        """As for every primitive, and a footprint too small to sweep the field with.

        The pattern is the one ``start`` will build, from the mission's field and sensor at
        the search altitude: a sensor whose field of view needs more than the leg limit
        would fail at the first step, so ``validate`` reports it instead.
        """
        problems = super().check(mission)
        name = str(self._params["sensor"])
        sensor = mission.sensors.get(name)
        if sensor is None:
            return problems  # reported as an unknown sensor
        pattern = self._pattern(mission.field, sensor)
        legs = _leg_count(mission.field, pattern.spacing_m)
        if legs > _MAX_LEGS:
            problems.append(ParamProblem(
                "sensor",
                f"the field of view of sensor {name!r} is too small to sweep the field: at "
                f"{format_quantity(pattern.altitude_m, LENGTH)} its footprint is "
                f"{format_quantity(pattern.swath_m, LENGTH)} wide, so the lawnmower would "
                f"fly {_legs(legs)} legs; at most {_MAX_LEGS} are allowed",
                f"check sensors.{name}.fov (in degrees, such as [102 deg, 67 deg]) or search "
                "higher"))
        return problems

    def _pattern(self, field: Field, sensor: Sensor) -> _Pattern:
        """The altitude, swath and spacing of the legs for ``field`` and ``sensor``."""
        altitude_m = (field.flying_band_m[1] if self._altitude_param_m is None
                      else self._altitude_param_m)
        along_x_m, along_y_m = sensor.footprint_m(altitude_m)
        # The image axis with the wider footprint goes across the legs: the swath is then as
        # wide as the camera allows, so the field takes the fewest legs and the least time. A
        # multirotor flies sideways as well as forwards, and along the leg the footprint only
        # has to outrun the drone, which at 30 frames a second it does by far.
        wide_is_x = along_x_m >= along_y_m
        swath_m = along_x_m if wide_is_x else along_y_m
        return _Pattern(altitude_m, swath_m, swath_m * (1.0 - self._overlap), wide_is_x)

    def _reset(self, ctx: MotionContext) -> None:
        field = ctx.field
        pattern = self._pattern(field, self._sensor(ctx))
        self._altitude_m = pattern.altitude_m
        self._waypoints, leg_rad = _boustrophedon(
            field, (ctx.drone.x_m, ctx.drone.y_m), pattern.spacing_m)
        # One heading for the whole pattern: the footprint is symmetric, so flying the return
        # legs backwards covers the same ground and spares a half-turn at every leg's end.
        self._yaw_rad = wrap_angle(leg_rad + (math.pi / 2.0 if pattern.wide_is_x else 0.0))
        self._index = 0

    def _setpoint(self, ctx: MotionContext, dt_s: float) -> Setpoint:
        # One waypoint per tick at most: a tolerance wider than the legs' spacing must not
        # spin through the whole list in one call.
        # Judged against the point the engine's clamp will really send: a waypoint on the
        # field's edge is flown to a metre inside it.
        target = reachable_xy(*self._waypoints[self._index], ctx.field)
        if horizontal_distance(ctx, target) <= self._tolerance_m:
            self._index = (self._index + 1) % len(self._waypoints)
        x, y = self._waypoints[self._index]
        return Setpoint(x, y, self._altitude_m, yaw_rad=self._yaw_rad,
                        speed_mps=self._speed_mps)
