"""The built-in motion primitives: one per phase of the reference mission (report 2.3.4).

Each class turns the drone's state, the targets' estimates and its own tracked variables into
a :class:`~alligatr.api.Setpoint` once per planner tick. Everything is in the field frame: ENU
metres with the origin at the field's south-west corner, x east, y north, z up from the pad's
ground; yaw in radians from east, counter-clockwise; time in seconds from ``ctx.time_s``.

The camera looks straight down with the image's x-axis along the body's x-axis (the yaw
direction), so a sensor's ``fov_rad[0]`` spans ground along the yaw direction and
``fov_rad[1]`` across it. A sensor's ``mount_rad`` is not applied here.

No primitive clamps its setpoints: the engine passes every one through
:func:`alligatr.safety.clamp`, which is the only place the geofence is enforced. The legs
between the pad and the field (``climb``, ``return_home``) are marked ``transit``.
"""

from __future__ import annotations

import difflib
import math
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar, Literal, NamedTuple, Protocol

from alligatr.api import MotionContext, ParamProblem, Setpoint, TargetView
from alligatr.errors import PluginError
from alligatr.geometry import nearest, rect_corners, wrap_angle
from alligatr.mission.model import Field, Sensor
from alligatr.mission.schema import quantity_property as _quantity
from alligatr.safety import reachable_xy
from alligatr.units import LENGTH, format_quantity

XY = tuple[float, float]
JointStage = Literal["rise", "spin", "descend"]

# Joint's rise counts as done within this height of the top of the band: the band is metres
# deep and the autopilot's altitude hold wanders by decimetres, so 1 m is reached but tight.
_VERTICAL_TOLERANCE_M = 1.0

# Joint's yaw: the yaws tried over the half turn (3 degrees apart) before a golden-section
# search, and how close to the best altitude (or ground left) counts as equally good.
_YAW_STEPS = 60
_YAW_TOLERANCE_M = 0.5
# Joint's descent: the share of climb_step it comes down by on a tick with every target in view.
_SETTLE_SHARE = 0.2
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
_GOLDEN_ITERATIONS = 12
# A lawnmower with more legs than this comes from a broken sensor (a near-zero field of view),
# not from a real field; refusing it keeps a bad camera from building millions of waypoints.
_MAX_LEGS = 10_000
# Slack for comparing lengths that went through unit conversion (30 ft is 9.144 m both as a
# parameter and as the band's bottom, but the two may differ in the last bit).
_EPS_M = 1e-9


class _MissionView(Protocol):
    """The part of a mission that ``check`` reads.

    A :class:`~alligatr.mission.model.Mission` has it, and so does any stand-in with the same
    two attributes.
    """

    @property
    def field(self) -> Field: ...

    @property
    def sensors(self) -> Mapping[str, Sensor]: ...


# --- parameter schemas ---------------------------------------------------------------------


def _object(properties: dict[str, dict[str, Any]], *required: str) -> Mapping[str, Any]:
    """A closed parameters object: unknown keys are errors, ``required`` must be given."""
    schema: dict[str, Any] = {"type": "object", "additionalProperties": False,
                              "properties": properties}
    if required:
        schema["required"] = list(required)
    return schema


def _sensor_property(purpose: str) -> dict[str, Any]:
    return {"type": "string", "minLength": 1,
            "description": f"The sensor (a name under sensors:) {purpose}."}


# ArduCopter flies GUIDED position targets at WPNAV_SPEED: 10 m/s by default, 20 m/s at most
# (AC_WPNav.cpp's @Range: 20 2000, in cm/s).
_SPEED_MAX_MPS = 20.0
_SPEED_USUAL_MPS = 10.0
_SPEED_WHY = ("ArduCopter flies GUIDED targets at WPNAV_SPEED, 10 m/s by default and 20 m/s at "
              "most")


def _speed(description: str) -> dict[str, Any]:
    return _quantity("speed", description, above=0.0, maximum=_SPEED_MAX_MPS,
                     usual=(None, _SPEED_USUAL_MPS), why=_SPEED_WHY)


def _speed_property() -> dict[str, Any]:
    return _speed("Speed limit on the way; absent: the vehicle's default.")


def _optional(params: Mapping[str, Any], name: str) -> float | None:
    """An optional quantity parameter with no default, in SI, or None when absent."""
    value = params.get(name)
    return None if value is None else float(value)


# --- geometry helpers ----------------------------------------------------------------------


def _estimate(view: TargetView | None, lead_s: float = 0.0) -> XY | None:
    """A target's estimate (x, y), predicted ``lead_s`` seconds ahead, or None if it has none."""
    if view is None or view.x_m is None or view.y_m is None:
        return None
    return (view.x_m + view.vx_mps * lead_s, view.y_m + view.vy_mps * lead_s)


def _estimates(ctx: MotionContext) -> list[tuple[XY, bool]]:
    """Every target's estimate with whether it is in view, in pursuit order."""
    out: list[tuple[XY, bool]] = []
    for view in ctx.targets.values():
        xy = _estimate(view)
        if xy is not None:
            out.append((xy, view.in_view))
    return out


def _horizontal_distance(ctx: MotionContext, xy: XY) -> float:
    return math.hypot(ctx.drone.x_m - xy[0], ctx.drone.y_m - xy[1])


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


def _image_spread(points: Sequence[XY], yaw_rad: float) -> tuple[float, float]:
    """The half-sizes along image x and y of the points' bounding box at ``yaw_rad``."""
    cos_y, sin_y = math.cos(yaw_rad), math.sin(yaw_rad)
    x0, y0 = points[0]
    lo_a = hi_a = x0 * cos_y + y0 * sin_y
    lo_b = hi_b = -x0 * sin_y + y0 * cos_y
    for x, y in points[1:]:
        a = x * cos_y + y * sin_y
        b = -x * sin_y + y * cos_y
        if a < lo_a:
            lo_a = a
        elif a > hi_a:
            hi_a = a
        if b < lo_b:
            lo_b = b
        elif b > hi_b:
            hi_b = b
    return (hi_a - lo_a) / 2.0, (hi_b - lo_b) / 2.0


def _image_extents(points: Sequence[XY], yaw_rad: float) -> tuple[XY, float, float]:
    """The points' bounding box in the image frame of a camera yawed ``yaw_rad``.

    Returns:
        The box's centre (x, y) in the field frame and its half-sizes along image x and y,
        metres.
    """
    cos_y, sin_y = math.cos(yaw_rad), math.sin(yaw_rad)
    a = [x * cos_y + y * sin_y for x, y in points]     # along image x
    b = [-x * sin_y + y * cos_y for x, y in points]    # along image y
    mid_a, mid_b = (max(a) + min(a)) / 2.0, (max(b) + min(b)) / 2.0
    centre = (mid_a * cos_y - mid_b * sin_y, mid_a * sin_y + mid_b * cos_y)
    return centre, (max(a) - min(a)) / 2.0, (max(b) - min(b)) / 2.0


# --- the shared lifecycle ------------------------------------------------------------------


class _Motion(ABC):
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

    def check(self, mission: _MissionView) -> list[ParamProblem]:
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
        xy = _estimate(ctx.focus_target, lead_s)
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


# --- the primitives ------------------------------------------------------------------------


class Climb(_Motion):
    """Take-off: straight up from where the drone stands to ``altitude``.

    The (x, y) is the drone's at ``start``, so the climb is vertical even if it drifts. The
    setpoint is ``transit``: the pad is outside the field and below the band.
    """

    description = "Climb straight up from the pad to an altitude."
    params_schema = _object({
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


class GotoCenter(_Motion):
    """Boundary control: fly to the field's centre, at ``altitude`` or mid-band."""

    description = "Fly to the centre of the field."
    params_schema = _object({
        "altitude": _quantity("length", "Altitude to fly at; absent: the middle of the band.",
                              above=0.0),
        "speed": _speed_property(),
    })
    _entry_point = "goto_center"

    def __init__(self, params: Mapping[str, Any]) -> None:
        super().__init__(params)
        self._altitude_m = _optional(params, "altitude")
        self._speed_mps = _optional(params, "speed")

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


class Lawnmower(_Motion):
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
    params_schema = _object({
        "sensor": _sensor_property("whose footprint sets the spacing of the legs"),
        "altitude": _quantity("length", "Altitude of the search; absent: the top of the band.",
                              above=0.0),
        "overlap": _quantity("number", "Fraction of the footprint's width that neighbouring "
                             "legs share, from 0 to 0.9.", default=0.2, minimum=0.0,
                             maximum=0.9),
        "tolerance": _quantity("length", "Horizontal distance at which a waypoint counts as "
                               "reached.", default="1 m", above=0.0),
        "speed": _speed_property(),
    }, "sensor")
    _entry_point = "lawnmower"

    def __init__(self, params: Mapping[str, Any]) -> None:
        super().__init__(params)
        self._altitude_param_m = _optional(params, "altitude")
        self._overlap = float(params["overlap"])
        self._tolerance_m = float(params["tolerance"])
        self._speed_mps = _optional(params, "speed")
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

    def check(self, mission: _MissionView) -> list[ParamProblem]:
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
        altitude_m = (field.altitude_max_m if self._altitude_param_m is None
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
        if _horizontal_distance(ctx, target) <= self._tolerance_m:
            self._index = (self._index + 1) % len(self._waypoints)
        x, y = self._waypoints[self._index]
        return Setpoint(x, y, self._altitude_m, yaw_rad=self._yaw_rad,
                        speed_mps=self._speed_mps)


class _OverFocus(_Motion):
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
    params_schema = _object({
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
    params_schema = _object({
        "altitude": _quantity("length", "Altitude to hover at.", default="30 ft", above=0.0),
    })
    _entry_point = "hold"


class Orbit(_Motion):
    """Coarse localization: circle the focus target's estimate at ``radius`` and ``speed``.

    The tracked angle ``theta`` (report 2.3.4) starts at the bearing from the estimate to the
    drone, so the orbit begins where the drone is, and advances by ``speed / radius`` radians
    a second, counter-clockwise for ``ccw``. The centre follows the estimate every tick.
    Without an estimate the drone holds its position and ``theta`` is forgotten, to be taken
    again from the drone's bearing when the estimate returns.

    With ``facing: target`` (the default) the nose points at the target, which puts it on the
    cameras' wide image axis (image x is body x): from 40 ft on a 15 ft circle the target is
    20 degrees off nadir, inside a 67 degree short side only with little room for the bank
    and an altimeter that reads high (one that reads 6 m high puts it 36 degrees off nadir).

    Attributes:
        theta_rad: The angle on the circle, from east, counter-clockwise, in [-pi, pi); None
            while there is no estimate to circle.
    """

    uses_focus = True

    description = "Circle the focus target at a radius and speed."
    params_schema = _object({
        "radius": _quantity("length", "Radius of the circle around the target.", above=0.0),
        "speed": _speed("Speed along the circle."),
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

    def check(self, mission: _MissionView) -> list[ParamProblem]:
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
        centre = _estimate(ctx.focus_target)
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


class Joint(_Motion):
    """Joint localization: see every estimated target at once, from as low as possible.

    Stages (report 2.3.4), in ``stage``:

    - ``rise``: to the top of the band over the centre of the estimates, at the yaw from
      which the footprint holds them all lowest (not always the long axis along the line
      between them: towards the diagonal is lower, see :meth:`_fitted_yaw`).
      Once there (within ``tolerance`` horizontally and 1 m vertically), ``descend`` if every
      estimated target is in view, else ``spin``.
    - ``spin``: turn at ``yaw_rate``, counter-clockwise, until every estimated target is in
      view, then ``descend``.
    - ``descend``: to the lowest altitude, within the band, at which every estimate with
      ``margin`` of ground around it lies inside the footprint at that yaw; stays. A
      tick on which some target is out of view raises that altitude by ``climb_step`` (an
      altimeter that reads high puts the camera lower than the drone believes, and a target
      may have driven off), and a tick with all in view lowers it by a fifth of that (a
      footprint that lost a target once will again, so it comes back down slowly); at the
      top of the band with some target unseen for ``patience`` (seen now and then is enough:
      near the edge of the footprint a target flickers), ``spin`` again.

    The centre is that of the estimates' bounding box in the image frame, which for two
    targets is their midpoint. With fewer than two estimates, hover at the top of the band
    over the one estimate, or the field's centre; the stage waits.

    Attributes:
        stage: ``rise``, ``spin`` or ``descend``.
    """

    description = "Rise, spin until every target is in view, then descend as low as that allows."
    params_schema = _object({
        "sensor": _sensor_property("whose footprint must hold every target"),
        "margin": _quantity("length", "Ground kept between a target and the footprint's edge.",
                            default="3 m", minimum=0.0),
        "yaw_rate": _quantity("angular rate", "Turn rate while spinning to find the targets.",
                              default="20 deg/s", above=0.0, maximum=math.radians(1080),
                              usual=(None, math.radians(90)),
                              why="ArduCopter's yaw rate (ATC_RATE_Y_MAX) goes to 1080 deg/s; "
                              "a camera turning faster than 90 deg/s blurs its frames"),
        "tolerance": _quantity("length", "Horizontal distance at which the point over the "
                               "targets counts as reached.", default="1 m", above=0.0),
        "climb_step": _quantity("length", "How much higher to go, per tick, while a target is "
                                "out of view during the descent.", default="0.5 m",
                                minimum=0.0),
        "patience": _quantity("time", "How long a target may stay out of view at the top of "
                              "the band before spinning to find it again.", default="5 s",
                              minimum=0.0),
    }, "sensor")
    _entry_point = "joint"

    def __init__(self, params: Mapping[str, Any]) -> None:
        super().__init__(params)
        self._margin_m = float(params["margin"])
        self._yaw_rate_radps = float(params["yaw_rate"])
        self._tolerance_m = float(params["tolerance"])
        self._climb_step_m = float(params.get("climb_step", 0.5))
        self._patience_s = float(params.get("patience", 5.0))
        self._stage: JointStage = "rise"
        self._spin_yaw_rad = 0.0
        self._extra_m = 0.0
        self._unseen_s: dict[str, float] = {}

    @property
    def stage(self) -> JointStage:
        """The current stage: ``rise``, ``spin`` or ``descend``."""
        return self._stage

    def _reset(self, ctx: MotionContext) -> None:
        self._stage = "rise"
        self._extra_m = 0.0
        self._unseen_s = {}

    def _setpoint(self, ctx: MotionContext, dt_s: float) -> Setpoint:
        field = ctx.field
        top_m = field.altitude_max_m
        seen = _estimates(ctx)
        points = [xy for xy, _ in seen]
        if len(points) < 2:
            x, y = points[0] if points else field.center_m
            return Setpoint(x, y, top_m)
        sensor = self._sensor(ctx)
        yaw_rad = self._fitted_yaw(points, sensor, top_m, ctx.drone.yaw_rad)
        centre, half_x_m, half_y_m = _image_extents(points, yaw_rad)
        all_in_view = all(in_view for _, in_view in seen)
        if self._stage == "rise":
            if (_horizontal_distance(ctx, centre) <= self._tolerance_m
                    and abs(ctx.drone.z_m - top_m) <= _VERTICAL_TOLERANCE_M):
                self._stage = "descend" if all_in_view else "spin"
                self._spin_yaw_rad = yaw_rad
        elif self._stage == "spin":
            if all_in_view:
                self._stage = "descend"
                self._unseen_s = {}
            else:
                self._spin_yaw_rad = wrap_angle(self._spin_yaw_rad + self._yaw_rate_radps * dt_s)
        if self._stage == "spin":
            return Setpoint(*centre, top_m, yaw_rad=self._spin_yaw_rad)
        if self._stage == "rise":
            return Setpoint(*centre, top_m, yaw_rad=yaw_rad)
        # The footprint's half-size along each image axis is altitude * tan(fov / 2); each
        # axis needs the estimates' half-spread plus the margin, so the higher need wins.
        tan_x, tan_y = (math.tan(f / 2.0) for f in sensor.fov_rad)
        need_m = max((half_x_m + self._margin_m) / tan_x, (half_y_m + self._margin_m) / tan_y)
        unseen = self._unseen_s
        for name, view in ctx.targets.items():
            if view.has_estimate:
                unseen[name] = 0.0 if view.in_view else unseen.get(name, 0.0) + dt_s
        if all_in_view:
            self._extra_m = max(0.0, self._extra_m - _SETTLE_SHARE * self._climb_step_m)
        else:
            self._extra_m += self._climb_step_m
            if (need_m + self._extra_m >= top_m
                    and max(unseen.values(), default=0.0) >= self._patience_s):
                self._stage, self._spin_yaw_rad = "spin", yaw_rad
                self._extra_m = 0.0
                self._unseen_s = {}
                return Setpoint(*centre, top_m, yaw_rad=yaw_rad)
        self._extra_m = min(self._extra_m, max(0.0, top_m - need_m))
        altitude_m = min(max(need_m + self._extra_m, field.altitude_min_m), top_m)
        return Setpoint(*centre, altitude_m, yaw_rad=yaw_rad)

    def _fitted_yaw(self, points: Sequence[XY], sensor: Sensor, top_m: float,
                    current_rad: float) -> float:
        """The yaw from which the footprint holds every estimate, with margin, lowest.

        The footprint's half-sizes grow with altitude by the tangents of the half fields of
        view, so at each yaw the need is the higher of the two axes' ``(half-spread + margin)
        / tangent``. Laying two targets along the long axis is not the best: turning the line
        towards the diagonal uses the short axis too, and brings the drone lower (for 20 m
        apart and a 3 m margin on the primary camera, about 21 degrees off the long axis and
        5 % lower). When no yaw fits them below the top of the band, the one that leaves the
        most ground around them at the top: two targets too far apart for the long axis often
        fit along the diagonal. A grid of :data:`_YAW_STEPS` over the half turn (the footprint
        is symmetric), then a golden-section search within a step of the chosen grid point: of the
        grid's local optima within :data:`_YAW_TOLERANCE_M` of the best, the one nearest the
        drone's heading, so noisy estimates never flip it between mirror-image optima.
        """
        tan_x, tan_y = (math.tan(f / 2.0) for f in sensor.fov_rad)
        margin_m = self._margin_m

        def need(yaw_rad: float) -> float:
            half_x, half_y = _image_spread(points, yaw_rad)
            return max((half_x + margin_m) / tan_x, (half_y + margin_m) / tan_y)

        def crowding(yaw_rad: float) -> float:  # minus the ground left at the top
            half_x, half_y = _image_spread(points, yaw_rad)
            return -min(top_m * tan_x - half_x, top_m * tan_y - half_y)

        step = math.pi / _YAW_STEPS
        grid = [k * step for k in range(_YAW_STEPS)]
        values = [need(y) for y in grid]
        cost = need
        if min(values) > top_m:
            cost = crowding
            values = [crowding(y) for y in grid]
        best = min(values)
        n = len(values)
        k = min((k for k, v in enumerate(values) if v <= best + _YAW_TOLERANCE_M
                 and v <= values[k - 1] and v <= values[(k + 1) % n]),
                key=lambda k: abs(wrap_angle(2.0 * (grid[k] - current_rad))))
        lo, hi = grid[k] - step, grid[k] + step
        for _ in range(_GOLDEN_ITERATIONS):
            a, b = hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo)
            if cost(a) <= cost(b):
                hi = b
            else:
                lo = a
        yaw_rad = wrap_angle((lo + hi) / 2.0)
        if abs(wrap_angle(yaw_rad - current_rad)) > math.pi / 2.0:
            yaw_rad = wrap_angle(yaw_rad + math.pi)
        return yaw_rad


class ReturnHome(_Motion):
    """Complete: fly back over the launch pad at ``altitude`` and hold for a manual landing.

    The setpoint is ``transit``: the pad is outside the field.
    """

    description = "Fly back over the launch pad and hold for a manual landing."
    params_schema = _object({
        "altitude": _quantity("length", "Altitude of the leg home.", above=0.0),
        "speed": _speed_property(),
    }, "altitude")
    _entry_point = "return_home"

    def __init__(self, params: Mapping[str, Any]) -> None:
        super().__init__(params)
        self._altitude_m = float(params["altitude"])
        self._speed_mps = _optional(params, "speed")

    def _setpoint(self, ctx: MotionContext, dt_s: float) -> Setpoint:
        x, y = ctx.field.home_m
        return Setpoint(x, y, self._altitude_m, speed_mps=self._speed_mps, transit=True)
